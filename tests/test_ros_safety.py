"""Tests of robot.ros.safety: every check, on plain stand-ins (no rclpy needed)."""

from types import SimpleNamespace

import numpy as np
import pytest
from helpers_ros import cloud

from nvp.errors import ConfigError
from robot.profile import load_profile
from robot.ros.safety import SafetyConfig, check_cloud, check_joint_state, check_pose, check_state_age, check_trajectory
from robot.trajectory import Trajectory, time_parameterize

ARM_JOINTS = load_profile("pr2").joints

Q0 = np.array([-0.99, -0.48, -1.36, -1.33, -1.03, -1.74, 2.54])


@pytest.fixture(scope="module")
def config():
    return SafetyConfig()


def planned(config, goal_offset=0.4, v_scale=0.5, a=2.0):
    goal = Q0 + goal_offset * np.array([1, 1, 1, 1, -1, 1, -1]) * 0.5
    return time_parameterize(np.vstack([Q0, goal]), v_scale * np.asarray(config.velocity), np.full(7, a))


def test_defaults_come_from_the_arm_model(config):
    assert config.joint_names == ARM_JOINTS
    assert config.upper[3] == pytest.approx(0.0) and config.velocity[0] == pytest.approx(2.088)
    with pytest.raises(ConfigError, match="limits"):
        SafetyConfig(joint_names=("a", "b"))
    with pytest.raises(ConfigError):
        SafetyConfig(acceleration=(1.0,) * 6)


def test_planned_trajectories_are_accepted_even_at_the_limits(config):
    assert check_trajectory(planned(config), ARM_JOINTS, Q0, config)
    # Timed exactly at the velocity and acceleration limits: still accepted (no false alarms).
    assert check_trajectory(planned(config, 1.0, 1.0, 4.0), ARM_JOINTS, Q0, config)


def test_position_limits(config):
    tr = planned(config)
    P = tr.positions.copy()
    P[-1, 3] = 0.2  # r_elbow_flex_joint's upper limit is 0
    v = check_trajectory(Trajectory(tr.times, P, tr.velocities), ARM_JOINTS, Q0, config)
    assert not v and "r_elbow_flex_joint" in v.reason and "limits" in v.reason


def test_velocity_limits_sent_and_by_finite_differences(config):
    tr = planned(config)
    V = tr.velocities.copy()
    V[5, 0] = 3.0
    v = check_trajectory(Trajectory(tr.times, tr.positions, V), ARM_JOINTS, Q0, config)
    assert not v and "velocity" in v.reason and "r_shoulder_pan_joint" in v.reason
    # Same positions in a tenth of the time, velocities claimed zero: caught by finite differences.
    fast = Trajectory(tr.times / 10, tr.positions, np.zeros_like(tr.velocities))
    v = check_trajectory(fast, ARM_JOINTS, Q0, config)
    assert not v and "finite difference" in v.reason


def test_acceleration_limits_sent_and_by_finite_differences(config):
    tr = planned(config, 1.0, 1.0, 5.0)  # 5 rad/s² > 4
    v = check_trajectory(tr, ARM_JOINTS, Q0, config)
    assert not v and "accelerates" in v.reason and "velocities sent" in v.reason
    fd_only = Trajectory(tr.times, tr.positions, np.zeros_like(tr.velocities) + 0.0)
    v = check_trajectory(fd_only, ARM_JOINTS, Q0, config)
    assert not v and "finite differences" in v.reason
    # A jump of 0.01 rad in 0.01 s from rest: 200 rad/s² at the start.
    jump = Trajectory(np.array([0.0, 0.01]), np.vstack([Q0, Q0 + 0.01]), np.zeros((2, 7)))
    assert not check_trajectory(jump, ARM_JOINTS, Q0, config)


def test_nan_and_bad_times(config):
    tr = planned(config)
    P = tr.positions.copy()
    P[3, 2] = np.nan
    v = check_trajectory(Trajectory(tr.times, P, tr.velocities), ARM_JOINTS, Q0, config)
    assert not v and "non-finite position at point 3" in v.reason
    t = tr.times.copy()
    t[4] = t[3]
    v = check_trajectory(Trajectory(t, tr.positions, tr.velocities), ARM_JOINTS, Q0, config)
    assert not v and "strictly increasing" in v.reason
    assert not check_trajectory(Trajectory(tr.times - 1.0, tr.positions, tr.velocities), ARM_JOINTS, Q0, config)
    assert not check_trajectory(Trajectory(np.zeros(0), np.zeros((0, 7)), np.zeros((0, 7))), ARM_JOINTS, Q0, config)


def test_joint_names(config):
    tr = planned(config)
    v = check_trajectory(tr, ("r_elbow_joint", *ARM_JOINTS[1:]), Q0, config)
    assert not v and "unknown joint" in v.reason
    v = check_trajectory(tr, (ARM_JOINTS[0], *ARM_JOINTS[:-1]), Q0, config)
    assert not v and "twice" in v.reason
    # Another column order is fine when the limits follow the names.
    perm = list(reversed(range(7)))
    assert check_trajectory(
        Trajectory(tr.times, tr.positions[:, perm], tr.velocities[:, perm]),
        [ARM_JOINTS[i] for i in perm],
        Q0[perm],
        config,
    )


def test_start_far_from_the_current_state(config):
    tr = planned(config)
    v = check_trajectory(tr, ARM_JOINTS, Q0 + np.array([0, 0, 0, 0, 0.2, 0, 0]), config)
    assert not v and "from the current state" in v.reason and "r_forearm_roll_joint" in v.reason
    assert not check_trajectory(tr, ARM_JOINTS, None, config)
    # A first point in the future is reached from the current state: that segment is checked too.
    hold = Trajectory(np.array([0.1]), (Q0 + 0.01)[None], np.zeros((1, 7)))
    assert check_trajectory(hold, ARM_JOINTS, Q0, config)
    snap = Trajectory(np.array([0.001]), (Q0 + 0.04)[None], np.zeros((1, 7)))
    assert not check_trajectory(snap, ARM_JOINTS, Q0, config)


def joint_state(names=ARM_JOINTS, position=None, velocity=()):
    position = list(Q0) if position is None else position
    return SimpleNamespace(name=list(names), position=list(position), velocity=list(velocity), effort=[])


def test_joint_states(config):
    assert check_joint_state(joint_state(), config)
    v = check_joint_state(joint_state(position=[*Q0[:6], np.nan]), config)
    assert not v and "non-finite" in v.reason
    v = check_joint_state(joint_state(names=[*ARM_JOINTS, "head_pan_joint"], position=[*Q0, 0.0]), config)
    assert not v and "unknown" in v.reason
    relaxed = SafetyConfig(allow_extra_joints=True)
    assert check_joint_state(joint_state(names=[*ARM_JOINTS, "head_pan_joint"], position=[*Q0, np.nan]), relaxed)
    v = check_joint_state(joint_state(position=Q0[:5]), config)
    assert not v and "positions" in v.reason
    v = check_joint_state(joint_state(velocity=[0.0] * 3), config)
    assert not v and "velocity" in v.reason
    v = check_joint_state(joint_state(names=ARM_JOINTS[:6], position=Q0[:6]), relaxed)
    assert not v and "lacks" in v.reason


def test_state_age(config):
    assert check_state_age(0.1, config)
    assert "stale" in check_state_age(2.0, config).reason
    assert "no joint state" in check_state_age(None, config).reason


def test_clouds(config):
    pts = np.random.default_rng(0).uniform(-1, 1, size=(50, 3))
    assert check_cloud(cloud(pts, extra=4), config, frames=("world",))
    bad = cloud(pts)
    bad.fields = [f for f in bad.fields if f.name != "y"]
    assert "no y field" in check_cloud(bad, config).reason
    bad = cloud(pts)
    bad.point_step = 10
    bad.row_step = 10 * 50
    assert "does not fit" in check_cloud(bad, config).reason
    bad = cloud(pts)
    bad.width = 60  # says more points than the data holds
    bad.row_step = 12 * 60
    assert "data bytes" in check_cloud(bad, config).reason
    huge = cloud(pts)
    huge.width, huge.height = 100_000, 100
    assert "more than" in check_cloud(huge, config).reason
    nan = np.vstack([pts, [np.nan, 0, 0]])
    assert "is_dense" in check_cloud(cloud(nan, dense=True), config).reason
    assert check_cloud(cloud(nan, dense=False), config)
    assert "coordinate" in check_cloud(cloud(np.vstack([pts, [1e3, 0, 0]])), config).reason
    assert "frame" in check_cloud(cloud(pts, frame="map"), config, frames=("world",)).reason


def pose(q, p=(0.5, 0.0, 1.0), frame="world"):
    return SimpleNamespace(
        header=SimpleNamespace(frame_id=frame),
        pose=SimpleNamespace(
            position=SimpleNamespace(x=p[0], y=p[1], z=p[2]),
            orientation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def test_poses(config):
    assert check_pose(pose((0, 0, 0, 1)), config, frames=("world",))
    assert "norm" in check_pose(pose((0, 0, 0, 1.1)), config).reason
    assert "non-finite" in check_pose(pose((0, 0, np.nan, 1)), config).reason
    assert "non-finite" in check_pose(pose((0, 0, 0, 1), p=(np.inf, 0, 0)), config).reason
    assert "frame" in check_pose(pose((0, 0, 0, 1), frame="odom"), config, frames=("world",)).reason


def test_joint_states_beyond_the_limits_are_rejected(config):
    # r_elbow_flex_joint's upper limit is 0: a little beyond is encoder noise, 0.5 rad is not.
    near = [*Q0[:3], 0.04, *Q0[4:]]
    assert check_joint_state(joint_state(position=near), config)
    v = check_joint_state(joint_state(position=[*Q0[:3], 0.5, *Q0[4:]]), config)
    assert not v and "r_elbow_flex_joint" in v.reason and "outside its limits" in v.reason
    assert not check_joint_state(joint_state(position=near), SafetyConfig(state_limit_tolerance=0.01))

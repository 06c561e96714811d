"""The one simulated arm (robot.sim_arm): run whole or over time, it moves through the same
states, counts collisions once per trajectory and renders from the camera pose it is at — with
any renderer and mesh source (here plain stand-ins: the robot layer needs no perception)."""

from dataclasses import dataclass

import numpy as np
import pytest

from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table
from robot.arm_interface import ArmInterface
from robot.kinematics import ArmKinematics
from robot.profile import load_profile
from robot.sim_arm import SimulatedArm, default_sim_scene
from robot.trajectory import Trajectory, time_parameterize

READY_Q = load_profile("pr2").ready_q

BOX = (
    np.array([[x, y, z] for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (-0.05, 0.05)]),
    np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1]]),
)


class Meshes:
    def mesh(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return BOX


@dataclass(frozen=True)
class Shot:
    points_world: np.ndarray
    points_cam: np.ndarray


class Renderer:
    """Returns the camera position as the one point it 'sees', and records its calls."""

    def __init__(self) -> None:
        self.poses: list[np.ndarray] = []

    def render(self, scene: Scene, db: Meshes, camera_pose: np.ndarray, rng: np.random.Generator) -> Shot:
        self.poses.append(camera_pose.copy())
        return Shot(camera_pose[None, :3, 3].copy(), np.zeros((1, 3)))


def make_arm(scene: Scene | None = None, q0: np.ndarray = READY_Q) -> tuple[SimulatedArm[Meshes], Renderer]:
    renderer = Renderer()
    arm = SimulatedArm(scene or Scene(Table()), Meshes(), renderer, np.random.default_rng(0), q0)
    return arm, renderer


def wrist_move(q0: np.ndarray, delta: float = 0.3) -> Trajectory:
    target = q0.copy()
    target[5] += delta
    return time_parameterize(np.vstack([q0, target]), np.full(7, 1.0), np.full(7, 2.0))


def test_is_an_arm_interface_and_renders_from_its_camera_pose():
    arm, renderer = make_arm()
    try:
        assert isinstance(arm, ArmInterface)
        shot = arm.capture()
        expected = ArmKinematics().camera_pose(READY_Q)
        np.testing.assert_allclose(shot.camera_pose, expected, atol=1e-5)
        np.testing.assert_allclose(renderer.poses[-1], shot.camera_pose)
        np.testing.assert_allclose(shot.points_world[0], expected[:3, 3], atol=1e-5)
        assert shot.stamp == 0.0
    finally:
        arm.close()


def test_execute_ends_at_the_last_sample_and_advances_the_clock():
    arm, _ = make_arm()
    try:
        traj = wrist_move(READY_Q)
        assert arm.execute(traj)
        np.testing.assert_allclose(arm.configuration(), traj.positions[-1])
        assert arm.executed == 1 and arm.collisions == 0
        assert arm.capture().stamp == pytest.approx(traj.duration)
    finally:
        arm.close()


def test_follow_samples_the_trajectory_over_time():
    arm, _ = make_arm()
    try:
        traj = wrist_move(READY_Q)
        assert not arm.begin(traj) and arm.moving
        before = arm.follow(-0.1)  # scheduled in the future: the arm waits where it is
        np.testing.assert_allclose(before.q, READY_Q)
        assert not before.finished
        mid = arm.follow(traj.duration / 2)
        np.testing.assert_allclose(mid.q, traj.sample(traj.duration / 2))
        np.testing.assert_allclose(mid.qd, traj.sample_velocity(traj.duration / 2))
        assert np.abs(mid.qd[5]) > 0 and not mid.finished
        end = arm.follow(traj.duration + 1.0)
        assert end.finished and not arm.moving and arm.executed == 1
        np.testing.assert_allclose(end.q, traj.positions[-1])
        np.testing.assert_allclose(end.qd, 0.0)
        np.testing.assert_allclose(arm.configuration(), traj.positions[-1])
    finally:
        arm.close()


def test_a_new_motion_preempts_and_halt_holds_the_position():
    arm, _ = make_arm()
    try:
        arm.begin(wrist_move(READY_Q))
        arm.follow(0.2)
        q = arm.configuration()
        assert arm.begin(wrist_move(q, -0.2))  # preempted the first
        arm.follow(0.1)
        arm.halt()
        held = arm.configuration()
        step = arm.follow(10.0)
        assert not arm.moving and not step.finished and arm.executed == 0
        np.testing.assert_allclose(step.q, held)
        np.testing.assert_allclose(arm.velocity, 0.0)
    finally:
        arm.close()


def test_a_collision_is_counted_once_per_trajectory_in_both_modes():
    kin = ArmKinematics()
    # An object right where the camera is at the ready pose: the wrist move starts in collision.
    pose = np.eye(4)
    pose[:3, 3] = kin.camera_pose(READY_Q)[:3, 3]
    arm, _ = make_arm(Scene(Table(), (PlacedObject("box", pose),)))
    try:
        traj = wrist_move(READY_Q)
        arm.execute(traj)
        assert arm.collisions == 1
        arm.execute(wrist_move(arm.configuration(), -0.3))
        assert arm.collisions == 2
        arm.begin(wrist_move(arm.configuration()))
        hits = [arm.follow(t).collided for t in np.linspace(0.0, 5.0, 40)]
        assert hits[0] and sum(hits) == 1 and arm.collisions == 3
    finally:
        arm.close()


def test_the_default_scene_stands_one_object_on_the_table_at_the_interest_position():
    scene = default_sim_scene(Meshes(), "box")
    (obj,) = scene.objects
    assert obj.name == "box"
    np.testing.assert_allclose(obj.pose[:2, 3], DEFAULT_INTEREST_XY)
    lowest = (obj.pose[:3, :3] @ BOX[0].T).T[:, 2].min() + obj.pose[2, 3]
    assert lowest == pytest.approx(scene.table.height, abs=1e-6)

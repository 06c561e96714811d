import numpy as np
import pytest

from nvp.errors import ConfigError
from nvp.scene import Scene, Table
from planning.motion.arm_motion import ArmMotionPlanner, MotionPlanConfig
from robot.kinematics import ArmKinematics
from robot.profile import load_profile
from robot.world import PyBulletWorld

READY_Q = load_profile("pr2").ready_q

# Two free configurations whose straight segment passes through the table.
A = np.array([-0.73, 0.3, -3.71, -1.87, 2.8, -1.75, 2.21])
B = np.array([0.18, 0.23, -1.71, -0.41, 1.14, -0.34, 1.62])


@pytest.fixture(scope="module")
def setup():
    kin = ArmKinematics()
    world = PyBulletWorld(scene=Scene(Table()))
    yield kin, world
    world.close()


def check_path(world, kin, path):
    assert kin.limits.contains(path).__bool__() if path.ndim == 1 else all(kin.limits.contains(q) for q in path)
    # Independent re-check at a finer resolution than the planner used.
    for a, b in zip(path[:-1], path[1:]):
        assert not world.segment_in_collision(a, b, resolution=0.005)


def test_plans_around_the_table(setup):
    kin, world = setup
    planner = ArmMotionPlanner(world, kin, MotionPlanConfig(timeout_s=5.0, seed=3))
    plan = planner.plan(A, B)
    assert plan.success, plan.reason
    assert plan.planner == "RRTConnect"  # the straight segment is blocked
    np.testing.assert_allclose(plan.path[0], A)
    np.testing.assert_allclose(plan.path[-1], B)
    check_path(world, kin, plan.path)
    assert np.all(np.abs(np.diff(plan.path, axis=0)) <= planner.config.interpolation_step + 1e-9)
    tr = plan.trajectory
    v_lim = planner.config.velocity_scale * kin.limits.velocity
    assert np.all(np.abs(tr.velocities) <= v_lim + 1e-9)
    check_path(world, kin, tr.positions)
    assert plan.joint_path_length >= np.linalg.norm(B - A) - 1e-9


def test_direct_segment_when_free(setup):
    kin, world = setup
    planner = ArmMotionPlanner(world, kin)
    goal = READY_Q + np.array([0.05, 0.0, 0.0, 0.05, 0.0, 0.0, 0.1])
    plan = planner.plan(READY_Q, goal)
    assert plan.success and plan.planner == "direct"
    check_path(world, kin, plan.path)


def test_failures_have_reasons(setup):
    kin, world = setup
    planner = ArmMotionPlanner(world, kin, MotionPlanConfig(timeout_s=0.2))
    in_table = np.array([0.15, 0.76, 0.6, -0.17, 1.56, -0.29, -1.59])
    res = planner.plan(READY_Q, in_table)
    assert not res.success and "goal configuration is in collision" in res.reason
    res = planner.plan(READY_Q, kin.limits.upper + 1.0)
    assert not res.success and "outside the joint limits" in res.reason
    res = planner.plan(np.full(7, np.nan), READY_Q)
    assert not res.success and "invalid" in res.reason


def test_timeout_is_a_failure_result(setup):
    kin, world = setup
    planner = ArmMotionPlanner(world, kin, MotionPlanConfig(timeout_s=0.001, try_direct=False))
    res = planner.plan(A, B)
    if res.success:  # planners may get lucky even in 1 ms; then the path must still be valid
        check_path(world, kin, res.path)
    else:
        assert "no path found" in res.reason


def test_execute_sets_the_arm_along_the_path(setup):
    kin, world = setup
    planner = ArmMotionPlanner(world, kin)
    goal = READY_Q + 0.05
    plan = planner.plan(READY_Q, goal)
    seen = []
    planner.execute(plan, on_state=lambda t, q: seen.append(q))
    np.testing.assert_allclose(world.configuration(), goal)
    assert len(seen) == len(plan.trajectory.times)


def test_unknown_planner(setup):
    kin, world = setup
    with pytest.raises(ConfigError, match="unknown planner"):
        ArmMotionPlanner(world, kin, MotionPlanConfig(planner="Teleport"))

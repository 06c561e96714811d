import numpy as np
import pytest

from nvp.errors import ConfigError
from nvp.scene import Table
from robot.ik import CameraIK, IKConfig, camera_pose_for
from robot.kinematics import ArmKinematics
from robot.obstacles import table_obstacle

CENTER = np.array([0.55, -0.30, 0.72])
TOP = np.array([-0.08, -0.13, 0.99])  # a viewpoint direction reachable at 0.5 m


@pytest.fixture(scope="module")
def ik():
    return CameraIK(ArmKinematics(), [table_obstacle(Table())])


def test_camera_pose_for_looks_at_the_centre_upright():
    d = np.array([-1.0, 0.2, 0.5])
    T = camera_pose_for(CENTER, d, 0.4)
    np.testing.assert_allclose(np.linalg.norm(T[:3, 3] - CENTER), 0.4)
    np.testing.assert_allclose(T[:3, 2], (CENTER - T[:3, 3]) / 0.4, atol=1e-12)
    assert T[:3, 1] @ np.array([0, 0, 1.0]) < 0  # image y (down) points down in the world
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) > 0


@pytest.mark.parametrize(
    "args",
    [
        (CENTER, np.zeros(3), 0.5),
        (CENTER, TOP, 0.0),
        (CENTER, TOP, -1.0),
        (np.array([np.nan, 0, 0]), TOP, 0.5),
        (CENTER, TOP, float("nan")),
    ],
)
def test_camera_pose_for_rejects_bad_viewpoints(args):
    with pytest.raises(ConfigError):
        camera_pose_for(*args)


def test_ik_reaches_a_reachable_viewpoint(ik):
    res = ik.solve_viewpoint(CENTER, TOP, 0.5)
    assert res.success, res.reason
    T = ik.kin.camera_pose(res.q)
    assert np.linalg.norm(T[:3, 3] - (CENTER + 0.5 * TOP / np.linalg.norm(TOP))) <= 0.005
    to_c = (CENTER - T[:3, 3]) / np.linalg.norm(CENTER - T[:3, 3])
    assert np.degrees(np.arccos(np.clip(T[:3, 2] @ to_c, -1, 1))) <= 2.0
    assert ik.kin.limits.contains(res.q)
    assert res.reason == "" and res.iterations > 0 and res.time_s > 0


def test_ik_reports_failure_with_a_reason_far_away(ik):
    res = ik.solve_viewpoint(CENTER + np.array([3.0, 0, 0]), TOP, 0.5)
    assert not res.success
    assert "out of reach" in res.reason
    assert res.q.shape == (7,)


def test_ik_reports_a_reason_for_an_unreachable_near_viewpoint(ik):
    # Behind the object, seen from the far side of the table: within the reach bound but not feasible.
    res = ik.solve_viewpoint(CENTER, np.array([1.0, 0.0, 0.1]), 0.3)
    assert not res.success
    assert any(k in res.reason for k in ("joint limit", "no convergence", "infeasible QP", "out of reach"))
    assert np.isfinite(res.position_error) and res.position_error > 0.005


def test_ik_invalid_targets_give_results_not_exceptions(ik):
    nan_pose = np.full((4, 4), np.nan)
    res = ik.solve(nan_pose, CENTER)
    assert not res.success and res.reason.startswith("invalid target")
    res = ik.solve_viewpoint(CENTER, TOP, -0.2)
    assert not res.success and res.reason.startswith("invalid target")


def test_ik_keeps_the_arm_off_the_table():
    # The constraint keeps every arm geom above the table slab, so a viewpoint grazing the table
    # top either succeeds with a clearance or fails; it never passes through the table.
    kin = ArmKinematics()
    ik = CameraIK(kin, [table_obstacle(Table())], IKConfig(restarts=1))
    res = ik.solve_viewpoint(CENTER, np.array([-0.9, -0.3, 0.05]), 0.35)
    if res.success:
        from nvp.scene import Scene
        from robot.world import PyBulletWorld

        with PyBulletWorld(scene=Scene(Table())) as w:
            assert not any(c.other == "table" for c in w.contacts(res.q))


def test_ik_is_deterministic_for_a_seed(ik):
    a = ik.solve_viewpoint(CENTER, np.array([-0.45, -0.87, 0.18]), 0.4, rng=np.random.default_rng(5))
    b = CameraIK(ik.kin, ik.obstacles).solve_viewpoint(
        CENTER, np.array([-0.45, -0.87, 0.18]), 0.4, rng=np.random.default_rng(5)
    )
    assert a.success == b.success
    np.testing.assert_allclose(a.q, b.q)

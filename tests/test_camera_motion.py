import numpy as np
import pytest

from nvp.errors import ConfigError
from nvp.geometry import make_transform
from nvp.scene import PlacedObject, Scene, Table
from perception.shapes import box as cube
from planning.motion.arm_stack import build_arm_stack
from planning.motion.camera_motion import RadiusConfig
from robot.ik import camera_pose_for
from robot.profile import load_profile

READY_Q = load_profile("pr2").ready_q

CENTER = np.array([0.55, -0.30, 0.72])
D = np.array([-0.56, -0.67, 0.49])  # reachable at 0.4 and 0.5 m
D = D / np.linalg.norm(D)


def box(h: float) -> tuple[np.ndarray, np.ndarray]:
    """A cube of half-size ``h`` centred at the origin."""
    return cube((2 * h, 2 * h, 2 * h))


def test_candidates_nearest_first():
    r = RadiusConfig(rho=0.5, rho_min=0.3, rho_max=0.8, step=0.1)
    assert r.candidates() == [0.5, 0.4, 0.6, 0.3, 0.7, 0.8]
    with pytest.raises(ConfigError):
        r.candidates(0.0)
    with pytest.raises(ConfigError):
        RadiusConfig(rho_min=0.9, rho_max=0.3)


def test_reaches_the_preferred_radius_when_free():
    stack = build_arm_stack(Scene(Table()), radii=RadiusConfig(rho=0.5, step=0.1))
    stack.world.set_configuration(READY_Q)
    move = stack.mover.move_camera_to(CENTER, D, READY_Q)
    assert move.success, move.reason
    assert move.radius == 0.5
    np.testing.assert_allclose(stack.world.configuration(), move.q)  # executed
    T = stack.world.camera_pose()
    assert np.linalg.norm(T[:3, 3] - (CENTER + 0.5 * D)) < 0.005
    stack.close()


def test_adapts_the_radius_when_an_obstacle_blocks_the_default():
    # A 16 cm block exactly where the camera would be at 0.5 m.
    block_at = camera_pose_for(CENTER, D, 0.5)[:3, 3]
    scene = Scene(Table(), (PlacedObject("block", make_transform(translation=block_at)),))
    stack = build_arm_stack(scene, {"block": box(0.08)}, radii=RadiusConfig(rho=0.5, step=0.1))
    move = stack.mover.move_camera_to(CENTER, D, READY_Q)
    assert move.success, move.reason
    assert move.radius != 0.5
    assert move.attempts[0].radius == 0.5 and move.attempts[0].stage != "ok"
    T = stack.kinematics.camera_pose(move.q)
    assert abs(np.linalg.norm(T[:3, 3] - CENTER) - move.radius) < 0.005
    assert not stack.world.in_collision(move.q)
    stack.close()


def test_unreachable_viewpoint_reports_every_radius():
    stack = build_arm_stack(Scene(Table()), radii=RadiusConfig(rho=0.5, rho_min=0.4, rho_max=0.6, step=0.1))
    far_side = np.array([1.0, 0.0, 0.15])
    move = stack.mover.move_camera_to(CENTER, far_side / np.linalg.norm(far_side), READY_Q)
    assert not move.success
    assert [a.radius for a in move.attempts] == [0.5, 0.4, 0.6]
    assert np.isnan(move.radius) and "ρ=0.50 m" in move.reason
    np.testing.assert_allclose(move.q, READY_Q)
    stack.close()


def test_min_rho_is_the_lower_end_of_the_candidates():
    r = RadiusConfig(rho=0.5, rho_min=0.3, rho_max=0.8, step=0.1)
    assert r.candidates(0.6, min_rho=0.6) == [0.6, 0.7, 0.8]
    assert r.candidates(1.2, min_rho=1.2) == [1.2]  # beyond the range: only the object's own radius
    assert r.candidates(0.5, min_rho=None) == r.candidates(0.5)
    with pytest.raises(ConfigError):
        r.candidates(0.5, min_rho=float("nan"))


def test_a_large_object_view_adapts_only_outwards():
    # The block of the test above sits where the camera would be at 0.5 m; with 0.5 m as the
    # lower end the arm must go farther out, never nearer.
    block_at = camera_pose_for(CENTER, D, 0.5)[:3, 3]
    scene = Scene(Table(), (PlacedObject("block", make_transform(translation=block_at)),))
    stack = build_arm_stack(scene, {"block": box(0.08)}, radii=RadiusConfig(rho=0.5, step=0.1))
    move = stack.mover.move_camera_to(CENTER, D, READY_Q, rho=0.5, min_rho=0.5, execute=False)
    assert move.success and move.radius > 0.5, move.reason
    assert all(a.radius >= 0.5 for a in move.attempts)
    free = stack.mover.move_camera_to(CENTER, D, READY_Q, rho=0.5, execute=False)
    assert any(a.radius < 0.5 for a in free.attempts)  # without the lower end it tries nearer too
    stack.close()

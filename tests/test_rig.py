"""The camera rigs behind the episode loop: the Rig protocol, the free camera's exact moves, the arm's failures."""

import numpy as np
import pytest

from nvp.scene import Scene, Table
from perception.camera import CameraConfig, DepthCamera
from perception.objects import ObjectDatabase
from planning.motion.arm_stack import build_arm_stack
from planning.motion.camera_motion import RadiusConfig
from planning.motion.rig import ArmRig, FreeCameraRig, Rig
from robot.arm_interface import Capture
from robot.profile import load_profile
from robot.trajectory import Trajectory

ARM_JOINTS = load_profile("pr2").joints
READY_Q = load_profile("pr2").ready_q

CENTER = np.array([0.55, -0.30, 0.72])
D = np.array([-0.56, -0.67, 0.49])  # reachable at 0.5 m from READY_Q (see test_camera_motion)
D = D / np.linalg.norm(D)
FAR_SIDE = np.array([1.0, 0.0, 0.15]) / np.linalg.norm([1.0, 0.0, 0.15])  # behind the object, out of reach


class RecordingArm:
    """An ArmInterface that jumps to the end of every trajectory and counts them."""

    joint_names = ARM_JOINTS

    def __init__(self, q: np.ndarray) -> None:
        self.q = np.array(q, dtype=float)
        self.executed: list[Trajectory] = []

    def configuration(self) -> np.ndarray:
        return self.q.copy()

    def execute(self, trajectory: Trajectory) -> bool:
        self.executed.append(trajectory)
        self.q = np.array(trajectory.positions[-1], dtype=float)
        return True

    def capture(self) -> Capture:
        return Capture(np.zeros((0, 3)), np.eye(4), 0.0)


@pytest.fixture
def free_rig() -> FreeCameraRig:
    camera = DepthCamera(CameraConfig(width=64, height=48))
    start = np.eye(4)
    start[:3, 3] = CENTER + [0.0, 0.0, 0.5]
    return FreeCameraRig(Scene(Table()), ObjectDatabase.default(), camera, np.random.default_rng(0), start)


@pytest.fixture(scope="module")
def arm_rig():
    stack = build_arm_stack(Scene(Table()), radii=RadiusConfig(rho=0.5, rho_min=0.4, rho_max=0.6, step=0.1))
    yield ArmRig(RecordingArm(READY_Q), stack, np.random.default_rng(0))
    stack.close()


def test_both_rigs_satisfy_the_rig_protocol(free_rig, arm_rig):
    def pose_of(rig: Rig) -> np.ndarray:
        return rig.camera_pose

    for rig in (free_rig, arm_rig):
        assert isinstance(rig, Rig)
        assert pose_of(rig).shape == (4, 4)
    assert free_rig.configuration() is None
    np.testing.assert_allclose(arm_rig.configuration(), arm_rig.arm.configuration())


@pytest.mark.parametrize("rho", [0.3, 0.5, 0.8])
@pytest.mark.parametrize("direction", [[0.0, 0.0, 1.0], [-0.5, 0.0, 0.866], D.tolist(), [0.3, -0.9, 0.1]])
def test_free_camera_moves_exactly_to_the_viewpoint_at_rho(free_rig, direction, rho):
    d = np.asarray(direction) / np.linalg.norm(direction)
    move = free_rig.move_to_viewpoint(CENTER, d, rho)
    assert move.success and move.reason == "" and move.radius == rho and move.radii_tried == (rho,)
    T = free_rig.camera_pose
    np.testing.assert_allclose(T[:3, 3], CENTER + rho * d, atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], -d, atol=1e-12)  # the optical axis (z) points at the centre
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(move.camera_pose, T)


def test_free_camera_look_at_faces_the_point_from_where_it_is(free_rig):
    free_rig.move_to_viewpoint(CENTER, D, 0.5)
    eye = free_rig.camera_pose[:3, 3].copy()
    point = np.array([0.8, 0.1, 0.75])
    turn = free_rig.look_at(point)
    assert turn.success and turn.joint_path_length == 0.0
    T = free_rig.camera_pose
    np.testing.assert_allclose(T[:3, 3], eye, atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], (point - eye) / np.linalg.norm(point - eye), atol=1e-12)


def test_free_camera_captures_from_its_pose(free_rig):
    free_rig.move_to_viewpoint(CENTER, np.array([0.0, 0.0, 1.0]), 0.5)
    first, second = free_rig.capture(), free_rig.capture()
    np.testing.assert_allclose(first.camera_pose, free_rig.camera_pose)
    assert second.stamp > first.stamp
    assert len(first.points_world) > 0  # the table below
    assert np.all(np.abs(first.points_world[:, 2] - Table().height) < 0.02)


def test_arm_rig_unreachable_viewpoint_fails_with_a_reason_and_does_not_move(arm_rig):
    arm = arm_rig.arm
    q0, n0 = arm.configuration(), len(arm.executed)
    move = arm_rig.move_to_viewpoint(CENTER, FAR_SIDE, 0.5)
    assert not move.success
    assert "ρ=0.50 m" in move.reason and move.radii_tried == (0.5, 0.4, 0.6)
    assert np.isnan(move.radius) and move.joint_path_length == 0.0
    assert len(arm.executed) == n0
    np.testing.assert_allclose(arm.configuration(), q0)


def test_arm_rig_reaches_a_reachable_viewpoint_through_the_arm(arm_rig):
    arm = arm_rig.arm
    n0 = len(arm.executed)
    move = arm_rig.move_to_viewpoint(CENTER, D, 0.5)
    assert move.success, move.reason
    assert move.radius == 0.5 and move.joint_path_length > 0
    assert len(arm.executed) == n0 + 1
    assert np.linalg.norm(arm_rig.camera_pose[:3, 3] - (CENTER + 0.5 * D)) < 0.005

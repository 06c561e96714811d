import numpy as np
import pytest

from nvp.errors import ConfigError, RobotModelError
from robot.description import RobotConfig
from robot.kinematics import ArmKinematics
from robot.mujoco_model import build_mujoco_arm, mujoco_frame_pose


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics(RobotConfig(base_xy=(0.1, -0.05), base_yaw=0.2))


def test_pinocchio_and_mujoco_agree_on_the_camera_pose(kin):
    arm = build_mujoco_arm(kin.config)
    rng = np.random.default_rng(7)
    for _ in range(100):
        q = kin.random_configuration(rng)
        A, B = kin.camera_pose(q), mujoco_frame_pose(arm, q)
        assert np.linalg.norm(A[:3, 3] - B[:3, 3]) <= 1e-6
        c = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2
        assert np.arccos(np.clip(c, -1, 1)) <= 1e-6


def test_jacobian_matches_finite_differences(kin):
    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation

    for _ in range(5):
        q = kin.random_configuration(rng)
        J = kin.jacobian(q)
        T0 = kin.camera_pose(q)
        eps = 1e-6
        num = np.zeros((6, 7))
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = eps
            T1 = kin.camera_pose(q + dq)
            num[:3, j] = (T1[:3, 3] - T0[:3, 3]) / eps
            num[3:, j] = Rotation.from_matrix(T1[:3, :3] @ T0[:3, :3].T).as_rotvec() / eps
        np.testing.assert_allclose(J, num, atol=1e-5)


def test_camera_frame_follows_the_optical_convention(kin):
    # At q = 0 the arm points forward: the optical axis (z) is the base's heading, y points down.
    T = kin.camera_pose(np.zeros(7))
    heading = np.array([np.cos(0.2), np.sin(0.2), 0.0])
    np.testing.assert_allclose(T[:3, 2], heading, atol=1e-9)
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-9)


def test_limits_and_manipulability(kin):
    assert kin.limits.lower.shape == (7,) and np.all(kin.limits.lower < kin.limits.upper)
    assert kin.limits.contains((kin.limits.lower + kin.limits.upper) / 2)
    assert not kin.limits.contains(kin.limits.upper + 0.1)
    # Stretched arm at q = 0 is singular; a bent one is not.
    assert kin.manipulability(np.zeros(7)) < 1e-6
    assert kin.manipulability(np.array([-0.5, 0.2, -1.0, -1.2, 0.5, -1.0, 0.0])) > 1e-3


def test_bad_inputs(kin):
    with pytest.raises(RobotModelError, match="no frame 'nope'"):
        kin.frame_pose(np.zeros(7), "nope")
    with pytest.raises(ConfigError, match="7 joint values"):
        kin.camera_pose(np.zeros(6))
    with pytest.raises(ConfigError, match="finite"):
        kin.camera_pose(np.array([0, 0, np.nan, 0, 0, 0, 0]))

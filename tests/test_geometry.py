"""nvp.geometry: transforms, look-at frames (optical convention), rotation and quaternion metrics."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nvp.errors import ConfigError
from nvp.geometry import (
    check_finite,
    invert_transform,
    look_at_rotation,
    look_at_transform,
    make_transform,
    matrix_to_quaternion,
    quaternion_distance,
    quaternion_to_matrix,
    rotation_angle,
    rotation_from_euler,
    transform_points,
)


def random_pose(rng: np.random.Generator) -> np.ndarray:
    return make_transform(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))


def assert_proper_rotation(R: np.ndarray) -> None:
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_make_transform_places_rotation_and_translation() -> None:
    R = rotation_from_euler(0.3, 0.2, 0.1)
    T = make_transform(R, np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(T[:3, :3], R)
    np.testing.assert_array_equal(T[:3, 3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(make_transform(), np.eye(4))


def test_invert_and_transform_points_round_trip() -> None:
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    pts = rng.normal(size=(20, 3))
    np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(transform_points(invert_transform(T), transform_points(T, pts)), pts, atol=1e-12)
    # against homogeneous multiplication
    homog = (T @ np.c_[pts, np.ones(len(pts))].T).T[:, :3]
    np.testing.assert_allclose(transform_points(T, pts), homog, atol=1e-12)
    # composition: (A·B)(p) = A(B(p))
    A, B = random_pose(rng), random_pose(rng)
    np.testing.assert_allclose(transform_points(A @ B, pts), transform_points(A, transform_points(B, pts)), atol=1e-12)


def test_check_finite() -> None:
    np.testing.assert_array_equal(check_finite("x", [1, 2]), [1.0, 2.0])
    for bad in ([1.0, np.nan], [np.inf], np.array([[0.0, -np.inf]])):
        with pytest.raises(ConfigError, match="x must be finite"):
            check_finite("x", bad)


def test_look_at_points_the_optical_axis_at_the_target_with_image_up_along_world_up() -> None:
    eye, target = np.array([0.2, -0.5, 1.1]), np.array([0.7, 0.1, 0.6])
    R = look_at_rotation(eye, target)
    assert_proper_rotation(R)
    z = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(R[:, 2], z, atol=1e-12)
    # x right is horizontal, and image up (−y) leans towards world up
    assert abs(R[2, 0]) < 1e-12
    assert -R[2, 1] > 0
    T = look_at_transform(eye, target)
    np.testing.assert_allclose(T[:3, 3], eye)
    # the target is on the optical axis, in front of the camera
    p = transform_points(invert_transform(T), target[None])[0]
    np.testing.assert_allclose(p[:2], 0.0, atol=1e-12)
    assert p[2] == pytest.approx(np.linalg.norm(target - eye))


@pytest.mark.parametrize("direction", [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
def test_look_at_along_the_up_axis_is_still_a_rotation(direction: list[float]) -> None:
    eye = np.array([0.5, 0.5, 1.0])
    R = look_at_rotation(eye, eye + np.array(direction))
    assert_proper_rotation(R)
    np.testing.assert_allclose(R[:, 2], direction, atol=1e-12)


def test_look_at_bad_input() -> None:
    with pytest.raises(ConfigError, match="equals the target"):
        look_at_rotation(np.ones(3), np.ones(3))
    with pytest.raises(ConfigError, match="eye must be finite"):
        look_at_rotation(np.array([np.nan, 0.0, 0.0]), np.zeros(3))
    with pytest.raises(ConfigError, match="target must be finite"):
        look_at_transform(np.zeros(3), np.array([0.0, np.inf, 0.0]))


def test_euler_convention_is_z_y_x() -> None:
    yaw, pitch, roll = 0.4, -0.3, 1.2
    c, s = np.cos, np.sin
    Rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    Ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    Rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    np.testing.assert_allclose(rotation_from_euler(yaw, pitch, roll), Rz @ Ry @ Rx, atol=1e-12)
    np.testing.assert_allclose(rotation_from_euler(yaw), Rz, atol=1e-12)


def test_rotation_angle_and_quaternion_distance_agree() -> None:
    rng = np.random.default_rng(0)
    for angle in (0.0, 0.3, 1.5, np.pi - 1e-3):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R1 = Rotation.random(random_state=rng).as_matrix()
        R2 = R1 @ Rotation.from_rotvec(angle * axis).as_matrix()
        assert rotation_angle(R1, R2) == pytest.approx(angle, abs=1e-6)
        q1, q2 = matrix_to_quaternion(R1), matrix_to_quaternion(R2)
        assert quaternion_distance(q1, q2) == pytest.approx(angle, abs=1e-6)
        # q and −q are the same rotation; scale does not matter
        assert quaternion_distance(q1, -q2) == pytest.approx(angle, abs=1e-6)
        assert quaternion_distance(3.0 * q1, q2) == pytest.approx(angle, abs=1e-6)


def test_quaternions_are_x_y_z_w_and_round_trip() -> None:
    R = rotation_from_euler(np.pi / 2)  # 90° about z
    np.testing.assert_allclose(np.abs(matrix_to_quaternion(R)), [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(5):
        R = Rotation.random(random_state=rng).as_matrix()
        np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-12)

"""Rigid-body helpers shared by every layer: homogeneous transforms, look-at frames, quaternions.

Conventions: world z up; camera optical frame z forward (optical axis), x right, y down
(the ROS optical convention). Quaternions are (x, y, z, w) like scipy and ROS.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from nvp.errors import ConfigError

WORLD_UP = np.array([0.0, 0.0, 1.0])


def make_transform(rotation: np.ndarray | None = None, translation: np.ndarray | None = None) -> np.ndarray:
    """A (4, 4) float64 homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = rotation
    if translation is not None:
        T[:3, 3] = translation
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Applies a (4, 4) transform to (N, 3) points."""
    points = np.asarray(points, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def check_finite(name: str, value) -> np.ndarray:
    """Returns ``value`` as a float array, raising ConfigError if it holds NaN or inf."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def look_at_rotation(eye: np.ndarray, target: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """Rotation (3, 3) of an optical frame at ``eye`` whose z axis points at ``target``.

    Image "up" (−y of the optical frame) is the projection of ``up`` onto the image plane;
    when the optical axis is (anti)parallel to ``up``, world x (then y) is used instead so
    the result is always a proper rotation.

    Args:
        eye: (3,) camera position.
        target: (3,) point to look at.
        up: (3,) preferred image-up direction in the world.
    """
    eye = check_finite("eye", eye)
    target = check_finite("target", target)
    z = target - eye
    n = np.linalg.norm(z)
    if n < 1e-12:
        raise ConfigError("look-at: the camera position equals the target")
    z = z / n
    for candidate in (np.asarray(up, dtype=float), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        down = -candidate
        y = down - np.dot(down, z) * z
        if np.linalg.norm(y) > 1e-6:
            break
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def look_at_transform(eye: np.ndarray, target: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """(4, 4) pose of an optical frame at ``eye`` looking at ``target`` (see look_at_rotation)."""
    return make_transform(look_at_rotation(eye, target, up), np.asarray(eye, dtype=float))


def rotation_angle(R1: np.ndarray, R2: np.ndarray) -> float:
    """Geodesic angle (rad) between two rotation matrices."""
    c = (np.trace(R1.T @ R2) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def quaternion_distance(q1: np.ndarray, q2: np.ndarray) -> float:
    """The paper's orientation error d(q1, q2) = arccos(2⟨q1, q2⟩² − 1), in radians.

    Args:
        q1, q2: (4,) unit quaternions (any component order, as long as both use the same).
    """
    q1 = np.asarray(q1, dtype=float) / np.linalg.norm(q1)
    q2 = np.asarray(q2, dtype=float) / np.linalg.norm(q2)
    return float(np.arccos(np.clip(2.0 * np.dot(q1, q2) ** 2 - 1.0, -1.0, 1.0)))


def rotation_from_euler(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """(3, 3) rotation R = Rz(yaw) · Ry(pitch) · Rx(roll) (the paper's (α, β, γ))."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation → (4,) quaternion (x, y, z, w)."""
    return Rotation.from_matrix(R).as_quat()


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """(4,) quaternion (x, y, z, w) → (3, 3) rotation."""
    return Rotation.from_quat(q).as_matrix()

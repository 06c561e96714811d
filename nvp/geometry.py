"""Rigid-body helpers shared by every layer: homogeneous transforms, look-at frames, quaternions.

Conventions: world z up; camera optical frame z forward (optical axis), x right, y down
(the ROS optical convention). Quaternions are (x, y, z, w) like scipy and ROS.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from nvp.errors import ConfigError
from nvp.typing import FloatArray

WORLD_UP: FloatArray = np.array([0.0, 0.0, 1.0])


def make_transform(rotation: npt.ArrayLike | None = None, translation: npt.ArrayLike | None = None) -> FloatArray:
    """A (4, 4) float64 homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = rotation
    if translation is not None:
        T[:3, 3] = translation
    return T


def invert_transform(T: FloatArray) -> FloatArray:
    """Inverse of a (4, 4) rigid transform."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def transform_points(T: FloatArray, points: npt.ArrayLike) -> FloatArray:
    """Applies a (4, 4) transform to (N, 3) points."""
    pts: FloatArray = np.asarray(points, dtype=float)
    return pts @ T[:3, :3].T + T[:3, 3]


def check_finite(name: str, value: npt.ArrayLike) -> FloatArray:
    """Returns ``value`` as a float array, raising ConfigError if it holds NaN or inf."""
    arr: FloatArray = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def look_at_rotation(eye: npt.ArrayLike, target: npt.ArrayLike, up: npt.ArrayLike = WORLD_UP) -> FloatArray:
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


def look_at_transform(eye: npt.ArrayLike, target: npt.ArrayLike, up: npt.ArrayLike = WORLD_UP) -> FloatArray:
    """(4, 4) pose of an optical frame at ``eye`` looking at ``target`` (see look_at_rotation)."""
    return make_transform(look_at_rotation(eye, target, up), np.asarray(eye, dtype=float))


def rotation_angle(R1: FloatArray, R2: FloatArray) -> float:
    """Geodesic angle (rad) between two rotation matrices."""
    c = (np.trace(R1.T @ R2) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def quaternion_distance(q1: npt.ArrayLike, q2: npt.ArrayLike) -> float:
    """The paper's orientation error d(q1, q2) = arccos(2⟨q1, q2⟩² − 1), in radians.

    Args:
        q1, q2: (4,) unit quaternions (any component order, as long as both use the same).
    """
    q1 = np.asarray(q1, dtype=float) / np.linalg.norm(q1)
    q2 = np.asarray(q2, dtype=float) / np.linalg.norm(q2)
    return float(np.arccos(np.clip(2.0 * np.dot(q1, q2) ** 2 - 1.0, -1.0, 1.0)))


def rotation_from_euler(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> FloatArray:
    """(3, 3) rotation R = Rz(yaw) · Ry(pitch) · Rx(roll) (the paper's (α, β, γ))."""
    R: FloatArray = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    return R


def matrix_to_quaternion(R: npt.ArrayLike) -> FloatArray:
    """(3, 3) rotation → (4,) quaternion (x, y, z, w)."""
    q: FloatArray = Rotation.from_matrix(R).as_quat()
    return q


def quaternion_to_matrix(q: npt.ArrayLike) -> FloatArray:
    """(4,) quaternion (x, y, z, w) → (3, 3) rotation."""
    R: FloatArray = Rotation.from_quat(q).as_matrix()
    return R

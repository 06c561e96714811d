"""Conversions between ROS 2 messages and the stack's numpy types.

* ``sensor_msgs/PointCloud2`` ↔ (N, 3) points (vectorised through a numpy structured dtype;
  any ``point_step``, row padding, extra fields and either endianness are read),
* ``sensor_msgs/JointState`` ↔ name → value dicts and arrays in a given joint order,
* ``trajectory_msgs/JointTrajectory`` ↔ :class:`robot.trajectory.Trajectory` (+ joint names),
* ``geometry_msgs/PoseStamped`` ↔ (4, 4) transforms,
* ``builtin_interfaces/Time`` and ``Duration`` ↔ float seconds (and integer nanoseconds).

The readers only look at message attributes, so they accept anything shaped like the
messages (tests use plain objects) and import no ROS package; the writers import the message
classes when called (the ``ros`` extra).
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from nvp.errors import InputError
from robot.trajectory import Trajectory

if TYPE_CHECKING:  # the message classes are the ros extra: the writers import them when called
    from builtin_interfaces.msg import Duration, Time
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState, PointCloud2
    from trajectory_msgs.msg import JointTrajectory

# sensor_msgs/PointField datatype constants → numpy type codes.
POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
FLOAT32 = 7
XYZ = ("x", "y", "z")


# -- time ---------------------------------------------------------------------------------------
def stamp_to_nanoseconds(stamp: Any) -> int:
    """``builtin_interfaces/Time`` (or ``Duration``) → integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_to_seconds(stamp: Any) -> float:
    """``builtin_interfaces/Time`` (or ``Duration``) → float seconds."""
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def _split_seconds(t: float) -> tuple[int, int]:
    if not math.isfinite(t):
        raise InputError(f"a time stamp must be finite, got {t}")
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def seconds_to_stamp(t: float) -> Time:
    """Float seconds → ``builtin_interfaces/Time`` (negative times are rejected)."""
    from builtin_interfaces.msg import Time  # the ros extra, only when a message is written

    sec, nsec = _split_seconds(t)
    if sec < 0:
        raise InputError(f"a ROS time stamp cannot be negative, got {t} s")
    return Time(sec=sec, nanosec=nsec)


def seconds_to_duration(t: float) -> Duration:
    """Float seconds → ``builtin_interfaces/Duration``."""
    from builtin_interfaces.msg import Duration  # the ros extra, only when a message is written

    sec, nsec = _split_seconds(t)
    return Duration(sec=sec, nanosec=nsec)


# -- PointCloud2 --------------------------------------------------------------------------------
def cloud_layout(msg: Any) -> tuple[np.dtype | None, str]:
    """The structured dtype that reads x, y, z of a PointCloud2, or ``(None, reason)``.

    Checks what a reader needs: x, y and z fields (float32 or float64, count 1) inside
    ``point_step``, ``row_step ≥ width · point_step`` and ``len(data) == row_step · height``.
    """
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in XYZ if n not in fields]
    if missing:
        return None, f"the cloud has no {'/'.join(missing)} field(s) (fields: {sorted(fields) or 'none'})"
    width, height, step, row = int(msg.width), int(msg.height), int(msg.point_step), int(msg.row_step)
    if width < 0 or height < 0 or step <= 0:
        return None, f"bad cloud geometry: width {width}, height {height}, point_step {step}"
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for n in XYZ:
        f = fields[n]
        code = POINT_FIELD_TYPES.get(int(f.datatype))
        if code not in ("f4", "f8") or int(f.count) != 1:
            return None, f"field '{n}' must be one float32 or float64 (datatype {f.datatype}, count {f.count})"
        size = int(code[1])
        if int(f.offset) < 0 or int(f.offset) + size > step:
            return None, f"field '{n}' (offset {f.offset}, {size} bytes) does not fit in point_step {step}"
        names.append(n)
        formats.append(endian + code)
        offsets.append(int(f.offset))
    if row < width * step:
        return None, f"row_step {row} is smaller than width × point_step = {width * step}"
    if len(msg.data) != row * height:
        return None, f"the cloud has {len(msg.data)} data bytes, row_step × height says {row * height}"
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step}), ""


def cloud_msg_to_points(msg: Any, keep_non_finite: bool = False) -> np.ndarray:
    """``sensor_msgs/PointCloud2`` → (N, 3) float64 x, y, z in the message's frame.

    Args:
        msg: The cloud (organised or not; extra fields and padding are skipped).
        keep_non_finite: Keep points with a NaN/inf coordinate (organised clouds mark invalid
            pixels so); by default they are dropped.

    Raises:
        InputError: The layout is malformed (see :func:`cloud_layout`).
    """
    dtype, reason = cloud_layout(msg)
    if dtype is None:
        raise InputError(f"malformed PointCloud2: {reason}")
    width, height, row = int(msg.width), int(msg.height), int(msg.row_step)
    if width * height == 0:
        return np.zeros((0, 3))
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    if row != width * dtype.itemsize:  # row padding: keep each row's points only
        raw = raw.reshape(height, row)[:, : width * dtype.itemsize].reshape(-1)
    rec = raw.view(dtype)
    pts = np.empty((len(rec), 3))
    for k, n in enumerate(XYZ):
        pts[:, k] = rec[n]
    if not keep_non_finite:
        pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts


def points_to_cloud_msg(points: np.ndarray, frame_id: str, stamp: Any | float) -> PointCloud2:
    """(N, 3) points → an unorganised, dense ``sensor_msgs/PointCloud2`` (x, y, z float32, 12 bytes).

    Args:
        points: (N, 3) finite coordinates, metres.
        frame_id: The frame the points are expressed in.
        stamp: A ``builtin_interfaces/Time`` or float seconds.
    """
    from sensor_msgs.msg import PointCloud2, PointField  # the ros extra, only when a message is written

    p = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp if not isinstance(stamp, (int, float)) else seconds_to_stamp(float(stamp))
    msg.height, msg.width = 1, len(p)
    msg.fields = [PointField(name=n, offset=4 * k, datatype=FLOAT32, count=1) for k, n in enumerate(XYZ)]
    msg.is_bigendian = False
    msg.point_step, msg.row_step = 12, 12 * len(p)
    msg.is_dense = bool(np.all(np.isfinite(p)))
    msg.data = array.array("B", np.ascontiguousarray(p.astype("<f4")).tobytes())
    return msg


# -- JointState ---------------------------------------------------------------------------------
def joint_state_dict(msg: Any) -> dict[str, float]:
    """``sensor_msgs/JointState`` → {name: position} (InputError if the lengths differ)."""
    if len(msg.position) != len(msg.name):
        raise InputError(f"joint state has {len(msg.name)} names and {len(msg.position)} positions")
    return {str(n): float(v) for n, v in zip(msg.name, msg.position)}


def joint_state_arrays(msg: Any, joint_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray | None]:
    """``sensor_msgs/JointState`` → positions (n,) and velocities (n,) (None if absent) in
    ``joint_names`` order; other joints of the message are ignored.

    Raises:
        InputError: A joint of ``joint_names`` is missing, or the arrays' lengths differ.
    """
    names = list(msg.name)
    if len(msg.position) != len(names):
        raise InputError(f"joint state has {len(names)} names and {len(msg.position)} positions")
    index = {n: i for i, n in enumerate(names)}
    missing = [j for j in joint_names if j not in index]
    if missing:
        raise InputError(f"joint state lacks the joints {missing}")
    order = [index[j] for j in joint_names]
    pos = np.asarray(msg.position, dtype=float)[order]
    vel = None
    if len(msg.velocity):
        if len(msg.velocity) != len(names):
            raise InputError(f"joint state has {len(names)} names and {len(msg.velocity)} velocities")
        vel = np.asarray(msg.velocity, dtype=float)[order]
    return pos, vel


def joint_state_msg(
    joint_names: Sequence[str], positions: np.ndarray, velocities: np.ndarray | None = None, stamp: Any | float = 0.0
) -> JointState:
    """Arrays in ``joint_names`` order → ``sensor_msgs/JointState``."""
    from sensor_msgs.msg import JointState  # the ros extra, only when a message is written

    msg = JointState()
    msg.header.stamp = stamp if not isinstance(stamp, (int, float)) else seconds_to_stamp(float(stamp))
    msg.name = [str(n) for n in joint_names]
    msg.position = [float(v) for v in np.asarray(positions, dtype=float).reshape(-1)]
    if velocities is not None:
        msg.velocity = [float(v) for v in np.asarray(velocities, dtype=float).reshape(-1)]
    if len(msg.position) != len(msg.name) or (velocities is not None and len(msg.velocity) != len(msg.name)):
        raise InputError(
            f"{len(msg.name)} joint names but {len(msg.position)} positions / {len(msg.velocity)} velocities"
        )
    return msg


# -- JointTrajectory ----------------------------------------------------------------------------
def trajectory_to_msg(trajectory: Trajectory, joint_names: Sequence[str], stamp: Any | float = 0.0) -> JointTrajectory:
    """:class:`Trajectory` (K, n) → ``trajectory_msgs/JointTrajectory`` with positions and velocities.

    Args:
        trajectory: times (K,), positions (K, n), velocities (K, n) in ``joint_names`` order.
        joint_names: n names.
        stamp: Start time; 0 (the default) means "start on receipt" (ros2_control convention).
    """
    # the ros extra, only when a message is written
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    P = np.asarray(trajectory.positions, dtype=float)
    V = np.asarray(trajectory.velocities, dtype=float)
    if P.ndim != 2 or P.shape[1] != len(joint_names) or V.shape != P.shape or len(trajectory.times) != len(P):
        raise InputError(
            f"trajectory of shape {P.shape} (velocities {V.shape}, {len(trajectory.times)} times) "
            f"does not match {len(joint_names)} joint names"
        )
    msg = JointTrajectory()
    msg.header.stamp = stamp if not isinstance(stamp, (int, float)) else seconds_to_stamp(float(stamp))
    msg.joint_names = [str(n) for n in joint_names]
    points = []
    for t, p, v in zip(np.asarray(trajectory.times, dtype=float), P, V):
        pt = JointTrajectoryPoint()
        pt.positions = p.tolist()
        pt.velocities = v.tolist()
        pt.time_from_start = seconds_to_duration(float(t))
        points.append(pt)
    msg.points = points
    return msg


def trajectory_from_msg(
    msg: Any, joint_names: Sequence[str] | None = None, start: np.ndarray | None = None
) -> Trajectory:
    """``trajectory_msgs/JointTrajectory`` → :class:`Trajectory` with columns in ``joint_names`` order.

    Args:
        msg: The trajectory; points without velocities get finite-difference estimates.
        joint_names: The column order (default: the message's own order). The message must
            name exactly these joints.
        start: (n,) current positions; if given and the first point's time_from_start is > 0,
            the start is prepended at t = 0 (how a trajectory controller interpolates from
            the current state to the first point).

    Raises:
        InputError: Unknown, missing or duplicate joint names; a point with the wrong number
            of values. (Values themselves — NaN, limits, timing — are the safety layer's.)
    """
    names = [str(n) for n in msg.joint_names]
    order_names = list(joint_names) if joint_names is not None else names
    if len(set(names)) != len(names):
        raise InputError(f"trajectory names a joint twice: {names}")
    unknown = [n for n in names if n not in order_names]
    missing = [n for n in order_names if n not in names]
    if unknown or missing:
        raise InputError(
            f"trajectory joints {names} do not match the arm's {order_names} (unknown: {unknown}, missing: {missing})"
        )
    n = len(names)
    cols = [names.index(j) for j in order_names]
    K = len(msg.points)
    times = np.empty(K)
    P = np.empty((K, n))
    V = np.full((K, n), np.nan)
    for k, pt in enumerate(msg.points):
        if len(pt.positions) != n or len(pt.velocities) not in (0, n):
            raise InputError(
                f"trajectory point {k} has {len(pt.positions)} positions and "
                f"{len(pt.velocities)} velocities for {n} joints"
            )
        times[k] = stamp_to_seconds(pt.time_from_start)
        P[k] = np.asarray(pt.positions, dtype=float)[cols]
        if len(pt.velocities):
            V[k] = np.asarray(pt.velocities, dtype=float)[cols]
    if start is not None and K and times[0] > 0:
        times = np.concatenate([[0.0], times])
        P = np.vstack([np.asarray(start, dtype=float).reshape(1, n), P])
        V = np.vstack([np.zeros((1, n)), V])
    missing_v = np.isnan(V).all(axis=1) & np.all(np.isfinite(P), axis=1)
    if missing_v.any():
        est = np.gradient(P, times, axis=0) if len(times) > 1 and np.all(np.diff(times) > 0) else np.zeros_like(P)
        V[missing_v] = est[missing_v]
    return Trajectory(times, P, V)


# -- PoseStamped --------------------------------------------------------------------------------
def pose_to_msg(T: np.ndarray, frame_id: str, stamp: Any | float) -> PoseStamped:
    """(4, 4) pose → ``geometry_msgs/PoseStamped`` (quaternion x, y, z, w)."""
    from geometry_msgs.msg import PoseStamped  # the ros extra, only when a message is written

    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError("a pose must be a finite (4, 4) transform")
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp if not isinstance(stamp, (int, float)) else seconds_to_stamp(float(stamp))
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in T[:3, 3])
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = float(x), float(y), float(z), float(w)
    return msg


def pose_quaternion(msg: Any) -> np.ndarray:
    """(4,) quaternion (x, y, z, w) of a ``PoseStamped`` (or ``Pose``), as sent (not normalised)."""
    pose = getattr(msg, "pose", msg)
    o = pose.orientation
    return np.array([o.x, o.y, o.z, o.w], dtype=float)


def pose_position(msg: Any) -> np.ndarray:
    """(3,) position of a ``PoseStamped`` (or ``Pose``)."""
    pose = getattr(msg, "pose", msg)
    p = pose.position
    return np.array([p.x, p.y, p.z], dtype=float)


def pose_from_msg(msg: Any) -> np.ndarray:
    """``geometry_msgs/PoseStamped`` (or ``Pose``) → (4, 4); the quaternion is normalised.

    Raises:
        InputError: Non-finite values or a (near) zero quaternion.
    """

    q, p = pose_quaternion(msg), pose_position(msg)
    norm = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(p))) or norm < 1e-6:
        raise InputError(f"pose with position {p.tolist()} and quaternion {q.tolist()} is not a valid pose")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / norm).as_matrix()
    T[:3, 3] = p
    return T

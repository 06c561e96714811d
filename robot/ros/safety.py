"""Safety checks on everything that crosses the ROS 2 wire (pure Python; no rclpy needed).

Every check returns a :class:`Verdict` (truthy when accepted) whose ``reason`` says what was
wrong. Outgoing trajectories (:func:`check_trajectory`) must name exactly the arm's joints,
hold finite values, stay within the position, velocity and acceleration limits — velocities
as sent and as finite differences of the positions over the times; accelerations from the
sent velocities and from second differences of the positions, including the start from the
current state and the stop at the end — have strictly increasing times, and start within a
tolerance of the current state. Incoming joint states (:func:`check_joint_state`), clouds
(:func:`check_cloud`) and poses (:func:`check_pose`) are checked before they are used, and
:func:`check_state_age` says whether the state is fresh enough to command from.

The checks read message attributes only (``name``, ``position``, ``fields``, ``data``, ...),
so tests can pass plain objects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from nvp.errors import ConfigError
from robot.description import RobotConfig
from robot.kinematics import ArmKinematics
from robot.profile import DEFAULT_PROFILE, RobotProfile, load_profile
from robot.ros.conversions import cloud_layout, cloud_msg_to_points, pose_position, pose_quaternion
from robot.trajectory import Trajectory


@dataclass(frozen=True)
class Verdict:
    """The outcome of a check: ``ok`` and, when not, the ``reason``."""

    ok: bool
    reason: str = ""

    def __bool__(self) -> bool:
        return self.ok


ACCEPTED = Verdict(True)


def _reject(reason: str) -> Verdict:
    return Verdict(False, reason)


@lru_cache(maxsize=8)
def _model_limits(profile: RobotProfile) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """(lower, upper, velocity) of the profile's chain, from its kinematic model (the URDF's limits)."""
    lim = ArmKinematics(RobotConfig(profile)).limits
    return tuple(lim.lower.tolist()), tuple(lim.upper.tolist()), tuple(lim.velocity.tolist())


@dataclass(frozen=True)
class SafetyConfig:
    """Limits and tolerances of the safety layer.

    Attributes:
        joint_names: The arm joints, in the order of the limit tuples (empty: the chain of
            ``robot``, e.g. the PR2's right arm).
        lower, upper: (n,) position limits, rad (None: from the kinematic model of ``robot``,
            :class:`robot.kinematics.ArmKinematics`).
        velocity: (n,) velocity limits, rad/s (None: the URDF limits via ``ArmKinematics``,
            times the profile's velocity scale).
        acceleration: (n,) acceleration limits, rad/s² (None: the profile's ``[limits]
            acceleration``; 4.0 for every joint of the shipped profiles, twice what the motion
            planner times trajectories with).
        position_tolerance: slack on the position limits, rad.
        limit_tolerance: relative slack on the velocity and acceleration limits.
        start_tolerance: largest per-joint distance of a trajectory's first point from the
            current state, rad.
        max_duration: longest accepted trajectory, s.
        max_state_age: joint states older than this (by receipt time) are stale, s.
        state_limit_tolerance: joint states with a position further than this beyond its
            limits are rejected (an encoder glitch or a wrong joint), rad. A trajectory from
            such a state would fail its own checks anyway.
        allow_extra_joints: accept joint states that also carry other joints (a whole-robot
            ``/joint_states``, as a real PR2 publishes); they are ignored. Off: such states
            are rejected as naming unknown joints.
        max_cloud_points: clouds with more points (width × height) are rejected as absurd.
        max_coordinate: clouds with a finite coordinate beyond this (m) are rejected.
        quaternion_tolerance: largest accepted | |q| − 1 | of a pose's quaternion.
        robot: The robot profile (a shipped name, a profile file or a :class:`RobotProfile`)
            whose chain and model give the defaults above; default the PR2's. Held as the
            loaded :class:`RobotProfile` (:attr:`profile`).
    """

    joint_names: tuple[str, ...] = ()
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None
    velocity: tuple[float, ...] | None = None
    acceleration: tuple[float, ...] | None = None
    position_tolerance: float = 1e-3
    limit_tolerance: float = 1e-3
    start_tolerance: float = 0.05
    max_duration: float = 120.0
    max_state_age: float = 0.5
    state_limit_tolerance: float = 0.05
    allow_extra_joints: bool = False
    max_cloud_points: int = 2_000_000
    max_coordinate: float = 50.0
    quaternion_tolerance: float = 1e-3
    robot: str | RobotProfile = DEFAULT_PROFILE

    def __post_init__(self) -> None:
        profile = load_profile(self.robot)
        object.__setattr__(self, "robot", profile)
        if not self.joint_names:
            object.__setattr__(self, "joint_names", profile.joints)
        object.__setattr__(self, "joint_names", tuple(str(j) for j in self.joint_names))
        n = len(self.joint_names)
        if len(set(self.joint_names)) != n:
            raise ConfigError(f"safety needs distinct joint names, got {self.joint_names}")
        defaults = None
        for name in ("lower", "upper", "velocity"):
            if getattr(self, name) is None:
                if self.joint_names != profile.joints:
                    raise ConfigError(
                        f"give the {name} limits of the joints {self.joint_names} (defaults exist for the joints "
                        f"of the robot profile {profile.name}: {list(profile.joints)})"
                    )
                defaults = defaults or _model_limits(profile)
                object.__setattr__(self, name, defaults[("lower", "upper", "velocity").index(name)])
        if self.acceleration is None:
            if n != profile.dof:
                raise ConfigError(
                    f"give the acceleration limits of the joints {self.joint_names} (the robot profile "
                    f"{profile.name} has {profile.dof})"
                )
            object.__setattr__(self, "acceleration", profile.acceleration)
        limits: dict[str, tuple[float, ...]] = {}
        for name in ("lower", "upper", "velocity", "acceleration"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise ConfigError(f"{name} limits must be {n} finite numbers, got {v}")
            object.__setattr__(self, name, v)
            limits[name] = v
        if any(lo > hi for lo, hi in zip(limits["lower"], limits["upper"])):
            raise ConfigError(f"lower limits {self.lower} exceed upper limits {self.upper}")
        if min(limits["velocity"]) <= 0 or min(limits["acceleration"]) <= 0:
            raise ConfigError("velocity and acceleration limits must be positive")
        for name in (
            "position_tolerance",
            "limit_tolerance",
            "start_tolerance",
            "max_duration",
            "max_state_age",
            "state_limit_tolerance",
            "max_coordinate",
            "quaternion_tolerance",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"safety {name} must be a finite number ≥ 0, got {v}")
        if self.max_cloud_points < 1:
            raise ConfigError(f"max_cloud_points must be ≥ 1, got {self.max_cloud_points}")

    @property
    def profile(self) -> RobotProfile:
        """The robot profile the defaults came from."""
        assert isinstance(self.robot, RobotProfile)  # __post_init__ loads it
        return self.robot

    def limits_for(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lower, upper, velocity, acceleration), each (n,), in the order of ``names``."""
        idx = [self.joint_names.index(n) for n in names]
        lower, upper, velocity, acceleration = (
            np.asarray(getattr(self, a), dtype=float)[idx] for a in ("lower", "upper", "velocity", "acceleration")
        )
        return lower, upper, velocity, acceleration


def _worst(values: np.ndarray, limit: np.ndarray) -> tuple[int, int]:
    """(point, joint) of the largest ratio |values| / limit over a (K, n) array."""
    ratio = np.abs(values) / limit
    k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return int(k), int(j)


def check_trajectory(
    trajectory: Trajectory, joint_names: Sequence[str], current: np.ndarray | None, config: SafetyConfig
) -> Verdict:
    """Whether a joint trajectory may be sent to the arm.

    Args:
        trajectory: times (K,) s from the start, positions and velocities (K, n) in
            ``joint_names`` order. If times[0] > 0 the arm moves from ``current`` to the first
            point in times[0] (checked like any segment).
        joint_names: n names of the trajectory's columns.
        current: (n,) the arm's current positions in ``joint_names`` order (None: unknown,
            which is rejected).
        config: The limits.
    """
    names = [str(n) for n in joint_names]
    unknown = [n for n in names if n not in config.joint_names]
    if unknown:
        return _reject(f"unknown joint(s) {unknown}; the arm's joints are {list(config.joint_names)}")
    if len(set(names)) != len(names):
        return _reject(f"a joint is named twice in {names}")
    missing = [n for n in config.joint_names if n not in names]
    if missing:
        return _reject(f"the trajectory does not command the joint(s) {missing}")
    t = np.asarray(trajectory.times, dtype=float).reshape(-1)
    P = np.asarray(trajectory.positions, dtype=float)
    V = np.asarray(trajectory.velocities, dtype=float)
    n = len(names)
    if len(t) == 0:
        return _reject("the trajectory has no points")
    if P.shape != (len(t), n) or V.shape != P.shape:
        return _reject(
            f"trajectory shapes disagree: {len(t)} times, positions {P.shape}, velocities {V.shape}, {n} joints"
        )
    for what, arr in (("time", t), ("position", P), ("velocity", V)):
        if not np.all(np.isfinite(arr)):
            k = int(np.flatnonzero(~np.all(np.isfinite(arr.reshape(len(t), -1)), axis=1))[0])
            return _reject(f"non-finite {what} at point {k}")
    if t[0] < 0:
        return _reject(f"the first point's time {t[0]:.4g} s is negative")
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        return _reject(f"times are not strictly increasing at point {k + 1} ({t[k]:.6g} s → {t[k + 1]:.6g} s)")
    if t[-1] > config.max_duration:
        return _reject(f"the trajectory lasts {t[-1]:.1f} s, more than the {config.max_duration:.0f} s allowed")
    lo, hi, vmax, amax = config.limits_for(names)
    tol = config.position_tolerance
    bad = (P < lo - tol) | (P > hi + tol)
    if bad.any():
        k, j = (int(x) for x in np.argwhere(bad)[0])
        return _reject(f"point {k}: {names[j]} = {P[k, j]:.4f} rad is outside its limits [{lo[j]:.4f}, {hi[j]:.4f}]")
    if current is None:
        return _reject("the arm's current state is unknown")
    q0 = np.asarray(current, dtype=float).reshape(-1)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        return _reject(f"the current state {q0.tolist()} is not {n} finite joint positions")
    start_err = np.abs(P[0] - q0)
    if start_err.max() > config.start_tolerance:
        j = int(np.argmax(start_err))
        return _reject(
            f"the first point is {start_err[j]:.4f} rad from the current state on {names[j]} "
            f"(tolerance {config.start_tolerance:.4f} rad)"
        )
    if t[0] > 0:  # the controller moves from the current state to the first point
        t = np.concatenate([[0.0], t])
        P = np.vstack([q0, P])
        V = np.vstack([np.zeros(n), V])
    slack = 1.0 + config.limit_tolerance
    if np.any(np.abs(V) > vmax * slack):
        k, j = _worst(V, vmax)
        return _reject(f"point {k}: {names[j]} velocity {V[k, j]:.3f} rad/s exceeds its limit {vmax[j]:.3f}")
    if len(t) > 1:
        dt = np.diff(t)[:, None]
        U = np.diff(P, axis=0) / dt  # mean velocity of each segment
        if np.any(np.abs(U) > vmax * slack):
            k, j = _worst(U, vmax)
            return _reject(
                f"segment {k}→{k + 1}: {names[j]} moves at {U[k, j]:.3f} rad/s (finite difference), "
                f"above its limit {vmax[j]:.3f}"
            )
        A_sent = np.diff(V, axis=0) / dt
        # Second differences of the positions; at the ends, from the sent velocity to the
        # first (last) segment's mean velocity over half a segment. Exact for quadratic motion.
        A_fd = np.vstack(
            [
                (U[:1] - V[:1]) / (dt[:1] / 2),
                2.0 * np.diff(U, axis=0) / (dt[1:] + dt[:-1]),
                (V[-1:] - U[-1:]) / (dt[-1:] / 2),
            ]
        )
        for label, A in (("velocities sent", A_sent), ("finite differences", A_fd)):
            if np.any(np.abs(A) > amax * slack):
                k, j = _worst(A, amax)
                return _reject(
                    f"near point {k}: {names[j]} accelerates at {A[k, j]:.3f} rad/s² ({label}), "
                    f"above its limit {amax[j]:.3f}"
                )
    return ACCEPTED


def check_joint_state(msg: Any, config: SafetyConfig) -> Verdict:
    """Whether an incoming ``sensor_msgs/JointState`` is usable: consistent lengths, no
    duplicate or unknown names (unless ``allow_extra_joints``), every arm joint present
    with a finite position within its limits (± ``state_limit_tolerance``), and finite
    velocities, if velocities are sent."""
    names = [str(n) for n in msg.name]
    n = len(names)
    if len(msg.position) != n:
        return _reject(f"joint state has {n} names but {len(msg.position)} positions")
    for field in ("velocity", "effort"):
        m = len(getattr(msg, field, ()))
        if m not in (0, n):
            return _reject(f"joint state has {n} names but {m} {field} values")
    if len(set(names)) != n:
        return _reject(f"joint state names a joint twice: {names}")
    unknown = [x for x in names if x not in config.joint_names]
    if unknown and not config.allow_extra_joints:
        return _reject(f"joint state names unknown joint(s) {unknown[:5]}{' ...' if len(unknown) > 5 else ''}")
    missing = [j for j in config.joint_names if j not in names]
    if missing:
        return _reject(f"joint state lacks the arm joint(s) {missing}")
    idx = [names.index(j) for j in config.joint_names]
    pos = np.asarray(msg.position, dtype=float)[idx]
    if not np.all(np.isfinite(pos)):
        return _reject(f"non-finite position of {[config.joint_names[i] for i in np.flatnonzero(~np.isfinite(pos))]}")
    lower, upper = np.asarray(config.lower, dtype=float), np.asarray(config.upper, dtype=float)
    tol = config.state_limit_tolerance
    out = np.flatnonzero((pos < lower - tol) | (pos > upper + tol))
    if len(out):
        j = int(out[0])
        return _reject(
            f"{config.joint_names[j]} = {pos[j]:.4f} rad is outside its limits [{lower[j]:.4f}, {upper[j]:.4f}]"
        )
    if len(msg.velocity) and not np.all(np.isfinite(np.asarray(msg.velocity, dtype=float)[idx])):
        return _reject("non-finite joint velocity")
    return ACCEPTED


def check_state_age(age: float | None, config: SafetyConfig) -> Verdict:
    """Whether a joint state received ``age`` seconds ago (None: never) is fresh enough to command from."""
    if age is None:
        return _reject("no joint state has been received yet")
    if not math.isfinite(age) or age > config.max_state_age:
        return _reject(f"the joint state is {age:.3f} s old (stale beyond {config.max_state_age:.3f} s)")
    return ACCEPTED


def _frame_verdict(msg: Any, frames: Sequence[str] | None, what: str) -> Verdict:
    frame = str(msg.header.frame_id)
    if frames is not None and frame not in frames:
        return _reject(f"{what} is in frame '{frame}', expected one of {list(frames)}")
    return ACCEPTED


def check_cloud(msg: Any, config: SafetyConfig, frames: Sequence[str] | None = None) -> Verdict:
    """Whether an incoming ``sensor_msgs/PointCloud2`` is usable.

    Rejected: more than ``max_cloud_points`` points; missing or non-float x/y/z fields; fields
    outside ``point_step``; inconsistent ``row_step``/``data`` sizes; NaN/inf in a cloud that
    claims ``is_dense`` (non-dense clouds may mark invalid pixels with NaN — they are
    dropped); a coordinate beyond ``max_coordinate``; a frame not in ``frames`` (if given).
    """
    size = int(msg.width) * int(msg.height)
    if size > config.max_cloud_points:
        return _reject(f"the cloud has {size} points, more than the {config.max_cloud_points} accepted")
    dtype, reason = cloud_layout(msg)
    if dtype is None:
        return _reject(reason)
    v = _frame_verdict(msg, frames, "the cloud")
    if not v:
        return v
    pts = cloud_msg_to_points(msg, keep_non_finite=True)
    finite = np.all(np.isfinite(pts), axis=1)
    if msg.is_dense and not finite.all():
        return _reject(f"the cloud claims is_dense but {int((~finite).sum())} points are NaN/inf")
    if finite.any() and float(np.abs(pts[finite]).max()) > config.max_coordinate:
        return _reject(
            f"the cloud has a coordinate of {float(np.abs(pts[finite]).max()):.3g} m "
            f"(beyond {config.max_coordinate:.3g} m)"
        )
    return ACCEPTED


def check_pose(msg: Any, config: SafetyConfig, frames: Sequence[str] | None = None) -> Verdict:
    """Whether an incoming ``geometry_msgs/PoseStamped`` is usable: finite position, finite
    quaternion of unit norm (within ``quaternion_tolerance``), frame in ``frames`` (if given)."""
    p, q = pose_position(msg), pose_quaternion(msg)
    if not np.all(np.isfinite(p)) or not np.all(np.isfinite(q)):
        return _reject(f"the pose has non-finite values (position {p.tolist()}, quaternion {q.tolist()})")
    if float(np.abs(p).max()) > config.max_coordinate:
        return _reject(f"the pose position {p.tolist()} is beyond {config.max_coordinate:.3g} m")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > config.quaternion_tolerance:
        return _reject(f"the pose quaternion has norm {norm:.6f}, not 1")
    return _frame_verdict(msg, frames, "the pose")

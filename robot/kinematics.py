"""The arm's kinematic model of record (Pinocchio).

The profile's joint chain (the PR2's 7-DOF right arm by default) with the held joints locked:
joint limits, forward kinematics of any frame (by default the wrist camera's optical frame) in
the world, frame Jacobians and manipulability.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nvp.errors import ConfigError, RobotModelError
from robot.description import RobotConfig, resolved_urdf


@dataclass(frozen=True)
class JointLimits:
    """Limits of the arm joints, in chain order.

    Attributes:
        lower, upper: (n,) position limits, rad.
        velocity: (n,) velocity limits, rad/s (the URDF's, times the profile's velocity scale).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray

    def contains(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)


class ArmKinematics:
    """Pinocchio model of the arm.

    Args:
        config: The robot profile, held joints and base pose.

    Attributes:
        joint_names: the n chain joint names.
        dof: n.
        limits: :class:`JointLimits`.
        base_pose: (4, 4) world pose of the base footprint.
    """

    def __init__(self, config: RobotConfig | None = None):
        import pinocchio as pin  # heavy (0.3 s): loaded when a model is built, not with robot/

        self._pin = pin
        self.config = config or RobotConfig()
        self.model = pin.buildModelFromUrdf(str(resolved_urdf(self.config)))
        self.data = self.model.createData()
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        expected = self.config.joint_names
        if tuple(names) != expected or self.model.nq != len(expected):
            raise RobotModelError(f"expected the {len(expected)} arm joints {expected}, the model has {names}")
        self.joint_names = expected
        self.dof = len(expected)
        self.limits = JointLimits(
            self.model.lowerPositionLimit.copy(),
            self.model.upperPositionLimit.copy(),
            self.model.velocityLimit.copy() * self.config.profile.velocity_scale,
        )
        self.base_pose = self.config.base_pose
        self._frame_ids: dict[str, int] = {}
        self.camera_frame = self.config.camera_frame
        self.frame_id(self.camera_frame)

    # -- frames -----------------------------------------------------------------------------
    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of a link/frame name (RobotModelError if unknown)."""
        if name not in self._frame_ids:
            if not self.model.existFrame(name):
                raise RobotModelError(f"the robot has no frame '{name}' (e.g. {self.camera_frame})")
            self._frame_ids[name] = self.model.getFrameId(name)
        return self._frame_ids[name]

    def check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.dof,):
            raise ConfigError(f"an arm configuration has {self.dof} joint values, got {q.shape[0]}")
        if not np.all(np.isfinite(q)):
            raise ConfigError(f"arm configuration must be finite, got {q.tolist()}")
        return q

    # -- kinematics -------------------------------------------------------------------------
    def frame_pose(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """(4, 4) world pose of ``frame`` (default: the camera optical frame) at configuration q (n,)."""
        pin = self._pin
        q = self.check_q(q)
        fid = self.frame_id(frame or self.camera_frame)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, fid)
        return self.base_pose @ self.data.oMf[fid].homogeneous

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """(4, 4) world pose of the wrist camera's optical frame (z forward, x right, y down)."""
        return self.frame_pose(q, self.camera_frame)

    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """(6, n) frame Jacobian [linear; angular] in world-aligned axes at the frame origin."""
        pin = self._pin
        q = self.check_q(q)
        fid = self.frame_id(frame or self.camera_frame)
        J = pin.computeFrameJacobian(self.model, self.data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        R = self.base_pose[:3, :3]
        return np.vstack([R @ J[:3], R @ J[3:]])

    def manipulability(self, q: np.ndarray, frame: str | None = None) -> float:
        """Yoshikawa's manipulability sqrt(det(J Jᵀ)) of the frame's 6-D Jacobian."""
        J = self.jacobian(q, frame)
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    def reach_bound(self) -> tuple[np.ndarray, float]:
        """(the first chain joint's world position (3,), an upper bound on the camera's distance from it).

        The distance between consecutive joint origins of a serial chain does not change with q,
        so their sum at q = 0 (plus the camera's distance from the last joint) bounds the reach.
        """
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, np.zeros(self.dof))
        fid = self.frame_id(self.camera_frame)
        pin.updateFramePlacement(self.model, self.data, fid)
        points = [self.data.oMi[i].translation.copy() for i in range(1, self.model.njoints)]
        points.append(self.data.oMf[fid].translation.copy())
        bound = float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:])))
        return (self.base_pose @ np.append(points[0], 1.0))[:3], bound

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration uniform within the joint limits."""
        return rng.uniform(self.limits.lower, self.limits.upper)

    def link_names(self) -> list[str]:
        return [f.name for f in self.model.frames if f.type == self._pin.FrameType.BODY]

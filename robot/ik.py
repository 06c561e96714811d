"""Differential IK with mink: put the wrist camera on a viewsphere point looking at an object.

``camera_pose_for`` turns a viewpoint (object centroid c, unit direction d, radius ρ) into the
desired optical-frame pose: the camera at c + ρ·d, optical axis (z) pointing at c, image "up"
(−y) as close to world up as possible. ``CameraIK.solve`` drives the camera there with mink:

* tasks: camera position (FrameTask, position part), optical axis at c (LookAtTask, which
  leaves the roll free) and a weak preference for the upright image (FrameTask orientation
  part, low cost) — so the axis is met exactly and the roll "as close as the arm allows";
* limits: joint positions (ConfigurationLimit), joint velocities (VelocityLimit, per IK step
  of ``dt``), and arm-vs-obstacle distances (CollisionAvoidanceLimit, table and object boxes);
* warm start from the current configuration, then a few restarts from random seeds.

A result object always comes back (never None, never a mink exception): success, errors,
iterations, time and, on failure, the reason (``invalid target``, ``out of reach``,
``infeasible QP``, ``joint limit``, ``no convergence``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nvp.errors import ConfigError
from nvp.geometry import look_at_transform, rotation_angle
from robot.description import RobotConfig
from robot.kinematics import ArmKinematics
from robot.mujoco_model import MujocoArm, build_mujoco_arm
from robot.obstacles import BoxObstacle


def camera_pose_for(center: np.ndarray, direction: np.ndarray, radius: float) -> np.ndarray:
    """The desired camera optical-frame pose for a viewpoint.

    Args:
        center: (3,) object centroid c in the world.
        direction: (3,) direction d from c to the camera (normalised here).
        radius: ρ > 0, metres.

    Returns:
        (4, 4) pose: position c + ρ·d, z axis pointing at c, −y as close to world up as possible.
    """
    c = np.asarray(center, dtype=float)
    d = np.asarray(direction, dtype=float)
    if c.shape != (3,) or d.shape != (3,) or not np.all(np.isfinite(c)) or not np.all(np.isfinite(d)):
        raise ConfigError(f"viewpoint centre and direction must be finite 3-vectors, got {c.tolist()}, {d.tolist()}")
    if not np.isfinite(radius) or radius <= 0:
        raise ConfigError(f"viewsphere radius must be positive, got {radius}")
    n = np.linalg.norm(d)
    if n < 1e-9:
        raise ConfigError("viewpoint direction must be non-zero")
    return look_at_transform(c + radius * d / n, c)


@dataclass(frozen=True)
class IKConfig:
    """Configuration of the camera IK.

    Attributes:
        position_tolerance: success threshold on the camera position error, m (default 5 mm).
        orientation_tolerance_deg: success threshold on the optical-axis error, degrees (2°).
        max_iterations: IK steps per attempt.
        dt: integration step of one IK iteration, s (the velocity limits apply per step).
        restarts: further attempts after the warm start fails: first from the stored solutions
            of the nearest earlier target (the seed bank), then from random configurations.
        damping: Levenberg–Marquardt damping of the QP.
        roll_cost: weight of the upright-image preference relative to position and axis (1).
        collision_avoidance: use mink's CollisionAvoidanceLimit against the obstacles.
        min_obstacle_distance: distance to keep between arm and obstacles, m.
        obstacle_detection_distance: distance at which the constraint becomes active, m.
        stall_iterations: stop an attempt after this many steps without progress.
    """

    position_tolerance: float = 0.005
    orientation_tolerance_deg: float = 2.0
    max_iterations: int = 50
    dt: float = 0.2
    restarts: int = 3
    damping: float = 1e-3
    roll_cost: float = 0.05
    collision_avoidance: bool = True
    min_obstacle_distance: float = 0.005
    obstacle_detection_distance: float = 0.05
    stall_iterations: int = 4
    solver: str = "daqp"
    seed_bank_size: int = 256


@dataclass(frozen=True)
class IKResult:
    """Outcome of an IK query.

    Attributes:
        success: both errors are within tolerance.
        q: (n,) the best configuration found (the start configuration if none was computed).
        position_error: |p − p*| of the camera, m.
        orientation_error: angle between the optical axis and the direction to the target, rad.
        roll_error: angle between image up and the upright image, rad (a preference, not a criterion).
        iterations: IK steps over all attempts.
        attempts: attempts made (1 = warm start only).
        time_s: wall time.
        reason: empty on success, else why it failed.
    """

    success: bool
    q: np.ndarray
    position_error: float
    orientation_error: float
    roll_error: float
    iterations: int
    attempts: int
    time_s: float
    reason: str = ""


class CameraIK:
    """mink IK for the wrist camera.

    Args:
        kinematics: the Pinocchio model (limits, FK checks).
        obstacles: boxes the arm keeps away from (table, objects).
        config: :class:`IKConfig`.
    """

    def __init__(
        self,
        kinematics: ArmKinematics | None = None,
        obstacles: Sequence[BoxObstacle] = (),
        config: IKConfig | None = None,
    ):
        import mink  # heavy (0.7 s with MuJoCo): loaded when an IK is built, not with robot/

        self._mink = mink
        self.kin = kinematics or ArmKinematics(RobotConfig())
        self.config = config or IKConfig()
        self.obstacles = tuple(obstacles)
        self.arm: MujocoArm = build_mujoco_arm(self.kin.config, self.obstacles)
        self.configuration = mink.Configuration(self.arm.model)
        self.frame_task = mink.FrameTask(
            self.arm.camera_body, "body", position_cost=1.0, orientation_cost=self.config.roll_cost, lm_damping=1e-3
        )
        self.look_task = mink.LookAtTask(self.arm.camera_body, "body", axis=(0.0, 0.0, 1.0), cost=1.0, lm_damping=1e-3)
        model = self.arm.model
        self.limits = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(
                model, {name: float(v) for name, v in zip(self.kin.joint_names, self.kin.limits.velocity)}
            ),
        ]
        if self.config.collision_avoidance and self.arm.obstacle_geoms:
            self.limits.append(
                mink.CollisionAvoidanceLimit(
                    model,
                    [(self.arm.arm_geoms, self.arm.obstacle_geoms)],
                    minimum_distance_from_collisions=self.config.min_obstacle_distance,
                    collision_detection_distance=self.config.obstacle_detection_distance,
                )
            )
        self._bank: list[tuple[np.ndarray, np.ndarray]] = []
        self._shoulder, self._reach = self.kin.reach_bound()

    # -- errors -----------------------------------------------------------------------------
    @staticmethod
    def errors(T: np.ndarray, target: np.ndarray, look_point: np.ndarray) -> tuple[float, float, float]:
        """(position error m, optical-axis error rad, roll error rad) of a camera pose T."""
        pos = float(np.linalg.norm(T[:3, 3] - target[:3, 3]))
        to = look_point - T[:3, 3]
        n = np.linalg.norm(to)
        axis = float(np.arccos(np.clip(T[:3, 2] @ to / n, -1.0, 1.0))) if n > 1e-9 else 0.0
        return pos, axis, rotation_angle(T[:3, :3], target[:3, :3])

    def _attempt(self, q0: np.ndarray, target: np.ndarray, look_point: np.ndarray) -> tuple[np.ndarray, int, str]:
        mink, cfg = self._mink, self.config
        self.configuration.update(q0)
        self.frame_task.set_target(mink.SE3.from_matrix(target))
        self.look_task.set_target(look_point)
        tasks = [self.frame_task, self.look_task]
        tol_p, tol_o = cfg.position_tolerance, np.radians(cfg.orientation_tolerance_deg)
        best_q, best_score, since_best, it = q0.copy(), np.inf, 0, 0
        reason = "no convergence"
        for it in range(1, cfg.max_iterations + 1):
            try:
                vel = mink.solve_ik(
                    self.configuration, tasks, cfg.dt, cfg.solver, damping=cfg.damping, limits=self.limits
                )
            except mink.NoSolutionFound:
                return best_q, it, "infeasible QP"
            except mink.NotWithinConfigurationLimits:
                return best_q, it, "joint limit"
            self.configuration.integrate_inplace(vel, cfg.dt)
            q = self.configuration.q.copy()
            p_err, o_err, _ = self.errors(self.kin.camera_pose(q), target, look_point)
            score = p_err / tol_p + o_err / tol_o
            if score < best_score - 1e-3:
                best_q, best_score, since_best = q, score, 0
            else:
                since_best += 1
            if p_err <= tol_p and o_err <= tol_o:
                # A few more steps polish the roll preference; stop once it stops improving.
                return q, it, ""
            if since_best >= cfg.stall_iterations:
                break
        lo, hi = self.kin.limits.lower, self.kin.limits.upper
        if np.any(np.minimum(best_q - lo, hi - best_q) < 1e-3):
            reason = "joint limit"
        return best_q, it, reason

    def _bank_seeds(self, position: np.ndarray, q0: np.ndarray, k: int) -> list[np.ndarray]:
        """Solutions of the k earlier targets nearest to ``position`` (not equal to q0)."""
        if not self._bank or k <= 0:
            return []
        pos = np.array([b[0] for b in self._bank])
        order = np.argsort(np.linalg.norm(pos - position, axis=1))
        out: list[np.ndarray] = []
        for i in order:
            q = self._bank[i][1]
            if np.linalg.norm(q - q0) > 1e-3 and all(np.linalg.norm(q - o) > 1e-3 for o in out):
                out.append(q)
            if len(out) == k:
                break
        return out

    def _remember(self, position: np.ndarray, q: np.ndarray) -> None:
        self._bank.append((position.copy(), q.copy()))
        if len(self._bank) > self.config.seed_bank_size:
            self._bank.pop(0)

    def solve(
        self,
        target: np.ndarray,
        look_point: np.ndarray,
        q_start: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> IKResult:
        """Drives the camera to the pose ``target`` (4, 4) with its axis on ``look_point`` (3,).

        Args:
            target: desired optical-frame pose (e.g. from :func:`camera_pose_for`).
            look_point: the point the optical axis must pass through (the object centroid).
            q_start: (n,) warm start; defaults to the middle of the joint ranges.
            rng: random restarts' generator (default: seeded from 0, deterministic).
        """
        t0 = time.perf_counter()
        q0 = (self.kin.limits.lower + self.kin.limits.upper) / 2 if q_start is None else np.asarray(q_start, float)
        target = np.asarray(target, dtype=float)
        look_point = np.asarray(look_point, dtype=float)
        nan = float("nan")
        if (
            target.shape != (4, 4)
            or look_point.shape != (3,)
            or q0.shape != (self.kin.dof,)
            or not (np.all(np.isfinite(target)) and np.all(np.isfinite(look_point)) and np.all(np.isfinite(q0)))
        ):
            return IKResult(
                False,
                q0.copy(),
                nan,
                nan,
                nan,
                0,
                0,
                time.perf_counter() - t0,
                f"invalid target (need a finite 4x4 pose, a finite look-at point and {self.kin.dof} joint values)",
            )
        reach = float(np.linalg.norm(target[:3, 3] - self._shoulder))
        if reach > self._reach + self.config.position_tolerance:  # a target within tolerance of the reach can succeed
            p, o, r = self.errors(self.kin.camera_pose(self.kin.limits.clip(q0)), target, look_point)
            return IKResult(
                False,
                q0.copy(),
                p,
                o,
                r,
                0,
                0,
                time.perf_counter() - t0,
                f"out of reach: {reach:.2f} m from the first joint, the arm reaches {self._reach:.2f} m",
            )
        rng = rng or np.random.default_rng(0)
        q0 = self.kin.limits.clip(q0)
        total_it, reasons = 0, []
        best: tuple[np.ndarray, float, float, float] | None = None
        seeds = [q0] + self._bank_seeds(target[:3, 3], q0, k=min(1, self.config.restarts))
        for attempt in range(1 + self.config.restarts):
            seed = seeds[attempt] if attempt < len(seeds) else self.kin.random_configuration(rng)
            q, it, reason = self._attempt(seed, target, look_point)
            total_it += it
            p, o, r = self.errors(self.kin.camera_pose(q), target, look_point)
            if (
                best is None
                or p / self.config.position_tolerance + o < best[1] / self.config.position_tolerance + best[2]
            ):
                best = (q, p, o, r)
            if not reason:
                self._remember(target[:3, 3], q)
                return IKResult(True, q, p, o, r, total_it, attempt + 1, time.perf_counter() - t0)
            reasons.append(reason)
        assert best is not None  # at least one attempt ran
        q, p, o, r = best
        reason = max(set(reasons), key=reasons.count)
        return IKResult(
            False,
            q,
            p,
            o,
            r,
            total_it,
            1 + self.config.restarts,
            time.perf_counter() - t0,
            f"{reason} (best: position error {1e3 * p:.1f} mm, axis error {np.degrees(o):.1f} deg)",
        )

    def solve_viewpoint(
        self,
        center: np.ndarray,
        direction: np.ndarray,
        radius: float,
        q_start: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> IKResult:
        """IK for the viewpoint (c, d, ρ): see :func:`camera_pose_for`."""
        try:
            target = camera_pose_for(center, direction, radius)
        except ConfigError as exc:
            q0 = np.zeros(self.kin.dof) if q_start is None else np.asarray(q_start, float)
            nan = float("nan")
            return IKResult(False, q0, nan, nan, nan, 0, 0, 0.0, f"invalid target: {exc}")
        return self.solve(target, np.asarray(center, dtype=float), q_start, rng)

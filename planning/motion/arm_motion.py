"""Collision-free joint-space motion planning for the arm (the profile's n joints) with OMPL.

The planner (RRTConnect by default; any geometric OMPL planner by name) works in the arm's
joint box, with states validated in the pybullet world (self, robot body, table, objects).
The straight segment is tried first — between neighbouring viewpoints it is usually free and
needs no sampling. Solutions are simplified, re-checked at the world's segment resolution,
interpolated and time-parameterised under velocity and acceleration limits. A timeout or an
invalid start/goal gives a failure result with the reason, never an exception.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from nvp.errors import ConfigError
from robot.kinematics import ArmKinematics
from robot.trajectory import Trajectory, time_parameterize
from robot.world import PyBulletWorld

PLANNERS = (
    "RRTConnect",
    "RRT",
    "RRTstar",
    "PRM",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
    "BITstar",
    "FMT",
    "InformedRRTstar",
    "AORRTC",
)


@dataclass(frozen=True)
class MotionPlanConfig:
    """Configuration of arm motion planning.

    Attributes:
        planner: OMPL geometric planner name (see :data:`PLANNERS`).
        timeout_s: planning time limit.
        simplify_time_s: time budget for path simplification (0 = none).
        try_direct: check the straight joint-space segment first.
        interpolation_step: largest joint step between returned path states, rad.
        velocity_scale: fraction of the URDF velocity limits used for timing.
        acceleration_limit: joint acceleration limit, rad/s² (all joints).
        seed: OMPL's random seed (planning is deterministic for a seed).
    """

    planner: str = "RRTConnect"
    timeout_s: float = 2.0
    simplify_time_s: float = 0.2
    try_direct: bool = True
    interpolation_step: float = 0.05
    velocity_scale: float = 0.5
    acceleration_limit: float = 2.0
    seed: int = 1


@dataclass(frozen=True)
class MotionPlan:
    """Result of a motion query.

    Attributes:
        success: a collision-free path was found.
        path: (K, n) waypoints from start to goal, interpolated (empty on failure).
        trajectory: the timed trajectory (None on failure).
        joint_path_length: Σ‖Δq‖ along the path, rad.
        planning_time_s: wall time of the query.
        planner: the planner that produced the path ("direct" for the straight segment).
        reason: empty on success, else why it failed.
    """

    success: bool
    path: np.ndarray
    trajectory: Trajectory | None
    joint_path_length: float
    planning_time_s: float
    planner: str
    reason: str = ""


def path_length(path: np.ndarray) -> float:
    """Σ‖q_{k+1} − q_k‖ of a (K, n) joint path."""
    path = np.asarray(path)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def interpolate(waypoints: np.ndarray, step: float) -> np.ndarray:
    """Inserts states so consecutive rows differ by at most ``step`` in every joint."""
    out = [waypoints[0]]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out.extend(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.asarray(out)


class ArmMotionPlanner:
    """OMPL planning for the arm, validated in a :class:`PyBulletWorld`.

    Args:
        world: the collision world (its configuration is restored after every query).
        kinematics: joint limits.
        config: :class:`MotionPlanConfig`.
    """

    def __init__(self, world: PyBulletWorld, kinematics: ArmKinematics, config: MotionPlanConfig | None = None) -> None:
        # OMPL (nanobind) prints leak warnings at exit once imported: only when an arm motion is planned.
        from ompl import base as ob
        from ompl import util

        self.world, self.kin = world, kinematics
        self.config = config or MotionPlanConfig()
        if self.config.planner not in PLANNERS:
            raise ConfigError(f"unknown planner '{self.config.planner}'; choose one of {', '.join(PLANNERS)}")
        util.setLogLevel(util.LogLevel.LOG_NONE)
        util.RNG.setSeed(int(self.config.seed))
        self.dof = n = kinematics.dof
        self.space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for i, (lo, hi) in enumerate(zip(kinematics.limits.lower, kinematics.limits.upper)):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        self.space.setBounds(bounds)
        self._bounds = bounds
        self.checks = 0

    def _valid(self, state: Any) -> bool:  # an OMPL RealVectorStateSpace state (no stubs)
        self.checks += 1
        q = np.array([state[i] for i in range(self.dof)])
        return not self.world.in_collision(q)

    def _fail(self, t0: float, reason: str, planner: str) -> MotionPlan:
        return MotionPlan(False, np.empty((0, self.dof)), None, 0.0, time.perf_counter() - t0, planner, reason)

    def plan(self, q_start: np.ndarray, q_goal: np.ndarray) -> MotionPlan:
        """Plans a collision-free motion from q_start (n,) to q_goal (n,)."""
        from ompl import geometric as og  # see __init__: OMPL only when an arm motion is planned

        t0 = time.perf_counter()
        cfg = self.config
        name = cfg.planner
        q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
        if (
            q_start.shape != (self.dof,)
            or q_goal.shape != (self.dof,)
            or not (np.all(np.isfinite(q_start)) and np.all(np.isfinite(q_goal)))
        ):
            return self._fail(t0, f"invalid start or goal (need {self.dof} finite joint values each)", name)
        for label, q in (("start", q_start), ("goal", q_goal)):
            if not self.kin.limits.contains(q, tol=1e-6):
                return self._fail(t0, f"{label} configuration is outside the joint limits", name)
        keep = self.world.configuration()
        try:
            for label, q in (("start", q_start), ("goal", q_goal)):
                contacts = self.world.contacts(q)
                if contacts:
                    c = contacts[0]
                    return self._fail(t0, f"{label} configuration is in collision ({c.link} touches {c.other})", name)
            if cfg.try_direct and not self.world.segment_in_collision(q_start, q_goal):
                return self._finish(t0, np.vstack([q_start, q_goal]), "direct")

            ss = og.SimpleSetup(self.space)
            ss.setStateValidityChecker(self._valid)
            si = ss.getSpaceInformation()
            extent = float(np.linalg.norm(self.kin.limits.upper - self.kin.limits.lower))
            si.setStateValidityCheckingResolution(self.world.config.segment_resolution / extent)
            start, goal = self.space.allocState(), self.space.allocState()
            for i in range(self.dof):
                start[i], goal[i] = float(q_start[i]), float(q_goal[i])
            ss.setStartAndGoalStates(start, goal)
            ss.setPlanner(getattr(og, name)(si))
            status = ss.solve(float(cfg.timeout_s))
            if not ss.haveExactSolutionPath():
                return self._fail(t0, f"no path found within {cfg.timeout_s:.1f} s ({status})", name)
            if cfg.simplify_time_s > 0:
                ss.simplifySolution(float(cfg.simplify_time_s))
            states = ss.getSolutionPath().getStates()
            waypoints = np.array([[s[i] for i in range(self.dof)] for s in states])
            # Independent re-check at the world's resolution (OMPL's check is by Euclidean step).
            for a, b in zip(waypoints[:-1], waypoints[1:]):
                if self.world.segment_in_collision(a, b):
                    return self._fail(t0, "the simplified path failed the re-check at fine resolution", name)
            return self._finish(t0, waypoints, name)
        finally:
            self.world.set_configuration(keep)

    def _finish(self, t0: float, waypoints: np.ndarray, planner: str) -> MotionPlan:
        cfg = self.config
        traj = time_parameterize(
            waypoints, cfg.velocity_scale * self.kin.limits.velocity, np.full(self.dof, cfg.acceleration_limit)
        )
        path = interpolate(waypoints, cfg.interpolation_step)
        return MotionPlan(True, path, traj, path_length(waypoints), time.perf_counter() - t0, planner)

    def execute(self, plan: MotionPlan, on_state: Callable[[float, np.ndarray], None] | None = None) -> None:
        """Moves the simulated arm along the plan's trajectory (sets joint states; no dynamics).

        Args:
            plan: a successful plan.
            on_state: optional callback ``(t, q)`` for every trajectory sample (e.g. a GUI or ROS node).
        """
        if not plan.success or plan.trajectory is None:
            raise ConfigError(f"cannot execute a failed plan ({plan.reason})")
        for t, q in zip(plan.trajectory.times, plan.trajectory.positions):
            self.world.set_configuration(q)
            if on_state is not None:
                on_state(float(t), q)

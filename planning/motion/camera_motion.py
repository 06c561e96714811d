"""Moving the wrist camera to a viewpoint, adapting the viewsphere radius when needed.

``CameraMover.move_camera_to`` tries the requested radius ρ first and, when IK or motion
planning fails there, the other radii of [ρ_min, ρ_max] nearest first (the paper: "if the next
viewpoint is not reachable, [the radius] can be adapted to accommodate for obstacles and the
sensor dynamics"). It returns the radius actually reached, or reports the viewpoint
unreachable with the reason for every radius tried, so the view planner can mask it and choose
another.

The paper's default radius is 1 m; the PR2 arm cannot hold the camera that far from a
table-top object (see docs/robot.md), so the default here is 0.5 m within [0.3, 0.8] m. An
object too large for the view at ρ is viewed from its own viewing radius (``perception.viewing``),
which is then the lower end of the adaptation (``min_rho``): the arm only moves farther out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.errors import ConfigError
from planning.motion.arm_motion import ArmMotionPlanner, MotionPlan
from robot.ik import CameraIK, IKResult


@dataclass(frozen=True)
class RadiusConfig:
    """Viewsphere radius and its adaptation range, metres.

    Attributes:
        rho: the preferred radius.
        rho_min, rho_max: the range adaptation may use.
        step: spacing of the candidate radii.
    """

    rho: float = WORKING_RADIUS
    rho_min: float = 0.3
    rho_max: float = 0.8
    step: float = 0.05

    def __post_init__(self) -> None:
        vals = (self.rho, self.rho_min, self.rho_max, self.step)
        if not all(np.isfinite(v) and v > 0 for v in vals):
            raise ConfigError(f"radii must be positive numbers of metres, got {vals}")
        if not self.rho_min <= self.rho_max:
            raise ConfigError(f"need rho_min <= rho_max, got {self.rho_min} > {self.rho_max}")

    def candidates(self, rho: float | None = None, min_rho: float | None = None) -> list[float]:
        """The radii to try: ``rho`` first, then the grid of [ρ_min, ρ_max] nearest first.

        Args:
            rho: the preferred radius (default: the configuration's ρ).
            min_rho: the lower end for this viewpoint (an object that fits the view only from
                there): grid radii below it are not tried; None: ρ_min.
        """
        rho = self.rho if rho is None else float(rho)
        if not np.isfinite(rho) or rho <= 0:
            raise ConfigError(f"viewsphere radius must be positive, got {rho}")
        if min_rho is not None and not (np.isfinite(min_rho) and min_rho > 0):
            raise ConfigError(f"the smallest viewsphere radius must be positive, got {min_rho}")
        grid = np.arange(self.rho_min, self.rho_max + 1e-9, self.step)
        if min_rho is not None:
            grid = grid[grid >= min_rho - 1e-9]
        others = sorted((float(r) for r in grid if abs(r - rho) > 1e-6), key=lambda r: (abs(r - rho), r))
        return [rho] + [round(r, 6) for r in others]


@dataclass(frozen=True)
class RadiusAttempt:
    """One radius tried: what failed there ("" if it worked)."""

    radius: float
    stage: str  # "ik", "collision", "planning" or "ok"
    reason: str = ""


@dataclass(frozen=True)
class CameraMove:
    """Outcome of ``move_camera_to``.

    Attributes:
        success: the camera is (or, with ``execute=False``, can be) at the viewpoint.
        radius: the radius reached (NaN when unreachable).
        q: (n,) the final configuration (the start one when unreachable).
        camera_pose: (4, 4) camera pose at q.
        plan: the executed motion plan (None when unreachable).
        ik: the IK result at the radius reached (or at the last radius tried).
        attempts: every radius tried, in order, with its failure reason.
    """

    success: bool
    radius: float
    q: np.ndarray
    camera_pose: np.ndarray
    plan: MotionPlan | None
    ik: IKResult | None
    attempts: tuple[RadiusAttempt, ...] = field(default_factory=tuple)

    @property
    def reason(self) -> str:
        if self.success:
            return ""
        return "; ".join(f"ρ={a.radius:.2f} m: {a.stage}: {a.reason}" for a in self.attempts) or "not tried"


class CameraMover:
    """IK + OMPL + adaptive radius for the wrist camera.

    Args:
        ik: the camera IK (its obstacles should match the world's scene).
        planner: the arm motion planner (holds the pybullet world).
        radii: :class:`RadiusConfig`.
    """

    def __init__(self, ik: CameraIK, planner: ArmMotionPlanner, radii: RadiusConfig | None = None):
        self.ik, self.planner = ik, planner
        self.world = planner.world
        self.radii = radii or RadiusConfig()

    def move_camera_to(
        self,
        center: np.ndarray,
        direction: np.ndarray,
        q_current: np.ndarray,
        rho: float | None = None,
        execute: bool = True,
        rng: np.random.Generator | None = None,
        max_radii: int | None = None,
        min_rho: float | None = None,
    ) -> CameraMove:
        """Moves the camera to the viewpoint (c, d) at the nearest reachable radius.

        Args:
            center: (3,) object centroid c.
            direction: (3,) viewpoint direction d from c.
            q_current: (n,) the arm's configuration now (the motion's start).
            rho: preferred radius (default: the configuration's ρ).
            execute: move the simulated arm along the plan when one is found.
            rng: random restarts of the IK.
            max_radii: try at most this many radii (default: all candidates).
            min_rho: try no radius below this (an object that fits the view only from there);
                None: the configuration's ρ_min.
        """
        q_current = np.asarray(q_current, dtype=float)
        attempts: list[RadiusAttempt] = []
        last_ik = None
        for radius in self.radii.candidates(rho, min_rho)[:max_radii]:
            ik = self.ik.solve_viewpoint(center, direction, radius, q_start=q_current, rng=rng)
            last_ik = ik
            if not ik.success:
                attempts.append(RadiusAttempt(radius, "ik", ik.reason))
                if ik.reason.startswith("invalid target"):
                    break
                continue
            contacts = self.world.contacts(ik.q)
            self.world.set_configuration(q_current)
            if contacts:
                attempts.append(RadiusAttempt(radius, "collision", f"{contacts[0].link} touches {contacts[0].other}"))
                continue
            plan = self.planner.plan(q_current, ik.q)
            if not plan.success:
                attempts.append(RadiusAttempt(radius, "planning", plan.reason))
                continue
            attempts.append(RadiusAttempt(radius, "ok"))
            if execute:
                self.planner.execute(plan)
            return CameraMove(True, radius, ik.q.copy(), self.planner.kin.camera_pose(ik.q), plan, ik, tuple(attempts))
        return CameraMove(
            False,
            float("nan"),
            q_current.copy(),
            self.planner.kin.camera_pose(q_current),
            None,
            last_ik,
            tuple(attempts),
        )

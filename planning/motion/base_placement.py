"""Where to put a fixed-base arm: a search over base poses around the table (``nvp reachability --place``).

A base pose (x, y, yaw) is scored by the number of planning viewpoints of the viewsphere at the
working radius ρ around the object centroid c that the camera reaches (IK onto the viewpoint,
then a collision check of the solution: :func:`planning.motion.reachability.reachability_at`).
The candidates are a grid of base positions on the table's near side (x below its near edge)
and on its two sides, outside its footprint (those :func:`robot.obstacles.check_base` accepts),
each heading towards c (plus optional yaw offsets); the base keeps the profile's height. A
candidate whose fixed links (those that do not move with the arm: a PR2's base and torso, a
Panda's link0) touch the table, or whose first joint is farther from c than the arm's reach
plus ρ, is recorded with that reason and not swept. A base where the profile's ready
configuration collides (an episode would refuse to start there) is swept and reported, and
ranks after every base where it is free.

Rebuilding the arm stack per candidate costs about as much as the sweep itself (the pybullet
world loads the robot and filters its link pairs anew: 0.3 s on 2 cores), so :func:`move_base`
moves the base of a built stack instead: the pybullet robot and its pedestal are moved, the
Pinocchio model's base pose is replaced and only the IK's MuJoCo model (which holds the base
and the pedestal as compiled geometry, 10 ms) is rebuilt.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from nvp.defaults import WORKING_RADIUS
from nvp.errors import ConfigError, InputError
from nvp.scene import Table
from planning.motion.arm_stack import ArmStack
from planning.motion.reachability import reachability_at
from robot.ik import CameraIK
from robot.obstacles import check_base, pedestal_obstacle


@dataclass(frozen=True)
class PlacementConfig:
    """The base-pose search.

    Attributes:
        step: spacing of the grid of base positions, m.
        extent: how far the grid reaches beyond the table's near edge and its sides, m.
        radius: ρ, the viewsphere radius the viewpoints are scored at, m (the working radius).
        warm_radii: smaller radii swept first for each viewpoint, in order, each IK warm-started
            from the previous radius's solution (as ``nvp reachability``'s per-radius report does,
            so a base's score is the report's figure at ρ); empty: ρ alone, from the ready pose.
        yaw_offsets_deg: headings tried at each position, degrees from facing the object.
        check_collisions: check each IK solution for collisions (pybullet).
        seed: seed of the IK's random restarts (the same for every candidate).
    """

    step: float = 0.20
    extent: float = 0.60
    radius: float = WORKING_RADIUS
    warm_radii: tuple[float, ...] = ()
    yaw_offsets_deg: tuple[float, ...] = (0.0,)
    check_collisions: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("step", "extent", "radius"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"base placement {name} must be a positive number of metres, got {v}")
        if not all(math.isfinite(r) and 0 < r < self.radius for r in self.warm_radii):
            raise ConfigError(
                f"base placement warm-up radii must be in (0, {self.radius}), got {list(self.warm_radii)}"
            )
        if not self.yaw_offsets_deg or not all(math.isfinite(v) for v in self.yaw_offsets_deg):
            raise ConfigError(f"base placement yaw offsets must be finite degrees, got {list(self.yaw_offsets_deg)}")


@dataclass(frozen=True)
class BaseCandidate:
    """One base pose of the search.

    Attributes:
        x, y, yaw: the base pose in the world (m, m, rad); its height is the profile's.
        status: ``swept``, ``base touches the table`` or ``out of reach``.
        reachable: the viewpoints (indices into the directions) reached, collision-free.
        reach_percent: their share of the viewpoints, %.
        ik_success_percent: share of viewpoints whose IK succeeded (before the collision check), %.
        mean_manipulability: over the reachable viewpoints (None without any).
        default: this is the profile's (or the given) base pose, not a grid point.
        ready_free: the profile's ready configuration is collision-free at this base (an episode
            can start there: ``planning.episode.run.check_start``).
    """

    x: float
    y: float
    yaw: float
    status: str
    reachable: tuple[int, ...] = ()
    reach_percent: float = 0.0
    ik_success_percent: float = 0.0
    mean_manipulability: float | None = None
    default: bool = False
    ready_free: bool = True

    def score(self) -> tuple[bool, int, float]:
        """What the search maximises: a base an episode can start from (the ready pose free),
        then the viewpoints reached, then their mean manipulability."""
        return (self.status == "swept" and self.ready_free, len(self.reachable), self.mean_manipulability or 0.0)


@dataclass(frozen=True)
class Placement:
    """Outcome of the search: every candidate, the best one and the default base's."""

    center: tuple[float, float, float]
    config: PlacementConfig
    candidates: tuple[BaseCandidate, ...]
    default: BaseCandidate
    n_viewpoints: int

    @property
    def best(self) -> BaseCandidate:
        """The candidate (the default base included) that reaches the most viewpoints, among those
        whose ready pose is collision-free when there are any."""
        return max((*self.candidates, self.default), key=lambda c: c.score())


def candidate_positions(table: Table, config: PlacementConfig) -> np.ndarray:
    """(N, 2) base positions: a grid of ``config.step`` on the near side (x below the table's
    near edge, down to ``extent`` before it) and the two sides (``extent`` beyond them), x not
    past the far edge; :func:`candidate_poses` drops those over the table or too near its edge.

    The grid lines run half a step off the near edge and the side edge at the table's low y, so
    no candidate stands on an edge.
    """
    lo = np.asarray(table.center_xy) - np.asarray(table.size_xy) / 2
    hi = np.asarray(table.center_xy) + np.asarray(table.size_xy) / 2
    h, eps = config.step, 1e-9

    def axis(start: float, low: float, high: float) -> np.ndarray:
        k_lo = math.ceil((low - start) / h - eps)
        k_hi = math.floor((high - start) / h + eps)
        return start + h * np.arange(k_lo, k_hi + 1)

    xs = axis(lo[0] - h / 2, lo[0] - config.extent, hi[0] - 1e-6)  # not on the far edge
    ys = axis(lo[1] - h / 2, lo[1] - config.extent, hi[1] + config.extent)
    return np.array([(x, y) for x in xs for y in ys])


def facing_yaw(xy: Sequence[float], center: np.ndarray) -> float:
    """The heading (rad) at base position ``xy`` that faces the object centroid's (x, y)."""
    return float(math.atan2(center[1] - xy[1], center[0] - xy[0]))


def move_base(stack: ArmStack, x: float, y: float, yaw: float) -> None:
    """Moves the base of a built stack to (x, y, yaw) (the height stays the configuration's).

    Pinocchio gets the new base pose, the pybullet robot and its pedestal are moved, the IK
    (its MuJoCo model holds the base) is rebuilt with the moved pedestal; the IK's seed bank
    starts empty. Perceived obstacles stay where they are.
    """
    config = dataclasses.replace(stack.kinematics.config, base_xy=(float(x), float(y)), base_yaw=float(yaw))
    stack.kinematics.config = config
    stack.kinematics.base_pose = config.base_pose
    world = stack.world
    world.robot_config = config
    p, cid = world.p, world.cid
    T = config.base_pose
    # pybullet places a body by its base's centre of mass, not its link frame.
    inertial_pos, inertial_orn = p.getDynamicsInfo(world.robot, -1, physicsClientId=cid)[3:5]
    com = T[:3, :3] @ np.asarray(inertial_pos) + T[:3, 3]
    orn = Rotation.from_matrix(T[:3, :3]) * Rotation.from_quat(inertial_orn)
    p.resetBasePositionAndOrientation(world.robot, com.tolist(), orn.as_quat().tolist(), physicsClientId=cid)
    bx, by, _, bz = config.base
    column = pedestal_obstacle((bx, by), bz)
    if world.pedestal is not None and column is not None:
        p.resetBasePositionAndOrientation(world.pedestal, column.center.tolist(), [0, 0, 0, 1], physicsClientId=cid)
    obstacles = [o for o in stack.ik.obstacles if o.name != "pedestal"] + ([column] if column is not None else [])
    stack.ik = CameraIK(stack.kinematics, obstacles, stack.ik.config)
    stack.mover.ik = stack.ik


def base_touches_table(stack: ArmStack) -> bool:
    """True if a robot link that does not move with the arm (or the pedestal) touches the table."""
    world = stack.world
    if world.table is None:
        return False
    p, cid = world.p, world.cid
    for c in p.getClosestPoints(world.robot, world.table, 0.0, physicsClientId=cid):
        if c[3] not in world.moving_links and c[8] < 0.0:
            return True
    if world.pedestal is not None:
        return bool(p.getClosestPoints(world.pedestal, world.table, -1e-4, physicsClientId=cid))
    return False


def _evaluate(
    stack: ArmStack,
    table: Table,
    center: np.ndarray,
    directions: np.ndarray,
    config: PlacementConfig,
    pose: tuple[float, float, float],
    default: bool,
    on_step: Callable[[], None] | None,
) -> BaseCandidate:
    x, y, yaw = pose
    move_base(stack, x, y, yaw)
    n = len(directions)

    def skipped(status: str) -> BaseCandidate:
        for _ in range(n * (1 + len(config.warm_radii)) if on_step is not None else 0):
            on_step()  # type: ignore[misc]  # on_step is not None here
        return BaseCandidate(x, y, yaw, status, default=default)

    if base_touches_table(stack):
        return skipped("base touches the table")
    shoulder, reach = stack.kinematics.reach_bound()
    if float(np.linalg.norm(center - shoulder)) > reach + config.radius:
        return skipped("out of reach")
    ready_free = not stack.world.contacts(stack.kinematics.config.profile.ready_q, first_only=True)
    rng = np.random.default_rng(config.seed)
    radii = [*config.warm_radii, config.radius]
    rows = reachability_at(stack, center, directions, radii, config.check_collisions, rng, on_step)
    rows = [r for r in rows if r.radius == config.radius]
    reach_rows = [r for r in rows if r.reachable]
    return BaseCandidate(
        x,
        y,
        yaw,
        "swept",
        tuple(r.viewpoint for r in reach_rows),
        100.0 * len(reach_rows) / n,
        100.0 * sum(r.ik_success for r in rows) / n,
        float(np.mean([r.manipulability for r in reach_rows])) if reach_rows else None,
        default,
        ready_free,
    )


def candidate_poses(
    table: Table, center: np.ndarray, config: PlacementConfig, stack: ArmStack
) -> list[tuple[float, float, float]]:
    """The grid's base poses outside the table's footprint that :func:`robot.obstacles.check_base`
    accepts, each heading to c."""
    out = []
    for xy in candidate_positions(table, config):
        if table.contains_xy(xy):
            continue  # on the table top: a base beside the table is what is searched
        for off in config.yaw_offsets_deg:
            yaw = facing_yaw(xy, center) + math.radians(off)
            probe = dataclasses.replace(stack.kinematics.config, base_xy=(float(xy[0]), float(xy[1])), base_yaw=yaw)
            try:
                check_base(probe, table)
            except ConfigError:
                continue
            out.append((float(xy[0]), float(xy[1]), yaw))
    return out


def search_base(
    stack: ArmStack,
    table: Table,
    center: np.ndarray,
    directions: np.ndarray,
    config: PlacementConfig | None = None,
    on_step: Callable[[], None] | None = None,
    poses: Sequence[tuple[float, float, float]] | None = None,
) -> Placement:
    """Scores every candidate base pose (and the stack's own) and leaves the stack at the best.

    Args:
        stack: a built arm stack; its base is moved and ends at the best pose.
        table: the table the grid is laid around.
        center: (3,) c, the object centroid.
        directions: (V, 3) the viewpoint directions (the 42 of the upper viewsphere).
        config: :class:`PlacementConfig`.
        on_step: called once per (viewpoint, radius) tested or skipped (a progress bar).
        poses: the candidates (default: :func:`candidate_poses`).

    Returns:
        The :class:`Placement`.
    """
    config = config or PlacementConfig()
    c = np.asarray(center, dtype=float)
    x0, y0, yaw0, _ = stack.kinematics.config.base
    poses = candidate_poses(table, c, config, stack) if poses is None else list(poses)
    if not poses:
        raise InputError(
            f"no base position of the grid (step {config.step} m, {config.extent} m around the table) "
            "is outside the table"
        )
    default = _evaluate(stack, table, c, directions, config, (x0, y0, yaw0), True, on_step)
    found = [_evaluate(stack, table, c, directions, config, pose, False, on_step) for pose in poses]
    placement = Placement((float(c[0]), float(c[1]), float(c[2])), config, tuple(found), default, len(directions))
    best = placement.best
    move_base(stack, best.x, best.y, best.yaw)
    return placement


def placement_summary(placement: Placement) -> dict:
    """The JSON-ready summary of a search (the best and the default base, the grid's counts)."""

    def row(c: BaseCandidate) -> dict:
        return {
            "x": c.x,
            "y": c.y,
            "yaw_rad": c.yaw,
            "yaw_deg": math.degrees(c.yaw),
            "status": c.status,
            "reach_percent": c.reach_percent,
            "ik_success_percent": c.ik_success_percent,
            "reachable_viewpoints": list(c.reachable),
            "mean_manipulability": c.mean_manipulability,
            "ready_free": c.ready_free,
        }

    statuses = [c.status for c in placement.candidates]
    return {
        "center": list(placement.center),
        "radius_m": placement.config.radius,
        "warm_radii_m": list(placement.config.warm_radii),
        "step_m": placement.config.step,
        "extent_m": placement.config.extent,
        "yaw_offsets_deg": list(placement.config.yaw_offsets_deg),
        "viewpoints": placement.n_viewpoints,
        "candidates": len(placement.candidates),
        "swept": statuses.count("swept"),
        "base_touches_table": statuses.count("base touches the table"),
        "out_of_reach": statuses.count("out of reach"),
        "ready_in_collision": sum(c.status == "swept" and not c.ready_free for c in placement.candidates),
        "best": row(placement.best) | {"is_default": placement.best.default},
        "default": row(placement.default),
        "grid": [row(c) for c in placement.candidates],
    }

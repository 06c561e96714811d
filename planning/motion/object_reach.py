"""Which objects of a database the arm can see whole (``nvp reachability``'s object table).

An object fits the camera's view from its viewing radius on (``perception.viewing``: its bounding
sphere inside the narrower field of view, with a margin, never below the working radius). For
each object resting upright at a table position, :func:`object_reachability` tests every planning
viewpoint of the upper viewsphere at that radius — IK onto the viewpoint, then a collision check
with the object's box as an obstacle — and says what share the arm reaches, or that it cannot
see the object whole at all. The caller applies the viewing rule (arm motion never imports
perception) and passes :class:`ObjectView` s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from nvp.scene import Table, resting_pose
from planning.motion.arm_stack import ArmStack
from planning.motion.reachability import reachability_at
from robot.obstacles import object_obstacle


@dataclass(frozen=True)
class ObjectView:
    """An object of a database as the reachability report needs it (the caller applies the
    viewing rule, ``perception.viewing``).

    Attributes:
        name: the model's name.
        vertices: (V, 3) float64 the model's vertices in its frame (origin at its centroid).
        bounding_radius: R, its bounding sphere about the centroid, m.
        viewing_radius: ρ(R), the radius it is viewed from, m.
        depth_limit: the camera's far clip, m (the far side of the sphere must be nearer).
    """

    name: str
    vertices: np.ndarray
    bounding_radius: float
    viewing_radius: float
    depth_limit: float = float("inf")


@dataclass(frozen=True)
class ObjectReach:
    """Whether the arm can hold the camera where an object fits the view.

    Attributes:
        name: the model.
        size_m: its largest axis-aligned extent, m.
        bounding_radius: R, m.
        viewing_radius: ρ(R), m.
        center: (3,) its centroid resting upright on the table at the position tested.
        reach_percent: % of the upper viewsphere's planning viewpoints the arm reaches (IK and
            collision-free, the object's box an obstacle) at ρ(R).
        reachable: those viewpoints.
        within_depth_range: ρ(R) + R is inside the camera's far clip.
    """

    name: str
    size_m: float
    bounding_radius: float
    viewing_radius: float
    center: tuple[float, float, float]
    reach_percent: float
    reachable: tuple[int, ...]
    within_depth_range: bool

    @property
    def sees_whole(self) -> bool:
        """Some viewpoint holds the whole object in view."""
        return self.within_depth_range and bool(self.reachable)

    @property
    def verdict(self) -> str:
        if not self.within_depth_range:
            return "cannot see whole (beyond the camera's depth range)"
        return f"sees whole from {self.reach_percent:.1f} %" if self.reachable else "cannot see whole"


def object_reachability(
    stack: ArmStack,
    table: Table,
    xy: Sequence[float],
    objects: Sequence[ObjectView],
    directions: np.ndarray,
    check_collisions: bool = True,
    rng: np.random.Generator | None = None,
    on_step: Callable[[], None] | None = None,
) -> list[ObjectReach]:
    """For each object resting upright at ``xy`` on the table: the viewpoints of ``directions``
    the arm reaches at the object's viewing radius, the object's bounding box an obstacle.

    The stack's perceived obstacles are replaced (one box at a time) and cleared at the end.
    """
    rng = rng or np.random.default_rng(0)
    out = []
    try:
        for obj in objects:
            pose = resting_pose(obj.vertices, table, float(xy[0]), float(xy[1]))
            stack.set_perceived_obstacles([object_obstacle(f"perceived_{obj.name}", obj.vertices, pose)])
            center = pose[:3, 3]
            rows = reachability_at(stack, center, directions, [obj.viewing_radius], check_collisions, rng, on_step)
            reach = tuple(r.viewpoint for r in rows if r.reachable)
            size = float((obj.vertices.max(axis=0) - obj.vertices.min(axis=0)).max())
            out.append(
                ObjectReach(
                    obj.name,
                    size,
                    float(obj.bounding_radius),
                    float(obj.viewing_radius),
                    (float(center[0]), float(center[1]), float(center[2])),
                    100.0 * len(reach) / len(directions),
                    reach,
                    obj.viewing_radius + obj.bounding_radius <= obj.depth_limit,
                )
            )
    finally:
        stack.set_perceived_obstacles([])
    return out

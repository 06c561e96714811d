"""Obstacles the arm must avoid, derived from a scene: the table slab and object boxes.

The pybullet world checks collisions against the objects' real meshes; the IK's
collision-avoidance constraint (mink, in MuJoCo) uses these boxes, which contain the meshes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from nvp.errors import ConfigError
from nvp.scene import Scene, Table
from robot.description import RobotConfig

Mesh = tuple[np.ndarray, np.ndarray]  # (V, 3) float vertices in the model frame, (T, 3) int triangles


@dataclass(frozen=True)
class BoxObstacle:
    """An oriented box.

    Attributes:
        name: identifier (``table`` or the object's name with its index).
        center: (3,) world position of the box centre.
        half_extents: (3,) half sizes along the box axes.
        rotation: (3, 3) world orientation of the box axes.
    """

    name: str
    center: np.ndarray
    half_extents: np.ndarray
    rotation: np.ndarray

    def contains(self, p: np.ndarray, margin: float = 0.0) -> bool:
        local = self.rotation.T @ (np.asarray(p, dtype=float) - self.center)
        return bool(np.all(np.abs(local) <= self.half_extents + margin))


def table_obstacle(table: Table) -> BoxObstacle:
    """The table top as a slab whose upper face is at the table height."""
    c = np.array([table.center_xy[0], table.center_xy[1], table.height - table.thickness / 2.0])
    h = np.array([table.size_xy[0] / 2.0, table.size_xy[1] / 2.0, table.thickness / 2.0])
    return BoxObstacle("table", c, h, np.eye(3))


# A base above the floor stands on a square column this wide, from the floor to the base.
PEDESTAL_HALF_WIDTH = 0.08
PEDESTAL_MIN_HEIGHT = 0.01


def pedestal_obstacle(base_xy: tuple[float, float], base_z: float) -> BoxObstacle | None:
    """The column a base at height ``base_z`` stands on (None for a base on the floor)."""
    if base_z <= PEDESTAL_MIN_HEIGHT:
        return None
    return BoxObstacle(
        "pedestal",
        np.array([base_xy[0], base_xy[1], base_z / 2]),
        np.array([PEDESTAL_HALF_WIDTH, PEDESTAL_HALF_WIDTH, base_z / 2]),
        np.eye(3),
    )


def check_base(config: RobotConfig, table: Table) -> None:
    """ConfigError if the robot's base is below the floor, inside the table or floating above it.

    A base may stand on the floor, on a pedestal beside the table (its column must clear the
    table's top) or on the table top itself (z = the table's height).
    """
    x, y, _, z = config.base
    where = f"robot base ({x:.3g}, {y:.3g}, z {z:.3g})"
    if (config.base_xy, config.base_z) == (config.profile.base_xy, config.profile.base_z):
        where = (
            f"robot profile {config.profile.path or config.profile.name}: base.xy/base.z ({x:.3g}, {y:.3g}, z {z:.3g})"
        )
    if z < 0:
        raise ConfigError(f"{where} is below the floor (z = 0)")
    margin = PEDESTAL_HALF_WIDTH if z > PEDESTAL_MIN_HEIGHT else 0.0
    over = table.contains_xy((x, y), margin=-margin)
    if not over:
        return
    top, bottom = table.height, table.height - table.thickness
    if abs(z - top) <= 1e-3 and table.contains_xy((x, y)):
        return  # standing on the table top
    if z < top:
        raise ConfigError(
            f"{where} is inside the table (its top spans x {table.center_xy[0] - table.size_xy[0] / 2:.2f}…"
            f"{table.center_xy[0] + table.size_xy[0] / 2:.2f}, y {table.center_xy[1] - table.size_xy[1] / 2:.2f}…"
            f"{table.center_xy[1] + table.size_xy[1] / 2:.2f} m, z {bottom:.2f}…{top:.2f} m): move the base"
        )
    raise ConfigError(f"{where} floats above the table: a base on the table stands at z = {top:.2f} m")


def object_obstacle(name: str, vertices: np.ndarray, pose: np.ndarray) -> BoxObstacle:
    """The box, in the object's own axes, containing its mesh placed at ``pose`` (4, 4)."""
    v = np.asarray(vertices, dtype=float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    center_local = (lo + hi) / 2.0
    return BoxObstacle(name, pose[:3, :3] @ center_local + pose[:3, 3], (hi - lo) / 2.0, pose[:3, :3].copy())


def scene_obstacles(scene: Scene, meshes: Mapping[str, Mesh] | None = None) -> list[BoxObstacle]:
    """Table + one box per object whose mesh is given (objects without a mesh are skipped)."""
    out = [table_obstacle(scene.table)]
    for i, obj in enumerate(scene.objects):
        if meshes is not None and obj.name in meshes:
            out.append(object_obstacle(f"{obj.name}_{i}", meshes[obj.name][0], np.asarray(obj.pose)))
    return out

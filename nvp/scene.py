"""Scene description shared by the pybullet world, the depth-camera renderer and the episodes.

A scene is pure data: a table and named objects at world poses. Object names refer to
the object database (``perception.objects``); whoever builds a physical or rendered scene
resolves the names to meshes. World frame: z up, origin on the floor under the robot's
base by default (the robot base pose is configuration of the robot layer).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from nvp.errors import InputError
from nvp.geometry import make_transform, rotation_from_euler
from nvp.typing import FloatArray


@dataclass(frozen=True)
class Table:
    """A box table.

    Attributes:
        center_xy: (2,) centre of the top surface in the world, metres.
        size_xy: (2,) extent of the top along world x and y, metres.
        height: z of the top surface, metres.
        thickness: thickness of the top slab, metres (legs are not modelled).
    """

    center_xy: tuple[float, float] = (0.75, -0.10)
    size_xy: tuple[float, float] = (0.70, 1.20)
    height: float = 0.65
    thickness: float = 0.04

    def contains_xy(self, xy: npt.ArrayLike, margin: float = 0.0) -> bool:
        """True if the world point's (x, y) lies on the table top, ``margin`` inside its edges."""
        d = np.abs(np.asarray(xy, dtype=float)[:2] - np.asarray(self.center_xy))
        return bool(np.all(d <= np.asarray(self.size_xy) / 2.0 - margin))

    @property
    def top_center(self) -> FloatArray:
        """(3,) world point at the centre of the top surface."""
        return np.array([self.center_xy[0], self.center_xy[1], self.height])


@dataclass(frozen=True)
class PlacedObject:
    """An object of the database at a world pose.

    Attributes:
        name: Model name in the object database.
        pose: (4, 4) float64 world pose of the model frame (origin at the model's centroid).
    """

    name: str
    pose: FloatArray

    @property
    def position(self) -> FloatArray:
        p: FloatArray = np.asarray(self.pose)[:3, 3]
        return p


@dataclass(frozen=True)
class Scene:
    """A table with objects on it."""

    table: Table = field(default_factory=Table)
    objects: tuple[PlacedObject, ...] = ()
    name: str = "scene"

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "table": {
                "center_xy": list(self.table.center_xy),
                "size_xy": list(self.table.size_xy),
                "height": self.table.height,
                "thickness": self.table.thickness,
            },
            "objects": [{"name": o.name, "pose": np.asarray(o.pose).tolist()} for o in self.objects],
        }

    @staticmethod
    def from_json(data: dict[str, Any], source: str = "scene") -> Scene:
        try:
            t = data.get("table", {})
            table = Table(
                center_xy=_xy(t.get("center_xy", Table.center_xy)),
                size_xy=_xy(t.get("size_xy", Table.size_xy)),
                height=float(t.get("height", Table.height)),
                thickness=float(t.get("thickness", Table.thickness)),
            )
            objects = []
            for o in data.get("objects", []):
                pose = np.asarray(o["pose"], dtype=float)
                if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
                    raise InputError(f"{source}: object '{o.get('name')}' needs a finite 4x4 pose")
                objects.append(PlacedObject(str(o["name"]), pose))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"{source}: not a valid scene description ({exc})") from exc
        return Scene(table, tuple(objects), str(data.get("name", Path(source).stem)))

    @staticmethod
    def load(path: str | Path) -> Scene:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"scene file {path} does not exist")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"scene file {path} is not valid JSON: {exc}") from exc
        return Scene.from_json(data, str(path))


def _xy(values: Iterable[Any]) -> tuple[float, float]:
    """Two numbers as an (x, y) pair; ValueError if there are not exactly two."""
    xy = tuple(float(v) for v in values)
    if len(xy) != 2:
        raise ValueError(f"expected two numbers (x, y), got {len(xy)}")
    return xy[0], xy[1]


def resting_pose(
    vertices: npt.ArrayLike, table: Table, x: float, y: float, yaw: float = 0.0, roll: float = 0.0, pitch: float = 0.0
) -> FloatArray:
    """World pose (4, 4) that rests a model (vertices in its centroid frame) on the table top.

    Args:
        vertices: (N, 3) model vertices in the model frame.
        table: The table.
        x, y: World position of the model centroid's projection.
        yaw, roll, pitch: Orientation R = Rz(yaw)·Ry(pitch)·Rx(roll), radians.
    """
    R = rotation_from_euler(yaw, pitch, roll)
    z_min = float((np.asarray(vertices) @ R.T)[:, 2].min())
    return make_transform(R, np.array([x, y, table.height - z_min]))


# The position (x, y) of the default scene's object of interest: in front of the right arm.
DEFAULT_INTEREST_XY = (0.55, -0.30)

"""The arm's visual meshes and where they are at a configuration (for the episode viewer).

The resolved URDF of the run's profile (``robot.description.resolved_urdf``) is read by
Pinocchio with its visual geometries (coal loads the meshes; boxes and cylinders are
triangulated with trimesh); :meth:`RobotMeshes.poses` places them at a joint configuration q,
in the world (the base pose applied).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robot.description import RobotConfig, resolved_urdf


@dataclass(frozen=True)
class VisualMesh:
    """One visual geometry of the arm.

    Attributes:
        name: the geometry's name (link name and index).
        vertices: (V, 3) float32 in the geometry's frame.
        faces: (F, 3) int32.
        color: (3,) uint8 RGB.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[int, int, int]


class RobotMeshes:
    """The visual meshes of a robot configuration's arm.

    Args:
        config: the robot profile, held joints and base pose.

    Attributes:
        meshes: the arm's visual meshes, in the order of :meth:`poses`.
        dof: n, the configuration's length.
    """

    def __init__(self, config: RobotConfig) -> None:
        import pinocchio as pin  # heavy (0.3 s): only when the arm is drawn

        self._pin = pin
        path = str(resolved_urdf(config))
        self.model = pin.buildModelFromUrdf(path)
        self.geom = pin.buildGeomFromUrdf(self.model, path, pin.GeometryType.VISUAL)
        self.data = self.model.createData()
        self.geom_data = pin.GeometryData(self.geom)
        self.base_pose = np.asarray(config.base_pose, dtype=float)
        self.dof = int(self.model.nq)
        self.meshes: list[VisualMesh] = []
        self._index: list[int] = []
        for i, go in enumerate(self.geom.geometryObjects):
            mesh = _triangles(go.geometry)  # meshes come scaled (coal applies meshScale on load)
            if mesh is None:
                continue
            rgb = np.clip(np.asarray(go.meshColor, dtype=float)[:3] * 255, 0, 255).astype(int)
            self.meshes.append(VisualMesh(go.name, mesh[0], mesh[1], (int(rgb[0]), int(rgb[1]), int(rgb[2]))))
            self._index.append(i)

    def poses(self, q: np.ndarray) -> list[np.ndarray]:
        """(4, 4) world pose of every mesh of :attr:`meshes` at configuration ``q`` (n,)."""
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.geom_data)
        return [self.base_pose @ self.geom_data.oMg[i].homogeneous for i in self._index]


def _triangles(geometry: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices (V, 3) float32, faces (F, 3) int32) of a coal geometry (None: a kind not drawn)."""
    import trimesh  # heavy: only for the arm's primitive shapes

    kind = type(geometry).__name__
    if kind.startswith("BVHModel"):
        v = np.asarray(geometry.vertices(), dtype=np.float32)
        n = int(geometry.num_tris)
        tri = [geometry.tri_indices(i) for i in range(n)]
        f = np.array([[t[0], t[1], t[2]] for t in tri], dtype=np.int32).reshape(-1, 3)
        return v, f
    if kind == "Box":
        m = trimesh.creation.box(extents=2 * np.asarray(geometry.halfSide, dtype=float))
    elif kind == "Cylinder":
        r, h = float(geometry.radius), 2 * float(geometry.halfLength)
        m = trimesh.creation.cylinder(radius=r, height=h, sections=24)
    elif kind == "Sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=float(geometry.radius))
    else:
        return None
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.int32)

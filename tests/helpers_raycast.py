"""Test helper: ray-cast world-frame depth clouds of Open3D meshes (segmentation / ICP tests).

Kept independent of ``perception.camera`` so these tests need only Open3D primitives.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from nvp.geometry import look_at_transform
from nvp.scene import Table


def table_mesh(table: Table = Table()) -> o3d.geometry.TriangleMesh:
    """The table top slab as a box mesh, its top face at ``table.height``."""
    sx, sy = table.size_xy
    box = o3d.geometry.TriangleMesh.create_box(sx, sy, table.thickness)
    box.translate([table.center_xy[0] - sx / 2, table.center_xy[1] - sy / 2, table.height - table.thickness])
    return box


def box_on_table(size, x, y, yaw=0.0, table: Table = Table()) -> o3d.geometry.TriangleMesh:
    """A box (sx, sy, sz) resting on the table, centred at (x, y), rotated by ``yaw``."""
    sx, sy, sz = size
    m = o3d.geometry.TriangleMesh.create_box(sx, sy, sz)
    m.translate([-sx / 2, -sy / 2, 0.0])
    m.rotate(o3d.geometry.get_rotation_matrix_from_xyz([0.0, 0.0, yaw]), center=[0, 0, 0])
    m.translate([x, y, table.height])
    return m


def cylinder_on_table(radius, height, x, y, table: Table = Table()) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_cylinder(radius, height, resolution=24)
    m.translate([x, y, table.height + height / 2])
    return m


def render(
    meshes,
    camera_pose: np.ndarray,
    width: int = 160,
    height: int = 120,
    fov_x_deg: float = 58.0,
    fov_y_deg: float = 45.0,
    far: float = 3.0,
    sigma: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """(H·W, 3) world points seen by a pinhole camera (NaN where no return within ``far``)."""
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    fx = width / 2 / np.tan(np.radians(fov_x_deg) / 2)
    fy = height / 2 / np.tan(np.radians(fov_y_deg) / 2)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    d_cam = np.stack([(u - width / 2) / fx, (v - height / 2) / fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    R, t = camera_pose[:3, :3], camera_pose[:3, 3]
    d = d_cam @ R.T
    rays = np.concatenate([np.broadcast_to(t, d.shape), d], axis=1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(float)  # in units of |d|
    if sigma > 0:
        hit = hit + (rng or np.random.default_rng(0)).normal(0.0, sigma, hit.shape) / np.linalg.norm(d, axis=1)
    hit[hit > far] = np.inf  # z-depth = t_hit since d_cam has z = 1
    pts = t + hit[:, None] * d
    pts[~np.isfinite(hit)] = np.nan
    return pts


def camera_looking_at(eye, target) -> np.ndarray:
    return look_at_transform(np.asarray(eye, float), np.asarray(target, float))

"""Segmentation, data association, exploration bookkeeping and ICP refinement timings.

A 160×120 cloud (58° × 45°) of the default table with five objects is ray-cast with
Open3D (boxes and cylinders built here, so the benchmark does not depend on the object
database), from a far (≈0.9 m) and a close (≈0.45 m) camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial.transform import Rotation

from bench.common import Timing, time_calls
from nvp.geometry import look_at_transform, make_transform, rotation_from_euler
from nvp.scene import Table
from perception.refine import RefineConfig, model_surface, orientation_error, refine_pose
from perception.segmentation import OccupancyGridConfig, SegmentationConfig, TableOccupancyGrid, segment

SEGMENT_BUDGET_MS = 5.0  # share of the 20 ms whole-measurement target (issue 3, benchmarks)
WIDTH, HEIGHT, FOV_DEG = 160, 120, (58.0, 45.0)  # the ray-cast camera
ICP_SIGMA = 0.003  # range noise of the ICP trials' clouds, m
SUCCESS_DEG, SUCCESS_MM = 2.0, 5.0  # an ICP trial succeeds below both errors
ICP_EYES = [
    [0.30, -0.30, 0.80],
    [0.35, -0.55, 0.85],
    [0.60, -0.70, 0.78],
    [0.90, -0.10, 0.80],
    [0.60, 0.00, 0.80],
    [0.50, -0.30, 1.00],
]  # camera positions of the ICP trials, m
ICP_EYE_REPEATS = 2


@dataclass(frozen=True)
class SegmentRow:
    """One `segment` timing: camera, valid points, variant, clusters found, time."""

    camera: str
    valid_points: int
    variant: str
    default: bool
    clusters: int
    timing: Timing

    def markdown(self) -> str:
        name = self.variant + (" (default)" if self.default else "")
        return f"| {self.camera} | {self.valid_points} | {name} | {self.clusters} | {self.timing.ms()} |"


def variant_name(cfg: SegmentationConfig) -> str:
    """A segmentation configuration in a few words, read from the configuration."""
    voxel = f"voxel {1e3 * cfg.voxel_size:g} mm" if cfg.voxel_size > 0 else "no voxel"
    return f"{cfg.cluster_method}, {cfg.plane_method}, {voxel}"


def budget_line(default_ms: list[float]) -> str:
    """The segmentation budget verdict from the default configuration's measured medians (ms)."""
    met = all(m <= SEGMENT_BUDGET_MS for m in default_ms)
    return (
        f"Budget (not an issue target): segmentation ≤ {SEGMENT_BUDGET_MS:g} ms median, a share of the "
        f"20 ms whole-measurement target. Default configuration: {', '.join(f'{m:.2f} ms' for m in default_ms)} "
        f"→ **{'met' if met else 'NOT met'}**."
    )


def _box(
    size: tuple[float, float, float], x: float, y: float, z0: float, yaw: float = 0.0
) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(*size)
    m.translate([-size[0] / 2, -size[1] / 2, 0.0])
    m.rotate(o3d.geometry.get_rotation_matrix_from_xyz([0, 0, yaw]), center=[0, 0, 0])
    return m.translate([x, y, z0])


def _cylinder(r: float, h: float, x: float, y: float, z0: float) -> o3d.geometry.TriangleMesh:
    return o3d.geometry.TriangleMesh.create_cylinder(r, h, 24).translate([x, y, z0 + h / 2])


def _scene(table: Table) -> list[o3d.geometry.TriangleMesh]:
    top = o3d.geometry.TriangleMesh.create_box(*table.size_xy, table.thickness)
    top.translate(
        [
            table.center_xy[0] - table.size_xy[0] / 2,
            table.center_xy[1] - table.size_xy[1] / 2,
            table.height - table.thickness,
        ]
    )
    z = table.height
    return [
        top,
        _box((0.06, 0.06, 0.12), 0.60, -0.30, z),
        _box((0.06, 0.06, 0.10), 0.60, -0.20, z),
        _cylinder(0.04, 0.15, 0.85, 0.05, z),
        _box((0.10, 0.05, 0.08), 0.90, -0.40, z, 0.5),
        _cylinder(0.03, 0.10, 0.70, 0.20, z),
    ]


def _render(
    meshes: list[o3d.geometry.TriangleMesh],
    pose: np.ndarray,
    w: int = WIDTH,
    h: int = HEIGHT,
    fov: tuple[float, float] = FOV_DEG,
    sigma: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    fx, fy = w / 2 / np.tan(np.radians(fov[0]) / 2), h / 2 / np.tan(np.radians(fov[1]) / 2)
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    d = np.stack([(u - w / 2) / fx, (v - h / 2) / fy, np.ones_like(u)], -1).reshape(-1, 3) @ pose[:3, :3].T
    rays = np.concatenate([np.broadcast_to(pose[:3, 3], d.shape), d], 1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(float)
    if sigma > 0:
        assert rng is not None, "noise needs a generator"
        t = t + rng.normal(0, sigma, t.shape) / np.linalg.norm(d, axis=1)
    pts = pose[:3, 3] + t[:, None] * d
    pts[~np.isfinite(t)] = np.nan
    return pts


def _watering_can() -> o3d.geometry.TriangleMesh:
    body = o3d.geometry.TriangleMesh.create_box(0.08, 0.05, 0.12).translate([-0.04, -0.025, -0.06])
    handle = o3d.geometry.TriangleMesh.create_box(0.02, 0.02, 0.07).translate([0.04, -0.01, -0.02])
    spout = o3d.geometry.TriangleMesh.create_cylinder(0.012, 0.06, 12)
    spout.rotate(o3d.geometry.get_rotation_matrix_from_xyz([0, np.pi / 3, 0]), center=[0, 0, 0])
    mesh = body + handle + spout.translate([-0.06, 0, 0.03])
    return mesh.translate(-mesh.get_center())


def _segmentation_rows(table: Table, meshes: list[o3d.geometry.TriangleMesh]) -> list[SegmentRow]:
    cams = {
        "far (0.9 m)": look_at_transform(np.array([0.25, -0.10, 1.15]), np.array([0.75, -0.10, 0.65])),
        "close (0.45 m)": look_at_transform(np.array([0.35, -0.30, 0.95]), np.array([0.60, -0.25, 0.70])),
    }
    variants = [
        SegmentationConfig(),
        SegmentationConfig(voxel_size=0.005),
        SegmentationConfig(voxel_size=0.0),
        SegmentationConfig(cluster_method="dbscan"),
        SegmentationConfig(cluster_method="dbscan", voxel_size=0.0),
        SegmentationConfig(plane_method="ransac"),
    ]
    rows = []
    for cam_name, pose in cams.items():
        cloud = _render(meshes, pose)
        n_valid = int(np.isfinite(cloud[:, 0]).sum())
        for cfg in variants:
            clusters = segment(cloud, table, cfg)
            t = time_calls(lambda cloud=cloud, cfg=cfg: segment(cloud, table, cfg), repeats=40, warmup=3)
            rows.append(SegmentRow(cam_name, n_valid, variant_name(cfg), cfg == SegmentationConfig(), len(clusters), t))
    return rows


def _grid_rows(table: Table, meshes: list[o3d.geometry.TriangleMesh]) -> list[str]:
    poses = [
        look_at_transform(np.array(e), np.array([0.72, -0.10, 0.70]))
        for e in ([0.25, -0.35, 1.10], [0.30, 0.20, 1.05], [1.15, -0.35, 1.05], [1.10, 0.30, 1.00])
    ]
    clouds = [_render(meshes, p) for p in poses]
    clusters = [segment(c, table) for c in clouds]

    def episode() -> TableOccupancyGrid:
        grid = TableOccupancyGrid(table)
        for p, cl in zip(poses, clusters):
            grid.associate(cl)
            grid.mark_seen(p, *FOV_DEG, 3.0)
        return grid

    grid = episode()
    t_ep = time_calls(episode, repeats=20, warmup=2)
    t_assoc = time_calls(lambda: grid.associate(clusters[0]), repeats=40)
    t_seen = time_calls(lambda: grid.mark_seen(poses[0], *FOV_DEG, 3.0), repeats=40)
    t_target = time_calls(grid.unexplored_target, repeats=40)
    n_objects = len(meshes) - 1  # the first mesh is the table top
    n_views = len(poses)
    return [
        f"- {n_views} views of {n_objects} objects → {len(grid.object_ids())} object IDs ({n_objects} expected), "
        f"explored fraction {grid.explored_fraction():.2f}; "
        f"{max(len(grid.object_points(i)) for i in grid.object_ids())} accumulated points in the largest object.",
        f"- `associate` (one view, {len(clusters[0])} clusters, grid already holding the objects): {t_assoc.ms()}",
        f"- `mark_seen` ({grid.shape[0]} × {grid.shape[1]} cells): {t_seen.ms()}; `unexplored_target`: {t_target.ms()}",
        f"- the whole {n_views}-view bookkeeping (associate + mark_seen per view, fresh grid): {t_ep.ms()}",
    ]


def _icp_rows(table: Table) -> list[str]:
    mesh = _watering_can()
    surface = model_surface(mesh, RefineConfig().model_points, rng=0)
    R_true = rotation_from_euler(0.7, 0.1, 0.0)
    T_true = make_transform(R_true, np.array([0.60, -0.30, 0.72]))
    world = o3d.geometry.TriangleMesh(mesh).transform(T_true)
    eyes = ICP_EYES * ICP_EYE_REPEATS  # each eye again with different noise and perturbation
    rows: list[str] = []
    centroid_only = RefineConfig(start_elevations_deg=())
    variants = [
        (10.0, True, RefineConfig()),
        (10.0, False, RefineConfig()),
        (30.0, False, RefineConfig()),
        (45.0, False, RefineConfig()),
        (30.0, False, centroid_only),
        (45.0, False, centroid_only),
    ]
    for deg, with_position, cfg in variants:
        rng = np.random.default_rng(int(deg))  # same trials for the same perturbation size
        errs, times = [], []
        for eye in eyes:
            cloud = _render([world], look_at_transform(np.array(eye), T_true[:3, 3]), sigma=ICP_SIGMA, rng=rng)
            cloud = cloud[np.isfinite(cloud[:, 0])]
            axis, off = rng.normal(size=3), rng.normal(size=3)
            R0 = R_true @ Rotation.from_rotvec(np.radians(deg) * axis / np.linalg.norm(axis)).as_matrix()
            t0 = T_true[:3, 3] + 0.02 * off / np.linalg.norm(off) if with_position else None
            res = refine_pose(cloud, surface, R0, t0, cfg)
            timing = time_calls(
                lambda cloud=cloud, R0=R0, t0=t0, cfg=cfg: refine_pose(cloud, surface, R0, t0, cfg), repeats=3, warmup=0
            )
            times.append(timing.median)
            errs.append(
                (
                    np.degrees(orientation_error(res.pose[:3, :3], R_true)),
                    1e3 * np.linalg.norm(res.pose[:3, 3] - T_true[:3, 3]),
                )
            )
        e = np.asarray(errs)
        ok = int(np.sum((e[:, 0] < SUCCESS_DEG) & (e[:, 1] < SUCCESS_MM)))
        start = (
            "given position (+2 cm)"
            if with_position
            else "multi-start at the cluster"
            if cfg.start_elevations_deg
            else "cluster centroid only"
        )
        rows.append(
            f"| {deg:.0f}° | {start} | {ok}/{len(eyes)} | {np.median(e[:, 0]):.2f}° / {e[:, 0].max():.2f}° "
            f"| {np.median(e[:, 1]):.2f} / {e[:, 1].max():.2f} mm | {1e3 * np.median(times):.1f} ms "
            f"(p95 {1e3 * np.percentile(times, 95):.1f} ms) |"
        )
    return rows


def run() -> str:
    table = Table()
    meshes = _scene(table)
    seg = _segmentation_rows(table, meshes)
    default_ms = [1e3 * r.timing.median for r in seg if r.default]
    refine = RefineConfig()
    voxels = "/".join(f"{1e3 * v:g}" for v in refine.voxel_sizes)
    lines = [
        "## Segmentation, data association and ICP refinement",
        "",
        f"`python -m bench segmentation`. A {WIDTH}×{HEIGHT} ray-cast cloud of the default table with "
        f"{len(meshes) - 1} objects (boxes and cylinders, two of them 10 cm apart), no noise.",
        "",
        budget_line(default_ms),
        "",
        "| camera | valid points | variant | clusters | `segment` time |",
        "| --- | --- | --- | --- | --- |",
        *(r.markdown() for r in seg),
        "",
        f"Occupancy grid ({1e2 * OccupancyGridConfig().cell_size:g} cm cells):",
        "",
        *_grid_rows(table, meshes),
        "",
        f"ICP refinement of a non-symmetric watering-can-like mesh ({refine.model_points} model points, voxels "
        f"{voxels} mm) from one partial view (σ = {1e3 * ICP_SIGMA:g} mm), {len(ICP_EYES) * ICP_EYE_REPEATS} trials "
        f"({len(ICP_EYES)} camera positions × {ICP_EYE_REPEATS}); success = error < {SUCCESS_DEG:g}° and "
        f"< {SUCCESS_MM:g} mm. Runs once per decision (no target).",
        "",
        "| rotation perturbation | initial translation | success | orientation error median / max "
        "| translation error median / max | `refine_pose` time |",
        "| --- | --- | --- | --- | --- | --- |",
        *_icp_rows(table),
    ]
    return "\n".join(lines) + "\n"

"""Predicted occlusion states ψ̂(x) of an object from the perceived scene (issue 16).

The paper plans with ψ = ψ∅ ("the future sequence of viewpoints is planned with the
assumption that there are no occlusions") and names the occlusion model in planning as its
first improvement. The robot already perceives what could occlude: the table occupancy grid
and the accumulated clouds of the other objects. This module predicts, for every candidate
sensor position, the occlusion state the detector would measure on the object from there —
from the *perceived* scene only, never the true one:

1. surface samples of the object: its accumulated cloud, thinned to one point per voxel;
2. occluders: the other objects' accumulated clouds, plus the columns of their occupied
   grid cells (each cell filled from the table up to the highest point seen in it, so that
   an occluder seen from one side still blocks rays through its unseen inside);
3. for each sensor position, a z-buffer in the depth camera's own image (its intrinsics, the
   look-at frame the detector measures in): an object sample is visible when no occluder
   sample lies nearer in its pixel (by ``depth_margin``) and it is not behind the object's
   own nearer surface (``self_margin``);
4. ψ̂ = the detector's rule (:func:`perception.occlusion.occlusion_state`) on the visible
   samples — ``FULL`` when too few are left (a viewpoint worth no measurement).

Interface::

    occ = occluder_points(grid, oid)                          # (K, 3) world
    psi = predict_states(grid.object_points(oid), occ, centroid, eyes, camera_cfg, occlusion_cfg)
    psi = predict_in_grid(grid, oid, centroid, eyes, camera_cfg, occlusion_cfg, cfg)  # the same, in one call
    seen = in_view(centroids, eyes, target, camera_cfg, far)  # (X, N) which points each view frames

Cost: one z-buffer over the object's image box per sensor position (≈ 1 ms each; 42
positions ≈ 40 ms on this machine, see docs/planning.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from nvp.errors import InputError
from nvp.geometry import look_at_rotation
from perception.camera import CameraConfig
from perception.features import cell_keys
from perception.occlusion import FULL, OcclusionConfig, occlusion_state
from perception.segmentation import TableOccupancyGrid


@dataclass(frozen=True)
class OcclusionPredictionConfig:
    """Parameters of the prediction (metres).

    Attributes:
        sample_voxel: the object's accumulated cloud is thinned to one sample per voxel of this size.
        splat: half-side of the square an occluder sample covers, at its depth (the grid's cells
            are 1 cm, its clouds 4 mm voxels: a 6 mm half-side closes the gaps between samples).
        depth_margin: an occluder sample hides an object sample only when nearer by this much.
        self_margin: an object sample more than this behind the object's own nearest sample in
            its pixel is on its far side (hidden by the object itself).
        column_step: vertical spacing of the samples filling an occupied grid cell's column.
        max_splat_px: cap on the splat's half-side in pixels (very near views).
    """

    sample_voxel: float = 0.008
    splat: float = 0.006
    depth_margin: float = 0.015
    self_margin: float = 0.02
    column_step: float = 0.01
    max_splat_px: int = 6

    def __post_init__(self) -> None:
        for name in ("sample_voxel", "splat", "depth_margin", "self_margin", "column_step"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"occlusion prediction {name} must be a positive number, got {v}")
        if self.max_splat_px < 0:
            raise InputError(f"occlusion prediction max_splat_px must be >= 0, got {self.max_splat_px}")


def thin(points: np.ndarray, voxel: float) -> np.ndarray:
    """(M, 3) the first point of every occupied voxel of size ``voxel`` (finite rows of (N, 3) only)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return p
    _, first = np.unique(cell_keys(np.floor(p / voxel).astype(np.int64)), return_index=True)
    return p[np.sort(first)]


def object_occluders(grid: TableOccupancyGrid, step: float = 0.01) -> dict[int, np.ndarray]:
    """Per perceived object, (K, 3) world samples of what it occludes with: its accumulated points
    and, for each of its occupied grid cells, a column of samples at the cell's centre from the
    table top up to the highest point seen in that cell (objects with no finite point are left out).

    Args:
        grid: the table occupancy grid (the perceived scene).
        step: vertical spacing of the column samples, m.
    """
    out: dict[int, np.ndarray] = {}
    c, h = grid.config.cell_size, float(grid.table.height)
    for j in grid.object_ids():
        pts = grid.object_points(j)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) == 0:
            continue
        parts = [pts]
        ij = np.floor((pts[:, :2] - grid.origin) / c).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < grid.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < grid.shape[1])
        if ok.any():
            flat = np.ravel_multi_index((ij[ok, 0], ij[ok, 1]), grid.shape)
            cells, inv = np.unique(flat, return_inverse=True)
            top = np.full(len(cells), -np.inf)
            np.maximum.at(top, inv, pts[ok, 2])
            n = np.maximum(np.ceil((top - h) / step).astype(np.int64), 0)
            if n.sum() > 0:
                ci, cj = np.unravel_index(np.repeat(cells, n), grid.shape)
                k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)  # 0 … n−1 within each column
                z = h + (k + 0.5) * step
                xy = grid.origin + (np.column_stack([ci, cj]) + 0.5) * c
                parts.append(np.column_stack([xy, np.minimum(z, np.repeat(top, n))]))
        out[j] = np.concatenate(parts)
    return out


def occluders_except(per_object: dict[int, np.ndarray], oid: int) -> np.ndarray:
    """(K, 3) the samples of every object of :func:`object_occluders` but ``oid``, in id order."""
    return np.concatenate([np.zeros((0, 3))] + [p for j, p in per_object.items() if j != oid])


def occluder_points(grid: TableOccupancyGrid, oid: int, step: float = 0.01) -> np.ndarray:
    """(K, 3) world samples of everything perceived on the table except object ``oid``.

    The other objects' accumulated points, and for each of their occupied grid cells a column of
    samples at the cell's centre from the table top up to the highest point seen in that cell
    (:func:`object_occluders`).

    Args:
        grid: the table occupancy grid (the perceived scene).
        oid: the object under evaluation (left out).
        step: vertical spacing of the column samples, m.
    """
    return occluders_except(object_occluders(grid, step), oid)


def predict_in_grid(
    grid: TableOccupancyGrid,
    oid: int,
    centroid: np.ndarray,
    eyes: np.ndarray,
    camera: CameraConfig,
    occlusion: OcclusionConfig,
    config: OcclusionPredictionConfig,
) -> np.ndarray:
    """(X,) ψ̂ of the grid's object ``oid`` from each of ``eyes``: :func:`predict_states` of its
    accumulated points against everything else the grid holds (:func:`occluder_points`)."""
    occluders = occluder_points(grid, oid, config.column_step)
    return predict_states(grid.object_points(oid), occluders, centroid, eyes, camera, occlusion, config)


def in_view(points: np.ndarray, eyes: np.ndarray, target: np.ndarray, camera: CameraConfig, far: float) -> np.ndarray:
    """(X, N) bool: point n projects into the image of a camera at ``eyes[x]`` facing ``target``,
    between the near plane and ``far``.

    Args:
        points: (N, 3) world points (e.g. the other objects' centroid estimates).
        eyes: (X, 3) camera positions, world frame.
        target: (3,) the point every camera faces (the look-at frame the episode captures in).
        camera: the depth camera's intrinsics and near plane.
        far: the farthest depth that counts as seen, m.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    eyes = np.asarray(eyes, dtype=float).reshape(-1, 3)
    out = np.zeros((len(eyes), len(pts)), dtype=bool)
    t = np.asarray(target, dtype=float)
    for i, eye in enumerate(eyes):
        if np.linalg.norm(t - eye) < 1e-6:
            continue
        s = (pts - eye) @ look_at_rotation(eye, t)
        front = (s[:, 2] > camera.near) & (s[:, 2] < far)
        u, v = _pixels(s, front, camera)
        out[i] = front & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    return out


def _nearest_depth(u: np.ndarray, v: np.ndarray, z: np.ndarray, r: int, box: tuple[int, int, int, int]) -> np.ndarray:
    """(H_b, W_b) the least depth of samples splatted over squares of half-side ``r`` px in ``box``.

    Args:
        u, v: (K,) int pixel columns and rows. z: (K,) depths. r: the squares' half-side, px.
        box: (u0, v0, u1, v1) the image box (inclusive lower, exclusive upper bounds).
    """
    u0, v0, u1, v1 = box
    buf = np.full((v1 - v0 + 2 * r, u1 - u0 + 2 * r), np.inf)  # padded by r: splats from outside reach in
    a, b = u - u0 + r, v - v0 + r
    ok = (a >= 0) & (a < buf.shape[1]) & (b >= 0) & (b < buf.shape[0])
    np.minimum.at(buf, (b[ok], a[ok]), z[ok])
    if r > 0:
        buf = ndimage.minimum_filter(buf, size=2 * r + 1, mode="constant", cval=np.inf)
    return buf[r : buf.shape[0] - r, r : buf.shape[1] - r]


def _pixels(p: np.ndarray, front: np.ndarray, camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) int pixel columns and rows of (N, 3) camera-frame points (the ``front`` ones; the
    others get the pixel of depth 1, to be masked by the caller)."""
    z = np.where(front, p[:, 2], 1.0)
    u = np.floor(camera.fx * p[:, 0] / z + camera.width / 2.0).astype(np.int64)
    v = np.floor(camera.fy * p[:, 1] / z + camera.height / 2.0).astype(np.int64)
    return u, v


def predict_states(
    object_points: np.ndarray,
    occluders: np.ndarray,
    centroid: np.ndarray,
    eyes: np.ndarray,
    camera: CameraConfig = CameraConfig(),
    occlusion: OcclusionConfig = OcclusionConfig(),
    config: OcclusionPredictionConfig = OcclusionPredictionConfig(),
) -> np.ndarray:
    """ψ̂ for every sensor position: the occlusion state the detector would measure from there.

    Args:
        object_points: (N, 3) the object's perceived points, world frame.
        occluders: (K, 3) perceived occluder samples, world frame (:func:`occluder_points`).
        centroid: (3,) the object's centroid estimate (the sensor faces it, as the detector's frame).
        eyes: (X, 3) sensor positions, world frame.
        camera: the depth camera's intrinsics.
        occlusion: ε, E and the voxel size of the occlusion states.
        config: the prediction's parameters.

    Returns:
        (X,) int64 occlusion states (bit masks, ``FULL`` = 15 for nothing measurable).
    """
    eyes = np.asarray(eyes, dtype=float).reshape(-1, 3)
    c = np.asarray(centroid, dtype=float)
    if not np.all(np.isfinite(eyes)) or not np.all(np.isfinite(c)) or c.shape != (3,):
        raise InputError("predict_states: centroid (3,) and eyes (X, 3) must be finite")
    samples = thin(object_points, config.sample_voxel)
    occ = np.asarray(occluders, dtype=float).reshape(-1, 3)
    occ = occ[np.all(np.isfinite(occ), axis=1)]
    out = np.full(len(eyes), FULL, dtype=np.int64)
    if len(samples) == 0:
        return out
    w, h, fx = camera.width, camera.height, camera.fx
    for i, eye in enumerate(eyes):
        if np.linalg.norm(c - eye) < 1e-6:
            continue
        R = look_at_rotation(eye, c)
        s = (samples - eye) @ R
        front = s[:, 2] > camera.near
        su, sv = _pixels(s, front, camera)
        inside = front & (su >= 0) & (su < w) & (sv >= 0) & (sv < h)
        if not inside.any():
            continue
        u0, u1 = int(su[inside].min()), int(su[inside].max()) + 1
        v0, v1 = int(sv[inside].min()), int(sv[inside].max()) + 1
        box = (u0, v0, u1, v1)
        iu, iv, iz = su[inside] - u0, sv[inside] - v0, s[inside, 2]
        # one splat size per view: the samples' and occluders' depths differ little against the distance
        r = int(min(np.ceil(config.splat * fx / float(np.median(iz))), config.max_splat_px))
        own = _nearest_depth(su[inside], sv[inside], iz, r, box)
        visible = inside.copy()
        visible[inside] = iz <= own[iv, iu] + config.self_margin
        if len(occ):
            o = (occ - eye) @ R
            near = (o[:, 2] > camera.near) & (o[:, 2] < iz.max())
            o = o[near]
            ou, ov = _pixels(o, np.ones(len(o), dtype=bool), camera)
            hit = (ou + r >= u0) & (ou - r < u1) & (ov + r >= v0) & (ov - r < v1)
            if hit.any():
                blocker = _nearest_depth(ou[hit], ov[hit], o[hit, 2], r, box)
                visible[inside] &= ~(blocker[iv, iu] < iz - config.depth_margin)
        out[i] = occlusion_state(s[visible], occlusion)
    return out

"""Local surface features of a point cloud: uniform-sampling keypoints and FPFH (Open3D).

The paper's pipeline (section "Feature extraction"): keypoints by sampling the cloud
uniformly (radius 0.02 m), surface normals (radius 0.04 m), Fast Point Feature Histograms
at the keypoints (radius 0.063 m, 33 bins), badly conditioned features filtered out.

Scale: the wrist camera views objects from 0.3–1 m, but templates are rendered at 1 m. A
cloud seen from closer is denser, and a feature whose neighbourhood is capped at a number
of neighbours would shrink its support. So every cloud is first voxel-downsampled to
``voxel_size`` (6 mm, about the pixel footprint of the 160 × 120 camera at 1 m) and all
neighbourhoods are pure radius searches: a feature then describes the same patch of surface
whatever the distance (see docs/perception.md for the measured scale check).

Interface::

    f = extract_features(points_cam, FeatureConfig())   # points in the camera frame (N, 3)
    f.descriptors   # (K, 33) float32 FPFH at the K valid keypoints
    f.keypoints     # (K, 3) float64
    f.n_points      # points after downsampling
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from nvp.errors import ConfigError

FPFH_BINS = 33


@dataclass(frozen=True)
class FeatureConfig:
    """Feature extraction parameters (defaults: the authors' values + the scale voxel).

    Attributes:
        voxel_size: Cloud voxel-downsampling size, metres (density normalisation).
        keypoint_radius: Uniform-sampling radius of the keypoints, metres.
        normal_radius: Radius of the normal estimation neighbourhood, metres.
        fpfh_radius: Radius of the FPFH support, metres.
        min_normal_neighbors: A point with fewer neighbours within normal_radius gets no normal
            it can trust; keypoints there are dropped.
        min_fpfh_neighbors: A keypoint with fewer neighbours within fpfh_radius is dropped.
        min_points: Clouds with fewer points (after downsampling) give no features.
    """

    voxel_size: float = 0.01
    keypoint_radius: float = 0.02
    normal_radius: float = 0.04
    fpfh_radius: float = 0.063
    min_normal_neighbors: int = 5
    min_fpfh_neighbors: int = 12
    min_points: int = 30

    def __post_init__(self) -> None:
        for name in ("voxel_size", "keypoint_radius", "normal_radius", "fpfh_radius"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0.0) or (name != "voxel_size" and v == 0.0):
                raise ConfigError(f"FeatureConfig.{name} must be positive, got {v}")


@dataclass(frozen=True)
class Features:
    """Features of one cloud.

    Attributes:
        descriptors: (K, 33) float32 FPFH histograms (each sums to 300 in Open3D's convention).
        keypoints: (K, 3) float64 keypoint positions (frame of the input cloud).
        n_points: Number of cloud points after cleaning and downsampling.
    """

    descriptors: np.ndarray
    keypoints: np.ndarray
    n_points: int

    def __len__(self) -> int:
        return len(self.descriptors)


EMPTY = Features(np.zeros((0, FPFH_BINS), np.float32), np.zeros((0, 3)), 0)


def clean_points(points: np.ndarray) -> np.ndarray:
    """(N, 3) float64 finite rows of ``points`` (NaN/inf rows dropped; bad shapes → empty)."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        return np.zeros((0, 3))
    return p[np.all(np.isfinite(p), axis=1)]


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """Centroid of the points in each occupied voxel: (M, 3) float64, M ≤ N."""
    if voxel <= 0.0 or len(points) == 0:
        return points
    keys = cell_keys(np.floor(points / voxel).astype(np.int64))
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    out = np.column_stack([np.bincount(inverse, weights=points[:, k], minlength=len(counts)) for k in range(3)])
    return out / counts[:, None]


def cell_keys(cells: np.ndarray) -> np.ndarray:
    """One int64 key per (N, 3) integer cell (cells offset to be non-negative, 21 bits each)."""
    c = cells - cells.min(axis=0)
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def uniform_keypoints(points: np.ndarray, radius: float) -> np.ndarray:
    """Uniform sampling (PCL style): in each cell of side ``radius`` the point nearest the cell centre.

    Returns:
        (K,) int64 indices into ``points``, sorted.
    """
    if len(points) == 0:
        return np.zeros(0, np.int64)
    cell = np.floor(points / radius)
    d = np.linalg.norm(points - (cell + 0.5) * radius, axis=1)
    keys = cell_keys(cell.astype(np.int64))
    order = np.lexsort((d, keys))
    k = keys[order]
    first = np.ones(len(order), bool)
    first[1:] = k[1:] != k[:-1]
    return np.sort(order[first])


def extract_features(
    points: np.ndarray, config: FeatureConfig | None = None, viewpoint: np.ndarray | None = None
) -> Features:
    """FPFH features at uniformly sampled keypoints of a cloud.

    Steps: drop NaN/inf rows → voxel-downsample (``voxel_size``) → uniform-sampling keypoints
    → drop keypoints with too few neighbours within the normal or FPFH radius (the paper's
    pass-through filter of badly conditioned features) → Open3D normals (radius search),
    oriented towards the viewpoint → Open3D FPFH at the keypoints (radius search, no
    neighbour cap) → drop non-finite or empty histograms.

    Args:
        points: (N, 3) cloud, ideally in the camera frame.
        config: Feature parameters.
        viewpoint: (3,) sensor position in the cloud's frame, to orient the normals towards
            it (the origin by default, i.e. a camera-frame cloud).

    Returns:
        :class:`Features`; empty (K = 0) when the cloud has fewer than ``min_points`` points
        after downsampling or no keypoint passes the filters. Never raises on bad clouds.
    """
    cfg = config or FeatureConfig()
    p = voxel_downsample(clean_points(points), cfg.voxel_size)
    if len(p) < cfg.min_points:
        return Features(EMPTY.descriptors, EMPTY.keypoints, len(p))
    tree = cKDTree(p)
    kp = uniform_keypoints(p, cfg.keypoint_radius)
    n_fpfh = tree.query_ball_point(p[kp], cfg.fpfh_radius, return_length=True)
    n_norm = tree.query_ball_point(p[kp], cfg.normal_radius, return_length=True)
    kp = kp[(n_fpfh > cfg.min_fpfh_neighbors) & (n_norm > cfg.min_normal_neighbors)]
    if len(kp) == 0:
        return Features(EMPTY.descriptors, EMPTY.keypoints, len(p))
    desc, ok = fpfh_at(p, kp, cfg, viewpoint)
    return Features(desc[ok], p[kp[ok]], len(p))


def fpfh_at(
    points: np.ndarray, keypoints: np.ndarray, config: FeatureConfig, viewpoint: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Open3D normals (radius search, oriented towards the viewpoint) and FPFH at the keypoints.

    Args:
        points: (N, 3) a cleaned, downsampled cloud.
        keypoints: (K,) indices into ``points``.

    Returns:
        (K, 33) float32 descriptors and (K,) bool: finite and non-empty (the usable ones).
    """
    import open3d as o3d  # heavy (seconds to import): only when features are computed

    pcd = _with_normals(points, config.normal_radius, viewpoint)
    f = o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamRadius(config.fpfh_radius), keypoints.tolist()
    )
    desc = np.asarray(f.data).T
    if len(desc) != len(keypoints):  # an Open3D without keypoint indices returns every point
        desc = desc[keypoints]
    ok = np.all(np.isfinite(desc), axis=1) & (desc.sum(axis=1) > 1e-6)
    return np.ascontiguousarray(desc, dtype=np.float32), ok


def _with_normals(points: np.ndarray, radius: float, viewpoint: np.ndarray | None) -> Any:
    import open3d as o3d  # heavy (seconds to import): only when features are computed

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(radius))
    pcd.orient_normals_towards_camera_location(np.zeros(3) if viewpoint is None else np.asarray(viewpoint, float))
    return pcd


def estimate_normals(points: np.ndarray, radius: float, viewpoint: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) Open3D normals of a cloud (radius search), turned towards the viewpoint (default the origin)."""
    return np.asarray(_with_normals(points, radius, viewpoint).normals)

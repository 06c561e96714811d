"""Table-top segmentation: table-plane removal, Euclidean clustering (paper: "Segmentation and
data association").

A world-frame cloud is cropped to the space above the table, the table plane is removed
(by its known height, or by RANSAC on a band around it), and the rest is split into
Euclidean clusters with a KD-tree: two points belong to the same cluster when a chain of
points, each within ``cluster_tolerance`` of the next, joins them (single linkage — the
PCL ``EuclideanClusterExtraction`` the authors used). :class:`TableOccupancyGrid` then
associates the clusters with new or existing object IDs and keeps the exploration bookkeeping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from nvp.errors import ConfigError, PerceptionError
from nvp.scene import Table

PLANE_METHODS = ("prior", "ransac")
CLUSTER_METHODS = ("kdtree", "dbscan")


@dataclass(frozen=True)
class SegmentationConfig:
    """Segmentation parameters (metres).

    Attributes:
        plane_method: "prior" removes every point less than ``table_tolerance`` above the
            known table height; "ransac" fits the plane with Open3D ``segment_plane`` on the
            points within ``ransac_band`` of the known height (so a table a few cm off its
            nominal height, or slightly tilted, is still removed) and falls back to the prior
            when no near-horizontal, table-sized plane is found.
        table_tolerance: Points closer than this above the table plane are table.
        ransac_band: Half-height of the band around the nominal table height given to RANSAC.
        ransac_distance: RANSAC inlier distance.
        ransac_iterations: RANSAC iterations.
        ransac_max_tilt_deg: A fitted plane whose normal is further than this from world z is
            rejected (then the prior is used).
        ransac_min_extent: A fitted plane whose inliers span less than this along both table
            axes is rejected (a box top filling a close view is not the table).
        ransac_seed: Seed of Open3D's global RNG before RANSAC, for repeatable results.
        table_margin: Points whose (x, y) is more than this outside the table top are dropped.
        max_height: Points more than this above the table are dropped (arm, walls).
        cluster_tolerance: Euclidean clustering distance (PCL's ``ClusterTolerance``).
        min_cluster_size: Smaller clusters are noise and dropped.
        max_cluster_size: Larger clusters are dropped (not an object on a table).
        cluster_method: "kdtree" (scipy ``cKDTree.query_pairs`` + connected components, the
            default: exact single linkage, no size threshold in the linkage itself) or
            "dbscan" (Open3D ``cluster_dbscan`` with ``min_points=1``, the same partition).
        voxel_size: If > 0, clustering links one representative point per voxel of this size
            (bounds the cost on dense close-range clouds; never merges what full-resolution
            linkage would keep apart); the clusters still hold every input point.
    """

    plane_method: str = "prior"
    table_tolerance: float = 0.01
    ransac_band: float = 0.05
    ransac_distance: float = 0.008
    ransac_iterations: int = 200
    ransac_max_tilt_deg: float = 10.0
    ransac_min_extent: float = 0.25
    ransac_seed: int = 0
    table_margin: float = 0.02
    max_height: float = 0.6
    cluster_tolerance: float = 0.02
    min_cluster_size: int = 30
    max_cluster_size: int = 200_000
    cluster_method: str = "kdtree"
    voxel_size: float = 0.008

    def __post_init__(self) -> None:
        if self.plane_method not in PLANE_METHODS:
            raise ConfigError(f"plane_method must be one of {PLANE_METHODS}, got {self.plane_method!r}")
        if self.cluster_method not in CLUSTER_METHODS:
            raise ConfigError(f"cluster_method must be one of {CLUSTER_METHODS}, got {self.cluster_method!r}")
        for name in ("table_tolerance", "ransac_band", "ransac_distance", "cluster_tolerance", "max_height"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"segmentation {name} must be a positive number, got {v}")
        if not (np.isfinite(self.voxel_size) and self.voxel_size >= 0):
            raise ConfigError(f"segmentation voxel_size must be >= 0, got {self.voxel_size}")
        if self.voxel_size * np.sqrt(3.0) > self.cluster_tolerance:
            raise ConfigError(
                f"segmentation voxel_size {self.voxel_size} is too coarse for cluster_tolerance "
                f"{self.cluster_tolerance}: need voxel_size * sqrt(3) <= cluster_tolerance"
            )
        if self.min_cluster_size < 1 or self.max_cluster_size < self.min_cluster_size:
            raise ConfigError(
                "segmentation needs 1 <= min_cluster_size <= max_cluster_size, got "
                f"{self.min_cluster_size}, {self.max_cluster_size}"
            )


@dataclass(frozen=True)
class Cluster:
    """One segmented surface.

    Attributes:
        points_world: (N, 3) float64 points of the surface, world frame.
        centroid: (3,) mean of ``points_world``.
        bbox_min: (3,) axis-aligned lower corner.
        bbox_max: (3,) axis-aligned upper corner.
        indices: (N,) int64 rows of the input cloud the points came from (so an organised
            cloud's pixels can be recovered: ``row = index // width``, ``col = index % width``).
    """

    points_world: np.ndarray
    centroid: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    indices: np.ndarray

    @property
    def size(self) -> int:
        return int(self.indices.size)

    @staticmethod
    def from_points(points: np.ndarray, indices: np.ndarray) -> Cluster:
        points = np.ascontiguousarray(points, dtype=float)
        return Cluster(
            points, points.mean(axis=0), points.min(axis=0), points.max(axis=0), np.asarray(indices, dtype=np.int64)
        )


def validate_cloud(points: np.ndarray, name: str = "cloud") -> np.ndarray:
    """Returns ``points`` as an (N, 3) float64 array; raises PerceptionError on a wrong shape.

    NaN / inf rows are allowed (a depth camera's "no return") and are ignored downstream.
    """
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PerceptionError(f"{name}: expected an (N, 3) array of numbers ({exc})") from exc
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim == 3 and arr.shape[-1] == 3:  # organised (H, W, 3) cloud
        arr = arr.reshape(-1, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PerceptionError(f"{name}: expected an (N, 3) or (H, W, 3) array, got shape {arr.shape}")
    return arr


def _plane_ransac(points: np.ndarray, table: Table, config: SegmentationConfig) -> np.ndarray | None:
    """(4,) plane (a, b, c, d), normal up, fitted near the table height; None if none found."""
    import open3d as o3d  # heavy (seconds to import): only when a cloud is segmented

    band = np.abs(points[:, 2] - table.height) <= config.ransac_band
    if band.sum() < 50:
        return None
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[band]))
    o3d.utility.random.seed(int(config.ransac_seed))
    plane, inliers = pc.segment_plane(config.ransac_distance, 3, int(config.ransac_iterations))
    plane = np.asarray(plane, dtype=float).ravel()
    norm = np.linalg.norm(plane[:3])
    if norm < 1e-9 or len(inliers) < 50:
        return None
    plane = plane / norm
    if plane[2] < 0:
        plane = -plane
    extent = np.ptp(np.asarray(pc.points)[np.asarray(inliers)][:, :2], axis=0)
    if extent.max() < config.ransac_min_extent:  # a small flat patch: an object's top, not the table
        return None
    if np.degrees(np.arccos(np.clip(plane[2], -1.0, 1.0))) > config.ransac_max_tilt_deg:
        return None
    return plane


def _euclidean_labels(points: np.ndarray, config: SegmentationConfig) -> np.ndarray:
    """(N,) int64 cluster label of every point (single linkage at ``cluster_tolerance``)."""
    n = len(points)
    if config.cluster_method == "dbscan":
        import open3d as o3d  # heavy (seconds to import): only for the DBSCAN clustering

        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        return np.asarray(pc.cluster_dbscan(config.cluster_tolerance, 1), dtype=np.int64)
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)  # faster to build, same queries
    pairs = tree.query_pairs(config.cluster_tolerance, output_type="ndarray")
    graph = csr_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def object_points_mask(
    points: np.ndarray, table: Table, config: SegmentationConfig = SegmentationConfig()
) -> np.ndarray:
    """(N,) bool mask of the finite points above the table top and over its footprint.

    Args:
        points: (N, 3) world-frame cloud (NaN rows allowed).
        table: The table (known height and footprint).
        config: Segmentation configuration (plane method and tolerances).
    """
    points = validate_cloud(points)
    mask = np.zeros(len(points), dtype=bool)
    # Cheap first pass on z (NaN compares False): keeps the few points that can be objects.
    z_min = table.height + (config.table_tolerance if config.plane_method == "prior" else -config.ransac_band)
    with np.errstate(invalid="ignore"):
        idx = np.flatnonzero((points[:, 2] > z_min) & (points[:, 2] <= table.height + config.max_height))
    sub = points[idx]
    half = np.asarray(table.size_xy) / 2.0 + config.table_margin
    keep = np.all(np.isfinite(sub), axis=1) & np.all(np.abs(sub[:, :2] - np.asarray(table.center_xy)) <= half, axis=1)
    idx, sub = idx[keep], sub[keep]
    if config.plane_method == "ransac":
        plane = _plane_ransac(sub, table, config)
        height = sub[:, 2] - table.height if plane is None else sub @ plane[:3] + plane[3]
        idx = idx[height > config.table_tolerance]
    mask[idx] = True
    return mask
    half = np.asarray(table.size_xy) / 2.0 + config.table_margin
    with np.errstate(invalid="ignore"):
        mask &= np.all(np.abs(points[:, :2] - np.asarray(table.center_xy)) <= half, axis=1)
        mask &= points[:, 2] <= table.height + config.max_height
    plane = _plane_ransac(points[mask], table, config) if config.plane_method == "ransac" else None
    with np.errstate(invalid="ignore"):
        if plane is None:
            height = points[:, 2] - table.height
        else:
            height = points @ plane[:3] + plane[3]
        mask &= height > config.table_tolerance
    return mask


def segment(
    points_world: np.ndarray, table: Table = Table(), config: SegmentationConfig = SegmentationConfig()
) -> list[Cluster]:
    """Splits a world-frame cloud into the surfaces of the objects on the table.

    Args:
        points_world: (N, 3) or organised (H, W, 3) float cloud, world frame; NaN / inf rows
            (no return) are ignored.
        table: The table: its height is the plane prior, its footprint the region of interest.
        config: Segmentation configuration.

    Returns:
        The clusters with at least ``min_cluster_size`` points, largest first. An empty cloud,
        an all-NaN cloud or a cloud of the bare table gives ``[]`` (no observation).

    Raises:
        PerceptionError: ``points_world`` is not an (N, 3) / (H, W, 3) numeric array.
    """
    points = validate_cloud(points_world, "segment: points_world")
    if len(points) == 0:
        return []
    idx = np.flatnonzero(object_points_mask(points, table, config))
    if idx.size < config.min_cluster_size:
        return []
    obj = points[idx]
    if config.voxel_size > 0:
        _, first, inverse = np.unique(_voxel_keys(obj, config.voxel_size), return_index=True, return_inverse=True)
        labels = _euclidean_labels(obj[first], config)[inverse.ravel()]
    else:
        labels = _euclidean_labels(obj, config)
    counts = np.bincount(labels[labels >= 0])  # label -1 (DBSCAN noise) never forms a cluster
    keep = np.flatnonzero((counts >= config.min_cluster_size) & (counts <= config.max_cluster_size))
    keep = keep[np.argsort(-counts[keep], kind="stable")]
    order = np.argsort(labels, kind="stable")
    starts = np.searchsorted(labels[order], keep)
    return [
        Cluster.from_points(obj[order[s : s + counts[k]]], idx[order[s : s + counts[k]]]) for k, s in zip(keep, starts)
    ]


@dataclass(frozen=True)
class OccupancyGridConfig:
    """Table occupancy grid parameters (metres).

    Attributes:
        cell_size: Side of a square grid cell.
        association_radius: A cluster whose centroid, projected to the table, lies within this
            distance of a cell occupied by object j is associated with j (the nearest such
            object wins). Smaller than the gap expected between neighbouring objects.
        overlap_fraction: Fallback when no occupied cell is near the centroid (a partial view
            from a new side): the cluster joins the object occupying at least this fraction of
            the cells under the cluster.
        voxel_size: Accumulated points of an object are kept one per voxel of this size, so
            memory stays bounded by the object's surface area, not by the number of views.
        max_points_per_object: Hard cap on an object's accumulated points (evenly thinned).
        min_unexplored_area: An unexplored region smaller than this (m²) is not worth a view:
            :meth:`TableOccupancyGrid.unexplored_target` ignores it.
    """

    cell_size: float = 0.01
    association_radius: float = 0.03
    overlap_fraction: float = 0.5
    voxel_size: float = 0.004
    max_points_per_object: int = 20_000
    min_unexplored_area: float = 0.0025

    def __post_init__(self) -> None:
        for name in ("cell_size", "association_radius", "voxel_size", "min_unexplored_area"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"occupancy grid {name} must be a positive number, got {v}")
        if not 0.0 < self.overlap_fraction <= 1.0:
            raise ConfigError(f"occupancy grid overlap_fraction must be in (0, 1], got {self.overlap_fraction}")
        if self.max_points_per_object < 1:
            raise ConfigError("occupancy grid max_points_per_object must be >= 1")


def _voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """(N,) int64 key of each point's voxel (21 bits per axis, ±4 km at 4 mm voxels)."""
    k = np.floor(points / voxel).astype(np.int64) + (1 << 20)
    k = np.clip(k, 0, (1 << 21) - 1)
    return (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]


class TableOccupancyGrid:
    """A 2-D grid over the table top for data association and exploration bookkeeping.

    Each cell holds the ID of the object occupying it (−1 if none) and whether the camera
    has seen it. Objects keep their accumulated world points across views (voxel-thinned)
    and the cells those points project to.

    Args:
        table: The table; the grid covers its top, cell (0, 0) at its (−x, −y) corner.
        config: Grid configuration.
    """

    def __init__(self, table: Table = Table(), config: OccupancyGridConfig = OccupancyGridConfig()):
        self.table = table
        self.config = config
        size = np.asarray(table.size_xy, dtype=float)
        self.origin = np.asarray(table.center_xy, dtype=float) - size / 2.0
        self.shape = tuple(int(v) for v in np.maximum(np.ceil(size / config.cell_size - 1e-9), 1))
        self.owner = np.full(self.shape, -1, dtype=np.int32)
        self.explored = np.zeros(self.shape, dtype=bool)
        self._points: dict[int, np.ndarray] = {}
        self._cells: dict[int, np.ndarray] = {}
        self._next_id = 0

    # ----- geometry -------------------------------------------------------------------
    def cell_centers(self) -> np.ndarray:
        """(nx, ny, 2) world (x, y) of every cell centre."""
        c = self.config.cell_size
        gx = self.origin[0] + (np.arange(self.shape[0]) + 0.5) * c
        gy = self.origin[1] + (np.arange(self.shape[1]) + 0.5) * c
        return np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1)

    def _cells_of(self, xy: np.ndarray) -> np.ndarray:
        """(K,) unique flat indices of the in-grid cells under the (N, 2) points ``xy``."""
        ij = np.floor((xy - self.origin) / self.config.cell_size).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[1])
        return np.unique(np.ravel_multi_index((ij[ok, 0], ij[ok, 1]), self.shape))

    # ----- data association -----------------------------------------------------------
    def _nearest_object(self, xy: np.ndarray) -> int | None:
        """ID of the object with an occupied cell nearest ``xy`` within the association radius."""
        c, r = self.config.cell_size, self.config.association_radius
        lo = np.floor((xy - r - self.origin) / c).astype(int)
        hi = np.floor((xy + r - self.origin) / c).astype(int) + 1
        lo, hi = np.maximum(lo, 0), np.minimum(hi, self.shape)
        if np.any(hi <= lo):
            return None
        window = self.owner[lo[0] : hi[0], lo[1] : hi[1]]
        ii, jj = np.nonzero(window >= 0)
        if ii.size == 0:
            return None
        centers = self.origin + (np.stack([ii + lo[0], jj + lo[1]], axis=1) + 0.5) * c
        d = np.linalg.norm(centers - xy, axis=1)
        best = int(np.argmin(d))
        return int(window[ii[best], jj[best]]) if d[best] <= r else None

    def _overlapping_object(self, cells: np.ndarray) -> int | None:
        if cells.size == 0:
            return None
        owners = self.owner.ravel()[cells]
        owners = owners[owners >= 0]
        if owners.size == 0:
            return None
        counts = np.bincount(owners)
        best = int(np.argmax(counts))
        return best if counts[best] >= self.config.overlap_fraction * cells.size else None

    def associate(self, clusters: list) -> list[int]:
        """Associates each cluster with an existing object ID or a new one (paper, Sec. VI-A).

        The cluster's centroid is projected to the table and compared with the occupied
        cells: within ``association_radius`` of an object's cell → that object (nearest
        wins); else, if the cluster's own cells mostly lie on one object's cells → that
        object; else a new ID. The cluster's points are then added to the object and its
        cells indexed by the object's ID. Clusters are processed in order, so two clusters
        of one view may join the same object (an object split by an occluder).

        Args:
            clusters: :class:`Cluster` objects (anything with ``points_world`` (N, 3)).

        Returns:
            The object ID of each cluster, in order (IDs are 0, 1, 2, ... by first sighting;
            −1 for a cluster without a finite point).
        """
        ids = []
        for cluster in clusters:
            pts = validate_cloud(cluster.points_world, "associate: cluster points")
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts) == 0:
                ids.append(-1)
                continue
            cells = self._cells_of(pts[:, :2])
            oid = self._nearest_object(pts[:, :2].mean(axis=0))
            if oid is None:
                oid = self._overlapping_object(cells)
            if oid is None:
                oid = self._next_id
                self._next_id += 1
                self._points[oid] = np.zeros((0, 3))
                self._cells[oid] = np.zeros(0, dtype=np.int64)
            self._add(oid, pts, cells)
            ids.append(oid)
        return ids

    def _add(self, oid: int, pts: np.ndarray, cells: np.ndarray) -> None:
        merged = np.concatenate([self._points[oid], pts])
        _, first = np.unique(_voxel_keys(merged, self.config.voxel_size), return_index=True)
        merged = merged[np.sort(first)]  # keep-first: points already stored stay put
        cap = self.config.max_points_per_object
        if len(merged) > cap:
            merged = merged[np.linspace(0, len(merged) - 1, cap).astype(np.int64)]
        self._points[oid] = merged
        self._cells[oid] = np.union1d(self._cells[oid], cells)
        flat = self.owner.ravel()
        free = cells[flat[cells] < 0]
        flat[free] = oid

    # ----- per-object accessors ----------------------------------------------------------
    def object_ids(self) -> list[int]:
        """IDs of every object instantiated so far."""
        return sorted(self._points)

    def _check_id(self, oid: int) -> None:
        if oid not in self._points:
            raise PerceptionError(f"unknown object id {oid}; known ids: {self.object_ids()}")

    def object_points(self, oid: int) -> np.ndarray:
        """(N, 3) float64 accumulated world points of object ``oid`` (a copy)."""
        self._check_id(oid)
        return self._points[oid].copy()

    def object_centroid(self, oid: int) -> np.ndarray:
        """(3,) centroid of the accumulated points of object ``oid``."""
        self._check_id(oid)
        return self._points[oid].mean(axis=0)

    def object_cells(self, oid: int) -> np.ndarray:
        """(K, 2) int64 grid indices (i along x, j along y) of the cells object ``oid`` occupies."""
        self._check_id(oid)
        return np.stack(np.unravel_index(self._cells[oid], self.shape), axis=1).astype(np.int64)

    # ----- exploration -------------------------------------------------------------------
    def mark_seen(
        self, camera_pose: np.ndarray, fov_x_deg: float, fov_y_deg: float, far: float, near: float = 0.0
    ) -> int:
        """Marks the table cells inside the camera's view frustum footprint as explored.

        A cell counts as seen when its centre, on the table top, lies in the frustum of a
        pinhole camera (optical frame: z forward, x right, y down) between ``near`` and
        ``far`` along the optical axis. Occlusion by objects is not modelled (cells under or
        behind an object count as seen).

        Args:
            camera_pose: (4, 4) world pose of the camera optical frame.
            fov_x_deg, fov_y_deg: Full horizontal / vertical field of view, degrees.
            far: Far clip (depth along the optical axis), metres.
            near: Near clip, metres.

        Returns:
            The number of cells newly marked.
        """
        T = np.asarray(camera_pose, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise PerceptionError(f"mark_seen: camera_pose must be a finite (4, 4) transform, got shape {T.shape}")
        if not (0 < fov_x_deg < 180 and 0 < fov_y_deg < 180):
            raise PerceptionError(
                f"mark_seen: fields of view must be in (0, 180) degrees, got {fov_x_deg}, {fov_y_deg}"
            )
        if not (np.isfinite(far) and 0 <= near < far):
            raise PerceptionError(f"mark_seen: need 0 <= near < far, got near={near}, far={far}")
        xy = self.cell_centers().reshape(-1, 2)
        p = np.column_stack([xy, np.full(len(xy), self.table.height)])
        pc = (p - T[:3, 3]) @ T[:3, :3]  # world → camera: R^T (p − t)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            inside = (
                (z > near)
                & (z <= far)
                & (np.abs(pc[:, 0]) <= z * np.tan(np.radians(fov_x_deg) / 2))
                & (np.abs(pc[:, 1]) <= z * np.tan(np.radians(fov_y_deg) / 2))
            )
        flat = self.explored.ravel()
        new = int(np.count_nonzero(inside & ~flat))
        flat[inside] = True
        return new

    def explored_fraction(self) -> float:
        """Fraction of the table's cells seen so far, in [0, 1]."""
        return float(self.explored.mean())

    def unexplored_target(self) -> np.ndarray | None:
        """(3,) world point on the table top at the centre of the largest unexplored region.

        The region is a 4-connected set of unseen cells; its "centre" is, among its most
        interior cells (within half a cell of the largest distance to a seen cell or the table
        edge), the one nearest the region's centroid — always inside the region, even when
        the region is not convex.

        Returns:
            The point, or None when every unexplored region is smaller than
            ``min_unexplored_area`` (the table counts as explored).
        """
        labels, n = ndimage.label(~self.explored)
        if n == 0:
            return None
        sizes = np.bincount(labels.ravel())[1:]
        k = int(np.argmax(sizes)) + 1
        if sizes[k - 1] * self.config.cell_size**2 < self.config.min_unexplored_area:
            return None
        region = labels == k
        depth = ndimage.distance_transform_edt(np.pad(region, 1))[1:-1, 1:-1]
        ii, jj = np.nonzero(depth >= depth.max() - 0.5)  # the ridge; pick its cell nearest the centroid
        ci, cj = np.nonzero(region)
        best = int(np.argmin((ii - ci.mean()) ** 2 + (jj - cj.mean()) ** 2))
        xy = self.origin + (np.array([ii[best], jj[best]]) + 0.5) * self.config.cell_size
        return np.array([xy[0], xy[1], self.table.height])

    def is_explored(self) -> bool:
        """True when no unexplored region is worth a view (see :meth:`unexplored_target`)."""
        return self.unexplored_target() is None

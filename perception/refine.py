"""Continuous pose refinement with ICP (paper: "Accuracy of the orientation estimates").

After a decision H(ĉ, r̂) with ĉ ≠ c∅, the surfaces accumulated of the object across views
(world frame) are aligned with the surface of model ĉ by point-to-plane ICP (Open3D
``registration_icp``), coarse to fine, starting from the hypothesis rotation r̂. The result
is a continuous 6-DOF pose; orientation errors use the paper's metric
d(q₁, q₂) = arccos(2⟨q₁, q₂⟩² − 1).

The observed surface is partial, so its centroid is not the model's centroid. Unless the
caller gives the model position, several translations are tried: for each of a few viewing
directions u, the model's side facing u (rotated by r̂) is moved onto the observed centroid;
every start is refined at the coarsest level and the best one (fitness, then RMSE, at the
finest correspondence distance) is refined to the end.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from nvp.errors import ConfigError, PerceptionError
from nvp.geometry import invert_transform, make_transform, matrix_to_quaternion, quaternion_distance


@dataclass(frozen=True)
class RefineConfig:
    """ICP refinement parameters (metres).

    Attributes:
        model_points: Points sampled (area-weighted, with the triangles' normals) from the
            model mesh as the ICP target.
        voxel_sizes: Coarse-to-fine voxel sizes the observed cloud is downsampled to.
        correspondence_factor: Maximum correspondence distance = factor × voxel size, per level.
        max_iterations: ICP iterations per level (same length as ``voxel_sizes``).
        start_elevations_deg: Elevations of the viewing directions used to build the initial
            translations (90 = from above), each with ``start_azimuths`` azimuths (one for 90).
        start_azimuths: Number of azimuths per elevation below 90°.
        min_points: Fewer finite observed points than this → a non-converged result.
        min_fitness: ``converged`` needs at least this fraction of observed points within the
            finest correspondence distance of the model after ICP.
        seed: Seed of the model-surface sampling.
    """

    model_points: int = 4000
    voxel_sizes: tuple[float, ...] = (0.008, 0.004, 0.002)
    correspondence_factor: float = 3.0
    max_iterations: tuple[int, ...] = (40, 30, 30)
    start_elevations_deg: tuple[float, ...] = (90.0, 35.0)
    start_azimuths: int = 8
    min_points: int = 30
    min_fitness: float = 0.6
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.voxel_sizes or any(not (np.isfinite(v) and v > 0) for v in self.voxel_sizes):
            raise ConfigError(f"refine voxel_sizes must be positive numbers, got {self.voxel_sizes}")
        if len(self.max_iterations) != len(self.voxel_sizes) or min(self.max_iterations) < 1:
            raise ConfigError("refine max_iterations needs one positive count per voxel size")
        if self.correspondence_factor <= 0 or self.model_points < 10 or self.min_points < 3:
            raise ConfigError("refine needs correspondence_factor > 0, model_points >= 10, min_points >= 3")


@dataclass(frozen=True)
class ModelSurface:
    """Points sampled on a model's surface, model frame (origin at the model's centroid).

    Attributes:
        points: (M, 3) float64 surface points.
        normals: (M, 3) float64 outward unit normals.
    """

    points: np.ndarray
    normals: np.ndarray


@dataclass(frozen=True)
class RefinedPose:
    """Result of :func:`refine_pose`.

    Attributes:
        pose: (4, 4) float64 world pose of the model frame.
        fitness: Fraction of observed points within the finest correspondence distance.
        inlier_rmse: RMSE of those inliers, metres (inf when there are none).
        converged: True when ICP ran and ``fitness >= min_fitness``.
        reason: Why the result did not converge ("" when it did).
    """

    pose: np.ndarray
    fitness: float
    inlier_rmse: float
    converged: bool
    reason: str = ""


def _mesh_arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(mesh, tuple) and len(mesh) == 2:
        vertices, triangles = mesh
    elif hasattr(mesh, "vertices") and hasattr(mesh, "triangles"):
        vertices, triangles = mesh.vertices, mesh.triangles
    elif hasattr(mesh, "mesh"):
        return _mesh_arrays(mesh.mesh)
    else:
        raise PerceptionError(
            f"model surface: expected a triangle mesh or (vertices, triangles), got {type(mesh).__name__}"
        )
    return np.asarray(vertices, dtype=float), np.asarray(triangles, dtype=np.int64)


def model_surface(
    mesh: Any, n_points: int = RefineConfig.model_points, rng: np.random.Generator | int = 0
) -> ModelSurface:
    """Samples a model mesh's surface uniformly by area, with the triangles' normals.

    Args:
        mesh: An Open3D ``TriangleMesh``, anything with ``vertices`` (V, 3) and ``triangles``
            (T, 3) (or a ``mesh`` attribute holding one), or a ``(vertices, triangles)`` tuple;
            model frame, metres.
        n_points: Number of samples M.
        rng: Generator or seed.

    Raises:
        PerceptionError: No triangles, non-finite vertices, or zero surface area.
    """
    v, tri = _mesh_arrays(mesh)
    if tri.ndim != 2 or tri.shape[1] != 3 or len(tri) == 0 or v.ndim != 2 or v.shape[1] != 3:
        raise PerceptionError("model surface: the mesh has no triangles (need (V, 3) vertices, (T, 3) triangles)")
    if not np.all(np.isfinite(v)) or tri.min() < 0 or tri.max() >= len(v):
        raise PerceptionError("model surface: the mesh has non-finite vertices or out-of-range triangle indices")
    a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    cross = np.cross(b - a, c - a)
    area = np.linalg.norm(cross, axis=1)
    if area.sum() <= 0:
        raise PerceptionError("model surface: the mesh has zero surface area")
    rng = np.random.default_rng(rng)
    k = rng.choice(len(tri), size=int(n_points), p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(len(k))), rng.random(len(k))
    pts = (1 - r1)[:, None] * a[k] + (r1 * (1 - r2))[:, None] * b[k] + (r1 * r2)[:, None] * c[k]
    normals = cross[k] / area[k, None]
    return ModelSurface(pts, normals)


def orientation_error(R1: np.ndarray, R2: np.ndarray) -> float:
    """The paper's d(q₁, q₂) = arccos(2⟨q₁, q₂⟩² − 1) between two (3, 3) rotations, radians."""
    return quaternion_distance(matrix_to_quaternion(np.asarray(R1, float)), matrix_to_quaternion(np.asarray(R2, float)))


def _check_rotation(R: npt.ArrayLike) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if (
        R.shape != (3, 3)
        or not np.all(np.isfinite(R))
        or not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
        or np.linalg.det(R) < 0
    ):
        raise PerceptionError(f"refine_pose: rotation must be a finite proper (3, 3) rotation matrix, got {R.tolist()}")
    return R


def _start_directions(config: RefineConfig) -> np.ndarray:
    dirs = []
    for el in np.radians(config.start_elevations_deg):
        n_az = 1 if np.isclose(el, np.pi / 2) else config.start_azimuths
        for az in np.arange(n_az) * 2 * np.pi / n_az:
            dirs.append([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return np.asarray(dirs)


def _start_positions(observed: np.ndarray, model: ModelSurface, R: np.ndarray, config: RefineConfig) -> np.ndarray:
    """(S, 3) candidate model positions: each viewing side's model centroid onto the cloud's."""
    c_obs = observed.mean(axis=0)
    pts, nrm = model.points @ R.T, model.normals @ R.T
    starts = [c_obs - pts.mean(axis=0)]
    for u in _start_directions(config):
        facing = nrm @ u > 0.2
        if facing.sum() >= 10:
            starts.append(c_obs - pts[facing].mean(axis=0))
    return np.asarray(starts)


def refine_pose(
    observed_world: np.ndarray,
    model: ModelSurface,
    rotation: np.ndarray,
    position: np.ndarray | None = None,
    config: RefineConfig = RefineConfig(),
) -> RefinedPose:
    """Aligns an object's accumulated surfaces with its model by coarse-to-fine ICP.

    Args:
        observed_world: (N, 3) accumulated world points of the object (NaN rows ignored).
        model: The model ĉ's surface (see :func:`model_surface`).
        rotation: (3, 3) world rotation of the hypothesis r̂ (initial orientation).
        position: (3,) initial world position of the model frame; None (default) tries the
            starts described in the module docstring around the observed centroid.
        config: ICP configuration.

    Returns:
        The refined pose. With fewer than ``min_points`` finite points: ``converged=False``,
        ``fitness=0``, ``inlier_rmse=inf`` and the initial pose (``rotation`` at ``position``,
        or at the centroid of the finite points).

    Raises:
        PerceptionError: ``observed_world`` is not an (N, 3) numeric array, ``rotation`` is not
            a rotation, ``position`` is not finite, or there are no finite points and no
            ``position`` (no pose at all to return).
    """
    import open3d as o3d  # heavy (seconds to import): only when a pose is refined

    reg = o3d.pipelines.registration
    try:
        obs = np.asarray(observed_world, dtype=float).reshape(-1, 3) if np.size(observed_world) else np.zeros((0, 3))
    except (TypeError, ValueError) as exc:
        raise PerceptionError(f"refine_pose: observed_world must be an (N, 3) array of numbers ({exc})") from exc
    if np.ndim(observed_world) != 2 and np.size(observed_world):
        raise PerceptionError(f"refine_pose: observed_world must be (N, 3), got shape {np.shape(observed_world)}")
    obs = obs[np.all(np.isfinite(obs), axis=1)]
    R = _check_rotation(rotation)
    if position is not None:
        position = np.asarray(position, dtype=float).reshape(3)
        if not np.all(np.isfinite(position)):
            raise PerceptionError(f"refine_pose: position must be finite, got {position.tolist()}")
    if len(obs) < config.min_points:
        if position is None and len(obs) == 0:
            raise PerceptionError("refine_pose: no finite observed points and no position: nothing to refine")
        t0 = position if position is not None else obs.mean(axis=0)
        return RefinedPose(
            make_transform(R, t0), 0.0, float("inf"), False, f"only {len(obs)} finite points (need {config.min_points})"
        )

    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.points))
    target.normals = o3d.utility.Vector3dVector(model.normals)
    source_full = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(obs))
    sources = [source_full.voxel_down_sample(v) for v in config.voxel_sizes]
    dists = [config.correspondence_factor * v for v in config.voxel_sizes]
    method = reg.TransformationEstimationPointToPlane()

    def icp(level: int, T: np.ndarray) -> np.ndarray:
        crit = reg.ICPConvergenceCriteria(1e-7, 1e-7, int(config.max_iterations[level]))
        return np.asarray(reg.registration_icp(sources[level], target, dists[level], T, method, crit).transformation)

    def score(T: np.ndarray) -> tuple[float, float]:
        ev = reg.evaluate_registration(sources[-1], target, dists[-1], T)
        return float(ev.fitness), float(ev.inlier_rmse) if ev.fitness > 0 else float("inf")

    # ICP estimates T = (world pose)^-1, mapping world points into the model frame.
    starts = [position] if position is not None else list(_start_positions(obs, model, R, config))
    candidates = [icp(0, invert_transform(make_transform(R, t))) for t in starts]
    scores = [score(T) for T in candidates]
    T = candidates[max(range(len(candidates)), key=lambda i: (scores[i][0], -scores[i][1]))]
    for level in range(1, len(config.voxel_sizes)):
        T = icp(level, T)
    fitness, rmse = score(T)
    converged = fitness >= config.min_fitness
    reason = "" if converged else f"fitness {fitness:.2f} < min_fitness {config.min_fitness}"
    return RefinedPose(invert_transform(T), fitness, rmse, converged, reason)

"""The detector on every occlusion crop of one render at once (training the observation model).

Building h° classifies each noisy training render cropped to every partial occlusion state ψ
(:func:`perception.occlusion.occlude`). Run one crop at a time, the detector recomputes the
cloud's voxel grid, neighbours, normals and FPFH for every crop, though the crops differ only in
the points they drop. Here the work is shared and each crop still gets its own answer:

* the render is cleaned and voxel-downsampled once; a crop keeps the voxels whose centroid lies
  outside its occlusion region (the detector crops the raw points and then grids them: the two
  differ only in the one column of voxels the crop line splits);
* each crop's occlusion state is measured on what it keeps, as the detector measures it;
* each crop's keypoints are its own uniform sampling, its neighbour-count filters count its own
  points, and its FPFH are those of the cropped cloud alone (own neighbours, own normals), from
  one neighbour graph of the render (:func:`perception.fpfh.crop_fpfh`);
* the features' tree paths are computed together and every crop is scored in one pass
  (:meth:`perception.vptree.VPTree.top_of_subsets`).

tests/test_crop_detection.py checks the answers against the detector run on each crop.

Interface::

    results = detect_crops(points_cam, states, tree, features, occlusion, n_interest)
    results[k] == (z or None, ψ measured)     # for the crop of states[k]
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from perception.features import FeatureConfig, cell_keys, clean_points, voxel_downsample
from perception.fpfh import NeighbourGraph, crop_fpfh, edge_bins, estimate_normals
from perception.observation_space import observation_index
from perception.occlusion import BOTTOM, FULL, LEFT, RIGHT, TOP, OcclusionConfig, occlusion_sides
from perception.vptree import VPTree

CropResult = tuple[int | None, int]


def _measured_states(keep: np.ndarray, points: np.ndarray, occlusion: OcclusionConfig) -> np.ndarray:
    """(C,) the occlusion state of each crop (rows of ``keep``) of voxel centroids ``points``."""
    e, E = occlusion.epsilon, occlusion.min_points
    x, y = points[:, 0], points[:, 1]
    sides = np.column_stack([x < -e, x > e, y < -e, y > e]).astype(np.int64)
    n_side = keep.astype(np.int64) @ sides  # (C, 4) voxels beyond each side's line
    psi = (n_side < E) @ np.array([LEFT, RIGHT, TOP, BOTTOM])
    return np.where(keep.sum(axis=1) < occlusion.min_total, FULL, psi)


def _crop_keypoints(order: np.ndarray, sorted_keys: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Uniform-sampling keypoints of the kept points (as :func:`perception.features.uniform_keypoints`)."""
    k = keep[order]
    idx, keys = order[k], sorted_keys[k]
    first = np.ones(len(idx), bool)
    first[1:] = keys[1:] != keys[:-1]
    return np.sort(idx[first])


def detect_crops(
    points_cam: np.ndarray,
    states: Sequence[int],
    tree: VPTree,
    features: FeatureConfig,
    occlusion: OcclusionConfig,
    n_interest: int,
) -> list[CropResult]:
    """(z, ψ measured) of the crop of ``points_cam`` to each of ``states`` (see the module docstring).

    z is None ("no observation") when the crop is fully occluded, too small for features or
    has no usable feature; ψ is then still the state measured on the crop (FULL when it is
    fully occluded).

    Args:
        points_cam: (N, 3) one render in a sensor frame facing the object (NaN rows allowed).
        states: The occlusion states to crop to (ψ = 0 keeps everything).
        tree, features, occlusion, n_interest: As the run-time detector's; the occlusion
            voxel must equal the feature voxel (the detector's shared grid).
    """
    if occlusion.voxel_size != features.voxel_size:
        raise ValueError("shared crop features need the occlusion voxel to equal the feature voxel")
    p = voxel_downsample(clean_points(points_cam), features.voxel_size)
    results: list[CropResult] = [(None, FULL)] * len(states)
    if len(p) == 0:
        return results
    sides = occlusion_sides(p, occlusion)
    crops = np.asarray(states, np.int64)
    keep = (sides[None, :] & crops[:, None]) == 0
    psi = _measured_states(keep, p, occlusion)
    live = [c for c in range(len(states)) if psi[c] != FULL and keep[c].sum() >= features.min_points]
    for c in range(len(states)):
        results[c] = (None, int(psi[c]))
    if not live:
        return results

    # keypoints of each crop, and the neighbour counts of the crop's own points
    cell = np.floor(p / features.keypoint_radius)
    dist = np.linalg.norm(p - (cell + 0.5) * features.keypoint_radius, axis=1)
    keys = cell_keys(cell.astype(np.int64))
    order = np.lexsort((dist, keys))
    crop_kp = {c: _crop_keypoints(order, keys[order], keep[c]) for c in live}
    union = np.unique(np.concatenate([crop_kp[c] for c in live]))
    graph = NeighbourGraph.within(p, features.fpfh_radius)
    good = (graph.counts(union, keep, features.fpfh_radius) > features.min_fpfh_neighbors) & (
        graph.counts(union, keep, features.normal_radius) > features.min_normal_neighbors
    )
    if not good.any():
        return results
    normals = estimate_normals(p, graph, features.normal_radius)
    bins = edge_bins(p, normals, graph)
    kp = []
    for c in live:
        u = np.searchsorted(union, crop_kp[c])
        kp.append(union[u[good[u, c]]])
    desc = crop_fpfh(p, normals, graph, bins, sides, crops[live], kp, features.normal_radius).astype(np.float32)
    ok = np.all(np.isfinite(desc), axis=1) & (desc.sum(axis=1) > 1e-6)
    rows = np.flatnonzero(ok)
    paths = tree.paths(desc[ok])
    ends = np.cumsum([len(k) for k in kp])
    starts = ends - [len(k) for k in kp]
    subsets = [np.arange(np.searchsorted(rows, a), np.searchsorted(rows, b)) for a, b in zip(starts, ends)]
    for c, top in zip(live, tree.top_of_subsets(paths, subsets)):
        if top is not None:
            m, g, _ = top
            results[c] = (observation_index(m, g, tree.n_views, n_interest), int(psi[c]))
    return results

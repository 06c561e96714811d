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

from perception.features import FeatureConfig, cell_keys, clean_points
from perception.fpfh import CropMembership, NeighbourGraph, crop_fpfh, edge_bins, estimate_normals
from perception.observation_space import observation_index
from perception.occlusion import BOTTOM, FULL, LEFT, RIGHT, TOP, OcclusionConfig, crop_states, occlusion_sides
from perception.vptree import VPTree

CropResult = tuple[int | None, int]


def _crop_keypoints(order: np.ndarray, sorted_keys: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Uniform-sampling keypoints of the kept points (as :func:`perception.features.uniform_keypoints`)."""
    k = keep[order]
    idx, keys = order[k], sorted_keys[k]
    first = np.ones(len(idx), bool)
    first[1:] = keys[1:] != keys[:-1]
    return np.sort(idx[first])


def crop_grid(points_cam: np.ndarray, voxel: float, occlusion: OcclusionConfig) -> tuple[np.ndarray, CropMembership]:
    """The voxel grids of every crop of a cloud, as one cloud with a membership rule.

    The detector crops the raw points and then grids what is left, so a voxel that a crop line
    splits has, in that crop, the centroid of its kept part. Such a voxel appears here once per
    way the crops can cut it (whole, and without each nonempty set of the sides that split it);
    every other voxel once. ``membership.keeps(ψ)`` picks exactly the centroids of
    ``voxel_downsample(occlude(points, ψ))``, the same sums in the same order.

    Returns:
        (M, 3) float64 centroids and their :class:`perception.fpfh.CropMembership`.
    """
    raw = clean_points(points_cam)
    if len(raw) == 0:
        return np.zeros((0, 3)), CropMembership.by_sides(np.zeros(0, np.int64))
    keys = cell_keys(np.floor(raw / voxel).astype(np.int64))
    _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    n = len(counts)
    side = occlusion_sides(raw, occlusion)
    every = np.full(n, LEFT | RIGHT | TOP | BOTTOM, np.int64)
    np.bitwise_and.at(every, inv, side)  # sides all of a voxel's points lie beyond
    some = np.zeros(n, np.int64)
    np.bitwise_or.at(some, inv, side)
    split = some & ~every
    cents = [np.column_stack([np.bincount(inv, weights=raw[:, k], minlength=n) for k in range(3)]) / counts[:, None]]
    viol, smask, sval = [every], [split], [np.zeros(n, np.int64)]
    for cut in range(1, FULL + 1):
        pts = ((split & cut) == cut)[inv] & ((side & cut) == 0)
        if not pts.any():
            continue
        cnt = np.bincount(inv[pts], minlength=n)
        sums = np.column_stack([np.bincount(inv[pts], weights=raw[pts, k], minlength=n) for k in range(3)])
        has = np.flatnonzero(cnt)
        cents.append(sums[has] / cnt[has, None])
        viol.append(every[has])
        smask.append(split[has])
        sval.append(np.full(len(has), cut, np.int64))
    member = CropMembership(np.concatenate(viol), np.concatenate(smask), np.concatenate(sval))
    return np.vstack(cents), member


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
    p, member = crop_grid(points_cam, features.voxel_size, occlusion)
    results: list[CropResult] = [(None, FULL)] * len(states)
    if len(p) == 0:
        return results
    crops = np.asarray(states, np.int64)
    keep = member.keeps(crops)
    psi = crop_states(p, keep, occlusion)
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
    # the uncropped cloud's normals and pair bins; a crop redoes those its cut changes
    whole = member.keeps([0])[0]
    normals = estimate_normals(p, graph, features.normal_radius, kept=whole)
    bins = edge_bins(p, normals, graph, whole)
    kp = []
    for c in live:
        u = np.searchsorted(union, crop_kp[c])
        kp.append(union[u[good[u, c]]])
    desc = crop_fpfh(p, normals, graph, bins, member, crops[live], kp, features.normal_radius).astype(np.float32)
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

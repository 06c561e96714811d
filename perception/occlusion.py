"""Occlusion states Ψ of an observed cloud (paper, section "Observation Model").

In the sensor frame (z = depth, x right, y down; the camera looks at the object's
centroid), a cloud is *occluded from left* if fewer than E points lie left of the line
x = −ε, *from right* if fewer than E lie right of x = ε, *from top* if fewer than E lie
above y = −ε (image y points down) and *from bottom* if fewer than E lie below y = ε.
Ψ holds every combination of the four sides plus the non-occluded ψ∅ and the fully
occluded state. A state is stored as an int: the bit mask of the occluded sides
(left = 1, right = 2, top = 4, bottom = 8), so ψ∅ = 0, left+top = 5, …; the mask with all
four sides (nothing outside the central 2ε square) is the fully occluded state
``FULL = 15``, which is also the state of an empty cloud or one with too few points.

Counts are of occupied voxels (``voxel_size``), not raw points, so that E means the same at
every viewing distance (a cloud seen from 0.3 m has ten times the points of one from 1 m).

Interface::

    psi = occlusion_state(points_cam)            # int in [0, 15]
    cropped = occlude(points_cam, psi)           # remove the occlusion region (training data)
    STATE_NAMES[psi]                             # "none", "left", ..., "full"
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np

LEFT, RIGHT, TOP, BOTTOM = 1, 2, 4, 8
NONE = 0
FULL = 15
N_STATES = 16
SIDE_NAMES: Final[Mapping[int, str]] = {LEFT: "left", RIGHT: "right", TOP: "top", BOTTOM: "bottom"}


def state_name(psi: int) -> str:
    """Human-readable name of an occlusion state ("none", "left+top", "full", ...)."""
    if psi == NONE:
        return "none"
    if psi == FULL:
        return "full"
    return "+".join(n for b, n in SIDE_NAMES.items() if psi & b)


STATE_NAMES: tuple[str, ...] = tuple(state_name(i) for i in range(N_STATES))


@dataclass(frozen=True)
class OcclusionConfig:
    """Parameters of the occlusion states.

    Attributes:
        epsilon: ε, the offset of the four lines from the optical axis, metres.
        min_points: E, a side with fewer occupied voxels beyond its line is occluded.
        voxel_size: Voxel size for counting points (density normalisation), metres.
        crop: Where ``occlude`` cuts (the authors cropped templates at 0.005 m).
        min_total: A cloud with fewer occupied voxels in all is fully occluded.
    """

    epsilon: float = 0.005
    min_points: int = 10
    voxel_size: float = 0.01
    crop: float = 0.005
    min_total: int = 30


def _occupied(points: np.ndarray, voxel: float) -> np.ndarray:
    """(M, 3) one representative point per occupied voxel."""
    if len(points) == 0 or voxel <= 0:
        return points
    c = np.floor(points / voxel).astype(np.int64)
    c -= c.min(axis=0)
    keys = (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]
    _, first = np.unique(keys, return_index=True)
    return points[first]


def _clean(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        return np.zeros((0, 3))
    return p[np.all(np.isfinite(p), axis=1)]


def occlusion_state(points_cam: np.ndarray, config: OcclusionConfig | None = None) -> int:
    """The occlusion state ψ of a cloud in a sensor frame looking at the object's centroid.

    Args:
        points_cam: (N, 3) points, optical frame (x right, y down, z depth); NaN rows ignored.
        config: ε, E and the voxel size.

    Returns:
        ψ as a bit mask in [0, 15] (FULL = 15 for an empty or nearly empty cloud).
    """
    cfg = config or OcclusionConfig()
    p = _occupied(_clean(points_cam), cfg.voxel_size)
    return int(crop_states(p, np.ones((1, len(p)), bool), cfg)[0])


def crop_states(points: np.ndarray, keep: np.ndarray, config: OcclusionConfig | None = None) -> np.ndarray:
    """(C,) the occlusion state of each sub-cloud ``points[keep[c]]`` of one cloud of occupied voxels.

    The rule of :func:`occlusion_state` (which counts one point per occupied voxel first), for
    many crops of one cloud at once.

    Args:
        points: (N, 3) one point per occupied voxel, sensor frame.
        keep: (C, N) bool, the points of each sub-cloud.
    """
    cfg = config or OcclusionConfig()
    e = cfg.epsilon
    x, y = points[:, 0], points[:, 1]
    sides = np.column_stack([x < -e, x > e, y < -e, y > e]).astype(np.int64)
    beyond = keep.astype(np.int64) @ sides  # (C, 4) points beyond each side's line
    psi = (beyond < cfg.min_points) @ np.array([LEFT, RIGHT, TOP, BOTTOM])
    return np.where(keep.sum(axis=1) < cfg.min_total, FULL, psi)


def occlusion_sides(points_cam: np.ndarray, config: OcclusionConfig | None = None) -> np.ndarray:
    """(N,) int64: the bit mask of the sides whose crop region each point lies in.

    A point survives the crop of a partial state ψ exactly when ``sides & ψ == 0`` (as
    :func:`occlusion_mask`).
    """
    cfg = config or OcclusionConfig()
    p = np.asarray(points_cam, dtype=float).reshape(-1, 3)
    c = cfg.crop
    return (
        np.where(p[:, 0] < -c, LEFT, 0)
        | np.where(p[:, 0] > c, RIGHT, 0)
        | np.where(p[:, 1] < -c, TOP, 0)
        | np.where(p[:, 1] > c, BOTTOM, 0)
    ).astype(np.int64)


def occlusion_mask(points_cam: np.ndarray, psi: int, config: OcclusionConfig | None = None) -> np.ndarray:
    """(N,) bool: True for the points that survive occlusion state ψ (outside its region)."""
    cfg = config or OcclusionConfig()
    p = np.asarray(points_cam, dtype=float).reshape(-1, 3)
    if psi == FULL:
        return np.zeros(len(p), bool)
    keep = np.ones(len(p), bool)
    c = cfg.crop
    if psi & LEFT:
        keep &= p[:, 0] >= -c
    if psi & RIGHT:
        keep &= p[:, 0] <= c
    if psi & TOP:
        keep &= p[:, 1] >= -c
    if psi & BOTTOM:
        keep &= p[:, 1] <= c
    return keep


def occlude(points_cam: np.ndarray, psi: int, config: OcclusionConfig | None = None) -> np.ndarray:
    """Removes the points in the occlusion region of ψ (synthesises occluded training clouds).

    Args:
        points_cam: (N, 3) points in a sensor frame looking at the object's centroid.
        psi: The occlusion state to synthesise; FULL removes everything.

    Returns:
        (M, 3) the remaining points.
    """
    p = np.asarray(points_cam, dtype=float).reshape(-1, 3)
    return p[occlusion_mask(p, psi, config)]

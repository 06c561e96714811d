"""The value a viewpoint of the current object has for the other undecided objects it would show
(the ``joint`` planner, issue 16; the policy that uses it is ``planning.policies.joint``).

From a candidate viewpoint x' of object i (at i's viewing radius, facing i's centroid estimate, as
the episode captures), Algorithm 1 turns to and measures every other undecided object j the capture
frames. For each such j this module predicts, from the perceived scene only (the occupancy grid and
the objects' accumulated clouds, never the truth):

* whether the capture frames j: j's centroid estimate projects into the image of the camera at x'
  facing i (``perception.occlusion_prediction.in_view``);
* the planning viewpoint v^j(x') it would be measured from: the one nearest the direction from j's
  centroid to the camera;
* its occlusion state ψ̂^j(x') from there, facing j (``perception.occlusion_prediction.predict_states``,
  the same prediction the occlusion planner makes for i);

and sums ΔR(p^j, h_z(v^j(x'), ·, ψ̂^j(x'))) − g₀, the expected one-step reduction of j's Bayes risk
(``planning.policies.joint.expected_risk_reduction``) less the measurement it costs, over those j:
Algorithm 1 measures every undecided object a capture frames, and each such measurement is charged
to that object (g₀, the paper's accounting), so a view that frames an object with little left to
learn is worth less than one that does not frame it.

Cost per step: one z-buffer per (other object, viewpoint that frames it) — the objects near i are
framed from a part of the viewsphere only — plus a (K, M, Z) product per object; docs/planning.md
gives the measured step times.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from perception.camera import CameraConfig
from perception.occlusion import FULL, OcclusionConfig
from perception.occlusion_prediction import (
    OcclusionPredictionConfig,
    in_view,
    object_occluders,
    occluders_except,
    predict_states,
)
from perception.segmentation import TableOccupancyGrid
from planning.policies.joint import bayes_risk, expected_risk_reduction


def value_of_others(
    grid: TableOccupancyGrid,
    others: Sequence[tuple[int, np.ndarray]],
    centroid: np.ndarray,
    eyes: np.ndarray,
    directions: np.ndarray,
    model_of: Callable[[int], np.ndarray],
    decision_cost: np.ndarray,
    camera: CameraConfig,
    occlusion: OcclusionConfig,
    config: OcclusionPredictionConfig = OcclusionPredictionConfig(),
    measurement_cost: float = 0.0,
) -> np.ndarray:
    """(K,) Σ_j (ΔR_j − g₀) over the other undecided objects the capture from each candidate position would show.

    Args:
        grid: the table occupancy grid (the perceived scene).
        others: (object id, (M,) belief p^j) of every other undecided object.
        centroid: (3,) i's centroid estimate (every candidate camera faces it).
        eyes: (K, 3) the candidate camera positions (viewpoints of i at its viewing radius).
        directions: (X, 3) the planning viewpoint directions (v^j is the nearest to j's view).
        model_of: ψ ↦ (X, M, Z) h_z(x, c, r, ψ) on the planning viewpoints.
        decision_cost: (M, M) λJ_D.
        camera: the depth camera (intrinsics, near and far planes).
        occlusion: the occlusion states' parameters.
        config: the prediction's parameters.
        measurement_cost: g₀, charged for every other object a capture would measure (ψ̂ ≠ full).
    """
    eyes = np.asarray(eyes, dtype=float).reshape(-1, 3)
    value = np.zeros(len(eyes))
    if measurement_cost <= 0.0:  # ΔR ≤ R(p): nothing to gain, and nothing charged
        others = [(j, p) for j, p in others if bayes_risk(p, decision_cost) > 1e-12]
    if not others:
        return value
    centroids = np.array([grid.object_centroid(j) for j, _ in others])
    framed = in_view(centroids, eyes, centroid, camera, camera.far)  # (X, K)
    per_object = object_occluders(grid, config.column_step)
    for k, (j, belief) in enumerate(others):
        xs = np.flatnonzero(framed[:, k])
        if len(xs) == 0:
            continue
        psi = predict_states(
            grid.object_points(j), occluders_except(per_object, j), centroids[k], eyes[xs], camera, occlusion, config
        )
        xs, psi = xs[psi != FULL], psi[psi != FULL]  # nothing measurable: worth nothing
        if len(xs) == 0:
            continue
        view = eyes[xs] - centroids[k]
        v = np.argmax(view @ directions.T, axis=1)  # v^j(x'): nearest in angle
        rows = np.stack([model_of(int(s))[int(vj)] for s, vj in zip(psi, v)])  # (K_j, M, Z)
        value[xs] += expected_risk_reduction(belief, rows, decision_cost) - measurement_cost
    return value

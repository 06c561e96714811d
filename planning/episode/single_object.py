"""The paper's single-object protocol (simulation study, orientation study).

One object under test at a known position c (the paper assumes segmentation gives accurate
object positions). From a start viewpoint the sensor measures — a rendered noisy cloud,
segmented, the cluster at c through the VP-Tree: z and ψ — updates the belief, and asks the
policy to move or decide. Observations always come from rendered clouds through the real
detector, never from the observation model.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.sphere import great_circle_distances
from perception.segmentation import segment
from planning.episode.detection_stack import DetectionStack
from planning.model.belief import update_checked
from planning.model.hypotheses import best_decision

ASSOCIATION_RADIUS = 0.08  # m: the cluster whose centroid is nearest c within this is the object


@dataclass
class SingleObjectResult:
    """One run on one object.

    Attributes:
        decided: hypothesis index decided; measurements; movement (great-circle, unit sphere).
        path: viewpoints measured, in order; zs, psis: the observations.
        unreachable: viewpoints the rig could not reach (arm only).
        joint_path_length: Σ‖Δq‖ of the arm's motions (arm only), rad.
        beliefs: the belief after each measurement.
    """

    decided: int
    measurements: int
    movement: float
    path: list[int] = field(default_factory=list)
    zs: list[int | None] = field(default_factory=list)
    psis: list[int] = field(default_factory=list)
    unreachable: list[int] = field(default_factory=list)
    joint_path_length: float = 0.0
    beliefs: list[np.ndarray] = field(default_factory=list)
    forced: str = ""
    wall_s: float = 0.0
    points: list[np.ndarray] = field(default_factory=list, repr=False)


def object_cloud(points_world: np.ndarray, center: np.ndarray, table) -> np.ndarray:
    """The segmented cluster whose centroid is nearest ``center`` in (x, y) (empty if none)."""
    best, best_d = None, ASSOCIATION_RADIUS
    for c in segment(points_world, table):
        d = float(np.linalg.norm(c.centroid[:2] - center[:2]))
        if d < best_d:
            best, best_d = c, d
    return np.zeros((0, 3)) if best is None else best.points_world


def run_single_object(
    rig,
    stack: DetectionStack,
    table,
    center: np.ndarray,
    start: int,
    policy,
    rng: np.random.Generator,
    rho: float = WORKING_RADIUS,
    max_measurements: int = 15,
    keep_points: bool = False,
) -> SingleObjectResult:
    """Runs one policy on one object from the start viewpoint ``start``.

    Args:
        rig: a camera rig (free camera or arm).
        stack: detector, observation model, POMDP.
        table: the table (segmentation).
        center: (3,) the object's centroid c.
        start: index of the start viewpoint in ``stack.directions``.
        policy: a fresh policy (reset here).
        rng: the policy's randomness.
        rho: viewsphere radius, m.
        max_measurements: decide (least expected cost) after this many measurements.
        keep_points: keep every measured cloud (for ICP refinement afterwards).
    """
    t0 = time.perf_counter()
    dirs = stack.directions
    gcd = great_circle_distances(dirs)
    policy.reset(rng)
    mask = np.ones(len(dirs), dtype=bool)
    belief = stack.problem.prior.copy()
    res = SingleObjectResult(-1, 0, 0.0)
    x = int(start)
    # Reach the start viewpoint (not part of the costs); try others if it is unreachable.
    order = [x] + [int(i) for i in np.argsort(gcd[x])[1:]]
    for cand in order:
        move = rig.move_to_viewpoint(center, dirs[cand], rho)
        res.joint_path_length += move.joint_path_length
        if move.success:
            x = cand
            break
        mask[cand] = False
        res.unreachable.append(cand)
    else:
        res.decided, res.forced = best_decision(belief, stack.problem.decision_cost)[0], "no reachable viewpoint"
        return res
    visited: list[int] = []
    while True:
        cap = rig.capture()
        pts = object_cloud(cap.points_world, center, table)
        offset = cap.camera_pose[:3, 3] - center
        direction = offset / np.linalg.norm(offset)
        obs = stack.detector.observe(pts, cap.camera_pose, center)
        belief, _ = update_checked(belief, stack.likelihood(direction, obs.z, obs.psi))
        res.measurements += 1
        res.path.append(x)
        res.zs.append(obs.z)
        res.psis.append(int(obs.psi))
        res.beliefs.append(belief.copy())
        if keep_points and len(pts):
            res.points.append(pts)
        if x not in visited:
            visited.append(x)
        if res.measurements >= max_measurements:
            res.decided, res.forced = best_decision(belief, stack.problem.decision_cost)[0], "measurement limit"
            break
        while True:
            action = policy.act(x, belief, set(visited), mask)
            if action.kind == "decide":
                res.decided = int(action.index)
                break
            move = rig.move_to_viewpoint(center, dirs[action.index], rho)
            res.joint_path_length += move.joint_path_length
            if move.success:
                res.movement += float(gcd[x, action.index])
                x = int(action.index)
                break
            mask[action.index] = False
            res.unreachable.append(int(action.index))
        if res.decided >= 0:
            break
    res.wall_s = time.perf_counter() - t0
    return res

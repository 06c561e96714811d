"""The paper's baselines: static, random walk and greedy mutual information (see ``planning.policies.base``)."""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from planning.model.pomdp import ActiveDetectionPomdp
from planning.policies.base import (
    STOP_THRESHOLD,
    Action,
    checked_belief,
    decide_min_cost,
    unvisited_viewpoints,
)


class StaticPolicy:
    """Decide from the first measurement: argmin_d Σ λJ_D(d, ·) p."""

    name = "static"

    def __init__(self, problem: ActiveDetectionPomdp) -> None:
        self.problem = problem

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, x: int, belief: np.ndarray, visited: Collection[int], mask: np.ndarray | None) -> Action:
        return decide_min_cost(self.problem, checked_belief(self.problem, belief))


class RandomWalkPolicy:
    """Random walk over the nearest unvisited viewpoints with the 0.6 stopping rule.

    Args:
        problem: The active-detection problem (its ``movement`` g_M ranks the viewpoints).
        threshold: Stop when max p ≥ threshold (paper: 0.6) and decide argmax p.
        rel_tolerance: "Closest" = within (1 + rel_tolerance) × the nearest distance.
    """

    name = "random"

    def __init__(
        self, problem: ActiveDetectionPomdp, threshold: float = STOP_THRESHOLD, rel_tolerance: float = 0.2
    ) -> None:
        self.problem, self.threshold, self.rel_tolerance = problem, threshold, rel_tolerance
        self.rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def act(self, x: int, belief: np.ndarray, visited: Collection[int], mask: np.ndarray | None) -> Action:
        p = checked_belief(self.problem, belief)
        if p.max() >= self.threshold:
            return Action("decide", int(np.argmax(p)))
        cand = np.flatnonzero(unvisited_viewpoints(self.problem, visited, mask))
        if cand.size == 0:
            return Action("decide", int(np.argmax(p)))
        dist = self.problem.movement[x, cand]
        near = cand[dist <= dist.min() * (1.0 + self.rel_tolerance) + 1e-9]
        return Action("move", int(self.rng.choice(near)))


def mutual_information(h: np.ndarray, belief: np.ndarray) -> np.ndarray:
    """I(H; Z | x') in bits for every viewpoint: (X,) from h (X, M, Z) and p (M,)."""
    p = np.asarray(belief, dtype=float)
    joint = p[None, :, None] * h  # (X, M, Z)
    pz = joint.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(joint > 0, joint * np.log2(h / pz), 0.0)
    return terms.sum(axis=(1, 2))


class GreedyMIPolicy:
    """μ_GMI(x, p) = argmax_{x' unvisited} I(H; Z | x') / g(x, x'), with the 0.6 stopping rule.

    The paper writes the argmax of I/g and then an argmin of the conditional entropy over g;
    the two are not equivalent once divided by g, and this implements the first (the mutual
    information per unit cost).
    """

    name = "gmi"

    def __init__(self, problem: ActiveDetectionPomdp, threshold: float = STOP_THRESHOLD) -> None:
        self.problem, self.threshold = problem, threshold

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, x: int, belief: np.ndarray, visited: Collection[int], mask: np.ndarray | None) -> Action:
        p = checked_belief(self.problem, belief)
        if p.max() >= self.threshold:
            return Action("decide", int(np.argmax(p)))
        ok = unvisited_viewpoints(self.problem, visited, mask)
        if not ok.any():
            return Action("decide", int(np.argmax(p)))
        score = mutual_information(self.problem.h, p) / self.problem.move_cost[x]
        score[~ok] = -np.inf
        return Action("move", int(np.argmax(score)))

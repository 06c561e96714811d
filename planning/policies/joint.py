"""Views that serve several objects (issue 16, item 2): the current object's policy, with the value
of the other undecided objects a candidate viewpoint would show counted.

Algorithm 1 measures every undecided object in view at every capture (the camera turns to each and
measures it), but the paper chooses the next viewpoint for the current object i alone ("we treat the
objects independently"). The joint planner keeps i's policy — the occlusion-aware NVP policy
(``planning.policies.occlusion_aware``), its Q-values Q^i(x, p^i, x') at the current belief — and
adds to each candidate move the expected one-step reduction of the other objects' Bayes risk:

    score(x') = Q^i(x, p^i, x') + Σ_{j ∈ S(x')} [ΔR(p^j, h_z(v^j(x'), ·, ψ̂^j(x'))) − g₀]
    ΔR(p, h)  = R(p) − Σ_z P_h(z | p) R(T_h(p, z)),   R(p) = min_d Σ_y λJ_D(d, y) p(y)

where S(x') are the undecided objects j ≠ i the capture from x' is predicted to frame, v^j(x') the
planning viewpoint they would be measured from and ψ̂^j(x') their predicted occlusion state (both
given by the episode, ``planning.episode.joint_planning``). ΔR ≥ 0 (R is concave), and it is in
the cost's own units (λJ_D), as the Q-values are; g₀ is the measurement every framed object j is then
charged (Algorithm 1 turns to and measures each, and the paper's accounting charges it to j), so a
view that frames objects with little left to learn scores below one that frames none. The decision
stays i's own: when i's policy decides, the joint planner decides the same; it only re-ranks i's best
moves (the ``candidates`` best by Q^i). With no value for the others (None, or 0 everywhere) it is
the occlusion-aware policy.

Why the one-step risk reduction and not a joint POMDP over the objects in view: the joint problem's
state is the product of the objects' hypotheses (7^k for k objects here) and cannot be solved
within the ≤ 1 s a step may take; the objects' own policies are already solved, and what a view
adds for an object that is not the current one is its next measurement, which is what ΔR prices.
The other half of serving several objects is in the episode (``decide_in_passing``,
``planning.episode.episode``): an object measured while the camera serves another is decided as
soon as its own policy would stop, rather than measured again until its turn.
"""

from __future__ import annotations

from collections.abc import Callable, Collection

import numpy as np

from nvp.errors import InputError
from planning.model.pomdp import ActiveDetectionPomdp
from planning.policies.base import Action
from planning.policies.occlusion_aware import ObservationModelOf, OcclusionAwareNvpPolicy
from planning.solver.alpha_policy import AlphaPolicy


def bayes_risk(beliefs: np.ndarray, decision_cost: np.ndarray) -> np.ndarray:
    """R(p) = min_d Σ_y λJ_D(d, y) p(y) for (..., M) beliefs: (...,) the expected cost of the best decision.

    Args:
        beliefs: (..., M) distributions over the hypotheses.
        decision_cost: (M, M) λJ_D (rows: decided, columns: true).
    """
    return np.min(beliefs @ decision_cost.T, axis=-1)


def expected_risk_reduction(belief: np.ndarray, h: np.ndarray, decision_cost: np.ndarray) -> np.ndarray:
    """ΔR(p, h) = R(p) − Σ_z P_h(z | p) R(T_h(p, z)) for K observation models at once.

    Args:
        belief: (M,) p, the object's current belief.
        h: (K, M, Z) h_z of K candidate measurements (a viewpoint's row of the model of its ψ).
        decision_cost: (M, M) λJ_D.

    Returns:
        (K,) float64 ≥ 0 (up to rounding): what one measurement is expected to take off the decision's cost.
    """
    p = np.asarray(belief, dtype=float)
    joint = p[None, :, None] * np.asarray(h, dtype=float)  # (K, M, Z) p(y) h(z | y)
    # Σ_z P(z) R(T(p, z)) = Σ_z min_d Σ_y λJ_D(d, y) p(y) h(z | y): no division by P(z) needed
    after = np.min(np.einsum("dy,kyz->kdz", decision_cost, joint), axis=1).sum(axis=1)
    return np.maximum(bayes_risk(p, decision_cost) - after, 0.0)


ValueOfOthers = Callable[[np.ndarray], np.ndarray]
"""(K,) viewpoint indices ↦ (K,) Σ_j ΔR of the other undecided objects each viewpoint would show."""


class JointNvpPolicy(OcclusionAwareNvpPolicy):
    """μ(x, p; ψ̂, V_others): the occlusion-aware policy's best moves re-ranked by the others' risk reduction.

    The others' value is asked for the ``candidates`` best moves of i's own policy only (by its
    Q-values; a cap on the step's time, docs/planning.md): a move farther down would need more
    than the gap to the best in risk reduction of the others. On a tie i's own choice is kept.

    Args:
        problem, policy, model_of: as :class:`OcclusionAwareNvpPolicy`.
        candidates: how many of i's best moves are scored for the others.

    Attributes:
        others: (X,) Σ_j ΔR at the viewpoints scored at the last step (NaN elsewhere; None: not scored).
        last_own: the occlusion-aware policy's own action at the last step (for reports and tests).
    """

    name = "nvp-joint"

    def __init__(
        self, problem: ActiveDetectionPomdp, policy: AlphaPolicy, model_of: ObservationModelOf, candidates: int = 8
    ) -> None:
        super().__init__(problem, policy, model_of)
        if candidates < 1:
            raise InputError(f"the joint policy scores at least one candidate move, got candidates={candidates}")
        self.candidates = candidates
        self.value_at: ValueOfOthers | None = None
        self.others: np.ndarray | None = None
        self.last_own: Action | None = None

    def set_others(self, value_at: ValueOfOthers | None) -> None:
        """How to price viewpoints for the other undecided objects (None: count nothing)."""
        self.value_at = value_at

    def act(self, x: int, belief: np.ndarray, visited: Collection[int], mask: np.ndarray | None) -> Action:
        own = super().act(x, belief, visited, mask)
        self.last_own, self.others = own, None
        if own.kind == "decide" or self.value_at is None:
            return own
        assert self.last_q is not None
        q = self.last_q[: self.problem.n_viewpoints]
        moves = np.flatnonzero(np.isfinite(q))
        best = moves[np.argsort(-q[moves], kind="stable")][: self.candidates]  # best[0] is i's own choice
        value = np.asarray(self.value_at(best), dtype=float)
        if value.shape != best.shape or not np.all(np.isfinite(value)):
            raise InputError(f"the others' values must be ({len(best)},) finite, got {value.shape}")
        self.others = np.full(len(q), np.nan)
        self.others[best] = value
        return Action("move", int(best[np.argmax(q[best] + value)]))

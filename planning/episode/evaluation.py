"""One object under evaluation: its belief p^i, where it was measured from, and the policy step.

This is the per-object part of Algorithm 1 that every episode shares (the table episode, the
single-object protocol and the model-sampled simulator): fold a measurement into the belief
(:meth:`ObjectEvaluation.incorporate`), ask the policy for x_{t+1} ← μ̂(v^i, p^i) with the
episode's rules around it (:meth:`ObjectEvaluation.next_action`), and keep the object's costs
(measurements, great-circle movement) and unreachable viewpoints.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nvp.errors import InputError
from planning.model.belief import update_checked
from planning.model.hypotheses import best_decision
from planning.policies.base import Action, Policy


@dataclass
class ObjectEvaluation:
    """What an episode knows about one object i.

    Attributes:
        oid: the object's id (the occupancy grid's, or 0 for a single object).
        belief: (M,) float64 p^i over the hypotheses.
        mask: (X,) bool viewpoints not yet found unreachable for this object (None: all, never masked).
        policy: μ̂ for this object (set when the object is assigned).
        viewpoint: v^i, the viewpoint of the last measurement (None before the first).
        target: the viewpoint the sensor was last sent to for this object (None if never).
        visited: the viewpoints measured, each once, in order of first visit.
        path: the viewpoint of every measurement, in order.
        beliefs: (M,) copies of the belief after each measurement.
        measurements: measurements folded into the belief (each costs g₀).
        movement: Σ distance of the policy's moves for this object (great-circle on the unit sphere).
        unreachable: viewpoints the rig could not reach, in order.
        decided: the hypothesis decided (None while undecided).
        forced: why the decision was not the policy's ("" when it was).
        pose: (4, 4) the refined pose after a decision of interest (table episodes).
        refine_info: how the refinement went.
        estimate: the final estimate's hypothesis — the decided class at the orientation bin of the
            refined pose (the paper: "the final decision includes both a class and a continuous pose
            estimate"); None unless the refinement converged (then the decision is the estimate).
    """

    oid: int
    belief: np.ndarray
    mask: np.ndarray | None
    policy: Policy | None = None
    viewpoint: int | None = None
    target: int | None = None
    visited: list[int] = field(default_factory=list)
    path: list[int] = field(default_factory=list)
    beliefs: list[np.ndarray] = field(default_factory=list)
    measurements: int = 0
    movement: float = 0.0
    unreachable: list[int] = field(default_factory=list)
    decided: int | None = None
    forced: str = ""
    pose: np.ndarray | None = None
    refine_info: dict[str, Any] = field(default_factory=dict)
    estimate: int | None = None

    def incorporate(self, viewpoint: int, likelihood: np.ndarray) -> bool:
        """p^i ← T(p^i, v, z, ψ) for a measurement from viewpoint ``viewpoint``.

        Args:
            viewpoint: v, the planning viewpoint the measurement was taken from.
            likelihood: (M,) h_z(v, c, r, ψ) of the observation (z, ψ) for every hypothesis.

        Returns:
            False when the observation carried no usable evidence (the belief is unchanged).
        """
        self.belief, informative = update_checked(self.belief, likelihood)
        self.viewpoint = viewpoint
        self.measurements += 1
        if viewpoint not in self.visited:
            self.visited.append(viewpoint)
        self.path.append(viewpoint)
        self.beliefs.append(self.belief.copy())
        return informative

    def next_action(
        self, decision_cost: np.ndarray, max_measurements: int, policy: Policy | None = None
    ) -> tuple[Action, str]:
        """x_{t+1} ← μ̂(v^i, p^i), or the decision of least expected cost when the rules force it.

        An object never measured, or measured ``max_measurements`` times, gets the decision of
        least expected λJ_D without asking the policy.

        Args:
            decision_cost: (M, M) λ·J_D (rows: decided, columns: true).
            max_measurements: measurements after which the decision is forced.
            policy: the policy to ask (None: the object's own, :attr:`policy`).

        Returns:
            (the action, why it was forced: "" for the policy's own action).

        Raises:
            InputError: the policy moved to a viewpoint its mask excludes.
        """
        if self.viewpoint is None:  # never measured (e.g. lost from view): decide from the prior
            return Action("decide", best_decision(self.belief, decision_cost)[0]), "no measurement"
        if self.measurements >= max_measurements:
            return Action("decide", best_decision(self.belief, decision_cost)[0]), "measurement limit"
        policy = self.policy if policy is None else policy
        if policy is None:
            raise InputError(f"object {self.oid} has no policy; assign it to the episode first")
        action = policy.act(self.viewpoint, self.belief, set(self.visited), self.mask)
        if action.kind == "move" and self.mask is not None and not self.mask[action.index]:
            raise InputError(f"policy {policy.name} moved to masked viewpoint {action.index}")
        return action, ""

    def mark_unreachable(self, viewpoint: int) -> None:
        """The rig cannot reach ``viewpoint`` for this object: the policy will not be offered it again."""
        if self.mask is None:
            raise InputError("an evaluation without a mask cannot mark viewpoints unreachable")
        self.mask[viewpoint] = False
        self.unreachable.append(int(viewpoint))

    def moved(self, viewpoint: int, distance: float) -> None:
        """The sensor reached ``viewpoint`` for this object, ``distance`` away from v^i."""
        self.movement += float(distance)
        self.target = int(viewpoint)

    def decide(self, hypothesis: int, forced: str = "") -> None:
        """(ĉ^i, r̂^i) ← hypothesis ``hypothesis``."""
        self.decided = int(hypothesis)
        self.forced = forced

"""The four view-selection policies of the paper behind one interface.

Interface (used by the model-sampled evaluator, the episode loop and the ROS node)::

    @dataclass(frozen=True)
    class Action:
        kind: Literal["move", "decide"]
        index: int          # viewpoint index (move) or hypothesis index (decide)

    class Policy(Protocol):
        name: str
        def reset(self, rng: np.random.Generator) -> None: ...
        def act(self, x: int, belief: np.ndarray, visited: Collection[int],
                mask: np.ndarray | None) -> Action: ...

``act`` is called after the measurement at viewpoint ``x`` has been folded into ``belief``
(M,); ``visited`` holds every viewpoint measured so far in this episode (including x);
``mask`` (X,) bool marks the viewpoints the robot can reach now (None: all). A policy never
returns a move to a masked viewpoint; if no allowed move is left it decides.

* :class:`StaticPolicy` — one measurement at the start viewpoint, then the decision of least
  expected cost λJ_D.
* :class:`RandomWalkPolicy` — a random one of the nearest (great-circle) unvisited viewpoints;
  stops when some hypothesis has probability ≥ 0.6 and decides it.
* :class:`GreedyMIPolicy` — argmax over unvisited viewpoints of I(H; Z | x') / g(x, x') (the
  paper's formula, first line); the same stopping rule.
* :class:`NvpPolicy` — the solver's policy μ(x, p) (stopping included). With a mask it
  maximises the lower-bound Q-values over the allowed actions only ("restrict", default: the
  same alpha vectors, no re-solve; their later steps may assume viewpoints that are now
  masked, so the value is optimistic, but every step re-reads the current mask). With
  ``on_mask_change="resolve"`` it re-solves the masked problem (time-limited, cached per mask).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from nvp.errors import InputError
from planning.model.belief import normalize
from planning.model.hypotheses import best_decision, break_decision_tie
from planning.model.pomdp import ActiveDetectionPomdp

STOP_THRESHOLD = 0.6


@dataclass(frozen=True)
class Action:
    """What a policy does next: move to viewpoint ``index`` or decide hypothesis ``index``."""

    kind: Literal["move", "decide"]
    index: int


class Policy(Protocol):
    name: str

    def reset(self, rng: np.random.Generator) -> None: ...

    def act(self, x: int, belief: np.ndarray, visited: Collection[int], mask: np.ndarray | None) -> Action: ...


def choose(q: np.ndarray, n_viewpoints: int) -> Action:
    """The action of greatest Q in (X + M,) ``q`` (moves, then decisions; the first on a tie), except
    that a decision tied with deciding the dummy hypothesis is the dummy one
    (:func:`~planning.model.hypotheses.break_decision_tie`)."""
    a = int(np.argmax(q))
    if a < n_viewpoints:
        return Action("move", a)
    return Action("decide", break_decision_tie(a - n_viewpoints, -np.asarray(q[n_viewpoints:], dtype=float)))


def allowed_viewpoints(problem: ActiveDetectionPomdp, mask: np.ndarray | None) -> np.ndarray:
    if mask is None:
        return np.ones(problem.n_viewpoints, dtype=bool)
    m = np.asarray(mask, dtype=bool)
    if m.shape != (problem.n_viewpoints,):
        raise InputError(f"mask must be ({problem.n_viewpoints},) bool, got shape {m.shape}")
    return m


def unvisited_viewpoints(
    problem: ActiveDetectionPomdp, visited: Collection[int], mask: np.ndarray | None
) -> np.ndarray:
    ok = allowed_viewpoints(problem, mask).copy()
    ok[list(visited)] = False
    return ok


def checked_belief(problem: ActiveDetectionPomdp, belief: np.ndarray) -> np.ndarray:
    """The belief as a checked (M,) distribution (InputError for NaN, negative or mis-sized)."""
    p = normalize(belief)
    if p.shape != (problem.n_hypotheses,):
        raise InputError(f"belief must have {problem.n_hypotheses} entries, got {p.shape[0]}")
    return p


def decide_min_cost(problem: ActiveDetectionPomdp, belief: np.ndarray) -> Action:
    return Action("decide", best_decision(belief, problem.decision_cost)[0])

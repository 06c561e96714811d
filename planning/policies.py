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

from dataclasses import dataclass
from typing import Collection, Literal, Protocol

import numpy as np

from nvp.errors import ConfigError, InputError
from planning.alpha_policy import AlphaPolicy
from planning.belief import normalize
from planning.hypotheses import best_decision
from planning.pomdp import ActiveDetectionPomdp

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


def _allowed(problem: ActiveDetectionPomdp, mask: np.ndarray | None) -> np.ndarray:
    if mask is None:
        return np.ones(problem.n_viewpoints, dtype=bool)
    m = np.asarray(mask, dtype=bool)
    if m.shape != (problem.n_viewpoints,):
        raise InputError(f"mask must be ({problem.n_viewpoints},) bool, got shape {m.shape}")
    return m


def _unvisited(problem: ActiveDetectionPomdp, visited: Collection[int], mask: np.ndarray | None) -> np.ndarray:
    ok = _allowed(problem, mask).copy()
    ok[list(visited)] = False
    return ok


def _belief(problem: ActiveDetectionPomdp, belief: np.ndarray) -> np.ndarray:
    """The belief as a checked (M,) distribution (InputError for NaN, negative or mis-sized)."""
    p = normalize(belief)
    if p.shape != (problem.n_hypotheses,):
        raise InputError(f"belief must have {problem.n_hypotheses} entries, got {p.shape[0]}")
    return p


def _decide_min_cost(problem: ActiveDetectionPomdp, belief: np.ndarray) -> Action:
    return Action("decide", best_decision(belief, problem.decision_cost)[0])


class StaticPolicy:
    """Decide from the first measurement: argmin_d Σ λJ_D(d, ·) p."""

    name = "static"

    def __init__(self, problem: ActiveDetectionPomdp):
        self.problem = problem

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, x, belief, visited, mask) -> Action:
        return _decide_min_cost(self.problem, _belief(self.problem, belief))


class RandomWalkPolicy:
    """Random walk over the nearest unvisited viewpoints with the 0.6 stopping rule.

    Args:
        problem: The active-detection problem (its ``movement`` g_M ranks the viewpoints).
        threshold: Stop when max p ≥ threshold (paper: 0.6) and decide argmax p.
        rel_tolerance: "Closest" = within (1 + rel_tolerance) × the nearest distance.
    """

    name = "random"

    def __init__(self, problem: ActiveDetectionPomdp, threshold: float = STOP_THRESHOLD, rel_tolerance: float = 0.2):
        self.problem, self.threshold, self.rel_tolerance = problem, threshold, rel_tolerance
        self.rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def act(self, x, belief, visited, mask) -> Action:
        p = _belief(self.problem, belief)
        if p.max() >= self.threshold:
            return Action("decide", int(np.argmax(p)))
        cand = np.flatnonzero(_unvisited(self.problem, visited, mask))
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

    def __init__(self, problem: ActiveDetectionPomdp, threshold: float = STOP_THRESHOLD):
        self.problem, self.threshold = problem, threshold

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, x, belief, visited, mask) -> Action:
        p = _belief(self.problem, belief)
        if p.max() >= self.threshold:
            return Action("decide", int(np.argmax(p)))
        ok = _unvisited(self.problem, visited, mask)
        if not ok.any():
            return Action("decide", int(np.argmax(p)))
        score = mutual_information(self.problem.h, p) / self.problem.move_cost[x]
        score[~ok] = -np.inf
        return Action("move", int(np.argmax(score)))


class NvpPolicy:
    """The non-myopic policy μ(x, p) from the solver's lower-bound vectors.

    Args:
        problem: The problem the policy was solved for.
        policy: Its :class:`AlphaPolicy` (from :func:`planning.solver.solve` on ``problem.to_momdp()``).
        on_mask_change: ``"restrict"`` (default) or ``"resolve"`` (see the module doc).
        resolve_time_s: Time limit of a re-solve.
    """

    name = "nvp"

    def __init__(self, problem: ActiveDetectionPomdp, policy: AlphaPolicy, on_mask_change: str = "restrict",
                 resolve_time_s: float = 10.0):
        if on_mask_change not in ("restrict", "resolve"):
            raise ConfigError(f"on_mask_change must be 'restrict' or 'resolve', got {on_mask_change!r}")
        n_act = problem.n_viewpoints + problem.n_hypotheses
        if policy.reward.shape[:2] != (problem.n_viewpoints, n_act):
            raise InputError(f"the policy was solved for {policy.reward.shape[0]} viewpoints and "
                             f"{policy.reward.shape[1]} actions, not this problem's {problem.n_viewpoints} and {n_act}")
        self.problem, self.policy = problem, policy
        self.on_mask_change, self.resolve_time_s = on_mask_change, resolve_time_s
        self._solved: dict[bytes, AlphaPolicy] = {problem.mask.tobytes(): policy}

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def _policy_for(self, mask: np.ndarray) -> AlphaPolicy:
        key = mask.tobytes()
        if key not in self._solved:
            from planning.solver import SolverConfig, solve

            res = solve(self.problem.with_mask(mask).to_momdp(), SolverConfig(time_limit_s=self.resolve_time_s))
            self._solved[key] = res.policy
        return self._solved[key]

    def act(self, x, belief, visited, mask) -> Action:
        nx = self.problem.n_viewpoints
        allowed_x = _allowed(self.problem, mask) & self.problem.mask
        pol = self.policy
        if mask is not None and self.on_mask_change == "resolve" and not np.array_equal(allowed_x, self.problem.mask):
            pol = self._policy_for(allowed_x)
        allowed = np.concatenate([allowed_x, np.ones(self.problem.n_hypotheses, dtype=bool)])
        a = pol.action(int(x), _belief(self.problem, belief), allowed)
        return Action("move", a) if a < nx else Action("decide", a - nx)


def make_policy(name: str, problem: ActiveDetectionPomdp, alpha_policy: AlphaPolicy | None = None, **kwargs) -> Policy:
    """A policy by name: ``static``, ``random``, ``gmi`` or ``nvp`` (which needs ``alpha_policy``)."""
    if name == "static":
        return StaticPolicy(problem)
    if name == "random":
        return RandomWalkPolicy(problem, **kwargs)
    if name == "gmi":
        return GreedyMIPolicy(problem, **kwargs)
    if name == "nvp":
        if alpha_policy is None:
            raise ConfigError("the nvp policy needs the solver's policy (planning.solver.solve(problem.to_momdp()))")
        return NvpPolicy(problem, alpha_policy, **kwargs)
    raise InputError(f"unknown policy {name!r}; known: static, random, gmi, nvp")

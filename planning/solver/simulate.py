"""Simulating an alpha-vector policy in its own MOMDP: the discounted return, with its 95 % interval.

An episode starts where the solver's roots are: x₀ ~ ``initial_x``, y₀ ~ b₀ and the belief b₀.
Each step the policy picks a = μ(x, b) (:meth:`AlphaPolicy.action`, ties to the first action),
the reward R[x, a, y] is collected with weight γᵗ, and unless a ends the episode
(``next_x = −1``) the model moves: y' ~ T_a(y, ·), z ~ O_a(y', ·), x' = next_x[x, a], and the
belief is updated, b'(y') ∝ O_a(y', z) Σ_y b(y) T_a(y, y'). An episode that reaches a state no
action leaves or rewards (Tag's tagged opponent) is over: its return is final. Episodes that never
end are cut at a horizon H with γᴴ·max|R|/(1 − γ) ≤ ``tolerance``, so the cut changes a return by
at most that.

All N episodes run side by side (numpy over the episodes; a sparse T_a when it is mostly zeros),
so thousands of episodes of a few-hundred-state problem take seconds. The mean of the returns
estimates the policy's value V^μ from the root, which is at most the solver's upper bound. It is
at least the lower bound when μ realises the plans behind its vectors; after pruning it need not
(docs/planning.md, Simulation: measured once below the bound on an 870-state Tag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from nvp.errors import ConfigError
from nvp.typing import BoolArray, FloatArray, IntArray
from planning.model.pomdp import TERMINAL, Momdp
from planning.solver.alpha_policy import AlphaPolicy

Z95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal


@dataclass(frozen=True)
class SimulationResult:
    """N simulated episodes (reward convention).

    Attributes:
        returns: (N,) float64 discounted return of each episode.
        steps: (N,) int64 steps each episode took (H for the ones cut at the horizon).
        horizon: H. truncation: the most a cut can change a return, γᴴ·max|R|/(1 − γ).
        seed: The seed the episodes were drawn with.
    """

    returns: FloatArray
    steps: IntArray
    horizon: int
    truncation: float
    seed: int

    @property
    def episodes(self) -> int:
        return len(self.returns)

    @property
    def mean(self) -> float:
        return float(self.returns.mean())

    @property
    def half_width(self) -> float:
        """Half-width of the 95 % interval of the mean (normal approximation; 0 for one episode)."""
        if self.episodes < 2:
            return 0.0
        return float(Z95 * self.returns.std(ddof=1) / math.sqrt(self.episodes))

    def summary(self, sign: float = 1.0) -> dict[str, float | int]:
        """JSON-ready summary; ``sign = -1`` reports costs."""
        return {
            "episodes": self.episodes,
            "mean_return": sign * self.mean,
            "ci95": self.half_width,
            "mean_steps": float(self.steps.mean()),
            "horizon": self.horizon,
            "truncation": self.truncation,
            "seed": self.seed,
        }


def horizon(model: Momdp, tolerance: float) -> tuple[int, float]:
    """H with γᴴ·max|R|/(1 − γ) ≤ tolerance, and that bound."""
    if not tolerance > 0:
        raise ConfigError(f"tolerance must be > 0, got {tolerance}")
    g = model.discount
    lo, hi = model.reward_range()
    scale = max(abs(lo), abs(hi)) / (1.0 - g)
    if scale <= tolerance:
        return 1, g * scale
    h = math.ceil(math.log(tolerance / scale) / math.log(g))
    return h, scale * g**h


def _sample(cdf_rows: FloatArray, u: FloatArray) -> IntArray:
    """Index drawn from each row's distribution, given its (N, K) cumulative sums and (N,) uniforms."""
    k: IntArray = (cdf_rows < (u * cdf_rows[:, -1])[:, None]).sum(axis=1)
    drawn: IntArray = np.minimum(k, cdf_rows.shape[1] - 1)
    return drawn


class _Actions:
    """μ(x, b) for many (x, b) at once, the same choice as :meth:`AlphaPolicy.action`."""

    def __init__(self, policy: AlphaPolicy) -> None:
        self.policy = policy
        order = np.argsort(policy.keys, kind="stable")
        self.vectors = policy.vectors[order]
        keys = policy.keys[order]
        self.n_keys = int(policy.key_of.max()) + 1 if policy.key_of.size else 0
        self.present = np.zeros(max(self.n_keys, 0), bool)
        self.present[keys] = True
        self.starts = np.searchsorted(keys, np.flatnonzero(self.present))

    def __call__(self, xs: IntArray, beliefs: FloatArray) -> IntArray:
        p = self.policy
        q = np.einsum("nay,ny->na", p.reward[xs], beliefs)
        k = p.key_of[xs]  # (N, A)
        if self.n_keys:
            best = np.full((len(xs), self.n_keys), -np.inf)
            if len(self.vectors):
                scores = beliefs @ self.vectors.T  # (N, V), vectors grouped by key
                best[:, self.present] = np.maximum.reduceat(scores, self.starts, axis=1)
            q = q + np.where(k >= 0, np.take_along_axis(best, np.maximum(k, 0), axis=1), 0.0)
        q = np.where(p.available[xs], q, -np.inf)
        if not np.isfinite(q).any(axis=1).all():
            raise ConfigError("the policy has no available action in an observed state it reached")
        chosen: IntArray = q.argmax(axis=1)
        return chosen


def _absorbing(model: Momdp) -> BoolArray:
    """(X, Y) bool: states no available action leaves or rewards (zero reward, x and y stay)."""
    stay = model.available & ((model.next_x == np.arange(model.n_x)[:, None]) | (model.next_x == TERMINAL))
    ok = np.where(model.available[:, :, None], (model.reward == 0) & stay[:, :, None], True)  # (X, A, Y)
    if model.transition is not None:
        fixed = np.diagonal(model.transition, axis1=1, axis2=2) == 1.0  # (A, Y) T_a(y, y) = 1
        ok &= np.where(model.available[:, :, None], fixed[None, :, :] | model.static_actions[None, :, None], True)
    still: BoolArray = np.asarray(ok.all(axis=1), dtype=bool)
    return still


def simulate(
    model: Momdp, policy: AlphaPolicy, episodes: int, seed: int = 0, tolerance: float = 1e-6
) -> SimulationResult:
    """Runs ``episodes`` episodes of ``policy`` in ``model`` from its root (see the module doc).

    Args:
        model: The MOMDP the policy was solved on.
        policy: μ(x, b) from the solver's lower-bound vectors.
        episodes: N ≥ 1.
        seed: Seed of the numpy Generator that draws every state and observation.
        tolerance: The most cutting a never-ending episode at the horizon may change its return.

    Raises:
        ConfigError: N < 1, a tolerance ≤ 0, or a policy of another model's shape.
    """
    if episodes < 1:
        raise ConfigError(f"the number of episodes must be >= 1, got {episodes}")
    if policy.reward.shape != model.reward.shape or policy.available.shape != model.available.shape:
        raise ConfigError(
            f"the policy is for a model of shape {policy.reward.shape} (X, A, Y), not {model.reward.shape}"
        )
    rng = np.random.default_rng(seed)
    h, cut = horizon(model, tolerance)
    act = _Actions(policy)
    n, ny = episodes, model.n_y
    x = rng.choice(model.n_x, size=n, p=model.initial_x)
    y = _sample(np.broadcast_to(np.cumsum(model.initial_belief), (n, ny)), rng.random(n))
    b = np.tile(model.initial_belief, (n, 1))
    trans_cdf = None if model.transition is None else np.cumsum(model.transition, axis=2)
    obs_cdf = np.cumsum(model.observation, axis=2)
    moving: dict[int, FloatArray | sparse.csr_array] = {}
    if model.transition is not None:
        for dynamic in np.flatnonzero(~model.static_actions).tolist():
            t = model.transition[dynamic]
            moving[dynamic] = sparse.csr_array(t) if np.count_nonzero(t) < 0.1 * t.size else t
    returns = np.zeros(n)
    steps = np.full(n, h, dtype=np.int64)
    still = _absorbing(model)
    live = np.arange(n)
    weight = 1.0
    for t in range(h):
        if not len(live):
            break
        xl, yl, bl = x[live], y[live], b[live]
        a = act(xl, bl)
        returns[live] += weight * model.reward[xl, a, yl]
        weight *= model.discount
        nxt = model.next_x[xl, a]
        ended = nxt == TERMINAL
        steps[live[ended]] = t + 1
        go = ~ended
        live, a, xl, yl, bl = live[go], a[go], nxt[go], yl[go], bl[go]
        if trans_cdf is not None:
            dyn = ~model.static_actions[a]
            yl[dyn] = _sample(trans_cdf[a[dyn], yl[dyn]], rng.random(int(dyn.sum())))
            for action in np.unique(a[dyn]).tolist():
                rows = a == action
                bl[rows] = np.asarray(bl[rows] @ moving[action])  # Σ_y b(y) T_a(y, ·)
        z = _sample(obs_cdf[a, yl], rng.random(len(live)))
        bl = bl * model.observation[a, :, z]
        bl /= bl.sum(axis=1, keepdims=True)  # the true y' has O_a(y', z) > 0, so the sum is > 0
        x[live], y[live], b[live] = xl, yl, bl
        done = still[xl, yl]  # nothing more to collect: the return is final
        steps[live[done]] = t + 1
        live = live[~done]
    return SimulationResult(returns, steps, h, cut, seed)

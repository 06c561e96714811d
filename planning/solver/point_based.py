"""A point-based POMDP solver of the SARSOP family, in numpy, for mixed observability.

Algorithm (Kurniawati, Hsu & Lee 2008, with Ong et al.'s mixed observability):

1. Bounds. The lower bound starts from plans known without search — for the active-detection
   problem the "decide now" vectors −λJ_D(d, ·) — and the upper bound from the fast informed
   bound (QMDP when the hidden state is static). See :mod:`planning.solver.lower_bound` and
   :mod:`planning.solver.upper_bound`.
2. Trials. From a root (x₀, b₀) the solver walks down the belief tree choosing the action
   with the best upper bound and the observation with the largest weighted excess gap
   P(z)·(V_U − V_L − εγ^{-t}), and stops when the gap is below εγ^{-t} or the upper bound
   is below both of SARSOP's targets L_t and max(U_t, V_L + εγ^{-t}) (the node cannot help the
   root reach them).
3. Backups. Each visited node is backed up on the way down and again on the way up. A backup
   at (x, b) evaluates every action's successors at once (vectorised over actions and
   observations) and adds one continuation alpha vector per improving key and one sawtooth
   point per observed state that shares those keys — in the active-detection problem a
   single backup improves the bounds at every viewpoint.
   Every second step is a rollout of the current lower-bound policy with sampled observations.
4. Pruning. Continuation vectors not best at any sampled belief where their key can be optimal
   are dropped; so are upper-bound points that newer points cover.
5. Stop when the root gap ≤ ``target_gap`` or at ``time_limit_s``; the bounds over time are
   recorded. The policy μ(x, b) is read from the lower-bound vectors
   (:class:`planning.solver.alpha_policy.AlphaPolicy`).

With several start states (``initial_x`` a distribution) every one is a root; the reported
bounds are the π-weighted sums and each trial starts at the root with the largest weighted gap.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from nvp.typing import BoolArray, FloatArray, IntArray
from planning.model.pomdp import Momdp
from planning.solver.alpha_policy import AlphaPolicy
from planning.solver.config import SolverConfig, SolveResult, TracePoint
from planning.solver.lower_bound import LowerBound
from planning.solver.upper_bound import UpperBound

__all__ = ["Solver", "SolverConfig", "SolveResult", "TracePoint", "solve"]

_KEEP_BELIEFS = 20000  # the most recently backed-up distinct beliefs, where pruning looks


@dataclass
class _Expansion:
    """Everything one backup computed at a node (x, b)."""

    q_lower: FloatArray  # (A,)
    q_upper: FloatArray  # (A,)
    acts: IntArray  # (n,) non-terminal actions evaluated
    prob: FloatArray  # (n, Z) P(z | b, a)
    vl: FloatArray  # (n, Z) P(z)·V_L(successor)
    vu: FloatArray  # (n, Z) P(z)·V_U(successor)
    succ: FloatArray  # (n, Z, u) normalised successor beliefs on the hidden states ``cols``
    cols: IntArray | None  # the successors' hidden states (None: all of them)
    lower: float
    upper: float
    n_y: int  # Y

    def successor(self, i: int, z: int) -> FloatArray:
        """The normalised successor belief of action acts[i] and observation z, (Y,)."""
        whole: FloatArray = self.succ[i, z]
        if self.cols is None:
            return whole
        b = np.zeros(self.n_y)
        b[self.cols] = whole
        return b


# A backup works on the successors' support only when it is at most this fraction of the hidden states.
_SPARSE_FRACTION = 1.0 / 3.0


class Solver:
    """Point-based solver state for one model; call :meth:`solve` (resumable)."""

    def __init__(self, model: Momdp, config: SolverConfig = SolverConfig()) -> None:
        self.model = model
        self.config = config
        self.gamma = model.discount
        self.lower = LowerBound(model)
        self.upper = UpperBound(model)
        self.roots = np.flatnonzero(model.initial_x > 0)
        self.b0 = model.initial_belief
        self._beliefs: dict[bytes, FloatArray] = {}
        self._last_prune = self.lower.n_vectors
        self._last_upper_prune = 64
        self.backups = 0
        self.trials = 0
        self._rng = np.random.default_rng(config.seed)
        self._fraction: dict[int, float] = {}
        keys = [set(model.key_of[x][model.key_of[x] >= 0].tolist()) for x in range(model.n_x)]
        self._group = [
            np.array([x2 for x2 in range(model.n_x) if keys[x2] <= keys[x]], dtype=np.int64) for x in range(model.n_x)
        ]
        self._best_lower = -np.inf
        self._best_upper = np.inf
        # Hidden transitions with few non-zeros as CSR (T_a and its transpose): a sparse belief's
        # prediction and a new vector's expectation then cost the non-zeros, not Y².
        self._t_sparse: dict[int, tuple[sparse.csr_array, sparse.csr_array]] = {}
        if model.transition is not None:
            for a in np.flatnonzero(~model.static_actions).tolist():
                t = model.transition[a]
                if np.count_nonzero(t) <= 0.1 * t.size:
                    self._t_sparse[a] = (sparse.csr_array(t), sparse.csr_array(t.T))
        self._dead: dict[int, FloatArray] = {}  # key → (Z, Y) search-free vectors at each observation's profile

    # -- model helpers ----------------------------------------------------------------------
    def _predict(self, a: int, b: FloatArray) -> FloatArray:
        """Σ_y b(y) T_a(y, ·), (Y,)."""
        if a in self._t_sparse:
            pred: FloatArray = self._t_sparse[a][1] @ b
            return pred
        return self.model.predict(a, b)

    def _adjoint(self, a: int, v: FloatArray) -> FloatArray:
        """Σ_{y'} T_a(y, y') v(y'), (Y,)."""
        if a in self._t_sparse:
            after: FloatArray = self._t_sparse[a][0] @ v
            return after
        return _adjoint(self.model, a, v)

    def _dead_alphas(self, x: int, acts: IntArray) -> FloatArray:
        """(n·Z, Y): per action and observation, the best search-free vector of the successor state at
        the observation's own profile O_a(·, z) (for observations the belief cannot produce)."""
        m = self.model
        out = []
        for a in acts.tolist():
            key = int(m.key_of[x, a])
            if key not in self._dead:
                prof = m.observation[a].T  # (Z, Y)
                prof = prof / np.maximum(prof.sum(axis=1, keepdims=True), 1e-300)
                xn = np.full(m.n_z, int(m.next_x[x, a]))
                self._dead[key] = self.lower.cheap_alpha(xn, prof)
            out.append(self._dead[key])
        return np.concatenate(out)

    # -- node evaluation ------------------------------------------------------------------
    def expand(self, x: int, b: FloatArray) -> _Expansion:
        """Backs up node (x, b): computes Q bounds of every action and updates both bounds.

        When the successors of b are supported on few hidden states (``_SPARSE_FRACTION``), every
        belief-side product runs on that support only (SARSOP's sparse beliefs); the new vectors
        are whole.
        """
        m, g = self.model, self.gamma
        avail = m.available[x]
        term = np.flatnonzero(avail & (m.next_x[x] < 0))
        acts = np.flatnonzero(avail & (m.next_x[x] >= 0))
        supp = np.flatnonzero(b > 0)
        bcols: IntArray | None = supp if len(supp) <= _SPARSE_FRACTION * m.n_y else None
        bs = b if bcols is None else b[bcols]
        rb = (m.reward[x] if bcols is None else m.reward[x][:, bcols]) @ bs  # (A,)
        ql = np.full(m.n_a, -np.inf)
        qu = np.full(m.n_a, -np.inf)
        ql[term] = qu[term] = rb[term]
        n, nz, ny = len(acts), m.n_z, m.n_y
        prob: FloatArray  # (n, Z), and (n, Z) vl, vu, (n, Z, u) succ once reshaped
        vl: FloatArray
        vu: FloatArray
        succ: FloatArray
        cols: IntArray | None = None
        if n:
            pred = np.stack([self._predict(int(a), b) for a in acts])  # (n, Y)
            reach = np.flatnonzero(pred.any(axis=0))
            cols = reach if len(reach) <= _SPARSE_FRACTION * ny else None
            if cols is None:
                obs = m.observation[acts]  # (n, Y, Z)
            else:
                pred = pred[:, cols]
                obs = m.observation[acts[:, None], cols[None, :]]  # (n, u, Z)
            nu = pred.shape[1]
            joint = pred[:, :, None] * obs  # (n, u, Z)
            prob = joint.sum(axis=1)  # (n, Z)
            bu = joint.transpose(0, 2, 1).reshape(n * nz, nu)
            xs = np.repeat(m.next_x[x, acts], nz)
            p = prob.reshape(-1)
            live = p > 1e-300
            full = live & ~self._cheap(prob).reshape(-1)
            succ = np.where(live[:, None], bu / np.where(live, p, 1.0)[:, None], 0.0)
            if cols is None:
                choose = bu.copy()  # zero-probability successors: pick vectors at the observation's own profile
                if not live.all():
                    prof = obs.transpose(0, 2, 1).reshape(n * nz, ny)
                    choose[~live] = prof[~live] / np.maximum(prof[~live].sum(axis=1, keepdims=True), 1e-300)
                alphas = self.lower.cheap_alpha(xs, choose)  # search-free plans (decide now, …)
            else:
                alphas = self._dead_alphas(x, acts)  # (n·Z, Y), a copy
                if live.any():
                    alphas[live] = self.lower.cheap_alpha(xs[live], succ[live], cols)
            vu = np.zeros(n * nz)
            if live.any():
                vu[live] = self.upper.fib(xs[live], succ[live], cols)
            # Where FIB equals a search-free plan's value both bounds are exact: nothing to search.
            known = np.einsum("sy,sy->s", succ, alphas if cols is None else alphas[:, cols])
            full &= vu > known + 1e-12 * (1.0 + np.abs(known))
            if full.any():
                alphas[full] = self.lower.argmax_alpha(xs[full], succ[full], cols)[1]
                vu[full] = self.upper.values(xs[full], succ[full], cols=cols)
            vu *= p
            vl = np.einsum("sy,sy->s", bu, alphas if cols is None else alphas[:, cols])
            # New continuation vectors c_a(y) = γ Σ_{y'} T_a(y,y') Σ_z O_a(y',z) α_z(y').
            w = np.einsum("ayz,azy->ay", m.observation[acts], alphas.reshape(n, nz, ny))
            cvec = np.stack([self._adjoint(int(a), w[i]) for i, a in enumerate(acts)]) * g
            ql[acts] = rb[acts] + (cvec @ b if bcols is None else cvec[:, bcols] @ bs)
            uc = g * vu.reshape(n, nz).sum(axis=1)  # upper continuation values at b
            qu[acts] = rb[acts] + uc
            self._update_lower(x, bs, bcols, acts, cvec, ql)
            here = self._update_upper(x, b, bs, bcols, acts, uc)
            vl, vu = vl.reshape(n, nz), vu.reshape(n, nz)
            succ = succ.reshape(n, nz, nu)
        else:
            prob = vl = vu = np.zeros((0, nz))
            succ = np.zeros((0, nz, ny))
            here = float(self.upper.values(np.array([x]), bs[None], cols=bcols)[0])
        self.backups += 1
        lower = float(ql.max())
        upper = min(float(qu.max()), here)
        key = b.tobytes()
        self._beliefs.pop(key, None)  # kept in order of last use
        self._beliefs[key] = b
        if len(self._beliefs) > _KEEP_BELIEFS:
            del self._beliefs[next(iter(self._beliefs))]
        return _Expansion(ql, qu, acts, prob, vl, vu, succ, cols, lower, max(upper, lower), ny)

    def _cheap(self, prob: FloatArray) -> BoolArray:
        """(n, Z) bool: per action, the least likely observations with total mass ≤ cheap_mass."""
        if self.config.cheap_mass <= 0:
            return np.zeros(prob.shape, dtype=bool)
        order = np.argsort(prob, axis=1)
        csum = np.cumsum(np.take_along_axis(prob, order, axis=1), axis=1)
        cheap = np.zeros(prob.shape, dtype=bool)
        np.put_along_axis(cheap, order, csum <= self.config.cheap_mass, axis=1)
        return cheap

    def _update_lower(
        self, x: int, bs: FloatArray, bcols: IntArray | None, acts: IntArray, cvec: FloatArray, ql: FloatArray
    ) -> None:
        m = self.model
        keys = m.key_of[x, acts]
        current = self.lower.continuation(bs[None], cols=bcols)[0]  # (K,)
        gain = (cvec if bcols is None else cvec[:, bcols]) @ bs - current[keys]
        tol = 1e-9 * (1.0 + np.abs(current[keys]))
        idx: Iterable[int]
        if self.config.broadcast == "best":
            best = int(np.argmax(ql))
            idx = [i for i, a in enumerate(acts) if a == best]
        else:
            idx = range(len(acts))
        for i in idx:
            if gain[i] > tol[i]:
                self.lower.add(int(keys[i]), cvec[i])

    def _update_upper(
        self, x: int, b: FloatArray, bs: FloatArray, bcols: IntArray | None, acts: IntArray, uc: FloatArray
    ) -> float:
        """Adds the backed-up point at b for every state sharing x's keys; returns V_U(x, b) before.

        ``bs`` is b on the hidden states ``bcols`` (None: b itself)."""
        m = self.model
        uc_key = np.full(m.n_keys, np.nan)
        uc_key[m.key_of[x, acts]] = uc
        group = self._group[x]
        keys = m.key_of[group]  # (G, A)
        rew = m.reward[group] if bcols is None else m.reward[group][:, :, bcols]
        q = rew @ bs + np.where(keys >= 0, uc_key[np.maximum(keys, 0)], 0.0)
        cand = np.where(m.available[group], q, -np.inf).max(axis=1)  # nan where a key was not computed
        current = self.upper.values(group, np.broadcast_to(bs, (len(group), len(bs))), cols=bcols)
        better = np.isfinite(cand) & (cand < current - 1e-9 * (1.0 + np.abs(cand)))
        if better.any():
            values = np.full(m.n_x, np.nan)
            values[group[better]] = cand[better]
            self.upper.add(b, values)
        mine = np.flatnonzero(group == x)
        if mine.size:
            return float(current[mine[0]])
        return float(self.upper.values(np.array([x]), bs[None], cols=bcols)[0])

    # -- root values ----------------------------------------------------------------------
    def root_bounds(self) -> tuple[FloatArray, FloatArray]:
        """(X,) lower and upper bounds at (x, b₀) for the start states (nan elsewhere)."""
        lo = np.full(self.model.n_x, np.nan)
        up = np.full(self.model.n_x, np.nan)
        bs = np.broadcast_to(self.b0, (len(self.roots), len(self.b0)))
        lo[self.roots] = self.lower.values(self.roots, bs)
        up[self.roots] = self.upper.values(self.roots, bs)
        return lo, np.maximum(up, lo)

    def bounds(self) -> tuple[float, float]:
        lo, up = self.root_bounds()
        w = self.model.initial_x[self.roots]
        lower = float(w @ lo[self.roots])
        upper = float(w @ up[self.roots])
        self._best_lower = max(self._best_lower, lower)
        self._best_upper = min(self._best_upper, upper)
        return self._best_lower, max(self._best_upper, self._best_lower)

    # -- trials ---------------------------------------------------------------------------
    def trial(self) -> None:
        """One search step: a SARSOP trial, or (every ``rollout_every``-th) a lower-bound rollout."""
        cfg = self.config
        if cfg.rollout_every and self.trials % cfg.rollout_every == cfg.rollout_every - 1:
            self._rollout()
        else:
            self._sarsop_trial()
        self.trials += 1
        if self.lower.n_vectors > cfg.prune_growth * max(self._last_prune, 64):
            self.prune()
        if self.upper._n > 2 * self._last_upper_prune:
            self.upper.prune()
            self._last_upper_prune = max(64, self.upper._n)

    def _pick_root(self) -> tuple[int, float, float]:
        lo, up = self.root_bounds()
        w = self.model.initial_x
        x = int(self.roots[np.argmax(w[self.roots] * (up[self.roots] - lo[self.roots]))])
        return x, float(lo[x]), float(up[x])

    def _sarsop_trial(self) -> None:
        """SARSOP sampling from the root with the largest weighted gap, then backups on the way up."""
        cfg, g = self.config, self.gamma
        x, lo, up = self._pick_root()
        frac = self._fraction.get(x, cfg.trial_gap_fraction)
        eps = max(cfg.target_gap, frac * (up - lo))
        b = self.b0
        target_l, target_u = lo, lo + eps
        path: list[tuple[int, FloatArray]] = []
        for t in range(cfg.max_depth):
            e = self.expand(x, b)
            scale = eps * g ** (-t)
            # HSVI's gap rule, or SARSOP's: nothing to gain for the root's targets here (the upper
            # bound stands in for SARSOP's value prediction).
            if (
                e.upper - e.lower <= scale
                or not len(e.acts)
                or (e.upper <= target_l and e.upper <= max(target_u, e.lower + scale))
            ):
                break
            a = int(np.argmax(np.where(e.q_upper >= e.q_upper.max() - 1e-12, e.q_lower, -np.inf)))
            hits = np.flatnonzero(e.acts == a)
            if hits.size == 0:  # best by the upper bound is a terminal action
                break
            i = int(hits[0])
            excess = e.vu[i] - e.vl[i] - e.prob[i] * eps * g ** (-(t + 1))
            z = int(np.argmax(excess))
            if excess[z] <= 0 or e.prob[i, z] <= 0:
                break
            path.append((x, b))
            rb = float(self.model.reward[x, a] @ b)
            l2 = max(target_l, e.lower)
            u2 = max(target_u, e.lower + scale)
            pz = e.prob[i, z]
            target_l = ((l2 - rb) / g - (e.vl[i].sum() - e.vl[i, z])) / pz
            target_u = ((u2 - rb) / g - (e.vu[i].sum() - e.vu[i, z])) / pz
            x, b = int(self.model.next_x[x, a]), e.successor(i, z)
        # A trial that could not leave the root aims lower next time; a deep one relaxes again.
        root = path[0][0] if path else x
        self._fraction[root] = frac * 0.5 if not path else min(cfg.trial_gap_fraction, frac * 1.5)
        for xb in reversed(path):
            self.expand(*xb)

    def _rollout(self) -> None:
        """Follows the current lower-bound policy from a root with sampled observations, then backs
        the visited beliefs up in reverse (the beliefs the policy actually reaches improve first)."""
        cfg = self.config
        x = int(self._rng.choice(self.roots, p=self.model.initial_x[self.roots]))
        b = self.b0
        lo, up = self.root_bounds()
        eps = max(cfg.target_gap, self._fraction.get(x, cfg.trial_gap_fraction) * (up[x] - lo[x]))
        path: list[tuple[int, FloatArray]] = []
        for t in range(cfg.max_depth):
            e = self.expand(x, b)
            if e.upper - e.lower <= eps * self.gamma ** (-t):
                break
            a = int(np.argmax(e.q_lower))
            hits = np.flatnonzero(e.acts == a)
            if hits.size == 0:
                break
            i = int(hits[0])
            pz = e.prob[i] / e.prob[i].sum()
            z = int(self._rng.choice(len(pz), p=pz))
            path.append((x, b))
            x, b = int(self.model.next_x[x, a]), e.successor(i, z)
        for xb in reversed(path):
            self.expand(*xb)

    def prune(self) -> None:
        """Drops lower-bound vectors not needed at any sampled belief where their key can be optimal."""
        beliefs = np.vstack([self.b0[None], *(b[None] for b in self._beliefs.values())])
        self.lower.prune(beliefs, self.lower.relevant_keys(beliefs))
        self._last_prune = self.lower.n_vectors

    def solve(
        self, time_limit_s: float | None = None, progress: Callable[[TracePoint], object] | None = None
    ) -> SolveResult:
        """Runs trials until the target gap, the time limit or ``max_trials``."""
        cfg = self.config
        limit = cfg.time_limit_s if time_limit_s is None else time_limit_s
        t0 = time.perf_counter()
        trace: list[TracePoint] = []
        lower, upper = self.bounds()
        trace.append(TracePoint(0.0, lower, upper, self.lower.n_vectors, self.backups))
        reason = "time_limit"
        last = 0.0
        try:
            while True:
                if upper - lower <= cfg.target_gap:
                    reason = "target_gap"
                    break
                if cfg.max_trials is not None and self.trials >= cfg.max_trials:
                    reason = "max_trials"
                    break
                if time.perf_counter() - t0 >= limit:
                    break
                self.trial()
                lower, upper = self.bounds()
                now = time.perf_counter() - t0
                if now - last >= cfg.trace_every_s:
                    trace.append(TracePoint(now, lower, upper, self.lower.n_vectors, self.backups))
                    last = now
                    if progress is not None:
                        progress(trace[-1])
        except KeyboardInterrupt:  # keep what is solved so far
            reason = "interrupted"
            lower, upper = self.bounds()
        self.prune()
        elapsed = time.perf_counter() - t0
        trace.append(TracePoint(elapsed, lower, upper, self.lower.n_vectors, self.backups))
        lo, up = self.root_bounds()
        vecs, keys = self.lower.vectors()
        policy = AlphaPolicy.from_model(self.model, vecs.copy(), keys.copy())
        return SolveResult(
            policy,
            lower,
            upper,
            elapsed,
            len(vecs),
            tuple(trace),
            reason,
            self.trials,
            self.backups,
            self.upper.n_points,
            lo,
            up,
        )


def _adjoint(model: Momdp, a: int, v: FloatArray) -> FloatArray:
    if model.transition is None or model.static_actions[a]:
        return v
    after: FloatArray = model.transition[a] @ v
    return after


def solve(
    model: Momdp, config: SolverConfig = SolverConfig(), progress: Callable[[TracePoint], object] | None = None
) -> SolveResult:
    """Solves a :class:`Momdp` (see the module doc). ``progress(TracePoint)`` is called as it goes."""
    return Solver(model, config).solve(progress=progress)

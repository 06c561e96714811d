"""Value-function bounds for the point-based solver (reward convention, maximised).

Both bounds exploit the factoring of a :class:`~planning.pomdp.Momdp` by *continuation
keys*: a key k = (a, x') is an action together with the observed state it leads to. The
value of "take a in x, then act well" is R[x, a]·b + C_k(b), where the continuation

    C_k(b) = γ Σ_z P(z | b, a) V(x', τ(b, a, z))

does not depend on x. In the active-detection problem every viewpoint shares the same 42
keys (a move's key is its destination), so one backup improves the bounds at *every*
viewpoint at once.

* :class:`LowerBound` — per key a set of continuation alpha vectors c (each the value of a
  conditional plan that starts with action a), so V_L(x, b) = max over actions of
  R[x, a]·b + max_c c·b, and terminal actions (decisions) contribute R[x, a]·b exactly:
  the "decide now" vectors are the starting lower bound. Pruning keeps, per key, the
  vectors that are best at some sampled belief.
* :class:`UpperBound` — per observed state the fast informed bound (FIB; equal to QMDP when
  the hidden state is static) and a sawtooth interpolation over belief points.
"""

from __future__ import annotations

import numpy as np

from planning.pomdp import TERMINAL, Momdp

_CHUNK = 4_000_000  # elements per temporary (beliefs × points × Y) block


class LowerBound:
    """Continuation alpha vectors per key; V_L(x, b) = max_a R[x,a]·b + max_{c ∈ Γ_k(x,a)} c·b."""

    def __init__(self, model: Momdp):
        self.model = model
        self.gamma = model.discount
        k = model.n_keys
        self._sets: list[np.ndarray] = [np.empty((0, model.n_y)) for _ in range(k)]
        self._dirty = True
        self._flat = np.empty((0, model.n_y))
        self._starts = np.zeros(max(k, 1), dtype=np.int64)
        init = self._initial_vectors()
        for key in range(k):
            a, xn = int(model.key_action[key]), int(model.key_next[key])
            # "take a, then follow a known plan of x' whatever is observed": c = γ T_a α.
            vecs = self.gamma * np.array([_adjoint(model, a, v) for v in init[xn]])
            self._sets[key] = _prune_pointwise(vecs)

    # -- construction -------------------------------------------------------------------
    def _initial_vectors(self) -> list[np.ndarray]:
        """Per observed state, alpha vectors of plans known without search.

        Terminal actions (exact: R[x, a]), "repeat a forever" for self-loop actions
        ((I − γT_a)⁻¹ R[x, a]), and as a fallback the constant min-reward plan.
        """
        m = self.model
        rmin, _ = m.reward_range()
        floor = (min(rmin, 0.0) if m.terminal.any() else rmin) / (1.0 - self.gamma)
        out = []
        for x in range(m.n_x):
            vecs = [m.reward[x, a] for a in np.flatnonzero(m.terminal[x])]
            for a in np.flatnonzero(m.available[x] & (m.next_x[x] == x)):
                if m.transition is None or m.static_actions[a]:
                    vecs.append(m.reward[x, a] / (1.0 - self.gamma))
                else:
                    vecs.append(np.linalg.solve(np.eye(m.n_y) - self.gamma * m.transition[a], m.reward[x, a]))
            if not vecs:
                vecs.append(np.full(m.n_y, floor))
            out.append(np.array(vecs))
        return out

    # -- storage ------------------------------------------------------------------------
    def _flatten(self) -> None:
        if self._dirty:
            sizes = np.array([len(s) for s in self._sets], dtype=np.int64)
            self._starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]) if len(sizes) else np.zeros(1, np.int64)
            self._flat = np.concatenate(self._sets) if self._sets else np.empty((0, self.model.n_y))
            self._dirty = False

    @property
    def n_vectors(self) -> int:
        return int(sum(len(s) for s in self._sets))

    def vectors(self) -> tuple[np.ndarray, np.ndarray]:
        """All continuation vectors (N, Y) and their keys (N,)."""
        self._flatten()
        keys = np.repeat(np.arange(len(self._sets)), [len(s) for s in self._sets])
        return self._flat, keys

    def add(self, key: int, vector: np.ndarray) -> None:
        self._sets[key] = np.vstack([self._sets[key], vector[None, :]])
        self._dirty = True

    # -- evaluation -----------------------------------------------------------------------
    def continuation(self, beliefs: np.ndarray) -> np.ndarray:
        """max_{c ∈ Γ_k} c·b for every belief and key: (N, K) (beliefs may be unnormalised)."""
        self._flatten()
        if not len(self._sets):
            return np.zeros((len(beliefs), 0))
        scores = beliefs @ self._flat.T
        return np.maximum.reduceat(scores, self._starts, axis=1)

    def best_vector(self, key: int, beliefs: np.ndarray) -> np.ndarray:
        """The maximising continuation vector of key k at each belief: (N, Y)."""
        s = self._sets[key]
        return s[np.argmax(beliefs @ s.T, axis=1)]

    def action_values(self, xs: np.ndarray, beliefs: np.ndarray, cont: np.ndarray | None = None) -> np.ndarray:
        """Q_L(x, b, a) for beliefs at observed states xs: (N, A), −inf where not available."""
        m = self.model
        xs = np.asarray(xs, dtype=np.int64)
        cont = self.continuation(beliefs) if cont is None else cont
        q = np.einsum("ny,nay->na", beliefs, m.reward[xs])
        keys = m.key_of[xs]
        q += np.where(keys >= 0, np.take_along_axis(cont, np.maximum(keys, 0), axis=1), 0.0) if cont.shape[1] else 0.0
        q[~m.available[xs]] = -np.inf
        return q

    def values(self, xs: np.ndarray, beliefs: np.ndarray) -> np.ndarray:
        """V_L at beliefs (N, Y) (unnormalised allowed: the value scales) at observed states xs (N,)."""
        return self.action_values(xs, beliefs).max(axis=1)

    def argmax_alpha(self, xs: np.ndarray, beliefs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The best alpha vector of Γ_x at each belief (values and (N, Y) vectors)."""
        m = self.model
        cont = self.continuation(beliefs)
        q = self.action_values(xs, beliefs, cont)
        best = np.argmax(q, axis=1)
        alphas = m.reward[xs, best].copy()
        keys = m.key_of[xs, best]
        for k in np.unique(keys[keys >= 0]):
            sel = np.flatnonzero(keys == k)
            alphas[sel] += self.best_vector(int(k), beliefs[sel])
        return q[np.arange(len(best)), best], alphas

    # -- pruning --------------------------------------------------------------------------
    def prune(self, beliefs: np.ndarray) -> int:
        """Keeps, per key, the vectors that are best at one of ``beliefs`` (N, Y); returns how many went."""
        if len(beliefs) == 0:
            return 0
        removed = 0
        for k, s in enumerate(self._sets):
            if len(s) <= 1:
                continue
            keep = np.zeros(len(s), dtype=bool)
            step = max(1, _CHUNK // len(s))
            for lo in range(0, len(beliefs), step):
                keep[np.argmax(beliefs[lo:lo + step] @ s.T, axis=1)] = True
            removed += int((~keep).sum())
            self._sets[k] = s[keep]
        self._dirty = True
        return removed


def _adjoint(model: Momdp, a: int, v: np.ndarray) -> np.ndarray:
    """Σ_{y'} T_a(y, y') v(y'): the expectation of v after the hidden transition, (Y,)."""
    if model.transition is None or model.static_actions[a]:
        return np.array(v, dtype=float)
    return model.transition[a] @ v


def _prune_pointwise(vecs: np.ndarray) -> np.ndarray:
    """Drops vectors that another one dominates (≤ everywhere)."""
    keep = []
    for i, v in enumerate(vecs):
        dominated = any(np.all(vecs[j] >= v) and (np.any(vecs[j] > v) or j < i) for j in range(len(vecs)) if j != i)
        if not dominated:
            keep.append(i)
    return vecs[keep]


class UpperBound:
    """Per observed state: FIB vectors and a sawtooth over belief points with corner values."""

    def __init__(self, model: Momdp, fib_tol: float = 1e-7, fib_max_iter: int = 20000):
        self.model = model
        self.gamma = model.discount
        self.q_fib = fast_informed_bound(model, fib_tol, fib_max_iter)  # (X, A, Y)
        q = np.where(model.available[:, :, None], self.q_fib, -np.inf)
        self.corners = q.max(axis=1)  # (X, Y)
        self._fib = [q[x][model.available[x]] for x in range(model.n_x)]
        ny = model.n_y
        self._points = [np.empty((0, ny)) for _ in range(model.n_x)]
        self._vals = [np.empty(0) for _ in range(model.n_x)]
        self._inv = [np.empty((0, ny)) for _ in range(model.n_x)]
        self._pen = [np.empty((0, ny)) for _ in range(model.n_x)]
        self._gain = [np.empty(0) for _ in range(model.n_x)]  # v_i − corners·p_i (≤ 0)

    @property
    def n_points(self) -> int:
        return int(sum(len(v) for v in self._vals))

    def values(self, x: int, beliefs: np.ndarray) -> np.ndarray:
        """V_U(x, b) for normalised beliefs (N, Y) at one observed state: (N,)."""
        b = np.atleast_2d(beliefs)
        base = b @ self.corners[x]
        fib = (b @ self._fib[x].T).max(axis=1)
        out = np.minimum(base, fib)
        n_p = len(self._vals[x])
        if n_p:
            step = max(1, _CHUNK // max(1, len(b) * self.model.n_y))
            for lo in range(0, n_p, step):
                inv, pen = self._inv[x][lo:lo + step], self._pen[x][lo:lo + step]
                ratio = (b[:, None, :] * inv[None] + pen[None]).min(axis=2)  # φ_i(b)
                val = base[:, None] + ratio * self._gain[x][None, lo:lo + step]
                out = np.minimum(out, val.min(axis=1))
        return out

    def add(self, x: int, belief: np.ndarray, value: float) -> None:
        """Adds the point (b, V_U(x, b) = value); a corner belief updates the corner instead."""
        b = np.asarray(belief, dtype=float)
        top = int(np.argmax(b))
        if b[top] >= 1.0 - 1e-12:
            self.corners[x, top] = min(self.corners[x, top], value)
            return
        gain = value - b @ self.corners[x]
        if gain >= 0:
            return
        pos = b > 0
        self._points[x] = np.vstack([self._points[x], b[None]])
        self._vals[x] = np.append(self._vals[x], value)
        self._inv[x] = np.vstack([self._inv[x], np.where(pos, 1.0 / np.where(pos, b, 1.0), 0.0)[None]])
        self._pen[x] = np.vstack([self._pen[x], np.where(pos, 0.0, np.inf)[None]])
        self._gain[x] = np.append(self._gain[x], gain)

    def refresh_gains(self) -> None:
        """Recomputes v_i − corners·p_i after corner updates."""
        for x in range(self.model.n_x):
            if len(self._vals[x]):
                self._gain[x] = np.minimum(self._vals[x] - self._points[x] @ self.corners[x], 0.0)


def fast_informed_bound(model: Momdp, tol: float = 1e-7, max_iter: int = 20000) -> np.ndarray:
    """The fast informed bound Q_FIB(x, a, y) (Hauskrecht 2000), (X, A, Y) float64.

    Q(x,a,y) = R[x,a,y] + γ Σ_z max_{a'} Σ_{y'} T_a(y,y') O_a(y',z) Q(x',a',y') for moves, R for
    terminal actions. For a static hidden state it is QMDP: R + γ max_{a'} Q(x', a', y).
    Iterated from a valid upper bound, so even an early stop stays an upper bound.
    """
    m = model
    g = m.discount
    _, rmax = m.reward_range()
    vmax = max(rmax, 0.0) / (1.0 - g) if m.terminal.any() else rmax / (1.0 - g)
    nonterm = m.available & (m.next_x >= 0)
    q = np.where(nonterm[:, :, None], vmax, m.reward)
    nxt = np.maximum(m.next_x, 0)
    dynamic = [a for a in range(m.n_a) if m.transition is not None and not m.static_actions[a]]
    mats = {a: m.transition[a][:, :, None] * m.observation[a][None, :, :] for a in dynamic}  # (Y, Y', Z)
    scale = max(1.0, abs(vmax), float(np.abs(m.reward[m.available]).max()))
    for _ in range(max_iter):
        qa = np.where(m.available[:, :, None], q, -np.inf)
        v = qa.max(axis=1)  # (X, Y)
        new = m.reward + g * v[nxt]  # static actions
        for a in dynamic:
            for x in np.flatnonzero(nonterm[:, a]):
                qn = qa[nxt[x, a]][m.available[nxt[x, a]]]  # (A', Y')
                inner = np.einsum("ijz,bj->izb", mats[a], qn)  # (Y, Z, A')
                new[x, a] = m.reward[x, a] + g * inner.max(axis=2).sum(axis=1)
        new = np.where(nonterm[:, :, None], new, m.reward)
        new = np.minimum(new, q)  # monotone from above
        delta = float(np.abs(new - q)[m.available].max())
        q = new
        if delta <= tol * scale:
            break
    return q


__all__ = ["LowerBound", "UpperBound", "fast_informed_bound", "TERMINAL"]

"""The lower bound of the point-based solver: continuation alpha vectors (reward convention).

The bounds exploit the factoring of a :class:`~planning.model.pomdp.Momdp` by *continuation
keys*: a key k = (a, x') is an action together with the observed state it leads to. The
value of "take a in x, then act well" is R[x, a]·b + C_k(b), where the continuation

    C_k(b) = γ Σ_z P(z | b, a) V(x', τ(b, a, z))

does not depend on x. In the active-detection problem every viewpoint shares the same 42
keys (a move's key is its destination), so one backup improves the bounds at *every*
viewpoint at once.

V_L(x, b) = max over actions of R[x, a]·b + max_{c ∈ Γ_k} c·b, each c the value of a
conditional plan that starts with action a; terminal actions (decisions) contribute
R[x, a]·b exactly, so the "decide now" vectors are the starting lower bound. Pruning keeps,
per key, the vectors that are best at some sampled belief.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import numpy.typing as npt

from nvp.typing import BoolArray, Float32Array, FloatArray, IntArray
from planning.model.pomdp import Momdp
from planning.solver.vector_choice import VectorChoice

_CHUNK = 4_000_000  # elements per temporary block
_CHOICE_MAX_Y = 64  # up to this many hidden states the vector choice goes by group bounds (VectorChoice)


class LowerBound:
    """Continuation alpha vectors per key; V_L(x, b) = max_a R[x,a]·b + max_{c ∈ Γ_k(x,a)} c·b."""

    def __init__(self, model: Momdp):
        self.model = model
        self.gamma = model.discount
        k = model.n_keys
        self._sets: list[FloatArray] = [np.empty((0, model.n_y)) for _ in range(k)]
        self._dirty = True
        self._flat: FloatArray = np.empty((0, model.n_y))
        self._flat32: Float32Array  # float32 copies, made with _flat by _flatten
        self._sets32: list[Float32Array]
        self._starts: IntArray = np.zeros(max(k, 1), dtype=np.int64)
        init = self._initial_vectors()
        self.init_vectors = init
        same = all(v.shape == init[0].shape and np.array_equal(v, init[0]) for v in init)
        self._init_shared: FloatArray | None = init[0] if same else None
        uniform = bool(np.all(model.key_of == model.key_of[:1]) and np.all(model.available == model.available[:1]))
        self._shared_keys: IntArray | None = model.key_of[0].copy() if uniform else None
        self._shared_avail: BoolArray | None = model.available[0].copy() if uniform else None
        for key in range(k):
            a, xn = int(model.key_action[key]), int(model.key_next[key])
            # "take a, then follow a known plan of x' whatever is observed": c = γ T_a α.
            vecs = self.gamma * np.array([_adjoint(model, a, v) for v in init[xn]])
            self._sets[key] = _prune_pointwise(vecs)
        # Every vector's id, in order of insertion (a key's earlier vector has the smaller id).
        sizes = [len(s) for s in self._sets]
        self._next_id = int(sum(sizes))
        self._ids: list[IntArray] = list(np.split(np.arange(self._next_id, dtype=np.int64), np.cumsum(sizes)[:-1]))
        self._choice: VectorChoice | None = None
        if model.n_y <= _CHOICE_MAX_Y:
            self._choice = VectorChoice(model.n_y, model.key_action)
            self._choice.reset(self._sets, self._ids)

    # -- construction -------------------------------------------------------------------
    def _initial_vectors(self) -> list[FloatArray]:
        """Per observed state, alpha vectors of plans known without search.

        Terminal actions (exact: R[x, a]), "repeat a forever" for self-loop actions
        ((I − γT_a)⁻¹ R[x, a]), and as a fallback the constant min-reward plan.
        """
        m = self.model
        rmin, _ = m.reward_range()
        floor = (min(rmin, 0.0) if m.terminal.any() else rmin) / (1.0 - self.gamma)
        out: list[FloatArray] = []
        for x in range(m.n_x):
            vecs: list[FloatArray] = [m.reward[x, a] for a in np.flatnonzero(m.terminal[x])]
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
            self._flat32 = self._flat.astype(np.float32)
            self._sets32 = [s.astype(np.float32) for s in self._sets]
            self._dirty = False

    @property
    def n_vectors(self) -> int:
        return int(sum(len(s) for s in self._sets))

    def vectors(self) -> tuple[FloatArray, IntArray]:
        """All continuation vectors (N, Y) and their keys (N,)."""
        self._flatten()
        keys: IntArray = np.repeat(np.arange(len(self._sets)), [len(s) for s in self._sets])
        return self._flat, keys

    def add(self, key: int, vector: FloatArray) -> None:
        self._sets[key] = np.vstack([self._sets[key], vector[None, :]])
        self._ids[key] = np.append(self._ids[key], self._next_id)
        if self._choice is not None:
            self._choice.add(key, self._sets[key][-1], self._next_id)
        self._next_id += 1
        self._dirty = True

    # -- evaluation -----------------------------------------------------------------------
    def continuation(self, beliefs: FloatArray, exact: bool = True, cols: IntArray | None = None) -> FloatArray:
        """max_{c ∈ Γ_k} c·b for every belief and key: (N, K) (beliefs may be unnormalised).

        ``exact=False`` computes in float32 — for choosing vectors only (values are recomputed
        exactly from the chosen vectors, so a near-tie resolved wrongly only loosens the bound).
        ``cols``: the beliefs are given on these hidden states only, (N, len(cols)), zero elsewhere.
        """
        self._flatten()
        if not len(self._sets):
            return np.zeros((len(beliefs), 0))
        best: FloatArray
        if exact:
            flat = self._flat if cols is None else self._flat[:, cols]
            best = np.maximum.reduceat(beliefs @ flat.T, self._starts, axis=1)
            return best
        flat32 = self._flat32 if cols is None else self._flat32[:, cols]
        scores = beliefs.astype(np.float32) @ flat32.T
        best = np.maximum.reduceat(scores, self._starts, axis=1).astype(np.float64)
        return best

    def best_vector(self, key: int, beliefs: FloatArray, cols: IntArray | None = None) -> FloatArray:
        """The maximising continuation vector of key k at each belief: (N, Y) (chosen in float32)."""
        self._flatten()
        vecs32 = self._sets32[key] if cols is None else self._sets32[key][:, cols]
        best: FloatArray = self._sets[key][np.argmax(beliefs.astype(np.float32) @ vecs32.T, axis=1)]
        return best

    def action_values(
        self, xs: npt.ArrayLike, beliefs: FloatArray, cont: FloatArray | None = None, cols: IntArray | None = None
    ) -> FloatArray:
        """Q_L(x, b, a) for beliefs at observed states xs: (N, A), −inf where not available."""
        m = self.model
        xs = np.asarray(xs, dtype=np.int64)
        cont = self.continuation(beliefs, cols=cols) if cont is None else cont
        q = np.empty((len(beliefs), m.n_a))
        for x, sel in _groups(xs):
            q[sel] = beliefs[sel] @ (m.reward[x].T if cols is None else m.reward[x][:, cols].T)
        if not cont.shape[1]:
            pass
        elif self._shared_keys is not None:  # every observed state has the same keys and actions
            cols = np.flatnonzero(self._shared_keys >= 0)
            q[:, cols] += cont[:, self._shared_keys[cols]]
        else:
            keys = m.key_of[xs]
            q += np.where(keys >= 0, np.take_along_axis(cont, np.maximum(keys, 0), axis=1), 0.0)
        if self._shared_avail is not None:
            q[:, ~self._shared_avail] = -np.inf
        else:
            q[~m.available[xs]] = -np.inf
        return q

    def values(self, xs: npt.ArrayLike, beliefs: FloatArray, cols: IntArray | None = None) -> FloatArray:
        """V_L at beliefs (N, Y) (unnormalised allowed: the value scales) at observed states xs (N,).

        ``cols``: the beliefs are given on these hidden states only, (N, len(cols)), zero elsewhere.
        """
        v: FloatArray = self.action_values(xs, beliefs, cols=cols).max(axis=1)
        return v

    def argmax_alpha(
        self, xs: IntArray, beliefs: FloatArray, cols: IntArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """The best alpha vector of Γ_x at each belief: (values, (N, Y) exact vectors).

        Up to ``_CHOICE_MAX_Y`` hidden states the choice is exact (:class:`VectorChoice`, float64,
        ties to the lowest action and the key's earliest vector) and so are the values; above, the
        vectors are chosen in float32 (a near-tie may go either way) and the values are approximate.
        ``cols``: the beliefs are given on these hidden states only (zero elsewhere); the vectors
        returned are whole, (N, Y).
        """
        m = self.model
        if self._choice is not None and len(beliefs) and beliefs.min() >= 0:
            whole = beliefs
            if cols is not None:  # few hidden states: the whole beliefs cost little, and give the same choice
                whole = np.zeros((len(beliefs), m.n_y))
                whole[:, cols] = beliefs
            return self._choose(np.asarray(xs, dtype=np.int64), whole)
        cont = self.continuation(beliefs, exact=False, cols=cols)
        q = self.action_values(xs, beliefs, cont, cols=cols)
        best = np.argmax(q, axis=1)
        alphas = m.reward[xs, best].copy()
        keys = m.key_of[xs, best]
        for k in np.unique(keys[keys >= 0]):
            sel = np.flatnonzero(keys == k)
            alphas[sel] += self.best_vector(int(k), beliefs[sel], cols)
        return q[np.arange(len(best)), best], alphas

    def _choose(self, xs: IntArray, beliefs: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`argmax_alpha` by :class:`VectorChoice`: the exact best action and vector (float64)."""
        m = self.model
        assert self._choice is not None  # the caller checked
        r = np.empty((len(beliefs), m.n_a))
        for x, sel in _groups(xs):
            r[sel] = beliefs[sel] @ m.reward[x].T
        ka = m.key_action
        mine = (m.key_of[xs][:, ka] == np.arange(len(ka))) & m.available[xs][:, ka]  # (N, K)
        offsets = np.where(mine, r[:, ka], -np.inf)
        keyless = m.available[xs] & (m.key_of[xs] < 0)
        r0 = np.where(keyless, r, -np.inf)
        a0 = np.argmax(r0, axis=1)
        q0 = r0[np.arange(len(r0)), a0]
        value, act, cont = self._choice.choose(beliefs, offsets, q0, a0, xs.tobytes())
        alphas: FloatArray = m.reward[xs, act] + cont
        return value, alphas

    def cheap_alpha(self, xs: IntArray, beliefs: FloatArray, cols: IntArray | None = None) -> FloatArray:
        """The best of the initial (search-free) vectors of each x at each belief: (N, Y).

        ``cols``: the beliefs are given on these hidden states only (zero elsewhere).
        """
        if self._init_shared is not None:
            vecs = self._init_shared
            best: FloatArray = vecs[np.argmax(beliefs @ (vecs.T if cols is None else vecs[:, cols].T), axis=1)]
            return best
        out = np.empty((len(beliefs), self.model.n_y))
        for x, sel in _groups(xs):
            vecs = self.init_vectors[int(x)]
            out[sel] = vecs[np.argmax(beliefs[sel] @ (vecs.T if cols is None else vecs[:, cols].T), axis=1)]
        return out

    # -- pruning --------------------------------------------------------------------------
    def relevant_keys(self, beliefs: FloatArray, margin: float = 1e-3) -> BoolArray:
        """(N, K) bool: keys whose action is (nearly) best at the belief in *some* observed state.

        A key k = (a, x') can only matter at belief b if, for some observed state x with an action
        of that key, R[x, a]·b + C_k(b) is within ``margin``·(1 + |V_L(x, b)|) of V_L(x, b).
        """
        m = self.model
        cont = self.continuation(beliefs)  # (N, K)
        out = np.zeros(cont.shape, dtype=bool)
        for x in range(m.n_x):
            q = self.action_values(np.full(len(beliefs), x), beliefs, cont)  # (N, A)
            best = q.max(axis=1, keepdims=True)
            near = q >= best - margin * (1.0 + np.abs(best))
            keys = m.key_of[x]
            for a in np.flatnonzero(keys >= 0):
                out[:, keys[a]] |= near[:, a]
        return out

    def prune(self, beliefs: FloatArray, relevant: BoolArray | None = None) -> int:
        """Keeps, per key, the vectors that are best at one of ``beliefs`` (N, Y) — only counting the
        beliefs where the key is relevant (``relevant`` (N, K) bool, default all). Returns how many went.

        Keys no belief needs keep their single best vector at the first belief.
        """
        if len(beliefs) == 0:
            return 0
        removed = 0
        for k, s in enumerate(self._sets):
            if len(s) <= 1:
                continue
            rows = np.flatnonzero(relevant[:, k]) if relevant is not None else np.arange(len(beliefs))
            if rows.size == 0:
                rows = np.array([0])
            keep = np.zeros(len(s), dtype=bool)
            step = max(1, _CHUNK // len(s))
            for lo in range(0, len(rows), step):
                keep[np.argmax(beliefs[rows[lo : lo + step]] @ s.T, axis=1)] = True
            removed += int((~keep).sum())
            self._sets[k] = s[keep]
            self._ids[k] = self._ids[k][keep]
        self._dirty = True
        if self._choice is not None:
            self._choice.reset(self._sets, self._ids)
        return removed


def _groups(xs: IntArray) -> Iterator[tuple[int, slice | IntArray]]:
    """(value, indices) for each distinct value of xs, in order of first appearance of runs."""
    xs = np.asarray(xs)
    if len(xs) and np.all(xs == xs[0]):
        yield int(xs[0]), slice(None)
        return
    order = np.argsort(xs, kind="stable")
    vals, starts = np.unique(xs[order], return_index=True)
    ends = np.append(starts[1:], len(xs))
    for v, a, b in zip(vals, starts, ends):
        yield int(v), order[a:b]


def _adjoint(model: Momdp, a: int, v: FloatArray) -> FloatArray:
    """Σ_{y'} T_a(y, y') v(y'): the expectation of v after the hidden transition, (Y,)."""
    if model.transition is None or model.static_actions[a]:
        return np.array(v, dtype=float)
    after: FloatArray = model.transition[a] @ v
    return after


def _prune_pointwise(vecs: FloatArray) -> FloatArray:
    """Drops vectors that another one dominates (≤ everywhere)."""
    keep = []
    for i, v in enumerate(vecs):
        dominated = any(np.all(vecs[j] >= v) and (np.any(vecs[j] > v) or j < i) for j in range(len(vecs)) if j != i)
        if not dominated:
            keep.append(i)
    return vecs[keep]

"""The lower bound's vector choice at many beliefs: the best action and alpha vector, exactly, by bounds.

A backup needs, at every successor belief b' of (x, b), the best of
Q_L(x', b', a) = R[x', a]·b' + max_{c ∈ Γ_k(x', a)} c·b' over the actions and the vector that attains
it — the argmax of α·b' over every vector of the lower bound. Scoring every vector at every
successor is most of a backup's work when the hidden state is small (the active-detection problem:
7 hypotheses, tens of thousands of vectors, a few thousand successors per backup).

Here the vectors of each key are grouped by their two largest components (which hypotheses the
plan is best and second best for); the componentwise maximum u_g of a group bounds every member,
c·b ≤ u_g·b for b ≥ 0. Per belief the group with the best bound is scored first, then only the
groups whose bound can still beat the best value found are scored (branch and bound). The
result is the exact maximiser in float64 (ties to the lowest action, then to the earliest vector
of the key, as ``argmax`` over the actions and over a key's vectors in order would give).

A belief set seen before (a node backed up again) starts from its earlier answer and scores only
the vectors added since: vectors are only appended between two prunes. The grouped index is
remade once more than ``_TAIL`` vectors were added after it; until then those are scored one by one.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from numba import njit

from nvp.typing import FloatArray, IntArray

_MEMO = 128  # belief sets whose answers are remembered between backups
_TOL = 1e-9  # relative slack of the bound test (far above the bounds' rounding)
_BLOCK = 16  # vectors per block of a group (each block has its own bound)
_TAIL = 512  # vectors added since the grouped index was made that are scored one by one before it is remade


class VectorChoice:
    """Exact argmax over actions and continuation vectors at many beliefs (see the module doc).

    Args:
        n_y: Hidden states Y. key_action: (K,) int64 the action of each key.
    """

    def __init__(self, n_y: int, key_action: IntArray) -> None:
        self.n_y = n_y
        self.key_action = np.asarray(key_action, dtype=np.int64)
        self._vecs = np.empty((0, n_y))  # every vector, in order of insertion since the last reset
        self._keys = np.empty(0, dtype=np.int64)
        self._ids = np.empty(0, dtype=np.int64)  # a key's earlier vector has the smaller id
        self._n = 0
        self._indexed = -1  # how many vectors the grouped index covers (-1: none)
        self._memo: OrderedDict[bytes, tuple[int, FloatArray, IntArray, IntArray, FloatArray]] = OrderedDict()
        # the grouped index: vectors sorted by group, group ranges, bounds and keys
        self._g_vecs = np.empty((0, n_y))
        self._g_ids = np.empty(0, dtype=np.int64)
        self._g_start = np.empty(0, dtype=np.int64)
        self._g_end = np.empty(0, dtype=np.int64)
        self._g_bound = np.empty((0, n_y))
        self._g_bound_t = np.empty((n_y, 0))
        self._g_key = np.empty(0, dtype=np.int64)
        self._k_start = np.zeros(len(self.key_action), dtype=np.int64)  # key k's groups: k_start[k]:k_end[k]
        self._k_end = np.zeros(len(self.key_action), dtype=np.int64)
        self._gb_start = np.empty(0, dtype=np.int64)  # group g's blocks: gb_start[g]:gb_end[g]
        self._gb_end = np.empty(0, dtype=np.int64)
        self._b_start = np.empty(0, dtype=np.int64)  # block j's vectors: b_start[j]:b_end[j]
        self._b_end = np.empty(0, dtype=np.int64)
        self._b_bound = np.empty((0, n_y))

    def reset(self, sets: list[FloatArray], ids: list[IntArray]) -> None:
        """Replaces every vector: ``sets[k]`` (n_k, Y) the vectors of key k with their ``ids[k]``."""
        self._vecs = np.concatenate(sets) if sets else np.empty((0, self.n_y))
        self._keys = np.repeat(np.arange(len(sets), dtype=np.int64), [len(s) for s in sets])
        self._ids = np.concatenate(ids).astype(np.int64) if ids else np.empty(0, dtype=np.int64)
        self._n = len(self._vecs)
        self._indexed = -1
        self._memo.clear()

    def add(self, key: int, vector: FloatArray, vid: int) -> None:
        """Appends one vector of ``key`` with id ``vid`` (larger than every id of that key)."""
        if self._n == len(self._vecs):
            cap = max(64, 2 * self._n)
            self._vecs = np.concatenate([self._vecs[: self._n], np.empty((cap - self._n, self.n_y))])
            self._keys = np.concatenate([self._keys[: self._n], np.empty(cap - self._n, dtype=np.int64)])
            self._ids = np.concatenate([self._ids[: self._n], np.empty(cap - self._n, dtype=np.int64)])
        self._vecs[self._n] = vector
        self._keys[self._n] = key
        self._ids[self._n] = vid
        self._n += 1

    def _index(self) -> None:
        """Groups the vectors by (key, largest component, second largest component)."""
        if self._indexed == self._n:
            return
        n, ny = self._n, self.n_y
        vecs, keys = self._vecs[:n], self._keys[:n]
        if n == 0:
            self._g_key = np.empty(0, dtype=np.int64)
            self._k_start[:] = self._k_end[:] = 0
            self._indexed = 0
            return
        if ny >= 2:
            top = np.argpartition(-vecs, 1, axis=1)[:, :2]
            first = np.where(
                np.take_along_axis(vecs, top[:, :1], 1)[:, 0] >= np.take_along_axis(vecs, top[:, 1:], 1)[:, 0],
                top[:, 0],
                top[:, 1],
            )
            second = np.where(first == top[:, 0], top[:, 1], top[:, 0])
            label = (keys * ny + first) * ny + second
            lead = np.take_along_axis(vecs, first[:, None], 1)[:, 0]
            order = np.lexsort((-lead, label))  # by group, then by the value at its first component
        else:
            label = keys.copy()
            order = np.argsort(label, kind="stable")
        sorted_label = label[order]
        starts = np.flatnonzero(np.concatenate([[True], sorted_label[1:] != sorted_label[:-1]]))
        ends = np.append(starts[1:], n)
        self._g_vecs = np.ascontiguousarray(vecs[order])
        self._g_ids = self._ids[:n][order]
        self._g_start = starts.astype(np.int64)
        self._g_end = ends.astype(np.int64)
        self._g_bound = np.maximum.reduceat(self._g_vecs, starts, axis=0)
        self._g_bound_t = np.ascontiguousarray(self._g_bound.T)  # (Y, G), for the kernel's inner loop
        self._g_key = keys[order][starts]
        # blocks of at most _BLOCK consecutive vectors of a group, with their own bounds
        pos = np.arange(n) - np.repeat(starts, ends - starts)
        blocks = np.flatnonzero(pos % _BLOCK == 0)
        self._b_start = blocks.astype(np.int64)
        self._b_end = np.append(blocks[1:], n).astype(np.int64)
        self._b_bound = np.ascontiguousarray(np.maximum.reduceat(self._g_vecs, blocks, axis=0))
        self._gb_start = np.searchsorted(blocks, starts).astype(np.int64)
        self._gb_end = np.searchsorted(blocks, ends).astype(np.int64)
        n_k = len(self.key_action)
        self._k_start = np.searchsorted(self._g_key, np.arange(n_k), side="left").astype(np.int64)
        self._k_end = np.searchsorted(self._g_key, np.arange(n_k), side="right").astype(np.int64)
        self._indexed = n

    def choose(
        self, beliefs: FloatArray, offsets: FloatArray, q0: FloatArray, a0: IntArray, tag: bytes
    ) -> tuple[FloatArray, IntArray, FloatArray]:
        """The best action and continuation vector at each belief.

        Args:
            beliefs: (N, Y) non-negative beliefs.
            offsets: (N, K) R[x, a_k]·b for the action a_k of key k where k is that action's key at
                the belief's observed state x, −inf where it is not.
            q0: (N,) the best value of the actions without a key (terminal ones), −inf if none.
            a0: (N,) their action (any value where q0 is −inf).
            tag: Identifies ``offsets`` given the beliefs (e.g. the observed states' bytes): with the
                beliefs, the key under which the answer is remembered.

        Returns:
            (N,) the best value, (N,) its action, (N, Y) its continuation vector (zero for a keyless
            action).
        """
        b = np.ascontiguousarray(beliefs, dtype=np.float64)
        off = np.ascontiguousarray(offsets, dtype=np.float64)
        memo_key = b.tobytes() + b"|" + tag
        hit = self._memo.pop(memo_key, None)
        if hit is not None:
            seen, bq, ba, bid, bvec = hit
            bq, ba, bid, bvec = bq.copy(), ba.copy(), bid.copy(), bvec.copy()
            if seen < self._n:
                _scan_new(
                    b, off, self._vecs[seen : self._n], self._keys[seen : self._n], self._ids[seen : self._n],
                    self.key_action, bq, ba, bid, bvec,
                )  # fmt: skip
        else:
            if self._indexed < 0 or self._n - self._indexed > _TAIL:
                self._index()
            bq = np.array(q0, dtype=np.float64)
            ba = np.array(a0, dtype=np.int64)
            bid = np.full(len(b), -1, dtype=np.int64)
            bvec = np.zeros((len(b), self.n_y))
            if len(self._g_key):
                _branch_and_bound(
                    b, off, self._g_bound_t, self._g_vecs, self._g_ids, self._g_start, self._g_end,
                    self._k_start, self._k_end, self._gb_start, self._gb_end, self._b_start, self._b_end,
                    self._b_bound, self.key_action, bq, ba, bid, bvec,
                )  # fmt: skip
            lo, hi = self._indexed, self._n  # added since the index was made: every one scored
            if hi > lo:
                _scan_new(
                    b, off, self._vecs[lo:hi], self._keys[lo:hi], self._ids[lo:hi], self.key_action, bq, ba, bid, bvec
                )
        self._memo[memo_key] = (self._n, bq, ba, bid, bvec)
        if len(self._memo) > _MEMO:
            self._memo.popitem(last=False)
        return bq.copy(), ba.copy(), bvec.copy()


@njit(cache=True, inline="always")
def _better(q: float, a: int, vid: int, bq: float, ba: int, bid: int) -> bool:
    """Is (q, a, vid) preferred to the incumbent: a larger value, then the lower action, then the earlier vector."""
    if q > bq:
        return True
    if q < bq:
        return False
    return a < ba or (a == ba and 0 <= vid < bid)


@njit(cache=True, fastmath={"nnan", "reassoc", "nsz"})
def _range_max(row, start, end):  # type: ignore[no-untyped-def]
    """max(row[start:end]) (−inf if empty): a pure reduction, vectorised (no NaN here)."""
    m = -np.inf
    for g in range(start, end):
        m = max(m, row[g])
    return m


@njit(cache=True, inline="always")
def _scan(bi, o, vecs, ids, start, end, a, best, buf):  # type: ignore[no-untyped-def]
    """Scores vectors start:end at belief bi (value o + c·b, action a); ``best`` = [q, action, id, row]
    of the incumbent, updated in place. The scores go to ``buf`` first: independent dot products
    overlap in the CPU, a compare after each would wait for it."""
    ny = len(bi)
    for j in range(start, end):
        s = 0.0
        for y in range(ny):
            s += bi[y] * vecs[j, y]
        buf[j - start] = o + s
    for j in range(start, end):
        q = buf[j - start]
        if q >= best[0] and _better(q, a, ids[j], best[0], int(best[1]), int(best[2])):
            best[0], best[1], best[2], best[3] = q, a, ids[j], j


@njit(cache=True)
def _branch_and_bound(  # type: ignore[no-untyped-def]
    b, off, g_bound_t, vecs, ids, g_start, g_end, k_start, k_end, gb_start, gb_end, b_start, b_end, b_bound,
    key_action, bq, ba, bid, bvec,
):  # fmt: skip
    """Per belief i: the group with the best bound first, then every key, group and block whose bound
    off + u·b can still reach the best value found (the groups of key k are k_start[k]:k_end[k], the
    blocks of group g gb_start[g]:gb_end[g], block j's vectors b_start[j]:b_end[j])."""
    n_k = len(k_start)
    ny, n_g = g_bound_t.shape
    key_top = np.empty(n_k)
    best = np.empty(4)
    buf = np.empty(max(1, int((g_end - g_start).max())) if len(g_start) else 1)
    row = np.empty(n_g)  # u_g·b_i of every group (no BLAS call: its threads cost more than they give here)
    for i in range(len(b)):
        bi = b[i]
        for g in range(n_g):
            row[g] = bi[0] * g_bound_t[0, g]
        for y in range(1, ny):
            for g in range(n_g):
                row[g] += bi[y] * g_bound_t[y, g]
        top, top_k = -np.inf, -1
        for k in range(n_k):
            o = off[i, k]
            key_top[k] = -np.inf if o == -np.inf else _range_max(row, k_start[k], k_end[k])
            if o + key_top[k] > top:
                top, top_k = o + key_top[k], k
        if top_k < 0:
            continue
        top_g = k_start[top_k]
        for g in range(k_start[top_k], k_end[top_k]):
            if row[g] == key_top[top_k]:
                top_g = g
                break
        best[0], best[1], best[2], best[3] = bq[i], ba[i], bid[i], -1
        _scan(bi, off[i, top_k], vecs, ids, g_start[top_g], g_end[top_g], key_action[top_k], best, buf)
        for k in range(n_k):
            o = off[i, k]
            if o == -np.inf:
                continue
            need = best[0] - _TOL * (1.0 + abs(best[0])) - o  # a group of key k can matter if u_g·b ≥ need
            if key_top[k] < need:
                continue
            for g in range(k_start[k], k_end[k]):
                if row[g] < need or g == top_g:
                    continue
                if gb_end[g] - gb_start[g] == 1:  # one block: its bound is the group's
                    _scan(bi, o, vecs, ids, g_start[g], g_end[g], key_action[k], best, buf)
                    need = best[0] - _TOL * (1.0 + abs(best[0])) - o
                    continue
                for blk in range(gb_start[g], gb_end[g]):
                    bound = 0.0
                    for y in range(ny):
                        bound += bi[y] * b_bound[blk, y]
                    if bound >= need:
                        _scan(bi, o, vecs, ids, b_start[blk], b_end[blk], key_action[k], best, buf)
                        need = best[0] - _TOL * (1.0 + abs(best[0])) - o
        if best[3] >= 0:
            j = int(best[3])
            bq[i], ba[i], bid[i] = best[0], int(best[1]), int(best[2])
            bvec[i] = vecs[j]


@njit(cache=True)
def _scan_new(b, off, vecs, keys, ids, key_action, bq, ba, bid, bvec):  # type: ignore[no-untyped-def]
    """Scores every one of ``vecs`` (keys, ids) at every belief against the incumbents, in place."""
    n, ny = b.shape
    buf = np.empty(len(vecs))
    for i in range(n):
        for j in range(len(vecs)):  # independent dot products first (they overlap in the CPU)
            s = 0.0
            for y in range(ny):
                s += b[i, y] * vecs[j, y]
            buf[j] = off[i, keys[j]] + s
        best_j = -1
        for j in range(len(vecs)):
            q = buf[j]
            a = key_action[keys[j]]
            if q >= bq[i] and q != -np.inf and _better(q, a, ids[j], bq[i], ba[i], bid[i]):
                bq[i], ba[i], bid[i] = q, a, ids[j]
                best_j = j
        if best_j >= 0:
            bvec[i] = vecs[best_j]

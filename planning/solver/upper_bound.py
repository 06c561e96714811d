"""The upper bound of the point-based solver: FIB and a sawtooth over belief points.

Per observed state x (reward convention):

* the fast informed bound FIB_x(b) = max_a Q_FIB(x, a)·b (Hauskrecht 2000; for a static
  hidden state it is QMDP — in the active-detection problem "decide now, or pay one move
  and then know everything");
* a sawtooth over points (b_i, v_i(x)) with v_i(x) ≥ V(x, b_i). Writing b = φ b_i + (1−φ) r
  with φ = φ_i(b) = min_{y: b_i(y)>0} b(y)/b_i(y), convexity gives

      V(x, b) ≤ φ v_i(x) + (1−φ) U(x, r),

  and the residual bound U(x, r) is taken as the better of the corner interpolation (HSVI2's
  sawtooth) and FIB itself (tighter when the corners are far too optimistic, as here).

The points are shared by all observed states: a backup adds its belief once with one value per
observed state it improved, so φ is computed once for every state. FIB vectors proportional to
the all-ones vector (moves, whose reward does not depend on the hidden state) are kept as one
constant per state; the others are shared rows with a membership mask.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy import sparse

from nvp.typing import BoolArray, Float32Array, FloatArray, IntArray
from planning.model.pomdp import Momdp

_CHUNK = 3_000_000  # elements per temporary block
_SMALL = 20_000  # beliefs × points × Y below which every point is evaluated exactly
_BIG = 1e300  # finite stand-in for "no value" (0·_BIG = 0, never NaN)
_F32_MAX = float(np.finfo(np.float32).max)  # largest finite float32
_SHRINK = 1.0 - 1e-6  # float32 ratios shrunk by more than their rounding: every φ used is ≤ the exact one


class UpperBound:
    """V_U(x, b) = min(FIB_x(b), corner interpolation, sawtooth points)."""

    def __init__(self, model: Momdp, fib_tol: float = 1e-7, fib_max_iter: int = 20000) -> None:
        self.model = model
        self.q_fib = fast_informed_bound(model, fib_tol, fib_max_iter)  # (X, A, Y)
        q = np.where(model.available[:, :, None], self.q_fib, -np.inf)
        self.corners: FloatArray = q.max(axis=1)  # (X, Y)
        self._const, self._rows, self._member = _split_fib(q, model.available)
        ny, nx = model.n_y, model.n_x
        self._n = 0
        cap = 64
        self._points: FloatArray = np.empty((cap, ny))
        self._vals: FloatArray = np.empty((cap, nx))
        self._gains: FloatArray = np.empty((cap, nx))
        self._qrows: FloatArray = np.empty((cap, len(self._rows)))  # rows·b_i
        self._inv32: Float32Array = np.empty((ny, cap), dtype=np.float32)  # 1/b_i(y), +inf where b_i(y) = 0
        self._nnz: IntArray = np.zeros(cap, dtype=np.int64)  # |supp b_i|
        # The points' supports and inverses as lists (one entry per point) and, made when needed,
        # concatenated (CSR): φ over sparse points costs their non-zeros, not Y per point.
        self._sp_idx: list[IntArray] = []
        self._sp_inv: list[Float32Array] = []
        self._cat: tuple[IntArray, Float32Array, IntArray] | None = None

    @property
    def n_points(self) -> int:
        """Number of (belief, observed state) pairs in the sawtooth."""
        return int((self._gains[: self._n] < 0).sum())

    def fib(self, xs: npt.ArrayLike, beliefs: FloatArray, cols: IntArray | None = None) -> FloatArray:
        """FIB_x(b) at normalised beliefs (N, Y): (N,).

        ``cols``: the beliefs are given on these hidden states only, (N, len(cols)), zero elsewhere.
        """
        b = np.atleast_2d(beliefs)
        xs = np.broadcast_to(np.asarray(xs, dtype=np.int64), (len(b),))
        rows, corners = (self._rows, self.corners) if cols is None else (self._rows[:, cols], self.corners[:, cols])
        out = self._const[xs].copy()
        if len(rows):
            qb = np.where(self._member[xs], b @ rows.T, -_BIG)
            out = np.maximum(out, qb.max(axis=1))
        fib: FloatArray = np.minimum(out, np.einsum("ny,ny->n", b, corners[xs]))
        return fib

    @staticmethod
    def _phi(b32: Float32Array, inv: Float32Array) -> FloatArray:
        """φ_i(b) for beliefs (N, u) float32 and points' inverses ``inv`` (u, c) (1/b_i(y), +inf where
        b_i(y) = 0, on the same u hidden states): (N, c) float64, never above the exact φ.

        Computed in float32 one component at a time (fast, little memory), then shrunk by 1e-6
        relative — more than float32 rounding — so every φ used is ≤ the exact ratio, which keeps
        the bound valid (any φ' ∈ [0, φ_i(b)] gives a valid sawtooth value).
        """
        phi = np.full((len(b32), inv.shape[1]), np.inf, dtype=np.float32)
        tmp = np.empty_like(phi)
        with np.errstate(invalid="ignore"):
            for y in range(b32.shape[1]):
                np.multiply.outer(b32[:, y], inv[y], out=tmp)  # 0·inf = nan is skipped by fmin
                np.fmin(phi, tmp, out=phi)
        out = phi.astype(np.float64)
        out *= _SHRINK
        clipped: FloatArray = np.clip(out, 0.0, 1.0, out=out)
        return clipped

    def values(
        self, xs: npt.ArrayLike, beliefs: FloatArray, top_k: int = 1, cols: IntArray | None = None
    ) -> FloatArray:
        """V_U(x, b) for normalised beliefs (N, Y) at observed states xs (N,): (N,).

        All points are screened with conservative float32 ratios; the ``top_k`` best of each
        belief are then evaluated exactly, with the FIB-residual refinement (a min over fewer
        valid bounds is still a valid bound).

        ``cols`` (sparse beliefs): the beliefs are given on these hidden states only,
        (N, len(cols)), and are zero elsewhere. Then only the points whose support lies within
        ``cols`` are screened: every other point has φ_i(b) = 0 for all of them and adds nothing
        below the corner interpolation (already in the bound).
        """
        b = np.atleast_2d(beliefs)
        xs = np.broadcast_to(np.asarray(xs, dtype=np.int64), (len(b),))
        rows, corners = (self._rows, self.corners) if cols is None else (self._rows[:, cols], self.corners[:, cols])
        base = np.einsum("ny,ny->n", b, corners[xs])
        const = self._const[xs]
        nf = len(rows)
        qb = np.where(self._member[xs], b @ rows.T, -_BIG) if nf else np.zeros((len(b), 0))
        out: FloatArray = np.minimum(base, np.maximum(const, qb.max(axis=1)) if nf else const)
        n_p = self._n
        if not n_p:
            return out
        cand: IntArray | None = None
        where: IntArray | None = None  # hidden state → its column in b (cols given)
        if cols is not None:
            idx_all, _, indptr = self._csr()
            inside = np.zeros(self.model.n_y, dtype=bool)
            inside[cols] = True
            cand = np.flatnonzero(np.minimum.reduceat(inside[idx_all], indptr[:-1]))
            if not cand.size:
                return out
            where = np.zeros(self.model.n_y, dtype=np.int64)
            where[cols] = np.arange(len(cols))
        n_c = n_p if cand is None else len(cand)
        small = len(b) * n_c * b.shape[1] <= _SMALL
        b32 = None if small else b.astype(np.float32)
        nnz = float(self._nnz[:n_p].mean()) if cand is None else float(self._nnz[cand].mean())
        by_points = nnz <= 0.5 * b.shape[1]  # sparse points: φ from their non-zeros
        step = n_c if small else max(1, _CHUNK // max(1, len(b) * (int(nnz) + 1 if by_points else 1)))
        for lo in range(0, n_c, step):
            hi = min(n_c, lo + step)
            sel: slice | IntArray = slice(lo, hi) if cand is None else cand[lo:hi]
            gains = self._gains[sel]
            if b32 is None:  # few points (small): evaluate every one exactly
                idx = np.broadcast_to(np.arange(hi - lo), (len(b), hi - lo))
            else:
                k = min(top_k, hi - lo)
                if k == 1 and not by_points:  # the same numbers as below, without (N, c) temporaries
                    inv = self._inv32[:, sel] if cols is None else self._inv32[cols[:, None], sel]
                    inv = np.ascontiguousarray(inv)  # contiguous: the kernel's inner loop vectorises
                    idx = _screen(np.ascontiguousarray(b32), inv, gains, xs, base)[:, None]
                else:
                    if by_points:
                        phi = self._phi_points(b32, np.arange(lo, hi) if cand is None else cand[lo:hi], where)
                    else:
                        phi = self._phi(b32, self._inv32[:, sel] if cols is None else self._inv32[cols[:, None], sel])
                    saw = phi * gains[:, xs].T
                    saw += base[:, None]
                    idx = np.argmin(saw, axis=1)[:, None] if k == 1 else np.argpartition(saw, k - 1, axis=1)[:, :k]
            # Exact ratios (float64) for the k best candidates: precise values at and near points.
            pts = np.arange(lo, hi)[idx] if cand is None else cand[lo:hi][idx]  # (N, k) point indices
            pk = self._points[pts] if cols is None else self._points[pts[:, :, None], cols]  # (N, k, u)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(pk > 0, b[:, None, :] / pk, np.inf)
            ph = np.clip(ratio.min(axis=2), 0.0, 1.0)  # (N, k)
            exact = base[:, None] + ph * self._gains[pts, xs[:, None]]
            out = np.minimum(out, exact.min(axis=1))
            resid = (1.0 - ph) * const[:, None]
            if nf:
                qr = self._qrows[pts]  # (N, k, F)
                resid = np.maximum(resid, (qb[:, None, :] - ph[:, :, None] * qr).max(axis=2))
            enh = ph * self._vals[pts, xs[:, None]] + resid
            out = np.minimum(out, enh.min(axis=1))
        return out

    def _csr(self) -> tuple[IntArray, Float32Array, IntArray]:
        """The points' supports, inverses and row pointers, concatenated (CSR over the points)."""
        if self._cat is None:
            n = self._n
            indptr = np.concatenate([[0], np.cumsum(self._nnz[:n])]).astype(np.int64)
            if n:
                self._cat = (np.concatenate(self._sp_idx[:n]), np.concatenate(self._sp_inv[:n]), indptr)
            else:
                self._cat = (np.zeros(0, np.int64), np.zeros(0, np.float32), indptr)
        return self._cat

    def _phi_points(self, b32: Float32Array, pts: IntArray, where: IntArray | None) -> FloatArray:
        """φ_i(b) for beliefs (N, u) float32 and the points ``pts`` (c,) from the points' non-zeros:
        (N, c) float64, never above the exact φ (as :meth:`_phi`). ``where`` maps a hidden state to
        its column of b (None: b is whole); every point's support must lie in b's columns."""
        idx, inv, indptr = self._csr()
        lens = self._nnz[pts]
        starts = np.cumsum(lens) - lens
        take = np.repeat(indptr[pts] - starts, lens) + np.arange(int(lens.sum()))
        col = idx[take] if where is None else where[idx[take]]
        prod = b32[:, col] * inv[take]  # (N, Σ nnz)
        phi = np.minimum.reduceat(prod, starts, axis=1)
        out = phi.astype(np.float64)
        out *= _SHRINK
        clipped: FloatArray = np.clip(out, 0.0, 1.0, out=out)
        return clipped

    def add(self, belief: npt.ArrayLike, values: FloatArray) -> None:
        """Adds belief b with V_U(x, b) ≤ values[x] (nan: no value for x); a corner updates in place."""
        b = np.asarray(belief, dtype=float)
        v = np.where(np.isfinite(values), values, _BIG)
        top = int(np.argmax(b))
        if b[top] >= 1.0 - 1e-12:
            self.corners[:, top] = np.minimum(self.corners[:, top], v)
            if self._n:
                pts = self._points[: self._n]
                self._gains[: self._n] = np.minimum(self._vals[: self._n] - pts @ self.corners.T, 0.0)
            return
        if self._n == len(self._points):
            self._points, self._vals, self._gains, self._qrows = (
                np.vstack([a, np.empty_like(a)]) for a in (self._points, self._vals, self._gains, self._qrows)
            )
            self._inv32 = np.hstack([self._inv32, np.empty_like(self._inv32)])
            self._nnz = np.concatenate([self._nnz, np.zeros_like(self._nnz)])
        i = self._n
        pos = b > 0
        self._points[i] = b
        # 1/b_i(y) beyond float32's range (b_i(y) < 2.9e-39) is stored as float32's largest finite
        # value: still ≤ the exact inverse, so φ stays conservative, and a belief with b(y) = 0 then
        # gets φ = 0 from it (an inf would make 0·inf = nan, which fmin skips). Where 1/b_i(y) fits,
        # the stored value is the same as a plain cast.
        inv = np.where(pos, np.minimum(1.0 / np.where(pos, b, 1.0), _F32_MAX), np.inf)
        self._inv32[:, i] = inv.astype(np.float32)
        self._nnz[i] = int(pos.sum())
        del self._sp_idx[i:], self._sp_inv[i:]
        self._sp_idx.append(np.flatnonzero(pos))
        self._sp_inv.append(self._inv32[pos, i].copy())
        self._cat = None
        self._vals[i] = v
        self._gains[i] = np.minimum(v - self.corners @ b, 0.0)
        self._qrows[i] = self._rows @ b
        self._n += 1

    def prune(self, keep: npt.ArrayLike | None = None) -> int:
        """Drops points that the newer points already bound as well (at their own belief).

        Args:
            keep: (n_points,) bool of points never to drop (e.g. the roots'), optional.

        Returns:
            How many points were dropped. Any subset of points is still a valid upper bound.
        """
        n = self._n
        if n < 2:
            return 0
        drop = np.zeros(n, dtype=bool)
        pts = self._points[:n]
        pts32 = pts.astype(np.float32)
        total = int(self._nnz[:n].sum())
        by_points = total <= 0.5 * n * self.model.n_y  # sparse points: φ from their non-zeros
        step = max(1, _CHUNK // max(1, n * self.model.n_x, total if by_points else 1))
        everyone = np.arange(n)
        for lo in range(0, n, step):
            hi = min(n, lo + step)
            if by_points:
                phi = self._phi_points(pts32[lo:hi], everyone, None)  # (c, n)
            else:
                phi = self._phi(pts32[lo:hi], self._inv32[:, :n])
            phi[np.arange(n)[None, :] <= np.arange(lo, hi)[:, None]] = 0.0  # only newer points count
            base = pts[lo:hi] @ self.corners.T  # (c, X)
            # best value each point's belief gets from newer points, per observed state: (c, X)
            others = (base[:, None, :] + phi[:, :, None] * self._gains[None, :n]).min(axis=1)
            mine = self._vals[lo:hi]
            drop[lo:hi] = np.all((others <= mine + 1e-12 * (1.0 + np.abs(mine))) | (mine >= _BIG / 2), axis=1)
        if keep is not None:
            drop &= ~np.asarray(keep, dtype=bool)[:n]
        kept = np.flatnonzero(~drop)
        for name in ("_points", "_vals", "_gains", "_qrows"):
            arr = getattr(self, name)
            arr[: len(kept)] = arr[kept]
        self._inv32[:, : len(kept)] = self._inv32[:, kept]
        self._nnz[: len(kept)] = self._nnz[kept]
        self._sp_idx = [self._sp_idx[i] for i in kept]
        self._sp_inv = [self._sp_inv[i] for i in kept]
        self._cat = None
        self._n = len(kept)
        return int(drop.sum())

    @property
    def points(self) -> FloatArray:
        """(n, Y) belief points of the sawtooth."""
        return self._points[: self._n]


@njit(cache=True)
def _screen(b32, inv, gains, xs, base):  # type: ignore[no-untyped-def]
    """argmin over points p of base[i] + φ_p(b_i)·gains[p, xs[i]] for beliefs (N, u) float32, the points'
    inverses ``inv`` (u, c) float32 and gains (c, X): (N,) int64.

    The arithmetic of :meth:`UpperBound._phi` followed by the product, the sum and ``argmin`` (the
    same float32 products and minimum skipping 0·inf, the same float64 shrink, clip, product and
    sum, the first minimum), one belief at a time instead of through (N, c) temporaries."""
    n, u = b32.shape
    c = inv.shape[1]
    out = np.zeros(n, dtype=np.int64)
    phi = np.empty(c, dtype=np.float32)
    for i in range(n):
        phi[:] = np.inf
        for y in range(u):
            by = b32[i, y]
            for p in range(c):
                t = by * inv[y, p]
                if t < phi[p]:  # False for 0·inf = nan, which np.fmin skips too
                    phi[p] = t
        x = xs[i]
        best = np.inf
        for p in range(c):
            f = np.float64(phi[p]) * _SHRINK
            f = min(max(f, 0.0), 1.0)
            saw = f * gains[p, x]
            saw = saw + base[i]
            if saw < best:
                best = saw
                out[i] = p
    return out


def _split_fib(q: FloatArray, available: BoolArray) -> tuple[FloatArray, FloatArray, BoolArray]:
    """FIB vectors → per-state best constant (X,), distinct non-constant rows (F, Y), membership (X, F)."""
    nx, _, ny = q.shape
    const = np.full(nx, -_BIG)
    rows: dict[tuple[float, ...], int] = {}
    member: list[list[int]] = [[] for _ in range(nx)]
    for x in range(nx):
        for a in np.flatnonzero(available[x]):
            v = q[x, a]
            if np.ptp(v) <= 1e-12 * (1.0 + abs(v[0])):
                const[x] = max(const[x], float(v[0]))
            else:
                key = tuple(np.round(v, 10))
                member[x].append(rows.setdefault(key, len(rows)))
    mat = np.array(list(rows.keys()), dtype=float).reshape(len(rows), ny)
    mem = np.zeros((nx, len(rows)), dtype=bool)
    for x, idx in enumerate(member):
        mem[x, idx] = True
    return const, mat, mem


def _transition_observation(t: FloatArray, o: FloatArray) -> tuple[sparse.csr_array, IntArray] | None:
    """W[(y, z), y'] = T(y, y') O(y', z) as CSR over the rows (y, z) with a non-zero, and each row's y.

    None when W would hold more than a quarter of Y·Y'·Z entries (then the dense path is as fast).
    """
    ny, nz = o.shape
    ti, tj = np.nonzero(t)
    o_csr = sparse.csr_array(o)
    counts = np.diff(o_csr.indptr)[tj]  # observations of each transition's end state
    total = int(counts.sum())
    if total > 0.25 * ny * ny * nz:
        return None
    first = np.repeat(o_csr.indptr[tj] - (np.cumsum(counts) - counts), counts) + np.arange(total)
    y, y_end = np.repeat(ti, counts), np.repeat(tj, counts)
    z = o_csr.indices[first]
    rows, row = np.unique(y * nz + z, return_inverse=True)
    w = sparse.csr_array((np.repeat(t[ti, tj], counts) * o_csr.data[first], (row, y_end)), shape=(len(rows), ny))
    row_y: IntArray = rows // nz
    return w, row_y


def fast_informed_bound(model: Momdp, tol: float = 1e-7, max_iter: int = 20000) -> FloatArray:
    """The fast informed bound Q_FIB(x, a, y), (X, A, Y) float64.

    Q(x,a,y) = R[x,a,y] + γ Σ_z max_{a'} Σ_{y'} T_a(y,y') O_a(y',z) Q(x',a',y') for non-terminal
    actions, R for terminal ones. For a static hidden state it is QMDP: R + γ max_{a'} Q(x', a', y).
    Iterated from a valid upper bound and kept monotone, so even an early stop is an upper bound.
    """
    m = model
    g = m.discount
    _, rmax = m.reward_range()
    vmax = max(rmax, 0.0) / (1.0 - g) if m.terminal.any() else rmax / (1.0 - g)
    nonterm = m.available & (m.next_x >= 0)
    q = np.where(nonterm[:, :, None], vmax, m.reward)
    nxt = np.maximum(m.next_x, 0)
    # Per moving action, W_a[(y, z), y'] = T_a(y, y') O_a(y', z) over the (y, z) it can reach, sparse
    # (a dense (Y, Y', Z) product per action was 180 MB and a minute of einsum on an 870-state Tag);
    # T_a alone (sparse or dense) when W_a would not be sparse.
    mats: dict[int, FloatArray | sparse.csr_array] = {}
    joint: dict[int, tuple[sparse.csr_array, IntArray]] = {}
    if m.transition is not None:
        for moving in np.flatnonzero(~m.static_actions).tolist():
            w = _transition_observation(m.transition[moving], m.observation[moving])
            if w is not None:
                joint[moving] = w
                continue
            t = m.transition[moving]
            mats[moving] = sparse.csr_array(t) if np.count_nonzero(t) < 0.1 * t.size else t
    dynamic = [*joint, *mats]
    scale = max(1.0, abs(vmax), float(np.abs(m.reward[m.available]).max()))
    for _ in range(max_iter):
        qa = np.where(m.available[:, :, None], q, -np.inf)
        v = qa.max(axis=1)  # (X, Y)
        new = m.reward + g * v[nxt]  # static actions
        for a in dynamic:
            for x in np.flatnonzero(nonterm[:, a]):
                qn = qa[nxt[x, a]][m.available[nxt[x, a]]]  # (A', Y')
                if a in joint:
                    w, w_y = joint[a]
                    best = np.asarray(w @ qn.T).max(axis=1)  # max_{a'} Σ_{y'} W_a[(y, z), y'] Q(x', a', y')
                    new[x, a] = m.reward[x, a] + g * np.bincount(w_y, weights=best, minlength=m.n_y)
                    continue
                # Σ_{y'} T_a(y, y') O_a(y', z) Q(x', a', y'), (Y, A', Z); max over the middle axis is fast
                oq = qn.T[:, :, None] * m.observation[a][:, None, :]  # (Y', A', Z)
                inner = np.asarray(mats[a] @ oq.reshape(len(oq), -1)).reshape(-1, *oq.shape[1:])
                new[x, a] = m.reward[x, a] + g * inner.max(axis=1).sum(axis=1)
        new = np.where(nonterm[:, :, None], new, m.reward)
        new = np.minimum(new, q)  # monotone from above
        delta = float(np.abs(new - q)[m.available].max())
        q = new
        if delta <= tol * scale:
            break
    return q

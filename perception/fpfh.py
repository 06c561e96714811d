"""Fast Point Feature Histograms as Open3D computes them, over a neighbour graph, for many crops of
one cloud at once (compiled with Numba).

Building the observation model describes 15 occlusion crops of each of ~30 000 noisy renders.
Open3D's ``compute_fpfh_feature`` walks a KD-tree point by point for every call and was half of
that build (docs/benchmarks.md). Here the radius neighbours of a render are found once and kept
as a graph; normals, pair features and histograms are sums over its edges; and a crop reuses
everything of the whole render that it does not change: a point keeps the whole render's normal
unless the crop dropped one of its normal neighbours, a pair keeps its bins unless one of its
normals changed, and what changed is cached per (point, the crop sides that cut its
neighbourhood), so crops that agree near a point share the work there. Each crop's histograms
are those of the cropped cloud alone: its own points, neighbours and normals.

Definitions (Rusu et al. 2009, "Fast Point Feature Histograms"; Open3D's ``Feature.cpp``;
tests/test_fpfh.py compares them with Open3D on renders):

* pair feature of points i, j with normals n_i, n_j, d = p_j − p_i: the source is the one whose
  normal makes the smaller angle with d (swapping them negates d); with u the source normal,
  v = (d × u)/‖d × u‖, w = u × v and n the target normal: f0 = atan2(w·n, u·n), f1 = v·n,
  f2 = u·d/‖d‖ (a zero d or d × u gives f = 0);
* SPFH(i): 11 bins for each of f0 ∈ [−π, π], f1 ∈ [−1, 1], f2 ∈ [−1, 1] over i's neighbours
  j within the radius, each adding 100 / (number of neighbours);
* FPFH(i) = SPFH(i) + Σ_j SPFH(j) / ‖p_i − p_j‖², each 11-bin group of the sum rescaled to 100
  (zero when i has no neighbour);
* normals: the eigenvector of the smallest eigenvalue of the covariance of the neighbours
  within the normal radius (three or more points, else (0, 0, 1)), turned towards the viewpoint
  (a closed-form 3 × 3 eigensolver; directions agree with Open3D's to ~1e-6°, so a pair whose
  feature sits on a bin edge can fall in the neighbouring bin).

Interface::

    g = NeighbourGraph.within(points, fpfh_radius)        # every ordered pair closer than the radius
    n = estimate_normals(points, g, normal_radius)         # (N, 3), towards the origin
    f = fpfh(points, n, g, at=keypoints)                   # (K, 33) float64
    f = crop_fpfh(points, n, g, edge_bins(points, n, g), sides, states, keypoints, normal_radius)
    c = g.counts(at=keypoints, keep=masks, radius=r)       # (K, C) neighbours in each crop
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

N_BINS = 11


@dataclass(frozen=True)
class NeighbourGraph:
    """Radius neighbours of every point as a CSR graph (a point is not its own neighbour).

    Attributes:
        ptr: (N + 1,) neighbours of point i are ``nbr[ptr[i]:ptr[i + 1]]``.
        nbr: (P,) the neighbours.
        dist2: (P,) squared distances to them.
        rev: (P,) the position of the reverse edge (j → i) of each edge (i → j).
    """

    ptr: np.ndarray
    nbr: np.ndarray
    dist2: np.ndarray
    rev: np.ndarray

    @staticmethod
    def within(points: np.ndarray, radius: float) -> NeighbourGraph:
        p = np.ascontiguousarray(points, dtype=np.float64)
        order = np.argsort(p[:, 0], kind="stable")
        ptr, nbr, dist2, rev = _graph(p, order, radius * radius)
        return NeighbourGraph(ptr, nbr, dist2, rev)

    def counts(self, at: np.ndarray, keep: np.ndarray, radius: float) -> np.ndarray:
        """(K, C) int64: neighbours within ``radius`` (≤ the graph's) of each point ``at``, counting the
        point itself, among the points kept by each row of ``keep`` (C, N) bool."""
        return _counts(self.ptr, self.nbr, self.dist2, np.asarray(at, np.int64), keep, radius * radius)


@njit(cache=True)
def _graph(p, order, r2):  # type: ignore[no-untyped-def]
    """Neighbours closer than √r2 by a sweep along x (points sorted by x), as CSR sorted by point."""
    n = len(p)
    r = np.sqrt(r2)
    deg = np.zeros(n, np.int64)
    for a in range(n):
        i = order[a]
        for b in range(a + 1, n):
            j = order[b]
            dx = p[j, 0] - p[i, 0]
            if dx > r:
                break
            dy, dz = p[j, 1] - p[i, 1], p[j, 2] - p[i, 2]
            if dx * dx + dy * dy + dz * dz <= r2:
                deg[i] += 1
                deg[j] += 1
    ptr = np.zeros(n + 1, np.int64)
    for i in range(n):
        ptr[i + 1] = ptr[i] + deg[i]
    nbr = np.empty(ptr[n], np.int64)
    dist2 = np.empty(ptr[n])
    rev = np.empty(ptr[n], np.int64)
    fill = ptr[:-1].copy()
    for a in range(n):
        i = order[a]
        for b in range(a + 1, n):
            j = order[b]
            dx = p[j, 0] - p[i, 0]
            if dx > r:
                break
            dy, dz = p[j, 1] - p[i, 1], p[j, 2] - p[i, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 <= r2:
                nbr[fill[i]], dist2[fill[i]], rev[fill[i]] = j, d2, fill[j]
                nbr[fill[j]], dist2[fill[j]], rev[fill[j]] = i, d2, fill[i]
                fill[i] += 1
                fill[j] += 1
    return ptr, nbr, dist2, rev


@njit(cache=True)
def _counts(ptr, nbr, dist2, at, keep, r2):  # type: ignore[no-untyped-def]
    out = np.zeros((len(at), keep.shape[0]), np.int64)
    for k in range(len(at)):
        i = at[k]
        for c in range(keep.shape[0]):
            out[k, c] = 1
        for e in range(ptr[i], ptr[i + 1]):
            if dist2[e] <= r2:
                j = nbr[e]
                for c in range(keep.shape[0]):
                    if keep[c, j]:
                        out[k, c] += 1
    return out


@njit(cache=True)
def _pair_bins(p, n, i, j):  # type: ignore[no-untyped-def]
    """The three bins (offset 0, 11, 22) of the pair feature asked by i about j, and whether it was a tie."""
    return _bins_of(p, i, j, n[i, 0], n[i, 1], n[i, 2], n[j, 0], n[j, 1], n[j, 2])


@njit(cache=True)
def _bins_of(p, i, j, ni0, ni1, ni2, nj0, nj1, nj2):  # type: ignore[no-untyped-def]
    """:func:`_pair_bins` with the two points' normals given."""
    d0, d1, d2 = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1], p[j, 2] - p[i, 2]
    dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    f0 = f1 = f2 = 0.0
    tie = False
    if dist > 0.0:
        a1 = (ni0 * d0 + ni1 * d1 + ni2 * d2) / dist
        a2 = (nj0 * d0 + nj1 * d1 + nj2 * d2) / dist
        tie = abs(a1) == abs(a2)
        u0, u1, u2, t0, t1, t2 = ni0, ni1, ni2, nj0, nj1, nj2
        if abs(a1) < abs(a2):  # acos(|a1|) > acos(|a2|): the smaller angle is at j
            u0, u1, u2, t0, t1, t2 = nj0, nj1, nj2, ni0, ni1, ni2
            d0, d1, d2 = -d0, -d1, -d2
            f2 = -a2
        else:
            f2 = a1
        v0, v1, v2 = d1 * u2 - d2 * u1, d2 * u0 - d0 * u2, d0 * u1 - d1 * u0
        vn = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if vn == 0.0:
            f2 = 0.0
        else:
            v0, v1, v2 = v0 / vn, v1 / vn, v2 / vn
            w0, w1, w2 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
            f1 = v0 * t0 + v1 * t1 + v2 * t2
            f0 = np.arctan2(w0 * t0 + w1 * t1 + w2 * t2, u0 * t0 + u1 * t1 + u2 * t2)
    b0 = min(max(int(np.floor(N_BINS * (f0 + np.pi) / (2.0 * np.pi))), 0), N_BINS - 1)
    b1 = min(max(int(np.floor(N_BINS * (f1 + 1.0) * 0.5)), 0), N_BINS - 1)
    b2 = min(max(int(np.floor(N_BINS * (f2 + 1.0) * 0.5)), 0), N_BINS - 1)
    return b0, b1 + N_BINS, b2 + 2 * N_BINS, tie


@njit(cache=True)
def _edge_bins(p, n, ptr, nbr, rev, kept):  # type: ignore[no-untyped-def]
    """(P, 3) the pair-feature bins of every edge i → j (asked by i about j) between kept points."""
    bins = np.zeros((len(nbr), 3), np.int64)
    # A pair's feature does not depend on which point asks (the source is the point with the
    # smaller angle either way), so each unordered pair is computed once, for both edges; only an
    # exact tie |n_i·d| = |n_j·d| is asked both ways, as Open3D does.
    for i in range(len(p)):
        if not kept[i]:
            continue
        for e in range(ptr[i], ptr[i + 1]):
            j = nbr[e]
            if j < i or not kept[j]:
                continue
            b0, b1, b2, tie = _pair_bins(p, n, i, j)
            bins[e, 0], bins[e, 1], bins[e, 2] = b0, b1, b2
            if tie:
                b0, b1, b2, tie = _pair_bins(p, n, j, i)
            r = rev[e]
            bins[r, 0], bins[r, 1], bins[r, 2] = b0, b1, b2
    return bins


N_VERSIONS = 16  # crops are unions of four half-planes: a point's view of a crop is one of 2⁴ side sets


@njit(cache=True)
def _crop_fpfh(p, normals, ptr, nbr, dist2, rev, bins, viol, smask, sval, states, kp_ptr, kp_idx, r2, view):  # type: ignore[no-untyped-def]
    """FPFH of each crop at its keypoints ``kp_idx[kp_ptr[c]:kp_ptr[c + 1]]``, with the crop's own
    normals (radius √r2) and neighbours. Crop c = ``states[c]`` keeps the points i with
    ``viol[i] & c == 0`` and ``c & smask[i] == sval[i]``.

    What a crop changes near a point depends only on the sides of the crop that cut the point's
    neighbourhood, so normals, pair bins and SPFH are cached per (point, those sides): a point
    near only the vertical cut line has the same normal in the crops "left" and "left+top".
    """
    npts = len(p)
    dep = viol | smask  # the sides a point's membership depends on
    rel_n = dep.copy()  # the sides cutting i's normal neighbourhood
    for i in range(npts):
        for e in range(ptr[i], ptr[i + 1]):
            if dist2[e] <= r2:
                rel_n[i] |= dep[nbr[e]]
    rel_s = rel_n.copy()  # ... and what its SPFH depends on (its neighbours and their normals)
    for i in range(npts):
        for e in range(ptr[i], ptr[i + 1]):
            rel_s[i] |= dep[nbr[e]] | rel_n[nbr[e]]
    ncache = np.zeros((npts, N_VERSIONS, 3))
    nknown = np.zeros((npts, N_VERSIONS), np.bool_)
    bcache = np.zeros((len(nbr), N_VERSIONS, 3), np.int8)
    bknown = np.zeros((len(nbr), N_VERSIONS), np.bool_)
    scache = np.zeros((npts, N_VERSIONS, 33))
    sknown = np.zeros((npts, N_VERSIONS), np.bool_)
    need = np.full(npts, -1, np.int64)
    kc = np.zeros(npts, np.bool_)
    out = np.zeros((len(kp_idx), 33))
    for c in range(len(states)):
        st = states[c]
        for i in range(npts):
            kc[i] = (viol[i] & st) == 0 and (st & smask[i]) == sval[i]
        for k in range(kp_ptr[c], kp_ptr[c + 1]):
            i = kp_idx[k]
            need[i] = c
            for e in range(ptr[i], ptr[i + 1]):
                if kc[nbr[e]]:
                    need[nbr[e]] = c
        # the crop's normals of the needed points whose normal neighbourhood it cuts (their
        # neighbours' as they are needed, below)
        for i in range(npts):
            v = st & rel_n[i]
            if need[i] == c and v != 0 and not nknown[i, v]:
                ncache[i, v, 0], ncache[i, v, 1], ncache[i, v, 2] = _normal_at(i, p, ptr, nbr, dist2, r2, view, kc)
                nknown[i, v] = True
        for j in range(npts):
            if need[j] != c:
                continue
            vs = st & rel_s[j]
            if sknown[j, vs]:
                continue
            sknown[j, vs] = True
            cnt = 0
            for e in range(ptr[j], ptr[j + 1]):
                if kc[nbr[e]]:
                    cnt += 1
            if cnt == 0:
                continue
            inc = 100.0 / cnt
            vj = st & rel_n[j]
            for e in range(ptr[j], ptr[j + 1]):
                m = nbr[e]
                if not kc[m]:
                    continue
                vm = st & rel_n[m]
                vb = vj | vm
                if vb == 0:
                    b0, b1, b2 = bins[e, 0], bins[e, 1], bins[e, 2]
                elif bknown[e, vb]:
                    b0, b1, b2 = bcache[e, vb, 0], bcache[e, vb, 1], bcache[e, vb, 2]
                else:
                    if vm != 0 and not nknown[m, vm]:
                        ncache[m, vm, 0], ncache[m, vm, 1], ncache[m, vm, 2] = _normal_at(
                            m, p, ptr, nbr, dist2, r2, view, kc
                        )
                        nknown[m, vm] = True
                    nj = ncache[j, vj] if vj != 0 else normals[j]
                    nm = ncache[m, vm] if vm != 0 else normals[m]
                    b0, b1, b2, tie = _bins_of(p, j, m, nj[0], nj[1], nj[2], nm[0], nm[1], nm[2])
                    bcache[e, vb, 0], bcache[e, vb, 1], bcache[e, vb, 2] = b0, b1, b2
                    bknown[e, vb] = True
                    if not tie:  # the reverse edge has the same feature
                        r = rev[e]
                        bcache[r, vb, 0], bcache[r, vb, 1], bcache[r, vb, 2] = b0, b1, b2
                        bknown[r, vb] = True
                scache[j, vs, b0] += inc
                scache[j, vs, b1] += inc
                scache[j, vs, b2] += inc
        for k in range(kp_ptr[c], kp_ptr[c + 1]):
            i = kp_idx[k]
            has = False
            for e in range(ptr[i], ptr[i + 1]):
                j = nbr[e]
                if not kc[j]:
                    continue
                has = True
                if dist2[e] == 0.0:
                    continue
                w = 1.0 / dist2[e]
                sj = scache[j, st & rel_s[j]]
                for b in range(33):
                    out[k, b] += sj[b] * w
            if not has:
                continue
            s0 = s1 = s2 = 0.0
            for b in range(N_BINS):
                s0 += out[k, b]
                s1 += out[k, b + N_BINS]
                s2 += out[k, b + 2 * N_BINS]
            s0 = 100.0 / s0 if s0 != 0.0 else 0.0
            s1 = 100.0 / s1 if s1 != 0.0 else 0.0
            s2 = 100.0 / s2 if s2 != 0.0 else 0.0
            si = scache[i, st & rel_s[i]]
            for b in range(N_BINS):
                out[k, b] = out[k, b] * s0 + si[b]
                out[k, b + N_BINS] = out[k, b + N_BINS] * s1 + si[b + N_BINS]
                out[k, b + 2 * N_BINS] = out[k, b + 2 * N_BINS] * s2 + si[b + 2 * N_BINS]
    return out


@njit(cache=True)
def _smallest_eigenvector(c00, c01, c02, c11, c12, c22):  # type: ignore[no-untyped-def]
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3 × 3 matrix (closed form)."""
    p1 = c01 * c01 + c02 * c02 + c12 * c12
    if p1 == 0.0:  # diagonal
        if c00 <= c11 and c00 <= c22:
            return 1.0, 0.0, 0.0
        if c11 <= c22:
            return 0.0, 1.0, 0.0
        return 0.0, 0.0, 1.0
    q = (c00 + c11 + c22) / 3.0
    p2 = (c00 - q) ** 2 + (c11 - q) ** 2 + (c22 - q) ** 2 + 2.0 * p1
    pp = np.sqrt(p2 / 6.0)
    b00, b11, b22 = (c00 - q) / pp, (c11 - q) / pp, (c22 - q) / pp
    b01, b02, b12 = c01 / pp, c02 / pp, c12 / pp
    r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
    phi = np.arccos(min(max(r, -1.0), 1.0)) / 3.0
    lam = q + 2.0 * pp * np.cos(phi + 2.0 * np.pi / 3.0)
    r0 = (c00 - lam, c01, c02)
    r1 = (c01, c11 - lam, c12)
    r2 = (c02, c12, c22 - lam)
    best0 = best1 = best2 = 0.0
    best = -1.0
    for a, b in ((r0, r1), (r0, r2), (r1, r2)):
        x0 = a[1] * b[2] - a[2] * b[1]
        x1 = a[2] * b[0] - a[0] * b[2]
        x2 = a[0] * b[1] - a[1] * b[0]
        m = x0 * x0 + x1 * x1 + x2 * x2
        if m > best:
            best, best0, best1, best2 = m, x0, x1, x2
    if best <= 0.0:
        return 0.0, 0.0, 1.0
    m = np.sqrt(best)
    return best0 / m, best1 / m, best2 / m


@njit(cache=True)
def _normal_at(i, p, ptr, nbr, dist2, r2, view, kept):  # type: ignore[no-untyped-def]
    """The normal of point i from its kept neighbours within √r2 (and itself), towards ``view``."""
    cnt = 1.0
    s0, s1, s2 = p[i, 0], p[i, 1], p[i, 2]
    q00, q01, q02 = p[i, 0] * p[i, 0], p[i, 0] * p[i, 1], p[i, 0] * p[i, 2]
    q11, q12, q22 = p[i, 1] * p[i, 1], p[i, 1] * p[i, 2], p[i, 2] * p[i, 2]
    for e in range(ptr[i], ptr[i + 1]):
        j = nbr[e]
        if dist2[e] > r2 or not kept[j]:
            continue
        x, y, z = p[j, 0], p[j, 1], p[j, 2]
        cnt += 1.0
        s0 += x
        s1 += y
        s2 += z
        q00 += x * x
        q01 += x * y
        q02 += x * z
        q11 += y * y
        q12 += y * z
        q22 += z * z
    if cnt < 3.0:
        v0, v1, v2 = 0.0, 0.0, 1.0
    else:
        m0, m1, m2 = s0 / cnt, s1 / cnt, s2 / cnt
        v0, v1, v2 = _smallest_eigenvector(
            q00 / cnt - m0 * m0,
            q01 / cnt - m0 * m1,
            q02 / cnt - m0 * m2,
            q11 / cnt - m1 * m1,
            q12 / cnt - m1 * m2,
            q22 / cnt - m2 * m2,
        )
    if v0 * (view[0] - p[i, 0]) + v1 * (view[1] - p[i, 1]) + v2 * (view[2] - p[i, 2]) < 0.0:
        v0, v1, v2 = -v0, -v1, -v2
    return v0, v1, v2


@njit(cache=True)
def _normals(p, ptr, nbr, dist2, r2, view, kept):  # type: ignore[no-untyped-def]
    out = np.zeros((len(p), 3))
    for i in range(len(p)):
        out[i, 0], out[i, 1], out[i, 2] = _normal_at(i, p, ptr, nbr, dist2, r2, view, kept)
    return out


def estimate_normals(
    points: np.ndarray,
    graph: NeighbourGraph,
    radius: float,
    viewpoint: np.ndarray | None = None,
    kept: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 3) normals as Open3D estimates them: the smallest-eigenvalue direction of the covariance of the
    neighbours within ``radius`` (≤ the graph's; three or more points, else (0, 0, 1)), turned towards the
    viewpoint (default the origin); with ``kept`` (N,) bool, of the sub-cloud of the kept points (the
    others' rows are then those of their kept neighbours). A closed-form eigensolver: directions agree
    with Open3D's to ~1e-6°."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    view = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, np.float64)
    keep = np.ones(len(p), np.bool_) if kept is None else np.asarray(kept, np.bool_)
    return _normals(p, graph.ptr, graph.nbr, graph.dist2, radius * radius, view, keep)


def edge_bins(
    points: np.ndarray, normals: np.ndarray, graph: NeighbourGraph, kept: np.ndarray | None = None
) -> np.ndarray:
    """(P, 3) int64 the three histogram bins of the pair feature of every edge of the graph (with ``kept``
    (N,) bool: of the edges between kept points only; the others' rows are 0)."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    n = np.ascontiguousarray(normals, dtype=np.float64)
    keep = np.ones(len(p), np.bool_) if kept is None else np.asarray(kept, np.bool_)
    return _edge_bins(p, n, graph.ptr, graph.nbr, graph.rev, keep)


def crop_fpfh(
    points: np.ndarray,
    normals: np.ndarray,
    graph: NeighbourGraph,
    bins: np.ndarray,
    membership: CropMembership,
    states: Sequence[int] | np.ndarray,
    keypoints: list[np.ndarray],
    normal_radius: float,
    viewpoint: np.ndarray | None = None,
) -> np.ndarray:
    """FPFH of crops of one cloud, each exactly as :func:`fpfh` of the cropped cloud alone.

    A crop is a set of sides (a bit mask, as the occlusion states); which points crop
    ``states[c]`` keeps is ``membership.keeps(states[c])``; it is described at ``keypoints[c]``
    (kept point indices). A kept point that lost a neighbour within ``normal_radius`` gets the
    crop's own normal and its pairs are binned again; the rest reuse the whole cloud's
    ``normals`` and ``bins`` (:func:`edge_bins`).

    Returns:
        (Σ_c K_c, 33) float64, the crops' rows one after the other.
    """
    sizes = np.array([len(k) for k in keypoints], np.int64)
    kp_ptr = np.zeros(len(keypoints) + 1, np.int64)
    np.cumsum(sizes, out=kp_ptr[1:])
    kp_idx = np.concatenate([np.asarray(k, np.int64) for k in keypoints]) if keypoints else np.zeros(0, np.int64)
    view = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, np.float64)
    return _crop_fpfh(
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(normals, dtype=np.float64),
        graph.ptr,
        graph.nbr,
        graph.dist2,
        graph.rev,
        bins,
        membership.viol,
        membership.smask,
        membership.sval,
        np.asarray(states, np.int64),
        kp_ptr,
        kp_idx,
        normal_radius * normal_radius,
        view,
    )


@dataclass(frozen=True)
class CropMembership:
    """Which points of a cloud each crop keeps: crop c (a bit mask of sides) keeps point i when
    ``viol[i] & c == 0`` and ``c & smask[i] == sval[i]``.

    ``viol`` holds the sides whose region the point lies in; ``smask``/``sval`` let one cloud hold
    several versions of a point, each for the crops that cut some of ``smask``'s sides in the way
    ``sval`` says (a voxel split by a crop line: its centroid with and without the cut-off part).

    Attributes:
        viol, smask, sval: (N,) int64 bit masks.
    """

    viol: np.ndarray
    smask: np.ndarray
    sval: np.ndarray

    @staticmethod
    def by_sides(sides: np.ndarray) -> CropMembership:
        """Every point once; crop c keeps the points outside its sides (``sides & c == 0``)."""
        z = np.zeros(len(sides), np.int64)
        return CropMembership(np.asarray(sides, np.int64), z, z.copy())

    def keeps(self, states: Sequence[int] | np.ndarray) -> np.ndarray:
        """(C, N) bool: the points each crop keeps."""
        c = np.asarray(states, np.int64)[:, None]
        return ((self.viol[None, :] & c) == 0) & ((c & self.smask[None, :]) == self.sval[None, :])


def fpfh(points: np.ndarray, normals: np.ndarray, graph: NeighbourGraph, at: np.ndarray) -> np.ndarray:
    """(K, 33) float64 FPFH at the points ``at`` (indices) of a cloud with normals and its neighbour graph."""
    member = CropMembership.by_sides(np.zeros(len(points), np.int64))
    bins = edge_bins(points, normals, graph)
    return crop_fpfh(points, normals, graph, bins, member, [0], [np.asarray(at, np.int64)], 0.0)

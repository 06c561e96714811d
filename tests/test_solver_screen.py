"""The upper bound's screening kernel (planning.solver.upper_bound._screen) picks the point numpy's
(N, c) formula picks: the same float32 ratios, the same float64 sawtooth values, the first minimum."""

import numpy as np

from planning.solver.upper_bound import UpperBound, _screen


def test_the_screening_kernel_picks_the_point_the_array_formula_picks() -> None:
    rng = np.random.default_rng(5)
    n, ny, c, nx = 300, 7, 90, 4
    b = rng.dirichlet(np.ones(ny) * 0.3, n)
    b[rng.random((n, ny)) < 0.3] = 0.0  # zeros meet points' infinite inverses: 0·inf is skipped
    b32 = b.astype(np.float32)
    pts = rng.dirichlet(np.ones(ny) * 0.5, c)
    pts[rng.random((c, ny)) < 0.3] = 0.0
    inv = np.where(pts > 0, 1.0 / np.where(pts > 0, pts, 1.0), np.inf).T.astype(np.float32)  # (ny, c)
    gains = np.minimum(rng.normal(-1.0, 1.0, (c, nx)), 0.0)
    gains[:10] = gains[10:20]  # equal candidates: the first wins
    xs = rng.integers(0, nx, n)
    base = rng.normal(-4.0, 0.5, n)
    saw = UpperBound._phi(b32, inv) * gains[:, xs].T
    saw += base[:, None]
    want = np.argmin(saw, axis=1)
    np.testing.assert_array_equal(_screen(b32, inv, gains, xs, base), want)
    assert len(np.unique(want)) > 10

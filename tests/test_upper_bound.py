"""planning.solver.upper_bound on a problem solved exactly (tests/helpers_tiger.py): the bound must
stay above V* everywhere, tighten where points are added, and never loosen when it learns more."""

import numpy as np
import pytest
from helpers_tiger import DECIDE, GAMMA, GRID, LISTEN, RIGHT, X0, P, references, tiger

from planning.solver.upper_bound import UpperBound, fast_informed_bound


@pytest.fixture(scope="module")
def refs() -> tuple[np.ndarray, np.ndarray]:
    return references()


def test_fib_is_qmdp_for_a_static_hidden_state() -> None:
    q = fast_informed_bound(tiger())
    # listening then knowing the state: −1 + γ·10 whatever the state
    np.testing.assert_allclose(q[0, 0], LISTEN + GAMMA * RIGHT)
    np.testing.assert_array_equal(q[0, 1:], DECIDE)
    ub = UpperBound(tiger())
    expected = np.minimum(np.maximum(LISTEN + GAMMA * RIGHT, (GRID @ DECIDE.T).max(axis=1)), RIGHT)
    np.testing.assert_allclose(ub.fib(X0, GRID), expected)
    np.testing.assert_array_equal(ub.corners, [[RIGHT, RIGHT]])


def test_an_early_stop_of_fib_is_still_above_and_iterations_only_lower_it() -> None:
    m = tiger()
    final = fast_informed_bound(m)
    qs = [fast_informed_bound(m, max_iter=k) for k in (1, 2, 5, 20, 100)]
    for a, b in zip(qs, qs[1:]):
        assert np.all(b <= a + 1e-12)
    for q in qs:
        assert np.all(q >= final - 1e-12)
    assert qs[0][0, 0, 0] > final[0, 0, 0] + 1.0  # one iteration is far from converged


def test_the_bound_without_points_is_above_v_star(refs: tuple[np.ndarray, np.ndarray]) -> None:
    lower, _ = refs
    v = UpperBound(tiger()).values(X0, GRID)
    assert np.all(v >= lower - 1e-9)
    assert v[1000] == pytest.approx(LISTEN + GAMMA * RIGHT)  # FIB at b = (½, ½)
    assert lower[1000] < v[1000] - 4.0  # ... which is loose: V*(½, ½) ≈ 3.77


def test_sawtooth_points_tighten_the_bound_and_keep_it_valid(refs: tuple[np.ndarray, np.ndarray]) -> None:
    lower, upper = refs
    ub = UpperBound(tiger())
    rng = np.random.default_rng(0)
    picks = [1000, *rng.choice(np.arange(1, len(P) - 1), 11, replace=False)]
    prev = ub.values(X0, GRID)
    for n, i in enumerate(picks, 1):
        ub.add(GRID[i], np.array([upper[i]]))
        assert ub.n_points == n and len(ub.points) == n
        now = ub.values(X0, GRID)
        assert np.all(now <= prev + 1e-9)  # learning more never loosens the bound
        assert np.all(now >= lower - 1e-9)  # ... and it stays above V*
        assert now[i] <= upper[i] + 1e-9  # at the point, the bound is the point's value
        prev = now
    assert prev[1000] == pytest.approx(lower[1000], abs=5e-3)
    # One belief at a time (every point evaluated exactly) vs. the batch (float32 screening):
    single = np.array([ub.values(X0[:1], GRID[j : j + 1])[0] for j in range(0, len(GRID), 10)])
    batch = prev[::10]
    assert len(GRID) * ub.n_points * 2 > 20_000  # the batch took the screening path
    assert np.all(batch >= single - 1e-9) and np.all(single >= lower[::10] - 1e-9)


def test_a_point_without_a_value_changes_nothing() -> None:
    ub = UpperBound(tiger())
    before = ub.values(X0, GRID)
    ub.add(np.array([0.3, 0.7]), np.array([np.nan]))
    np.testing.assert_array_equal(ub.values(X0, GRID), before)


def test_a_corner_value_updates_the_corner_in_place() -> None:
    ub = UpperBound(tiger())
    ub.add(np.array([1.0, 0.0]), np.array([9.0]))
    assert ub.n_points == 0 and len(ub.points) == 0
    np.testing.assert_array_equal(ub.corners, [[9.0, RIGHT]])
    assert ub.values(X0[:1], np.array([[1.0, 0.0]]))[0] == pytest.approx(9.0)
    ub.add(np.array([1.0, 0.0]), np.array([9.5]))  # a looser value does not loosen it
    np.testing.assert_array_equal(ub.corners, [[9.0, RIGHT]])


def test_prune_drops_points_newer_ones_bound_as_well(refs: tuple[np.ndarray, np.ndarray]) -> None:
    lower, upper = refs
    ub = UpperBound(tiger())
    i, j = 600, 1400
    ub.add(GRID[i], np.array([upper[i] + 2.0]))  # looser, then superseded at the same belief
    ub.add(GRID[j], np.array([upper[j]]))
    ub.add(GRID[i], np.array([upper[i]]))
    keep_all = ub.prune(keep=np.ones(3, bool))
    assert keep_all == 0 and ub.n_points == 3
    assert ub.prune() == 1 and ub.n_points == 2
    v = ub.values(X0, GRID)
    assert v[i] <= upper[i] + 1e-9 and v[j] <= upper[j] + 1e-9
    assert np.all(v >= lower - 1e-9)

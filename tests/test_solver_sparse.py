"""The solver's sparse-belief path (beliefs and successors on their support only) computes what the
whole-vector path computes: the same bound values, the same solve, and bounds a simulated policy
lands between."""

import numpy as np
import pytest

from planning.formats.tag import rectangle, tag_problem
from planning.solver import point_based
from planning.solver.lower_bound import LowerBound
from planning.solver.point_based import Solver, SolverConfig
from planning.solver.simulate import simulate
from planning.solver.upper_bound import UpperBound


def _sparse_beliefs(rng: np.random.Generator, n: int, ny: int, support: int) -> np.ndarray:
    b = np.zeros((n, ny))
    for row in b:
        idx = rng.choice(ny, support, replace=False)
        row[idx] = rng.dirichlet(np.ones(support))
    return b


@pytest.mark.parametrize("n_beliefs", [2, 60])  # every point exact / float32 screening
def test_bounds_on_a_support_equal_the_bounds_on_whole_beliefs(n_beliefs: int) -> None:
    model = tag_problem(rectangle(2, 3)).to_momdp()  # 42 hidden states
    rng = np.random.default_rng(0)
    ub, lb = UpperBound(model), LowerBound(model)
    cols = np.sort(rng.choice(model.n_y, 12, replace=False))
    inside = np.zeros((20, model.n_y))
    inside[:, cols] = _sparse_beliefs(rng, 20, len(cols), 4)
    points = np.vstack([inside, _sparse_beliefs(rng, 20, model.n_y, 4)])  # half of them outside cols
    for p in points:
        ub.add(p, ub.values([0], p[None]) - rng.uniform(0.1, 2.0))
    for _ in range(30):
        lb.add(int(rng.integers(model.n_keys)), rng.normal(-5.0, 3.0, model.n_y))
    b = np.zeros((n_beliefs, model.n_y))
    b[:, cols] = _sparse_beliefs(rng, n_beliefs, len(cols), 5)
    b[0, cols] = inside[0, cols]  # at a point: its value
    xs = np.zeros(n_beliefs, dtype=np.int64)
    whole, part = ub.values(xs, b), ub.values(xs, b[:, cols], cols=cols)
    np.testing.assert_allclose(part, whole, rtol=0, atol=1e-12)
    assert np.any(whole < ub.fib(xs, b) - 1e-6)  # the points matter here
    np.testing.assert_allclose(ub.fib(xs, b[:, cols], cols), ub.fib(xs, b), rtol=0, atol=1e-12)
    np.testing.assert_allclose(lb.values(xs, b[:, cols], cols), lb.values(xs, b), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(lb.argmax_alpha(xs, b[:, cols], cols)[1], lb.argmax_alpha(xs, b)[1])


def test_a_tag_solve_is_the_same_with_and_without_sparse_beliefs(monkeypatch: pytest.MonkeyPatch) -> None:
    model = tag_problem(rectangle(3, 4)).to_momdp()  # 156 hidden states, beliefs on ≤ 13 after a step
    config = SolverConfig(time_limit_s=1e9, max_trials=12, target_gap=1e-9)
    sparse = Solver(model, config)
    res = sparse.solve()
    monkeypatch.setattr(point_based, "_SPARSE_FRACTION", 0.0)  # every backup on whole vectors
    dense = Solver(model, config).solve()
    assert res.backups == dense.backups and res.alpha_vectors == dense.alpha_vectors
    assert res.lower_bound == pytest.approx(dense.lower_bound, abs=1e-9)
    assert res.upper_bound == pytest.approx(dense.upper_bound, abs=1e-9)
    assert res.lower_bound > -1.0 / (1.0 - model.discount)  # it searched: above the blind plans' −20


def test_simulated_tag_episodes_land_between_the_sparse_solves_bounds() -> None:
    model = tag_problem(rectangle(2, 3)).to_momdp()
    res = Solver(model, SolverConfig(time_limit_s=1e9, max_trials=60, target_gap=1e-9)).solve()
    sim = simulate(model, res.policy, 3000, seed=1)
    assert res.lower_bound <= sim.mean + sim.half_width
    assert res.upper_bound >= sim.mean - sim.half_width

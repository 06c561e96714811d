import warnings
from pathlib import Path

import numpy as np
import pytest

from nvp.errors import ConfigError, ModelFileError
from planning.formats.cassandra import read_pomdp
from planning.model.hypotheses import HypothesisConfig
from planning.model.pomdp import build_active_detection
from planning.model.problem import ProblemConfig, default_problem
from planning.solver.alpha_policy import AlphaPolicy
from planning.solver.point_based import Solver, SolverConfig, solve

FIX = Path(__file__).parent / "fixtures" / "pomdp"


def grid_value(problem, n_grid=2001, tol=1e-10, max_iter=5000):
    """Exact-DP reference for two hypotheses: value iteration on a fine grid of p = P(H₀).

    Linear interpolation of a convex function lies above it, so starting from the upper bound 0
    the iterates stay above V* and converge to it as the grid is refined (reward = −cost).
    """
    h, g, d, gam = problem.h, problem.move_cost, problem.decision_cost, problem.discount
    grid = np.linspace(0.0, 1.0, n_grid)
    dec = -np.min(grid[None, :] * d[:, :1] + (1 - grid)[None, :] * d[:, 1:2], axis=0)
    pz = grid[None, :, None] * h[:, 0, None, :] + (1 - grid)[None, :, None] * h[:, 1, None, :]
    post = grid[None, :, None] * h[:, 0, None, :] / pz
    v = np.zeros((len(h), n_grid))
    for _ in range(max_iter):
        a = np.stack([gam * (pz[x] * np.interp(post[x], grid, v[x])).sum(axis=1) for x in range(len(h))])
        cont = (-g[:, :, None] + a[None]).max(axis=1)
        new = np.maximum(dec[None], cont)
        if np.abs(new - v).max() < tol:
            v = new
            break
        v = new
    return grid, v, dec, cont


def two_hypothesis_problem(start=0, prior=(0.5, 0.5)):
    h = np.array(
        [
            [[0.6, 0.3, 0.1], [0.3, 0.4, 0.3]],
            [[0.8, 0.1, 0.1], [0.1, 0.1, 0.8]],
            [[0.5, 0.5, 0.0 + 1e-3], [0.45, 0.55, 1e-3]],
        ]
    )
    h /= h.sum(axis=2, keepdims=True)
    g = np.array([[3.0, 1.5, 1.2], [1.5, 3.0, 2.0], [1.2, 2.0, 3.0]])
    d = np.array([[0.0, 20.0], [20.0, 0.0]])
    return build_active_detection(h, g, d, np.array(prior), 0.95, start=start)


def test_tiger_value():
    res = solve(read_pomdp(FIX / "tiger.pomdp").to_momdp(), SolverConfig(target_gap=0.01, time_limit_s=30))
    assert res.lower_bound >= 19.3
    assert res.lower_bound <= 19.372 <= res.upper_bound + 1e-9  # the optimal value is ≈ 19.371
    assert res.upper_bound - res.lower_bound <= 0.01 and res.reason == "target_gap"


@pytest.mark.parametrize("start, prior", [(0, (0.5, 0.5)), (2, (0.5, 0.5)), (1, (0.8, 0.2))])
def test_bounds_bracket_exact_dp_value(start, prior):
    problem = two_hypothesis_problem(start, prior)
    grid, v, _, _ = grid_value(problem)
    exact = float(np.interp(prior[0], grid, v[start]))
    res = solve(problem.to_momdp(), SolverConfig(target_gap=1e-4, time_limit_s=30))
    assert res.lower_bound <= exact + 1e-4
    assert res.upper_bound >= exact - 1e-3  # the grid value is exact to ~1e-4 here
    assert res.upper_bound - res.lower_bound <= 1e-3
    # The greedy policy read from the lower-bound vectors is what the bound promises.
    assert res.policy.value(start, np.array(prior)) == pytest.approx(res.lower_bound, abs=1e-9)


def test_bounds_are_monotone_over_time():
    problem = default_problem(config=ProblemConfig(n_viewpoints=10, hypotheses=HypothesisConfig(n_yaw=3)))
    res = solve(problem.to_momdp(), SolverConfig(max_trials=15, time_limit_s=120))
    lows = np.array([t.lower for t in res.trace])
    ups = np.array([t.upper for t in res.trace])
    assert len(res.trace) >= 10
    assert np.all(np.diff(lows) >= -1e-12) and np.all(np.diff(ups) <= 1e-12)
    assert np.all(lows <= ups + 1e-12)
    assert ups[-1] < ups[0] and lows[-1] > lows[0]


def test_symmetric_sensor_stops_at_the_exact_dp_threshold():
    q, k_wrong = 0.7, 20.0
    h = np.array([[[q, 1 - q], [1 - q, q]]])
    problem = build_active_detection(
        h, np.array([[1.0]]), np.array([[0.0, k_wrong], [k_wrong, 0.0]]), np.array([0.5, 0.5]), 0.99, start=0
    )
    grid, v, dec, cont = grid_value(problem, n_grid=4001)
    res = solve(problem.to_momdp(), SolverConfig(target_gap=1e-5, time_limit_s=30))
    checked = 0
    for k in range(0, 9):
        p = q**k / (q**k + (1 - q) ** k)  # the beliefs reachable from 1/2
        margin = float(np.interp(p, grid, dec) - np.interp(p, grid, cont[0]))
        if abs(margin) < 0.02:
            continue  # too close to the threshold to call
        a = res.policy.action(0, np.array([p, 1 - p]))
        assert (a >= 1) == (margin > 0), (k, p, margin)
        checked += 1
    thresholds = [
        k
        for k in range(9)
        if np.interp(q**k / (q**k + (1 - q) ** k), grid, dec) >= np.interp(q**k / (q**k + (1 - q) ** k), grid, cont[0])
    ]
    assert checked >= 7 and 1 <= min(thresholds) <= 6  # a non-trivial threshold was tested on both sides


def test_policy_save_load_and_masks(tmp_path):
    problem = default_problem(config=ProblemConfig(n_viewpoints=10, hypotheses=HypothesisConfig(n_yaw=3)))
    res = solve(problem.to_momdp(), SolverConfig(max_trials=8))
    path = tmp_path / "pol.npz"
    res.policy.save(path)
    back = AlphaPolicy.load(path)
    rng = np.random.default_rng(3)
    for _ in range(20):
        b = rng.dirichlet(np.ones(4))
        x = int(rng.integers(10))
        assert back.action(x, b) == res.policy.action(x, b)
        allowed = np.ones(14, bool)
        allowed[:10] = rng.random(10) < 0.5
        a = back.action(x, b, allowed)
        assert allowed[a]
    path.write_bytes(b"not an npz")
    with pytest.raises(ModelFileError):
        AlphaPolicy.load(path)


def test_solver_on_a_masked_problem_never_moves_to_masked_viewpoints():
    problem = default_problem(config=ProblemConfig(n_viewpoints=10, hypotheses=HypothesisConfig(n_yaw=3)))
    mask = np.ones(10, bool)
    mask[[1, 4, 7]] = False
    masked = problem.with_mask(mask)
    solver = Solver(masked.to_momdp(), SolverConfig(max_trials=8))
    res = solver.solve()
    assert np.all(res.policy.available[:, [1, 4, 7]] == False)  # noqa: E712
    rng = np.random.default_rng(0)
    for _ in range(30):
        assert res.policy.action(int(rng.integers(10)), rng.dirichlet(np.ones(4))) not in (1, 4, 7)


@pytest.mark.parametrize("kw", [{"target_gap": -1}, {"time_limit_s": 0}, {"broadcast": "all"}, {"max_depth": 0}])
def test_bad_solver_config(kw):
    with pytest.raises(ConfigError):
        SolverConfig(**kw)


def flat_grid_value(model, n_grid=2001, tol=1e-9, max_iter=5000):
    """Value iteration on a grid of p = P(s₀) for a flat two-state POMDP (reward convention)."""
    r = model.reward[0]  # (A, 2)
    grid = np.linspace(0.0, 1.0, n_grid)
    b = np.stack([grid, 1 - grid], axis=1)
    v = np.full(n_grid, r.max() / (1 - model.discount))  # an upper bound to start from
    for _ in range(max_iter):
        q = []
        for a in range(model.n_a):
            pred = model.predict(a, b)  # (G, 2)
            joint = pred[:, :, None] * model.observation[a][None]  # (G, 2, Z)
            pz = joint.sum(axis=1)
            post = np.where(pz > 0, joint[:, 0, :] / np.where(pz > 0, pz, 1), 0.5)
            q.append(b @ r[a] + model.discount * (pz * np.interp(post, grid, v)).sum(axis=1))
        new = np.max(q, axis=0)
        if np.abs(new - v).max() < tol:
            return grid, new
        v = new
    return grid, v


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_two_state_pomdps_with_dynamics_are_bracketed(seed):
    from planning.model.pomdp import Momdp

    rng = np.random.default_rng(seed)
    na, nz = 3, 3
    trans = rng.dirichlet(np.ones(2) * 2, size=(na, 2))
    obs = rng.dirichlet(np.ones(nz), size=(na, 2))
    rew = rng.uniform(-5, 5, size=(1, na, 2))
    model = Momdp(
        rew, np.ones((1, na), bool), np.zeros((1, na), np.int64), obs, trans, 0.8, np.ones(1), np.array([0.3, 0.7])
    )
    grid, v = flat_grid_value(model)
    exact = float(np.interp(0.3, grid, v))
    res = solve(model, SolverConfig(target_gap=1e-3, time_limit_s=30))
    assert res.lower_bound <= exact + 1e-4
    assert res.upper_bound >= exact - 1e-4
    assert res.upper_bound - res.lower_bound <= 1e-3


def sparse_pomdp_text(n_states=92, n_actions=5, n_obs=17, noise=1e-20, seed=0):
    """A seeded random Cassandra POMDP of Hallway2's size: three successors per (a, s), and per end
    state one likely observation and two of probability ``noise`` (beliefs get entries ~1e-40)."""
    rng = np.random.default_rng(seed)
    lines = ["discount: 0.95", "values: reward", f"states: {n_states}", f"actions: {n_actions}"]
    lines += [f"observations: {n_obs}", "start: uniform"]
    for a in range(n_actions):
        for s in range(n_states):
            for e, q in zip(rng.choice(n_states, 3, replace=False), rng.dirichlet(np.ones(3))):
                lines.append(f"T: {a} : {s} : {e} {q:.17g}")
        for e in range(n_states):
            for z, q in zip(rng.choice(n_obs, 3, replace=False), (1.0, noise, noise)):
                lines.append(f"O: {a} : {e} : {z} {q:.17g}")
    lines += [f"R: * : {g} : * : * 1" for g in rng.choice(n_states, 4, replace=False)]
    return "\n".join(lines) + "\n"


def test_beliefs_below_float32_range_do_not_overflow_the_upper_bound(tmp_path):
    # `nvp solve` on a 92-state file warned "overflow encountered in cast": the sawtooth stored
    # 1/b_i(y) as float32, which overflows for b_i(y) < 2.9e-39.
    path = tmp_path / "sparse92.pomdp"
    path.write_text(sparse_pomdp_text())
    model = read_pomdp(path).to_momdp()
    assert model.n_y == 92
    solver = Solver(model, SolverConfig(max_trials=4, time_limit_s=60))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = solver.solve()
    points = solver.upper.points
    tiny = (points > 0) & (points < 1.0 / np.finfo(np.float32).max)
    assert tiny.any()  # the case the warning came from did arise
    assert np.isfinite(res.lower_bound) and res.lower_bound <= res.upper_bound


@pytest.mark.parametrize("start", [0, 2])
def test_first_measurement_roots_bracket_the_exact_value_after_a_free_measurement(start):
    """With ``first_measurement`` the root is where an episode starts: it measures at its start
    viewpoint (cost g₀) and only then asks the policy, so the value is
    −g₀ + γ Σ_z P(z | p₀, v) V*(v, T(p₀, v, z)), which the bounds must bracket."""
    problem = two_hypothesis_problem(start=start, prior=(0.3, 0.7))
    grid, v, _, _ = grid_value(problem)
    h, p0 = problem.h[start], 0.3
    pz = p0 * h[0] + (1 - p0) * h[1]
    post = p0 * h[0] / pz
    exact = -problem.g0 + problem.discount * float(pz @ np.interp(post, grid, v[start]))
    momdp = problem.to_momdp(first_measurement=True)
    assert momdp.n_x == 4 and momdp.x_names[3] == f"start@v{start}" and momdp.initial_x[3] == 1.0
    res = solve(momdp, SolverConfig(target_gap=1e-3, time_limit_s=5))
    assert res.lower_bound - 1e-6 <= exact <= res.upper_bound + 1e-6
    assert res.upper_bound - res.lower_bound <= 0.01 * abs(exact)
    # the plain root (v, p₀) has its own value: the policy may decide there without measuring
    plain = solve(problem.to_momdp(), SolverConfig(target_gap=1e-3, time_limit_s=5))
    assert plain.lower_bound - 1e-6 <= float(np.interp(p0, grid, v[start])) <= plain.upper_bound + 1e-6

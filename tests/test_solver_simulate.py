"""planning.solver.simulate: episodes of a solved policy land between the solver's bounds."""

from pathlib import Path

import numpy as np
import pytest

from nvp.errors import ConfigError
from planning.formats.cassandra import read_pomdp
from planning.formats.tag import rectangle, tag_problem
from planning.model.hypotheses import HypothesisConfig
from planning.model.pomdp import Momdp
from planning.model.problem import ProblemConfig, default_problem
from planning.solver.alpha_policy import AlphaPolicy
from planning.solver.point_based import SolverConfig, solve
from planning.solver.simulate import _Actions, horizon, simulate
from tests.helpers_tiger import tiger

FIX = Path(__file__).parent / "fixtures" / "pomdp"


def _inside(model: Momdp, seconds: float, episodes: int, seed: int = 0) -> tuple[float, float, float, float]:
    # Both tigers reach the target gap in under a second of CPU (54 and 16 trials); the wall-clock limit
    # is only a cap, generous because the test machine's cores are shared.
    res = solve(model, SolverConfig(time_limit_s=seconds, target_gap=1e-3))
    sim = simulate(model, res.policy, episodes, seed=seed)
    assert res.lower_bound <= sim.mean + sim.half_width and res.upper_bound >= sim.mean - sim.half_width
    return res.lower_bound, res.upper_bound, sim.mean, sim.half_width


def test_tiger_episodes_land_between_the_bounds():
    lo, up, mean, ci = _inside(read_pomdp(FIX / "tiger.pomdp").to_momdp(), 30.0, 2000)
    assert up - lo < 0.01 and 0 < ci < 2.0  # a tight solve: the interval is the test's slack


def test_a_tiger_that_ends_at_the_decision_lands_between_the_bounds():
    _inside(tiger(), 30.0, 3000)


def test_a_small_active_detection_momdp_lands_between_the_bounds():
    problem = default_problem(config=ProblemConfig(n_viewpoints=8, hypotheses=HypothesisConfig(n_yaw=3)))
    model = problem.to_momdp()
    assert model.n_x > 1 and model.terminal.any()
    res = solve(model, SolverConfig(time_limit_s=3.0, target_gap=1e-3))
    sim = simulate(model, res.policy, 3000, seed=5)
    assert res.lower_bound <= sim.mean + sim.half_width and res.upper_bound >= sim.mean - sim.half_width
    assert sim.steps.max() < sim.horizon  # every episode ends with a decision


def test_batched_actions_are_the_policys_actions():
    problem = default_problem(config=ProblemConfig(n_viewpoints=8, hypotheses=HypothesisConfig(n_yaw=3)))
    model = problem.to_momdp()
    policy = solve(model, SolverConfig(time_limit_s=1.0)).policy
    rng = np.random.default_rng(0)
    xs = rng.integers(0, model.n_x, 300)
    beliefs = rng.dirichlet(np.ones(model.n_y), 300)
    chosen = _Actions(policy)(xs, beliefs)
    assert [policy.action(int(x), b) for x, b in zip(xs, beliefs)] == chosen.tolist()


def test_a_deterministic_reward_stream_is_summed_exactly_up_to_the_cut():
    # one state, one action paying 1 forever: the return is Σ_{t<H} γᵗ, with no sampling noise
    model = Momdp(np.ones((1, 1, 1)), np.ones((1, 1), bool), np.zeros((1, 1), np.int64), np.ones((1, 1, 1)), None,
                  0.9, np.ones(1), np.ones(1))  # fmt: skip
    policy = AlphaPolicy.from_model(model, [[9.0]], [0])  # the continuation γ·V = 0.9·10
    sim = simulate(model, policy, 5, tolerance=1e-4)
    h, cut = horizon(model, 1e-4)
    assert sim.horizon == h and cut <= 1e-4 and sim.half_width == 0.0
    np.testing.assert_allclose(sim.returns, (1 - 0.9**h) / (1 - 0.9))
    assert abs(sim.mean - 10.0) <= cut + 1e-12


def test_tagged_episodes_stop_early_and_seeds_repeat():
    model = tag_problem(rectangle(2, 3)).to_momdp()
    policy = solve(model, SolverConfig(time_limit_s=1.0)).policy
    a, b = simulate(model, policy, 200, seed=3), simulate(model, policy, 200, seed=3)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert a.steps.max() < a.horizon  # the opponent gets tagged; nothing is left to collect
    assert not np.array_equal(a.returns, simulate(model, policy, 200, seed=4).returns)


def test_bad_requests_are_refused():
    model = read_pomdp(FIX / "tiger.pomdp").to_momdp()
    policy = solve(model, SolverConfig(time_limit_s=0.2)).policy
    with pytest.raises(ConfigError, match=">= 1"):
        simulate(model, policy, 0)
    with pytest.raises(ConfigError, match="shape"):
        simulate(tag_problem(rectangle(1, 3)).to_momdp(), policy, 10)
    with pytest.raises(ConfigError, match="tolerance"):
        simulate(model, policy, 10, tolerance=0.0)

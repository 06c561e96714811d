import numpy as np
import pytest

from planning.episode.simulate import LABEL, simulate_episode, sweep
from planning.model.hypotheses import HypothesisConfig
from planning.model.problem import ProblemConfig, default_problem
from planning.policies.factory import make_policy
from planning.solver.point_based import SolverConfig, solve


@pytest.fixture(scope="module")
def setup():
    problem = default_problem(config=ProblemConfig(n_viewpoints=16, hypotheses=HypothesisConfig(n_yaw=4)))
    res = solve(problem.to_momdp(), SolverConfig(max_trials=25, time_limit_s=300))
    return problem, res


def test_episode_accounting(setup):
    problem, res = setup
    pol = make_policy("gmi", problem)
    ep = simulate_episode(problem, pol, true_hypothesis=1, start=3, rng=np.random.default_rng(0))
    assert ep.label == LABEL == "model-sampled"
    assert ep.path[0] == 3 and ep.measurements == len(ep.path)
    moves = sum(problem.movement[a, b] for a, b in zip(ep.path[:-1], ep.path[1:]))
    assert ep.movement == pytest.approx(moves)
    assert ep.decision_cost == problem.decision_cost[ep.decided, 1]
    assert ep.total == pytest.approx(ep.measurements * problem.g0 + ep.movement + ep.decision_cost)
    static = simulate_episode(problem, make_policy("static", problem), 1, 3, np.random.default_rng(0))
    assert static.measurements == 1 and static.movement == 0.0


def test_same_seed_same_episode(setup):
    problem, res = setup
    pol = make_policy("random", problem)
    a = simulate_episode(problem, pol, 2, 0, np.random.default_rng(7))
    b = simulate_episode(problem, pol, 2, 0, np.random.default_rng(7))
    assert a == b


def test_mask_is_honoured_in_episodes(setup):
    problem, res = setup
    mask = np.zeros(16, bool)
    mask[::2] = True
    for name in ("random", "gmi", "nvp"):
        pol = make_policy(name, problem, res.policy)
        for seed in range(5):
            ep = simulate_episode(problem, pol, seed % 5, 0, np.random.default_rng(seed), mask=mask)
            assert all(mask[x] for x in ep.path[1:])


def test_nvp_is_no_worse_than_the_baselines_on_the_model(setup):
    problem, res = setup
    pols = {n: make_policy(n, problem, res.policy) for n in ("static", "random", "gmi", "nvp")}
    sw = sweep(problem, pols, episodes_per_hypothesis=60, seed=11)
    assert sw.label == "model-sampled" and "model-sampled" in sw.to_markdown()
    for other in ("static", "random", "gmi"):
        diff, half = sw.paired_difference("nvp", other)
        assert diff <= half, (other, diff, half)  # NVP's mean total cost ≤ the other's, within sampling error
    s = sw.summaries["nvp"]
    assert s.episodes == 60 * 5 and 0 <= s.accuracy <= 1
    assert sw.to_json()["policies"]["nvp"]["total_cost"]["mean"] == pytest.approx(s.total_mean)
    # The simulated POMDP cost of NVP is close to what its lower bound promises (discounting aside).
    assert s.model_cost_mean <= -res.lower_bound * 1.25 + 0.5

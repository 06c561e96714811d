import numpy as np
import pytest

from nvp.errors import InputError
from planning.episode.simulate import LABEL, simulate_episode, sweep
from planning.model.belief import update
from planning.model.hypotheses import HypothesisConfig, best_decision
from planning.model.problem import ProblemConfig, default_problem
from planning.policies.base import Action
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


class Stubborn:
    """Moves to viewpoint 1 whatever the mask says, and never decides."""

    name = "stubborn"

    def reset(self, rng):
        pass

    def act(self, x, belief, visited, mask):
        return Action("move", 1)


def test_max_steps_forces_the_least_cost_decision_and_charges_every_move(setup):
    problem, _ = setup
    ep = simulate_episode(problem, Stubborn(), 2, 0, np.random.default_rng(3), max_steps=4)
    assert ep.forced and ep.measurements == 4 and ep.path == (0, 1, 1, 1)
    assert ep.movement == pytest.approx(problem.movement[0, 1])  # staying in place moves nowhere
    stays = problem.move_cost[0, 1] + 2 * problem.move_cost[1, 1]  # the POMDP charges staying (g₀ surcharge)
    assert ep.model_cost == pytest.approx(problem.g0 + stays + ep.decision_cost)
    # The forced decision is the least-cost one for the belief after the four observations.
    rng = np.random.default_rng(3)
    cdf = np.cumsum(problem.h[:, 2, :], axis=1)
    p = problem.prior
    for x in ep.path:
        z = min(int(np.searchsorted(cdf[x], rng.random() * cdf[x, -1], side="right")), problem.h.shape[2] - 1)
        p = update(p, problem.h[x, :, z])
    assert ep.decided == best_decision(p, problem.decision_cost)[0]


def test_a_policy_moving_to_a_masked_viewpoint_is_an_error(setup):
    problem, _ = setup
    mask = np.ones(problem.n_viewpoints, bool)
    mask[1] = False
    with pytest.raises(InputError, match="masked viewpoint 1"):
        simulate_episode(problem, Stubborn(), 0, 0, np.random.default_rng(0), mask=mask)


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

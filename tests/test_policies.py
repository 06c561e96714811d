import numpy as np
import pytest

from nvp.errors import ConfigError, InputError
from planning.model.hypotheses import HypothesisConfig
from planning.model.problem import ProblemConfig, default_problem
from planning.policies.base import Action
from planning.policies.baselines import GreedyMIPolicy, RandomWalkPolicy, StaticPolicy, mutual_information
from planning.policies.factory import make_policy
from planning.policies.nvp import NvpPolicy
from planning.solver.point_based import SolverConfig, solve


@pytest.fixture(scope="module")
def problem():
    return default_problem(config=ProblemConfig(n_viewpoints=12, hypotheses=HypothesisConfig(n_yaw=4)))


@pytest.fixture(scope="module")
def nvp(problem):
    return NvpPolicy(problem, solve(problem.to_momdp(), SolverConfig(max_trials=10)).policy)


def test_static_decides_the_least_expected_cost_hypothesis(problem):
    p = np.array([0.3, 0.1, 0.1, 0.1, 0.4])
    assert StaticPolicy(problem).act(0, p, {0}, None) == Action("decide", 4)


def test_random_walk_stops_at_0_6_and_otherwise_moves_to_a_nearest_unvisited_allowed_view(problem):
    pol = RandomWalkPolicy(problem)
    pol.reset(np.random.default_rng(1))
    assert pol.act(0, np.array([0.05, 0.6, 0.1, 0.1, 0.15]), {0}, None) == Action("decide", 1)
    uniform = np.full(5, 0.2)
    mask = np.ones(12, bool)
    mask[3] = False
    for _ in range(20):
        a = pol.act(0, uniform, {0, 1}, mask)
        assert a.kind == "move" and a.index not in (0, 1, 3)
        d = problem.movement[0]
        allowed = [i for i in range(12) if i not in (0, 1, 3)]
        assert d[a.index] <= 1.2 * min(d[allowed]) + 1e-9
    # Nothing left to visit: decide.
    assert pol.act(0, uniform, set(range(12)), None).kind == "decide"


def test_random_walk_is_reproducible(problem):
    a, b = RandomWalkPolicy(problem), RandomWalkPolicy(problem)
    a.reset(np.random.default_rng(5))
    b.reset(np.random.default_rng(5))
    u = np.full(5, 0.2)
    assert [a.act(2, u, {2}, None) for _ in range(5)] == [b.act(2, u, {2}, None) for _ in range(5)]


def test_mutual_information_matches_the_papers_sum(problem):
    p = np.array([0.4, 0.2, 0.2, 0.1, 0.1])
    mi = mutual_information(problem.h, p)
    x = 5
    h = problem.h[x]
    pz = p @ h
    brute = sum(p[c] * h[c, z] * np.log2(h[c, z] / pz[z]) for c in range(5) for z in range(h.shape[1]))
    assert mi[x] == pytest.approx(brute)
    assert np.all(mi >= -1e-12) and np.all(mi <= np.log2(5) + 1e-9)


def test_gmi_picks_the_most_information_per_cost_among_allowed_unvisited(problem):
    pol = GreedyMIPolicy(problem)
    p = np.full(5, 0.2)
    score = mutual_information(problem.h, p) / problem.move_cost[0]
    mask = np.ones(12, bool)
    best = int(np.argmax(np.where(np.arange(12) == 0, -np.inf, score)))
    assert pol.act(0, p, {0}, None) == Action("move", best)
    mask[best] = False
    a = pol.act(0, p, {0}, mask)
    assert a.kind == "move" and a.index not in (0, best)
    assert pol.act(0, np.array([0.7, 0.1, 0.1, 0.05, 0.05]), {0}, None) == Action("decide", 0)


def test_nvp_decides_when_sure_and_honours_masks(problem, nvp):
    sure = np.array([0.996, 0.001, 0.001, 0.001, 0.001])
    assert nvp.act(3, sure, {3}, None) == Action("decide", 0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        mask = rng.random(12) < 0.4
        mask[0] = True
        a = nvp.act(int(rng.integers(12)), rng.dirichlet(np.ones(5)), set(), mask)
        assert a.kind == "decide" or mask[a.index]
    a = nvp.act(0, np.full(5, 0.2), {0}, None)
    assert a.kind == "move"  # uniform belief: worth looking


def test_nvp_resolve_on_a_new_mask(problem, nvp):
    pol = NvpPolicy(problem, nvp.policy, on_mask_change="resolve", resolve_time_s=2.0)
    mask = np.ones(12, bool)
    mask[6:] = False
    a = pol.act(0, np.full(5, 0.2), {0}, mask)
    assert a.kind == "decide" or a.index < 6
    assert len(pol._solved) == 2


def test_factory_and_errors(problem, nvp):
    assert make_policy("gmi", problem).name == "gmi"
    assert make_policy("nvp", problem, nvp.policy).name == "nvp"
    for name, cls in (("static", StaticPolicy), ("random", RandomWalkPolicy), ("gmi", GreedyMIPolicy)):
        assert type(make_policy(name, problem)) is cls
    made = make_policy("nvp", problem, nvp.policy)
    assert isinstance(made, NvpPolicy) and made.policy is nvp.policy
    with pytest.raises(ConfigError):
        make_policy("nvp", problem)
    with pytest.raises(InputError):
        make_policy("oracle", problem)
    # A uniform belief with nothing visited is valid input: static decides the least expected cost
    # (every decision's is the same there, and the tie goes to the dummy hypothesis).
    uniform = np.full(5, 0.2)
    assert StaticPolicy(problem).act(0, uniform, set(), None) == Action("decide", 4)
    # A mask of the wrong size is refused by every policy that reads it.
    for pol in (RandomWalkPolicy(problem), GreedyMIPolicy(problem), nvp):
        with pytest.raises(InputError, match="mask must be"):
            pol.act(0, uniform, set(), np.ones(3, bool))
    for pol in (StaticPolicy(problem), RandomWalkPolicy(problem), GreedyMIPolicy(problem), nvp):
        with pytest.raises(InputError):
            pol.act(0, np.array([0.5, np.nan, 0.5, 0.0, 0.0]), {0}, None)
        with pytest.raises(InputError):
            pol.act(0, np.full(3, 1 / 3), {0}, None)
    other = default_problem(config=ProblemConfig(n_viewpoints=8, hypotheses=HypothesisConfig(n_yaw=4)))
    with pytest.raises(InputError):
        NvpPolicy(other, nvp.policy)


def test_with_no_evidence_either_way_nothing_is_declared_of_interest(problem, nvp):
    # At the uniform prior every decision costs the same (λJ_D is the same for every mistake); the
    # first least-cost decision used to be H(c, 0°), so an object never measured informatively with
    # no move left was reported as an object of interest.
    from planning.model.hypotheses import best_decision, break_decision_tie
    from planning.policies.occlusion_aware import OcclusionAwareNvpPolicy

    m, null = problem.n_hypotheses, problem.n_hypotheses - 1
    uniform = np.full(m, 1.0 / m)
    e = problem.decision_cost @ uniform
    assert np.ptp(e) < 1e-9 and int(np.argmin(e)) == 0  # a tie, which argmin gives to H(c, 0°)
    assert best_decision(uniform, problem.decision_cost)[0] == null
    assert StaticPolicy(problem).act(0, uniform, {0}, None) == Action("decide", null)
    no_moves = np.zeros(12, dtype=bool)
    assert nvp.act(3, uniform, {3}, no_moves) == Action("decide", null)
    occ = OcclusionAwareNvpPolicy(problem, nvp.policy, lambda psi: problem.h)
    assert occ.act(3, uniform, {3}, no_moves) == Action("decide", null)
    # evidence, however slight, decides as before
    tilted = uniform + 1e-3 * (np.arange(m) == 1) - 1e-3 * (np.arange(m) == null)
    assert best_decision(tilted, problem.decision_cost)[0] == 1
    assert nvp.act(3, tilted, {3}, no_moves) == Action("decide", 1)
    assert break_decision_tie(2, np.array([1.0, 1.0, 0.5, 0.5 + 1e-6, 9.0])) == 2

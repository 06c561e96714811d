"""Occlusion-aware planning (issue 16): the predicted ψ̂ from the perceived scene, the policy that
plans with it, and the benchmark's planner bookkeeping."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from nvp.scene import Table
from perception.occlusion import BOTTOM, FULL, NONE
from perception.occlusion_prediction import occluder_points, predict_states
from perception.segmentation import TableOccupancyGrid
from planning.model.hypotheses import HypothesisConfig, HypothesisSet
from planning.model.problem import ProblemConfig, default_problem
from planning.policies.occlusion_aware import OcclusionAwareNvpPolicy
from planning.solver.point_based import SolverConfig, solve
from planning.studies.planner_comparison import compare_planners, comparison_markdown
from planning.studies.tabletop import TabletopConfig, own_measurements, predicted_and_measured, tabletop_tasks

H = Table().height


def box(x: float, y: float, dx: float, dy: float, top: float, step: float = 0.004) -> np.ndarray:
    """(N, 3) the surface points of an axis-aligned box standing on the table."""
    xs = np.arange(x - dx, x + dx + 1e-9, step)
    ys = np.arange(y - dy, y + dy + 1e-9, step)
    zs = np.arange(H + 0.01, H + top + 1e-9, step)
    faces = [
        np.stack(np.meshgrid(xs, [y - dy, y + dy], zs), -1).reshape(-1, 3),
        np.stack(np.meshgrid([x - dx, x + dx], ys, zs), -1).reshape(-1, 3),
        np.stack(np.meshgrid(xs, ys, [H + top]), -1).reshape(-1, 3),
    ]
    return np.concatenate(faces)


@pytest.fixture(scope="module")
def scene() -> TableOccupancyGrid:
    """An object at (0.5, 0) (id 0), a tall wall on its −x side (1) and a low box on its −y side (2)."""
    grid = TableOccupancyGrid(Table())
    ids = grid.associate(
        [
            SimpleNamespace(points_world=box(0.5, 0.0, 0.04, 0.04, 0.15)),
            SimpleNamespace(points_world=box(0.38, 0.0, 0.02, 0.2, 0.4)),
            SimpleNamespace(points_world=box(0.5, -0.15, 0.08, 0.02, 0.09)),
        ]
    )
    assert ids == [0, 1, 2]
    return grid


def test_occluders_are_the_other_objects_filled_from_the_table_to_their_top(scene):
    occ = occluder_points(scene, 0)
    assert len(occ) > len(scene.object_points(1)) + len(scene.object_points(2))  # clouds + column samples
    assert not np.any((np.abs(occ[:, 0] - 0.5) < 0.05) & (np.abs(occ[:, 1]) < 0.05))  # nothing of object 0
    assert occ[:, 2].max() <= H + 0.4 + 1e-9 and occ[:, 2].min() < H + 0.01


def test_a_view_through_the_wall_is_fully_occluded_and_an_open_one_is_not(scene):
    c = scene.object_centroid(0)
    eyes = c + np.array([[-0.5, 0.0, 0.05], [0.5, 0.0, 0.05], [0.0, -0.5, 0.0], [0.0, 0.5, 0.0]])
    psi = predict_states(scene.object_points(0), occluder_points(scene, 0), c, eyes)
    # through the wall: nothing; from the open side: all of it; over the low box: its lower part is hidden
    assert psi.tolist() == [FULL, NONE, BOTTOM, NONE]
    # without occluders every view sees the object
    assert predict_states(scene.object_points(0), np.zeros((0, 3)), c, eyes).tolist() == [NONE] * 4


def test_no_points_nothing_measurable():
    assert predict_states(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(3), np.ones((2, 3))).tolist() == [FULL, FULL]


@pytest.fixture(scope="module")
def solved():
    problem = default_problem(config=ProblemConfig(n_viewpoints=12, hypotheses=HypothesisConfig(n_yaw=4)))
    return problem, solve(problem.to_momdp(), SolverConfig(max_trials=10)).policy


def uniform_for(problem):
    return np.full(problem.h.shape, 1.0 / problem.n_observations)


def test_without_prediction_it_is_the_solved_policy(solved):
    problem, alpha = solved
    pol = OcclusionAwareNvpPolicy(problem, alpha, lambda psi: problem.h)
    p = np.array([0.4, 0.1, 0.1, 0.1, 0.3])
    nx = problem.n_viewpoints
    a = alpha.action(0, p, None)
    want = ("move", a) if a < nx else ("decide", a - nx)
    got = pol.act(0, p, {0}, None)
    assert (got.kind, got.index) == want


def test_a_fully_occluded_viewpoint_is_never_a_move_and_a_partial_one_loses_its_backup(solved):
    problem, alpha = solved
    blurred = 0.5 * problem.h + 0.5 * uniform_for(problem)  # a partial state's model: less informative
    models = {NONE: problem.h, 1: blurred, FULL: uniform_for(problem)}
    pol = OcclusionAwareNvpPolicy(problem, alpha, lambda psi: models[psi])
    p = np.full(5, 0.2)
    pol.set_occlusion(np.zeros(12, dtype=np.int64))
    first = pol.act(0, p, {0}, None)
    assert first.kind == "move"
    assert pol.last_q is not None
    assert np.array_equal(pol.last_q, alpha.q_values(0, p, None))  # nothing predicted occluded: the solved policy
    psi = np.zeros(12, dtype=np.int64)
    psi[first.index] = FULL
    x2 = (first.index + 1) % 12
    psi[x2] = 1
    pol.set_occlusion(psi)
    again = pol.act(0, p, {0}, None)
    assert not (again.kind == "move" and again.index == first.index)
    assert pol.last_q[first.index] == -np.inf
    # the correction by hand: Q_L − [B(ψ∅) − B(ψ̂)], B_h = γ Σ_z P_h(z) V_L(x', posterior)
    allowed = np.r_[psi != FULL, np.ones(5, bool)]

    def backup(h):
        joint = p[:, None] * h
        pz = joint.sum(0)
        v = [alpha.q_values(x2, joint[:, z] / pz[z], allowed).max() for z in range(len(pz))]
        return alpha.discount * float(pz @ np.array(v))

    want = alpha.q_values(0, p, allowed)[x2] - (backup(problem.h[x2]) - backup(blurred[x2]))
    assert pol.last_q[x2] == pytest.approx(want, rel=1e-9)
    assert backup(problem.h[x2]) > backup(blurred[x2])  # the occlusion costs information


def test_every_viewpoint_occluded_means_decide(solved):
    problem, alpha = solved
    pol = OcclusionAwareNvpPolicy(problem, alpha, lambda psi: uniform_for(problem))
    pol.set_occlusion(np.full(12, FULL))
    assert pol.act(0, np.full(5, 0.2), {0}, None).kind == "decide"


def test_planner_tasks_share_seeds_and_keep_the_sequential_keys():
    seq = tabletop_tasks(TabletopConfig(setups=2, reps=1))
    both = tabletop_tasks(TabletopConfig(setups=2, reps=1, planner="both"))
    assert [t.key for t in seq] == ["00-00", "01-00"]
    assert [t.key for t in both] == [
        "00-00",
        "occlusion-00-00",
        "joint-00-00",
        "01-00",
        "occlusion-01-00",
        "joint-01-00",
    ]
    assert [t.payload["planner"] for t in both] == ["sequential", "occlusion", "joint"] * 2
    assert both[0].payload["seed"] == both[2].payload["seed"] and both[0].payload["setup"] == both[2].payload["setup"]


def test_own_measurements_and_the_predicted_measured_pairs():
    steps = [
        {"kind": "measure_turned", "object": 1, "psi": 0},
        {"kind": "move", "object": 0, "predicted_psi": 2},
        {"kind": "measure", "object": 0, "psi": 2},
        {"kind": "measure_turned", "object": 1, "psi": 1},
        {"kind": "move", "object": 0, "predicted_psi": 0},
        {"kind": "measure", "object": 0, "psi": 4},
        {"kind": "move", "object": 1},
        {"kind": "measure", "object": 1, "psi": 0},
    ]
    assert own_measurements(steps) == {0: 2, 1: 1}
    assert predicted_and_measured(steps) == [[2, 2], [0, 4]]


def test_the_comparison_pairs_episodes_and_says_what_is_significant():
    stack = SimpleNamespace(hypotheses=HypothesisSet.from_config(HypothesisConfig(interest=("bottle",), n_yaw=2)))

    def rec(planner: str, setup: int, cost: float) -> dict:
        o = {"true": 2, "decided_index": 2, "measurements": 3, "own_measurements": 1, "movement": 0.5}
        o2 = {"true": 0, "decided_index": 0, "measurements": 2, "own_measurements": 2, "movement": 1.0}
        return {
            "planner": planner,
            "setup": setup,
            "rep": 0,
            "summary": {"wall_s": 10.0 + setup},
            "objects": [
                o | {"total_cost": cost, "own_total_cost": cost - 2},
                o2 | {"total_cost": cost, "own_total_cost": cost},
            ],
            "plan_s": [0.1, 0.3] if planner == "occlusion" else [],
            "own_psi": {"0": 2, "15": 1},
            "own_no_observation": 1,
            "psi_predicted_measured": [[0, 0], [2, 0]] if planner == "occlusion" else [],
        }

    records = [rec("sequential", s, 10.0 + s) for s in range(4)] + [
        rec("occlusion", s, 8.0 + s + 0.1 * (s % 2)) for s in range(4)
    ]
    cmp = compare_planners(records, stack)
    seq, occ = cmp["planners"]["sequential"], cmp["planners"]["occlusion"]
    assert seq["objects"] == occ["objects"] == 8
    assert seq["true_positive"]["percent"] == 100.0 and seq["true_negative"]["percent"] == 100.0
    d = cmp["differences"]["occlusion"]["total_cost"]
    assert d["n"] == 4 and d["mean"] == pytest.approx(-1.95) and d["significant"]
    assert not cmp["differences"]["occlusion"]["true_positive"]["significant"]
    assert occ["plan_s"] == {"steps": 8, "median": pytest.approx(0.2), "max": pytest.approx(0.3)}
    assert occ["psi_prediction"]["agree"] == 0.5
    assert seq["own_measurements_psi"] == {"measurements": 12, "psi_none": 8, "psi_full": 4, "no_observation": 4}
    text = comparison_markdown(cmp)
    assert "| | sequential | occlusion |" in text and "significant" in text


def test_the_planner_option_needs_nvp(capsys):
    from launch_scripts.cli import main

    assert main(["benchmark", "tabletop", "--planner", "occlusion", "--policy", "gmi"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--planner occlusion" in err[0]


class OnceSeen:
    """An observation source that measures object 0 at the first capture only (then it is hidden)."""

    def __init__(self, problem) -> None:
        self.problem, self.captures = problem, 0

    def sense(self, episode) -> None:
        self.captures += 1
        if self.captures == 1:
            episode.update_belief(episode.evaluation(0), 0, np.ones(self.problem.n_hypotheses))

    def centroid(self, oid: int) -> np.ndarray:
        return np.zeros(3)

    def view_radius(self, oid: int, rho: float) -> float:
        return rho

    def explore(self, episode) -> str | None:
        return "table explored"

    def conclude(self, episode, evaluation) -> None:
        pass


def test_a_viewpoint_whose_capture_missed_the_object_is_full_for_it_and_never_revisited(solved):
    from planning.episode.episode import Episode

    problem, alpha = solved
    models = {NONE: problem.h, FULL: uniform_for(problem)}
    calls: list[int] = []

    def predict(oid: int) -> np.ndarray:
        calls.append(oid)
        return np.zeros(problem.n_viewpoints, dtype=np.int64)

    def episode(predict_occlusion):
        ep = Episode(
            OnceSeen(problem),
            problem,
            lambda: OcclusionAwareNvpPolicy(problem, alpha, lambda psi: models[psi]),
            np.random.default_rng(0),
            problem.movement,
            max_iterations=40,
            predict_occlusion=predict_occlusion,
        )
        ep.run()
        return ep

    ep = episode(predict)
    ev = ep.tracks[0]
    assert ev.decided is not None and calls and ev.measurements == 1
    assert len(ep.unseen[0]) >= 1 and ep.t < 40  # every miss masks its viewpoint: no loop to the iteration limit
    assert ev.target in ep.unseen[0]
    # without the prediction (the paper's planning) the policy sends the sensor to the same hidden view again
    blind = episode(None)
    assert blind.t == 39 and blind.stop_reason == "iteration limit" and not blind.unseen


@pytest.mark.parametrize("masked", [True, False])
def test_the_sequential_planner_is_not_offered_a_viewpoint_whose_capture_missed_the_object(solved, masked):
    # Before, the paper's planner chose the same move again at every capture until the iteration
    # limit (23 of 120 default-model cluttered-table episodes); without a mask nothing can be withheld.
    from planning.episode.episode import Episode
    from planning.policies.nvp import NvpPolicy

    problem, alpha = solved
    ep = Episode(
        OnceSeen(problem),
        problem,
        lambda: NvpPolicy(problem, alpha),
        np.random.default_rng(0),
        problem.movement,
        max_iterations=40,
        mask=np.ones(problem.n_viewpoints, dtype=bool) if masked else None,
    )
    ep.run()
    ev = ep.tracks[0]
    assert ev.decided is not None and ev.measurements == 1
    if masked:
        assert ep.t < 39 and ep.stop_reason == "table explored" and ep.unseen[0]
        assert not ev.mask[sorted(ep.unseen[0])].any() and ev.unreachable == []
    else:
        assert ep.t == 39 and ep.stop_reason == "iteration limit" and not ep.unseen


def test_every_occlusion_state_is_built_before_the_first_step_and_only_once():
    from perception.occlusion import FULL, N_STATES, NONE
    from planning.episode.occlusion_planning import OcclusionModels

    built: list[int] = []
    h = np.full((3, 2, 4), 0.25)

    def planning_model(directions, hypotheses, psi):
        built.append(psi)
        return np.full(h.shape, 0.25)

    stack = SimpleNamespace(
        problem=SimpleNamespace(h=h, n_observations=4),
        observation_model=SimpleNamespace(planning_model=planning_model),
        directions=np.eye(3),
        hypothesis_tuples=[],
    )
    models = OcclusionModels(stack)  # type: ignore[arg-type]
    models.prepare()
    assert sorted(built) == [s for s in range(N_STATES) if s not in (NONE, FULL)]  # ψ∅ is h, full is uniform
    models.prepare()
    models(3)
    assert len(built) == N_STATES - 2 and models(NONE) is h

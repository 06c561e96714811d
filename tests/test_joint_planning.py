"""The joint planner (issue 16, item 2): the others' expected risk reduction, which objects a view
frames, the re-ranked moves; and the single-object study's occlusion planner bookkeeping."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from test_occlusion_planning import H, box

from nvp.scene import Table
from perception.camera import CameraConfig
from perception.occlusion import FULL, NONE, OcclusionConfig
from perception.occlusion_prediction import in_view
from perception.segmentation import TableOccupancyGrid
from planning.episode.episode import Episode
from planning.episode.joint_planning import value_of_others
from planning.episode.single_object import KnownObject, object_cloud
from planning.model.hypotheses import HypothesisConfig, HypothesisSet
from planning.model.problem import ProblemConfig, default_problem
from planning.policies.base import Action
from planning.policies.joint import JointNvpPolicy, bayes_risk, expected_risk_reduction
from planning.policies.occlusion_aware import OcclusionAwareNvpPolicy
from planning.solver.alpha_policy import AlphaPolicy
from planning.studies.planner_comparison import compare_planners, comparison_markdown, single_object_records
from planning.studies.simulation import StudyConfig, study_tasks, table_method

NX = 12


@pytest.fixture(scope="module")
def problem():
    return default_problem(config=ProblemConfig(n_viewpoints=NX, hypotheses=HypothesisConfig(n_yaw=4)))


def tied_policy(problem) -> AlphaPolicy:
    """An alpha policy whose every move has the same value (−1) and every decision −100."""
    m = problem.n_hypotheses
    reward = np.zeros((NX, NX + m, m))
    reward[:, :NX] = -1.0
    reward[:, NX:] = -100.0
    key_of = np.tile(np.r_[np.arange(NX), -np.ones(m, dtype=np.int64)], (NX, 1))
    return AlphaPolicy(np.zeros((NX, m)), np.arange(NX), reward, np.ones((NX, NX + m), bool), key_of, 0.95)


def models(problem):
    uniform = np.full(problem.h.shape, 1.0 / problem.n_observations)
    blurred = 0.5 * problem.h + 0.5 * uniform
    return lambda psi: {NONE: problem.h, FULL: uniform}.get(psi, blurred)


def test_the_risk_reduction_is_zero_for_no_information_and_positive_for_a_view(problem):
    dc = problem.decision_cost
    p = np.full(problem.n_hypotheses, 1.0 / problem.n_hypotheses)
    uniform = np.full((1, *problem.h.shape[1:]), 1.0 / problem.n_observations)
    assert expected_risk_reduction(p, uniform, dc)[0] == pytest.approx(0.0, abs=1e-9)
    got = expected_risk_reduction(p, problem.h[:3], dc)
    assert np.all(got > 0) and np.all(got <= bayes_risk(p, dc) + 1e-9)
    # by hand: R(p) − Σ_z P(z) R(posterior)
    h = problem.h[1]
    pz = p @ h
    after = sum(pz[z] * bayes_risk(p * h[:, z] / pz[z], dc) for z in range(len(pz)) if pz[z] > 0)
    assert got[1] == pytest.approx(bayes_risk(p, dc) - after, rel=1e-9)
    certain = np.eye(problem.n_hypotheses)[0]
    assert expected_risk_reduction(certain, problem.h[:2], dc) == pytest.approx([0.0, 0.0], abs=1e-9)


@pytest.fixture(scope="module")
def table():
    """The current object 0 at (0.5, 0); two others (1, 2) at y = −0.35, on its −y side."""
    grid = TableOccupancyGrid(Table())
    ids = grid.associate(
        [
            SimpleNamespace(points_world=box(0.5, 0.0, 0.04, 0.04, 0.15)),
            SimpleNamespace(points_world=box(0.38, -0.35, 0.04, 0.04, 0.12)),
            SimpleNamespace(points_world=box(0.62, -0.35, 0.04, 0.04, 0.12)),
        ]
    )
    assert ids == [0, 1, 2]
    c = grid.object_centroid(0)
    # from +y the capture facing 0 frames 1 and 2 behind it; from +x it frames neither
    eyes = c + 0.5 * np.array([[0.0, 0.8, 0.6], [1.0, 0.0, 0.0]])
    return grid, c, eyes


def test_which_objects_a_view_frames(table):
    grid, c, eyes = table
    others = np.array([grid.object_centroid(1), grid.object_centroid(2)])
    assert in_view(others, eyes, c, CameraConfig(), far=3.5).tolist() == [[True, True], [False, False]]
    assert in_view(others, eyes, c, CameraConfig(), far=0.3).tolist() == [[False, False], [False, False]]


def test_a_view_of_two_undecided_objects_beats_one_of_the_current_object_alone_when_its_values_tie(problem, table):
    grid, c, eyes = table
    p = np.full(problem.n_hypotheses, 1.0 / problem.n_hypotheses)
    dirs = np.array([[np.cos(a), np.sin(a), 0.5] for a in np.linspace(0, 2 * np.pi, NX, endpoint=False)])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    worth = value_of_others(
        grid, [(1, p), (2, p)], c, eyes, dirs, models(problem), problem.decision_cost, CameraConfig(), OcclusionConfig()
    )
    assert worth[0] > 0 and worth[1] == 0.0
    decided = value_of_others(
        grid,
        [(1, np.eye(5)[0])],
        c,
        eyes,
        dirs,
        models(problem),
        problem.decision_cost,
        CameraConfig(),
        OcclusionConfig(),
    )
    assert decided.tolist() == [0.0, 0.0]  # an object already certain gains nothing

    seen_two, only_current = 5, 0  # viewpoint 5 is the +y view, 0 the +x one; every move ties for object 0

    def value_at(xs: np.ndarray) -> np.ndarray:
        return np.array([worth[0] if x == seen_two else worth[1] if x == only_current else 0.0 for x in xs])

    alpha = tied_policy(problem)
    joint = JointNvpPolicy(problem, alpha, models(problem))
    joint.set_occlusion(np.zeros(NX, dtype=np.int64))
    joint.set_others(value_at)
    got = joint.act(3, p, {3}, None)
    assert joint.last_own is not None and joint.last_own.index == only_current  # the own policy's tie-break
    assert (got.kind, got.index) == ("move", seen_two)
    assert joint.others is not None and joint.others[seen_two] == pytest.approx(worth[0])
    # nothing for the others: the occlusion-aware policy's own move
    joint.set_others(lambda xs: np.zeros(len(xs)))
    own = OcclusionAwareNvpPolicy(problem, alpha, models(problem))
    own.set_occlusion(np.zeros(NX, dtype=np.int64))
    assert joint.act(3, p, {3}, None) == own.act(3, p, {3}, None)


def test_every_object_a_view_frames_is_charged_its_measurement(problem, table):
    grid, c, eyes = table
    dirs = np.array([[np.cos(a), np.sin(a), 0.5] for a in np.linspace(0, 2 * np.pi, NX, endpoint=False)])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)

    def worth(others, g0):
        return value_of_others(
            grid, others, c, eyes, dirs, models(problem), problem.decision_cost, CameraConfig(), OcclusionConfig(),
            measurement_cost=g0,
        )  # fmt: skip

    certain = np.eye(problem.n_hypotheses)[0]
    # an object with nothing left to learn costs its measurement where the view frames it, nothing elsewhere
    assert worth([(1, certain)], 1.0).tolist() == [-1.0, 0.0]
    p = np.full(problem.n_hypotheses, 1.0 / problem.n_hypotheses)
    free, charged = worth([(1, p), (2, p)], 0.0), worth([(1, p), (2, p)], 1.0)
    measured = free[0] - charged[0]  # one g₀ per object measured from there: 1 or 2 of them
    assert charged[1] == 0.0 and measured == pytest.approx(round(measured)) and round(measured) in (1, 2)


class _StopWhenSure:
    """Decides the most probable hypothesis once it has 0.9, else moves on."""

    name = "stop-when-sure"

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, x, belief, visited, mask) -> Action:
        return Action("decide", int(np.argmax(belief))) if belief.max() >= 0.9 else Action("move", (x + 1) % NX)


class _Measures:
    """Every capture measures each undecided object with its fixed likelihood, from viewpoint 0."""

    def __init__(self, likelihoods: dict[int, np.ndarray]) -> None:
        self.likelihoods = likelihoods

    def sense(self, episode: Episode) -> None:
        for oid, likelihood in self.likelihoods.items():
            ev = episode.evaluation(oid)
            if ev.decided is None:
                episode.update_belief(ev, 0, likelihood)

    def centroid(self, oid: int) -> np.ndarray:
        return np.zeros(3)

    def conclude(self, episode: Episode, evaluation) -> None:
        pass


@pytest.mark.parametrize("in_passing", [True, False])
def test_an_object_measured_while_another_is_served_is_decided_as_soon_as_its_policy_would_stop(problem, in_passing):
    m = problem.n_hypotheses
    sure = np.full(m, 0.01)
    sure[2] = 1.0
    source = _Measures({0: sure, 1: sure, 2: np.ones(m)})  # 0 is served; 1 is clear after one look, 2 is not
    ep = Episode(
        source,  # type: ignore[arg-type]
        problem,
        _StopWhenSure,
        np.random.default_rng(0),
        np.ones((NX, NX)),
        decide_in_passing=in_passing,
    )
    ep.assign(0)
    ep.sense()
    decided = {oid: ev.decided for oid, ev in ep.tracks.items()}
    assert decided == ({0: None, 1: 2, 2: None} if in_passing else {0: None, 1: None, 2: None})
    assert [ev.measurements for ev in ep.tracks.values()] == [1, 1, 1]
    ep.sense()  # a decided object is not measured again
    assert ep.tracks[1].measurements == (1 if in_passing else 2)
    assert ep.tracks[0].decided is None  # the current object's decision is its own step's


def test_the_decision_stays_the_current_objects_own(problem):
    m = problem.n_hypotheses
    alpha = tied_policy(problem)
    reward = alpha.reward.copy()
    reward[:, NX + 2] = 0.0  # deciding hypothesis 2 beats every move
    alpha = AlphaPolicy(alpha.vectors, alpha.keys, reward, alpha.available, alpha.key_of, alpha.discount)
    joint = JointNvpPolicy(problem, alpha, models(problem))
    joint.set_others(lambda xs: np.full(len(xs), 1e6))
    got = joint.act(0, np.full(m, 1.0 / m), {0}, None)
    assert (got.kind, got.index) == ("decide", 2)


def test_the_single_object_source_perceives_the_same_cloud_it_measures():
    pts = np.concatenate([box(0.5, 0.0, 0.04, 0.04, 0.15), box(0.5, -0.2, 0.05, 0.02, 0.09)])
    center = np.array([0.5, 0.0, H + 0.075])
    stack = SimpleNamespace(directions=np.eye(3))
    src = KnownObject(SimpleNamespace(), stack, Table(), center, perceive=True)
    assert np.array_equal(src.perceive(pts), object_cloud(pts, center, Table()))
    assert src.grid is not None and src.grid.object_ids() == [0, 1] and src.grid_id == 0
    assert KnownObject(SimpleNamespace(), stack, Table(), center).grid is None


def test_the_simulation_studys_planners_share_seeds_and_keep_the_sequential_keys():
    seq = study_tasks(StudyConfig(reps=1, methods=("static", "nvp")), n_scenes=1)
    both = study_tasks(StudyConfig(reps=1, methods=("static", "nvp"), planner="both"), n_scenes=1)
    assert [t.key for t in seq] == ["000-00-static", "000-00-nvp"]
    assert [t.key for t in both] == ["000-00-static", "000-00-nvp", "occlusion-000-00-nvp"]
    assert [t.payload["planner"] for t in both] == ["sequential", "sequential", "occlusion"]
    assert [table_method(t.payload) for t in both] == ["static", "nvp", "nvp-occlusion"]


def test_single_object_lines_compare_as_one_object_episodes():
    def line(planner: str, scene: int, total: float) -> dict:
        return {
            "method": "nvp",
            "planner": planner,
            "scene": scene,
            "rep": 0,
            "true": 0,
            "decided": 0,
            "measurements": 3,
            "movement": 1.0,
            "total_cost": total,
            "wall_s": 1.0,
            "psis": [0, 0, 8],
        }

    lines = [line("sequential", s, 10.0 + s) for s in range(3)] + [line("occlusion", s, 9.0 + s) for s in range(3)]
    lines.append(line("sequential", 0, 99.0) | {"method": "static"})  # not NVP's: left out
    recs = single_object_records(lines)
    assert len(recs) == 6 and recs[0]["own_psi"] == {"0": 2, "8": 1}
    assert recs[0]["objects"][0]["own_total_cost"] == recs[0]["objects"][0]["total_cost"] == 10.0
    stack = SimpleNamespace(hypotheses=HypothesisSet.from_config(HypothesisConfig(interest=("bottle",), n_yaw=2)))
    d = compare_planners(recs, stack)["differences"]["occlusion"]["total_cost"]
    assert d["n"] == 3 and d["mean"] == pytest.approx(-1.0)
    psi = compare_planners(recs, stack)["planners"]["occlusion"]["own_measurements_psi"]
    assert psi == {"measurements": 9, "psi_none": 6, "psi_full": 0, "no_observation": None}  # z not kept: unknown


def test_the_simulation_studys_planner_option_needs_nvp(capsys):
    from launch_scripts.cli import main  # the CLI pulls in every command: only this test needs it

    assert main(["benchmark", "simulation", "--planner", "occlusion", "--methods", "gmi"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--planner occlusion" in err[0]


def test_the_joint_planner_is_compared_with_the_occlusion_planner_too():
    stack = SimpleNamespace(hypotheses=HypothesisSet.from_config(HypothesisConfig(interest=("bottle",), n_yaw=2)))

    def rec(planner: str, setup: int, cost: float) -> dict:
        o = {"true": 0, "decided_index": 0, "measurements": 3, "own_measurements": 1, "movement": 0.5}
        return {
            "planner": planner,
            "setup": setup,
            "rep": 0,
            "summary": {"wall_s": 1.0},
            "objects": [o | {"total_cost": cost, "own_total_cost": cost}],
            "others_moves": [4, 1] if planner == "joint" else [0, 0],
            "in_passing": 2 if planner == "joint" else 0,
        }

    costs = {"sequential": 10.0, "occlusion": 9.0, "joint": 7.5}
    cmp = compare_planners([rec(p, s, c + 0.1 * s * (p == "joint")) for s in range(3) for p, c in costs.items()], stack)
    assert cmp["differences"]["joint"]["total_cost"]["mean"] == pytest.approx(-2.4)
    assert cmp["joint_vs_occlusion"]["total_cost"]["mean"] == pytest.approx(-1.4)
    assert cmp["planners"]["joint"]["others_moves"] == {"moves": 12, "changed": 3}
    assert "others_moves" not in cmp["planners"]["occlusion"]
    text = comparison_markdown(cmp)
    assert "Differences joint − occlusion" in text and "| 3 of 12 |" in text
    assert cmp["planners"]["joint"]["in_passing"] == 6 and "in_passing" not in cmp["planners"]["sequential"]
    assert "| objects decided while the camera served another | – | – | 6 |" in text


def test_the_comparison_scores_the_final_estimates_too_and_leaves_them_out_of_old_records():
    stack = SimpleNamespace(hypotheses=HypothesisSet.from_config(HypothesisConfig(interest=("bottle",), n_yaw=2)))

    def rec(planner: str, setup: int, estimate: int | None) -> dict:
        # one bottle (true H(bottle, 0)) decided in the wrong bin; the refined pose's bin is `estimate`
        o = {"true": 0, "decided_index": 1, "measurements": 3, "own_measurements": 1, "movement": 0.5}
        o |= {"total_cost": 78.5, "own_total_cost": 76.5}
        if estimate is not None:
            cost = 75.0 * (estimate != 0)
            o |= {"estimate_index": estimate, "estimate_total_cost": 3.5 + cost, "own_estimate_total_cost": 1.5 + cost}
        return {"planner": planner, "setup": setup, "rep": 0, "summary": {"wall_s": 1.0}, "objects": [o]}

    # the joint planner's refined poses land in the true bin in 2 of 3 episodes, the sequential one's never
    recs = [rec("sequential", s, 1) for s in range(3)] + [rec("joint", s, 0 if s < 2 else 1) for s in range(3)]
    cmp = compare_planners(recs, stack)
    seq, joint = cmp["planners"]["sequential"], cmp["planners"]["joint"]
    assert seq["true_positive"]["k"] == joint["true_positive"]["k"] == 0  # the decisions: all wrong
    assert seq["estimate_true_positive"]["k"] == 0 and joint["estimate_true_positive"]["k"] == 2
    assert cmp["differences"]["joint"]["estimate_total_cost"]["mean"] == pytest.approx(-50.0)
    assert cmp["differences"]["joint"]["total_cost"]["mean"] == pytest.approx(0.0)
    text = comparison_markdown(cmp)
    assert "| true positives, yaw of the refined pose | 0.0 ± 0.0 % (0/3) | 66.7 ± 53.3 % (2/3) |" in text
    assert "- cost per object, the paper's accounting, yaw of the refined pose: -50.00" in text
    old = compare_planners([rec(p, s, None) for s in range(3) for p in ("sequential", "joint")], stack)
    assert "estimate_true_positive" not in old["planners"]["joint"]
    assert "estimate_total_cost" not in old["differences"]["joint"]
    assert "refined pose" not in comparison_markdown(old)


class _DecidesAtOnce:
    """Decides at every step (the solved policy at a belief it has no move left for)."""

    name = "decides-at-once"

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, x, belief, visited, mask) -> Action:
        return Action("decide", int(np.argmax(belief)))


def test_a_measurement_that_leaves_the_belief_as_it_was_decides_nothing_in_passing(problem):
    # A glimpse with nothing measurable (ψ = full, a flat likelihood) gives no reason to stop; before,
    # such an object could be decided in passing from its prior, never looked at for itself.
    m = problem.n_hypotheses
    tilted = np.ones(m)
    tilted[1] = 2.0
    source = _Measures({0: tilted, 1: tilted, 2: np.ones(m)})  # 0 is served; 2's measurements carry nothing
    ep = Episode(source, problem, _DecidesAtOnce, np.random.default_rng(0), np.ones((NX, NX)), decide_in_passing=True)  # type: ignore[arg-type]
    ep.assign(0)
    ep.sense()
    ep.sense()
    assert ep.tracks[1].decided == 1 and ep.tracks[1].measurements == 1  # evidence: decided in passing
    assert ep.tracks[2].decided is None and ep.tracks[2].measurements == 2  # none: it waits for its turn
    assert ep.tracks[0].decided is None

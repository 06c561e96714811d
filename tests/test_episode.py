"""Episodes end to end, on a one-object scene with small models (``--quick``)."""

import json

import numpy as np
import pytest

from nvp.scene import PlacedObject, Scene, Table, resting_pose

MODELS = ("handlebottle", "mug", "cerealbox")


@pytest.fixture(scope="module")
def objects_dir(small_objects):
    return small_objects(*MODELS)


@pytest.fixture(scope="module")
def stack(objects_dir):
    from planning.episode.detection_stack import database_and_config, load_detection_stack

    db, cfg = database_and_config(str(objects_dir), "handlebottle", quick=True)
    st = load_detection_stack(db, cfg, progress=False, workers=1)
    st.ensure_solved()
    return st


def one_object_scene(db, yaw=np.radians(120)):
    table = Table()
    return Scene(
        table, (PlacedObject("handlebottle", resting_pose(db.mesh("handlebottle")[0], table, 0.55, -0.30, yaw)),), "one"
    )


@pytest.mark.slow
def test_episode_cli_decides_and_writes_every_file(objects_dir, stack, tmp_path, capsys):
    from launch_scripts.cli import main

    scene_file = tmp_path / "one.json"
    scene_file.write_text(json.dumps(one_object_scene(stack.db).to_json()))
    out = tmp_path / "run"
    code = main(
        [
            "episode",
            "--quick",
            "--objects",
            str(objects_dir),
            "--interest",
            "handlebottle",
            "--scene",
            str(scene_file),
            "--out",
            str(out),
            "--json",
            "--seed",
            "3",
        ]
    )
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    for name in ("episode.json", "beliefs.png", "viewsphere_paths.png", "scene.png"):
        assert (out / name).stat().st_size > 500, name
    doc = json.loads((out / "episode.json").read_text())
    assert printed["totals"] == doc["totals"]
    assert len(doc["objects"]) == 1
    obj = doc["objects"][0]
    assert obj["decision"] is not None and obj["truth"]["name"] == "handlebottle"
    # The quick models tell the object of interest from the rest reliably (its orientation less so).
    assert obj["interest"] is True and obj["decision"].split("@")[0] == obj["truth"]["name"]
    assert doc["summary"]["decided_interest"] == 1 and doc["summary"]["missed"] == 0
    g0 = 1.0
    assert obj["total_cost"] == pytest.approx(obj["measurements"] * g0 + obj["movement"] + obj["decision_cost"])
    assert obj["measurements"] == len(obj["path"]) == len(obj["beliefs"])
    assert doc["totals"]["total_cost"] == pytest.approx(sum(o["total_cost"] for o in doc["objects"]))
    measures = [s for s in doc["steps"] if s["kind"].startswith("measure")]
    assert measures and all(
        len(s["q"]) == 7 and len(s["camera_pose"]) == 4 and "psi" in s and "belief" in s for s in measures
    )
    assert any(s["kind"] == "decide" for s in doc["steps"])
    for s in measures:
        np.testing.assert_allclose(sum(s["belief"]), 1.0, atol=1e-5)


def test_same_seed_same_result(stack):
    from planning.episode.episode import EpisodeConfig
    from planning.episode.run import SimulationSetup, simulate_episode

    scene = one_object_scene(stack.db)
    runs = [
        simulate_episode(scene, stack, EpisodeConfig(policy="gmi"), SimulationSetup(use_arm=False), seed=5)[0]
        for _ in range(2)
    ]

    def strip(r):
        return [(s["kind"], s.get("z"), s.get("viewpoint")) for s in r["steps"]]

    assert strip(runs[0]) == strip(runs[1])
    assert runs[0]["totals"] == runs[1]["totals"]
    (obj,) = runs[0]["objects"]
    assert obj["interest"] is True and obj["decision"].split("@")[0] == "handlebottle" == obj["truth"]["name"]


@pytest.mark.parametrize("name", ["mug", "cerealbox"])
def test_an_object_not_of_interest_is_decided_null(stack, name):
    from planning.episode.episode import EpisodeConfig
    from planning.episode.run import SimulationSetup, simulate_episode

    table = Table()
    scene = Scene(table, (PlacedObject(name, resting_pose(stack.db.mesh(name)[0], table, 0.55, -0.30)),), name)
    results, _ = simulate_episode(scene, stack, EpisodeConfig(policy="nvp"), SimulationSetup(use_arm=False), seed=5)
    (obj,) = results["objects"]
    assert obj["truth"]["name"] == name and obj["truth"]["hypothesis"] == "null"
    assert obj["decision"] == "null" and obj["interest"] is False
    assert obj["decision_cost"] == 0.0 and obj["pose"] is None  # no false alarm, nothing to refine
    assert results["summary"]["correct"] == 1 and results["summary"]["decided_interest"] == 0


def test_measurement_limit_forces_the_least_cost_decision(stack):
    from planning.episode.episode import EpisodeConfig
    from planning.episode.run import SimulationSetup, simulate_episode

    config = EpisodeConfig(policy="nvp", max_measurements=1)
    results, log = simulate_episode(one_object_scene(stack.db), stack, config, SimulationSetup(use_arm=False), seed=5)
    (obj,) = results["objects"]
    assert obj["measurements"] == 1 and obj["movement"] == 0.0 and len(obj["path"]) == 1
    (decide,) = [s for s in results["steps"] if s["kind"] == "decide"]
    assert decide["forced"] == "measurement limit" and decide["decision"] == obj["decision"]
    (track,) = log.tracks.values()
    assert track.forced == "measurement limit" and track.decided == obj["decided_index"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["episode", "--policy", "oracle"], "unknown policy 'oracle'"),
        (["episode", "--objects", "/nonexistent/objects", "--interest", "x"], "no such directory"),
        (["episode", "--scene", "tabletop:99"], "K must be in"),
        (["episode", "--scene", "/nonexistent/scene.json"], "does not exist"),
        (["episode", "--planner", "joint", "--policy", "static"], "--planner joint adapts the nvp policy"),
    ],
)
def test_bad_options_are_one_clear_line(argv, message, capsys):
    from launch_scripts.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


class Recorder:
    """A policy that records what it is asked and moves to viewpoint 2 (or decides 0 with 2 masked)."""

    name = "recorder"

    def __init__(self):
        self.calls = []

    def reset(self, rng):
        pass

    def act(self, x, belief, visited, mask):
        from planning.policies.base import Action

        self.calls.append((x, sorted(visited), mask.copy()))
        return Action("move", 2) if mask[2] else Action("decide", 0)


def test_object_evaluation_folds_measurements_and_applies_the_rules():
    from planning.episode.evaluation import ObjectEvaluation

    cost = np.array([[0.0, 10.0], [10.0, 0.0]])
    ev = ObjectEvaluation(0, np.array([0.5, 0.5]), np.ones(4, dtype=bool), Recorder())
    action, forced = ev.next_action(cost, max_measurements=3)
    assert forced == "no measurement" and action.kind == "decide"  # never measured: the prior decides
    assert ev.incorporate(1, np.array([0.9, 0.1]))
    assert ev.incorporate(1, np.array([0.9, 0.1]))
    np.testing.assert_allclose(ev.belief, [0.81 / 0.82, 0.01 / 0.82])
    assert ev.path == [1, 1] and ev.visited == [1] and ev.measurements == 2 and len(ev.beliefs) == 2
    assert not ev.incorporate(3, np.zeros(2))  # no evidence: the belief stays
    np.testing.assert_allclose(ev.beliefs[-1], ev.beliefs[-2])
    action, forced = ev.next_action(cost, max_measurements=3)
    assert (action.kind, action.index, forced) == ("decide", 0, "measurement limit")
    action, forced = ev.next_action(cost, max_measurements=12)
    assert (action.kind, action.index, forced) == ("move", 2, "")
    assert ev.policy.calls[-1][:2] == (3, [1, 3])
    ev.mark_unreachable(2)
    assert ev.unreachable == [2] and not ev.mask[2]
    action, _ = ev.next_action(cost, max_measurements=12)
    assert action.kind == "decide" and not ev.policy.calls[-1][2][2]  # the policy saw the masked viewpoint
    ev.moved(1, 0.25)
    assert ev.movement == 0.25 and ev.target == 1


def test_the_joint_planner_decides_the_objects_it_measures_in_passing(stack):
    from planning.episode.episode import EpisodeConfig
    from planning.episode.run import SimulationSetup, simulate_episode

    table, db = Table(), stack.db
    placed = [("handlebottle", 0.55, -0.30), ("mug", 0.55, -0.12), ("cerealbox", 0.70, -0.45)]
    scene = Scene(
        table, tuple(PlacedObject(n, resting_pose(db.mesh(n)[0], table, x, y, 0.3)) for n, x, y in placed), "three"
    )
    results, _ = simulate_episode(scene, stack, EpisodeConfig(planner="joint"), SimulationSetup(use_arm=False), seed=5)
    steps = results["steps"]
    passing = [s for s in steps if s["kind"] == "decide" and s.get("in_passing")]
    assert passing, [(s["kind"], s.get("object")) for s in steps]
    for d in passing:  # decided while the camera served another object (or explored), never measured again
        assert d["serving"] != d["object"]
        later = steps[steps.index(d) + 1 :]
        assert not [s for s in later if s["kind"].startswith("measure") and s["object"] == d["object"]]
    assert all(o["decision"] is not None for o in results["objects"])
    assert sorted(o["truth"]["name"] for o in results["objects"] if o["truth"]) == sorted(n for n, _, _ in placed)


@pytest.mark.parametrize("turn", ["fails", "misses the object"])
def test_an_object_seen_whose_turn_fails_is_measured_from_the_capture_it_was_seen_in(stack, monkeypatch, turn):
    # Before, such an object was tracked but never measured, so never entered pq, and ended the
    # episode undecided when no later capture framed it (10 % of the cluttered-table objects).
    from planning.episode.episode import EpisodeConfig
    from planning.episode.run import SimulationSetup, simulate_episode
    from planning.motion.rig import FreeCameraRig, RigMove
    from robot.arm_interface import Capture

    if turn == "fails":
        monkeypatch.setattr(FreeCameraRig, "look_at", lambda self, point: RigMove(False, self.pose.copy(), reason="x"))
    else:  # the turn succeeds, its capture comes back empty (a cloud lost on the wire)
        real_look_at = FreeCameraRig.look_at
        turned: list[bool] = []

        def look_at(self, point):
            turned.append(True)
            return real_look_at(self, point)

        def capture(self, real=FreeCameraRig.capture):
            cap = real(self)
            if turned:
                turned.clear()
                return Capture(np.zeros((0, 3)), cap.camera_pose, cap.stamp, np.zeros((0, 3)))
            return cap

        monkeypatch.setattr(FreeCameraRig, "look_at", look_at)
        monkeypatch.setattr(FreeCameraRig, "capture", capture)
    table, db = Table(), stack.db
    placed = [("handlebottle", 0.55, -0.30), ("mug", 0.55, -0.12), ("cerealbox", 0.70, -0.45)]
    scene = Scene(
        table, tuple(PlacedObject(n, resting_pose(db.mesh(n)[0], table, x, y, 0.3)) for n, x, y in placed), "three"
    )
    results, _ = simulate_episode(scene, stack, EpisodeConfig(), SimulationSetup(use_arm=False), seed=5)
    steps = results["steps"]
    kinds = {s["kind"] for s in steps}
    assert ("turn_failed" if turn == "fails" else "turned_unseen") in kinds and "measure_turned" not in kinds
    unturned = [s for s in steps if s["kind"] == "measure_unturned"]
    assert unturned and all(s["measurements"] == 1 for s in unturned)  # only an object's first measurement
    assert all(o["decision"] is not None and o["measurements"] >= 1 for o in results["objects"]), results["objects"]
    assert sorted(o["truth"]["name"] for o in results["objects"] if o["truth"]) == sorted(n for n, _, _ in placed)


@pytest.mark.parametrize("converged", [True, False])
def test_the_final_estimate_takes_the_orientation_bin_of_the_refined_pose(stack, monkeypatch, converged):
    # The paper: "the final decision includes both a class and a continuous pose estimate". The
    # estimate is the decided class at the refined pose's bin, and only a converged refinement moves it.
    import planning.episode.table as table_mod
    from nvp.geometry import rotation_from_euler
    from perception.refine import RefinedPose
    from planning.episode.episode import EpisodeConfig
    from planning.episode.run import SimulationSetup, simulate_episode

    hyps = stack.hypotheses
    yaws = {i: h.yaw for i, h in enumerate(hyps) if not h.is_null}
    refined_to: list[int] = []

    def refine(points, surface, rotation):
        # a pose in the bin opposite the decided one, 10° off its centre
        decided = next(i for i in yaws if np.allclose(hyps[i].rotation, rotation))
        target = next(
            i for i in yaws if hyps[i].orientation == (hyps[decided].orientation + len(yaws) // 2) % len(yaws)
        )
        refined_to.append(target)
        pose = np.eye(4)
        pose[:3, :3] = rotation_from_euler(yaws[target] + np.radians(10), 0.0, 0.0)
        return RefinedPose(pose, 0.9 if converged else 0.1, 0.001, converged, "" if converged else "low fitness")

    monkeypatch.setattr(table_mod, "refine_pose", refine)
    results, _ = simulate_episode(one_object_scene(stack.db), stack, EpisodeConfig(), SimulationSetup(use_arm=False), 5)
    (obj,) = results["objects"]
    assert obj["interest"] is True and len(refined_to) == 1
    truth = obj["truth"]["index"]
    if converged:
        assert obj["estimate_index"] == refined_to[0] != obj["decided_index"]
    else:
        assert obj["estimate_index"] == obj["decided_index"]
    cost = stack.problem.decision_cost
    assert obj["decision_cost"] == cost[obj["decided_index"], truth]
    assert obj["estimate_decision_cost"] == cost[obj["estimate_index"], truth]
    assert obj["estimate_total_cost"] == pytest.approx(
        obj["measurement_cost"] + obj["movement"] + obj["estimate_decision_cost"]
    )
    assert results["summary"]["estimates_correct"] == int(obj["estimate_index"] == truth)
    assert obj["estimate"] == hyps[obj["estimate_index"]].label


def test_the_nearest_hypothesis_of_a_class_is_its_orientation_bin(stack):
    from nvp.geometry import rotation_from_euler

    hyps = stack.hypotheses
    for i, h in enumerate(hyps):
        if h.is_null:
            continue
        for off in (-25.0, 0.0, 25.0):  # within half a bin (60°) of its centre
            assert hyps.nearest(h.cls, rotation_from_euler(h.yaw + np.radians(off), 0.0, 0.0)) == i
    assert hyps.nearest("mug", np.eye(3)) == hyps.null_index  # a class with no hypotheses

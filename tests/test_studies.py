"""planning.studies: the tasks of each study, their keys (what a resumed sweep skips), and the
aggregation of episode records into the paper's tables (means, 95 % CIs, confusion)."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from nvp.io import read_jsonl
from planning.model.hypotheses import HypothesisConfig, HypothesisSet
from planning.studies.orientation import OrientationConfig, grid, orientation_tasks, summarize
from planning.studies.report import aggregate, markdown_table, mean_ci, plot_study, true_index
from planning.studies.simulation import METHODS, StudyConfig, episode_rng, study_tasks
from planning.studies.tabletop import TabletopConfig, aggregate_tabletop, tabletop_tasks

LABELS = ["bottle@yaw0", "bottle@yaw180", "null"]


def fake_stack(n_yaw: int = 2, n_roll: int = 1) -> SimpleNamespace:
    hyps = HypothesisSet.from_config(HypothesisConfig(interest=("bottle",), n_yaw=n_yaw, n_roll=n_roll))
    return SimpleNamespace(hypotheses=hyps, config=SimpleNamespace(n_roll=n_roll))


def record(method: str, true: int, decided: int, measurements: int, movement: float, dc: float, **extra) -> dict:
    return {
        "method": method,
        "true": true,
        "decided": decided,
        "measurements": measurements,
        "movement": movement,
        "decision_cost": dc,
        "total_cost": measurements + movement + dc,
        **extra,
    }


RECORDS = [
    record("static", 0, 0, 1, 0.0, 0.0),
    record("static", 0, 1, 1, 0.0, 75.0),
    record("static", 1, 1, 1, 0.0, 0.0),
    record("static", 2, 2, 1, 0.0, 0.0),
    record("nvp", 0, 0, 3, 1.5, 0.0),
    record("nvp", 1, 1, 2, 0.5, 0.0),
    record("nvp", 1, 2, 4, 2.0, 50.0),
    record("nvp", 1, 1, 2, 0.7, 0.0),
]


def test_mean_ci_is_the_normal_95_interval() -> None:
    v = [1.0, 2.0, 4.0, 9.0]
    ci = mean_ci(v)
    assert ci["mean"] == pytest.approx(4.0) and ci["n"] == 4
    assert ci["ci95"] == pytest.approx(1.96 * np.std(v, ddof=1) / 2.0)
    one = mean_ci([3.0])
    assert one["mean"] == 3.0 and np.isnan(one["ci95"]) and one["n"] == 1
    assert mean_ci([]) == {"mean": None, "ci95": None, "n": 0}
    assert mean_ci([5.0, 5.0, 5.0])["ci95"] == 0.0


def test_aggregate_confusion_means_and_accuracy() -> None:
    agg = aggregate(RECORDS, LABELS, ["static", "random", "nvp"])
    assert agg["hypotheses"] == LABELS
    assert list(agg["methods"]) == ["static", "nvp"]  # a method with no records is left out
    s, n = agg["methods"]["static"], agg["methods"]["nvp"]
    assert s["episodes"] == 4 and n["episodes"] == 4
    assert s["accuracy"] == 0.75 and n["accuracy"] == 0.75
    assert s["confusion_percent"] == [[50.0, 50.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 100.0]]
    # nvp never saw the null hypothesis: its row stays zero
    np.testing.assert_allclose(n["confusion_percent"], [[100, 0, 0], [0, 100 * 2 / 3, 100 / 3], [0, 0, 0]], atol=0.01)
    assert n["mean_measurements"] == pytest.approx(11 / 4) and n["mean_movement"] == pytest.approx(4.7 / 4)
    assert n["mean_decision_cost"] == pytest.approx(12.5)
    totals = [r["total_cost"] for r in RECORDS if r["method"] == "nvp"]
    assert n["overall_total_cost"] == mean_ci(totals)
    pt = n["per_true_hypothesis"]
    assert pt["bottle@yaw180"]["measurements"] == mean_ci([2, 4, 2])
    assert pt["null"]["total_cost"] == {"mean": None, "ci95": None, "n": 0}
    # the free-camera figures carry no arm fields
    assert "mean_unreachable_viewpoints" not in s and "orientation_error_deg" not in s


def test_aggregate_arm_and_orientation_fields() -> None:
    recs = [
        record("nvp", 0, 0, 2, 1.0, 0.0, unreachable=2, joint_path_length=1.5, orientation_error_deg=10.0),
        record("nvp", 1, 1, 2, 1.0, 0.0, unreachable=0, joint_path_length=0.5, orientation_error_deg=None),
        record("nvp", 2, 2, 2, 1.0, 0.0, orientation_error_deg=20.0),
    ]
    e = aggregate(recs, LABELS, ["nvp"])["methods"]["nvp"]
    assert e["mean_unreachable_viewpoints"] == pytest.approx(2 / 3)
    assert e["mean_joint_path_length"] == pytest.approx(2.0 / 3)
    assert e["orientation_error_deg"] == mean_ci([10.0, 20.0])


def test_markdown_table_rows() -> None:
    agg = aggregate(RECORDS, LABELS, ["static", "nvp"])
    text = markdown_table(agg, "Tiny", unit="objects")
    lines = text.splitlines()
    assert lines[0] == "### Tiny"
    header = lines[2]
    assert header.startswith("| method | true | pred H(0°) | pred H(180°) | pred H(∅) |")
    rows = [l for l in lines if l.startswith("| NVP |") or l.startswith("| Static |")]
    assert len(rows) == 2 * (3 + 1)  # one per true hypothesis and an overall row, per method
    assert all(r.count("|") == header.count("|") for r in rows)
    assert "| Static | H(0°) | 50.0 | 50.0 | 0.0 | 1.00 ± 0.00 |" in text
    assert "| NVP | H(∅) | 0.0 | 0.0 | 0.0 | - | - | - | - |" in text  # no episodes: dashes
    c = agg["methods"]["nvp"]["overall_total_cost"]
    assert f"| **{c['mean']:.2f} ± {c['ci95']:.2f}** |" in text
    assert "- NVP: " in text and "accuracy 75.0 %, 4 objects" in text


def test_plot_study_writes_a_png(tmp_path: Path) -> None:
    path = tmp_path / "study.png"
    plot_study(aggregate(RECORDS, LABELS, ["static", "nvp"]), path, "cost")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 1000


def test_true_index() -> None:
    stack = fake_stack(n_yaw=2)
    assert [true_index(stack, "bottle", k) for k in (0, 1)] == [0, 1]
    assert true_index(stack, "bottle", -1) == 2  # no yaw: the null hypothesis
    assert true_index(stack, "mug", 0) == 2  # not an object of interest
    rolls = fake_stack(n_yaw=3, n_roll=4)
    i = true_index(rolls, "bottle", 2, roll_index=3)
    h = rolls.hypotheses[i]
    assert h.cls == "bottle" and h.yaw == pytest.approx(4 * np.pi / 3) and h.roll == pytest.approx(3 * np.pi / 2)


def test_study_tasks_one_per_scene_rep_method_with_stable_unique_keys() -> None:
    cfg = StudyConfig(scenes_per_hypothesis=1, reps=3, methods=("static", "nvp"), seed=4)
    tasks = study_tasks(cfg, n_scenes=5)
    assert len(tasks) == 5 * 3 * 2
    keys = [t.key for t in tasks]
    assert len(set(keys)) == len(keys)
    assert keys == [t.key for t in study_tasks(cfg, n_scenes=5)]  # a resumed run finds the same keys
    combos = {(t.payload["scene"], t.payload["rep"], t.payload["method"]) for t in tasks}
    assert combos == {(s, r, m) for s in range(5) for r in range(3) for m in ("static", "nvp")}
    assert all(t.payload["seed"] == 4 and t.payload["methods"] == ["static", "nvp"] for t in tasks)
    # a key names its task: more scenes or repetitions keep the keys of the ones already done
    more = {t.key: t.payload for t in study_tasks(StudyConfig(reps=4, methods=("static", "nvp")), n_scenes=6)}
    for t in study_tasks(StudyConfig(reps=3, methods=("static", "nvp")), n_scenes=5):
        assert {k: more[t.key][k] for k in ("scene", "rep", "method")} == {
            k: t.payload[k] for k in ("scene", "rep", "method")
        }
    assert METHODS == ("static", "random", "gmi", "nvp")


def test_episode_rng_is_paired_across_methods_and_distinct_across_episodes() -> None:
    a, b = episode_rng(0, 3, 1).random(4), episode_rng(0, 3, 1).random(4)
    np.testing.assert_array_equal(a, b)
    others = [episode_rng(0, 3, 2), episode_rng(0, 4, 1), episode_rng(1, 3, 1)]
    assert all(not np.array_equal(a, g.random(4)) for g in others)


def test_orientation_grid_and_tasks() -> None:
    assert grid(OrientationConfig(step_deg=180)) == [(0.0, 0.0), (0.0, 180.0), (180.0, 0.0), (180.0, 180.0)]
    assert len(grid(OrientationConfig())) == 48 * 48  # the paper's 7.5° grid
    cfg = OrientationConfig(step_deg=120, reps=2)
    tasks = orientation_tasks(cfg)
    assert len(tasks) == 9 * 2 and len({t.key for t in tasks}) == 18
    assert {(t.payload["yaw_deg"], t.payload["roll_deg"], t.payload["rep"]) for t in tasks} == {
        (y, r, k) for y in (0.0, 120.0, 240.0) for r in (0.0, 120.0, 240.0) for k in (0, 1)
    }


def test_orientation_summary() -> None:
    def rec(decided: bool, err: float | None, hyp: float | None, conv: bool | None, m: int) -> dict:
        return {
            "interest_decided": decided,
            "orientation_error_deg": err,
            "hypothesis_error_deg": hyp,
            "icp_converged": conv,
            "measurements": m,
            "movement": 0.5 * m,
        }

    recs = [rec(True, 10.0, 0.0, True, 2), rec(True, 30.0, 60.0, False, 4), rec(False, None, None, None, 3)]
    cfg = OrientationConfig(step_deg=90)
    s = summarize(recs, cfg)
    assert s["episodes"] == 3 and s["config"]["step_deg"] == 90
    assert s["orientation_error_deg"] == mean_ci([10.0, 30.0])
    assert s["hypothesis_error_deg"] == mean_ci([0.0, 60.0])
    assert s["detected_percent"] == pytest.approx(200 / 3)
    assert s["icp_converged_percent"] == pytest.approx(50.0)
    assert s["mean_measurements"] == pytest.approx(3.0) and s["mean_movement"] == pytest.approx(1.5)


def test_tabletop_tasks_and_aggregate() -> None:
    tasks = tabletop_tasks(TabletopConfig(setups=3, reps=2))
    assert [t.key for t in tasks] == [f"{s:02d}-{r:02d}" for s in range(3) for r in range(2)]
    stack = fake_stack(n_yaw=2)

    def obj(true: int | None, decided: int | None, dc: float) -> dict:
        return {
            "id": 0,
            "true": true,
            "decided_index": decided,
            "measurements": 2,
            "movement": 1.0,
            "decision_cost": dc,
            "total_cost": 3.0 + dc,
        }

    summary = {"wall_s": 10.0, "explored_fraction": 0.5}
    records = [
        {
            "objects": [obj(0, 0, 0.0), obj(1, 2, 50.0), obj(2, 2, 0.0), obj(None, 1, 0.0)],
            "missed": [{"interest": True}],
            "summary": summary,
        },
        {
            "objects": [obj(1, 1, 0.0), obj(2, 0, 60.0), obj(0, None, 0.0)],
            "missed": [{"interest": False}],
            "summary": {"wall_s": 20.0, "explored_fraction": 1.0},
        },
    ]
    agg = aggregate_tabletop(records, stack)
    assert agg["objects_evaluated"] == 5 and agg["objects_without_truth_match"] == 2
    assert agg["methods"]["nvp"]["episodes"] == 5
    # objects of interest (true 0, 1): 3 seen, 2 right, the third called null
    assert agg["true_positive_percent"] == pytest.approx(200 / 3)
    assert agg["class_detected_percent"] == pytest.approx(200 / 3)
    assert agg["true_negative_percent"] == pytest.approx(50.0)  # two null objects, one called null
    assert agg["missed_objects"] == 2 and agg["missed_objects_of_interest"] == 1
    assert agg["episodes"] == 2
    assert agg["mean_episode_wall_s"] == pytest.approx(15.0) and agg["mean_explored_fraction"] == pytest.approx(0.75)


def echo_worker(payload: dict) -> dict:
    """A stand-in for simulation_worker: a result determined by the task (scene, rep, method)."""
    rng = episode_rng(payload["seed"], payload["scene"], payload["rep"])
    return {k: payload[k] for k in ("scene", "rep", "method")} | {"total_cost": float(rng.random())}


def test_a_resumed_study_redoes_nothing_and_gives_the_same_records(tmp_path: Path) -> None:
    from nvp.sweep import run_sweep

    cfg = StudyConfig(reps=2, methods=("static", "nvp"), seed=7)
    tasks = study_tasks(cfg, n_scenes=2)
    fresh = run_sweep(tasks, "test_studies:echo_worker", tmp_path / "fresh.jsonl", workers=1)
    out = tmp_path / "resumed.jsonl"
    run_sweep(tasks[:3], "test_studies:echo_worker", out, workers=1)  # a run killed after three tasks ...
    with open(out, "a", encoding="utf-8") as f:
        f.write('{"key": "001-00-static", "sce')  # ... in the middle of writing the fourth
    resumed = run_sweep(tasks, "test_studies:echo_worker", out, workers=1, resume=True)
    assert resumed == fresh
    keys = [r["key"] for r in read_jsonl(out)]
    assert sorted(keys) == sorted(t.key for t in tasks)  # every task once: the first three were not redone


def test_studies_say_how_many_occluders_each_scene_got() -> None:
    recs = [
        record("static", 0, 0, 1, 0.0, 0.0, scene=0, occluders=3, occluders_asked=3),
        record("nvp", 0, 0, 1, 0.0, 0.0, scene=0, occluders=3, occluders_asked=3),
        record("static", 1, 1, 1, 0.0, 0.0, scene=1, occluders=1, occluders_asked=4),
    ]
    occ = aggregate(recs, LABELS, ["static", "nvp"])["occluders"]
    assert occ == {"per_scene": {"0": 3, "1": 1}, "mean": 2.0, "mean_asked": 3.5, "scenes_short": 1}
    assert "occluders" not in aggregate(RECORDS, LABELS, ["static"])  # records without the field: none
    summary = {"wall_s": 1.0, "explored_fraction": 1.0}
    tab = [
        {"setup": s, "objects": [], "missed": [], "summary": summary, "objects_placed": p, "objects_asked": 12}
        for s, p in ((0, 12), (0, 12), (1, 9))
    ]
    got = aggregate_tabletop(tab, fake_stack())["scene_objects"]
    assert got == {"per_scene": {"0": 12, "1": 9}, "mean": 10.5, "mean_asked": 12.0, "scenes_short": 1}


def test_tabletop_scores_the_final_estimates_only_when_every_object_has_one() -> None:
    stack = fake_stack(n_yaw=2)

    def rec(*estimates: int | None) -> dict:
        # true H(c, 0) objects decided H(c, 1); the refined pose's bin is each estimate (None: not kept)
        objs = [
            {"id": k, "true": 0, "decided_index": 1, "measurements": 1, "movement": 0.0, "decision_cost": 75.0}
            | {"total_cost": 76.0}
            | ({} if e is None else {"estimate_index": e})
            for k, e in enumerate(estimates)
        ]
        return {"objects": objs, "missed": [], "summary": {"wall_s": 1.0, "explored_fraction": 1.0}}

    new = aggregate_tabletop([rec(0, 1), rec(0, 0)], stack)
    assert new["true_positive_percent"] == 0.0 and new["estimate_true_positive_percent"] == pytest.approx(75.0)
    assert aggregate_tabletop([rec(None, None)], stack)["estimate_true_positive_percent"] is None  # old records
    # a resumed run mixing old records with new ones: no estimate figure over only part of the objects
    assert aggregate_tabletop([rec(None), rec(0)], stack)["estimate_true_positive_percent"] is None

"""The experiment runners at tiny sizes: shapes of the outputs, resume, bad options."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from nvp.geometry import matrix_to_quaternion, quaternion_distance, rotation_from_euler
from nvp.io import read_jsonl
from nvp.paths import PACKAGE_ROOT

MODELS = ("handlebottle", "mug", "cerealbox")


@pytest.fixture(scope="module")
def objects_dir(small_objects):
    return small_objects(*MODELS)


def sim_args(objects_dir, out, *extra):
    return [
        "benchmark",
        "simulation",
        "--quick",
        "--objects",
        str(objects_dir),
        "--interest",
        "handlebottle",
        "--scenes",
        "1",
        "--reps",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
        *extra,
    ]


@pytest.fixture(scope="module")
def full_run(objects_dir, tmp_path_factory):
    from launch_scripts.cli import main

    out = tmp_path_factory.mktemp("sim-full")
    assert main(sim_args(objects_dir, out, "--json")) == 0
    return out


@pytest.mark.slow
def test_simulation_study_outputs(full_run):
    agg = json.loads((full_run / "results.json").read_text())
    assert set(agg["methods"]) == {"static", "random", "gmi", "nvp"}
    labels = agg["hypotheses"]
    assert len(labels) == 7 and labels[-1] == "null"
    records = read_jsonl(full_run / "results.jsonl")
    for m, e in agg["methods"].items():
        assert set(e["overall_total_cost"]) >= {"mean", "ci95"}
        assert e["episodes"] == 7 * 2
        conf = e["confusion_percent"]
        assert len(conf) == 7 and all(len(r) == 7 and abs(sum(r) - 100) < 1e-6 for r in conf)
        # The aggregate is what the episodes say: accuracy, confusion and means from the records.
        rs = [r for r in records if r["method"] == m]
        assert e["accuracy"] == pytest.approx(sum(r["decided"] == r["true"] for r in rs) / len(rs))
        for t in range(7):
            sel = [r for r in rs if r["true"] == t]
            assert len(sel) == 2  # one scene per hypothesis × 2 repetitions
            for d in range(7):
                assert conf[t][d] == pytest.approx(100 * sum(r["decided"] == d for r in sel) / len(sel))
        costs = [r["total_cost"] for r in rs]
        assert e["overall_total_cost"]["mean"] == pytest.approx(sum(costs) / len(costs))
        assert e["mean_measurements"] == pytest.approx(sum(r["measurements"] for r in rs) / len(rs))
    assert agg["methods"]["static"]["mean_measurements"] == 1.0
    assert len(records) == 7 * 2 * 4
    # Every (scene, repetition, method) exactly once; a paired comparison: the same truth for every method.
    assert sorted((r["scene"], r["rep"], r["method"]) for r in records) == sorted(
        (s, k, m) for s in range(7) for k in range(2) for m in agg["methods"]
    )
    truth = {(r["scene"], r["rep"]): r["true"] for r in records}
    assert all(r["true"] == truth[r["scene"], r["rep"]] for r in records)
    assert sorted(truth.values()) == sorted(list(range(7)) * 2)
    cost_of = {}
    for r in records:
        assert r["total_cost"] == pytest.approx(r["measurements"] + r["movement"] + r["decision_cost"])
        # λJ_D(decided, true): zero exactly when right, one value per (decided, true) pair
        assert (r["decision_cost"] == 0) == (r["decided"] == r["true"])
        assert cost_of.setdefault((r["decided"], r["true"]), r["decision_cost"]) == r["decision_cost"]
        assert r["measurements"] >= 1
        if r["method"] == "static":  # one measurement where it starts, no movement
            assert r["measurements"] == 1 and r["movement"] == 0 and not r["forced"]
        if r["method"] in ("random", "gmi"):  # they never revisit: every further measurement is a move
            assert (r["movement"] > 0) == (r["measurements"] > 1)
    cap = max(r["measurements"] for r in records)
    assert {r["measurements"] for r in records if r["forced"]} <= {cap}  # decisions are forced only at the cap
    table = (full_run / "table.md").read_text()
    assert "| NVP | H(∅) |" in table and "Overall average total cost" in table
    for m, name in (("static", "Static"), ("random", "Random"), ("gmi", "Greedy MI"), ("nvp", "NVP")):
        e = agg["methods"][m]
        c = e["overall_total_cost"]
        assert (
            f"- {name}: {c['mean']:.2f} ± {c['ci95']:.2f}, accuracy {100 * e['accuracy']:.1f} %, 14 episodes" in table
        )
    assert (full_run / "study.png").stat().st_size > 1000


@pytest.mark.slow
def test_resume_after_a_killed_run_gives_the_same_json(objects_dir, full_run, tmp_path):
    out = tmp_path / "resumed"
    cmd = [
        sys.executable,
        "-c",
        "import sys; from launch_scripts.cli import main; sys.exit(main(sys.argv[1:]))",
        *sim_args(objects_dir, out),
    ]
    proc = subprocess.Popen(
        cmd, cwd=PACKAGE_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(read_jsonl(out / "results.jsonl")) < 10:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(read_jsonl(out / "results.jsonl"))
    assert 10 <= done < 56, done
    from launch_scripts.cli import main

    assert main(sim_args(objects_dir, out, "--resume")) == 0
    a = json.loads((out / "results.json").read_text())
    b = json.loads((full_run / "results.json").read_text())
    a["config"].pop("out", None), b["config"].pop("out", None)
    assert a == b


def test_resume_with_another_configuration_is_refused(objects_dir, full_run, capsys):
    from launch_scripts.cli import main

    args = sim_args(objects_dir, full_run, "--resume")
    args[args.index("--reps") + 1] = "3"
    assert main(args) == 2
    assert "another configuration" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["benchmark", "simulation", "--methods", "static,oracle"], "unknown method"),
        (["benchmark", "simulation", "--objects", "/nonexistent", "--interest", "x"], "no such directory"),
        (["benchmark", "tabletop", "--policy", "oracle"], "unknown policy"),
        (["benchmark", "orientation", "--step", "0"], "--step"),
    ],
)
def test_bad_options(argv, message, capsys):
    from launch_scripts.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.mark.slow
def test_orientation_study_smoke(small_objects, tmp_path, capsys):
    from launch_scripts.cli import main

    d = small_objects("watercan", "mug", "cerealbox")
    out = tmp_path / "orientation"
    assert (
        main(
            [
                "benchmark",
                "orientation",
                "--quick",
                "--objects",
                str(d),
                "--interest",
                "watercan",
                "--step",
                "180",
                "--workers",
                "1",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 4
    assert summary["config"]["n_yaw"] == 6 and summary["config"]["n_roll"] == 4
    records = json.loads((out / "results.json").read_text())["records"]
    assert {(r["yaw_deg"], r["roll_deg"]) for r in records} == {(0, 0), (0, 180), (180, 0), (180, 180)}
    for r in records:
        assert r["interest_decided"] == (r["decided"] != "null")
        if not r["interest_decided"]:
            assert r["orientation_error_deg"] is None and r["hypothesis_error_deg"] is None
            continue
        # The decided hypothesis' error is d(q_true, q_decided), recomputed from its label.
        angles = dict(re.findall(r"(yaw|roll)(-?\d+)", r["decided"].split("@", 1)[1]))
        decided = rotation_from_euler(np.radians(float(angles["yaw"])), 0.0, np.radians(float(angles.get("roll", 0))))
        true = rotation_from_euler(np.radians(r["yaw_deg"]), 0.0, np.radians(r["roll_deg"]))
        expected = np.degrees(quaternion_distance(matrix_to_quaternion(true), matrix_to_quaternion(decided)))
        assert r["hypothesis_error_deg"] == pytest.approx(expected, abs=1e-6)
        if r["hypothesis_error_deg"] < 1e-6:  # ICP started from the true orientation stays there
            assert r["icp_converged"] and r["orientation_error_deg"] < 5.0
    # Which orientation is decided depends on the quick NVP policy, and its solve is time-limited (10 s; the
    # 25-hypothesis problem stops there with bounds about −15.5 / −4.2), so how good it is depends on the
    # machine's load: no exact orientation was decided once in a fresh-clone run (20 December). The class is
    # not in doubt, and ICP from a given start is tested in tests/test_refine.py.
    assert any(r["interest_decided"] for r in records), records
    errs = [r["orientation_error_deg"] for r in records if r["orientation_error_deg"] is not None]
    assert summary["orientation_error_deg"]["mean"] == pytest.approx(sum(errs) / len(errs))
    assert summary["detected_percent"] == pytest.approx(100 * sum(r["interest_decided"] for r in records) / 4)
    assert (out / "orientation.png").stat().st_size > 1000

"""The experiment runners at tiny sizes: shapes of the outputs, resume, bad options."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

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
    for m, e in agg["methods"].items():
        assert set(e["overall_total_cost"]) >= {"mean", "ci95"}
        assert e["episodes"] == 7 * 2
        conf = e["confusion_percent"]
        assert len(conf) == 7 and all(len(r) == 7 and abs(sum(r) - 100) < 1e-6 for r in conf)
        assert 0 <= e["accuracy"] <= 1
    assert agg["methods"]["static"]["mean_measurements"] == 1.0
    records = read_jsonl(full_run / "results.jsonl")
    assert len(records) == 7 * 2 * 4
    for r in records:
        assert r["total_cost"] == pytest.approx(r["measurements"] + r["movement"] + r["decision_cost"])
    table = (full_run / "table.md").read_text()
    assert "| NVP | H(∅) |" in table and "Overall average total cost" in table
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
        if r["orientation_error_deg"] is not None:
            assert 0 <= r["orientation_error_deg"] <= 180
    assert (out / "orientation.png").stat().st_size > 1000

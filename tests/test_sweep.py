import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from sweep_workers import counted, fail_on, scaled, thread_settings

from nvp.errors import InputError, NvpError
from nvp.io import read_jsonl
from nvp.sweep import Task, TaskError, map_tasks, resolve_workers, run_sweep
from perception.objects import ObjectDatabase
from perception.pipeline import PerceptionConfig
from perception.training import train_vptree

WORKER = "sweep_workers:square_noise"  # tests/ is on sys.path under pytest
ROOT = Path(__file__).resolve().parent.parent


def tasks(n, sleep=0.0):
    return [Task(f"t{i:03d}", {"x": i, "seed": 100 + i, "sleep": sleep}) for i in range(n)]


def test_inline_and_process_pool_agree(tmp_path):
    a = run_sweep(tasks(6), WORKER, tmp_path / "a.jsonl", workers=1)
    b = run_sweep(tasks(6), WORKER, tmp_path / "b.jsonl", workers=2)
    assert a == b
    assert [r["key"] for r in a] == [f"t{i:03d}" for i in range(6)]
    assert len(read_jsonl(tmp_path / "b.jsonl")) == 6


def test_resume_after_a_killed_run_gives_the_same_result(tmp_path):
    out = tmp_path / "r.jsonl"
    paths = [str(ROOT), str(ROOT / "tests")]
    script = (
        f"import sys; sys.path[:0] = {paths!r};"
        "from nvp.sweep import Task, run_sweep;"
        f"run_sweep([Task(f't{{i:03d}}', {{'x': i, 'seed': 100 + i, 'sleep': 0.3}}) for i in range(8)],"
        f" {WORKER!r}, {str(out)!r}, workers=1)"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT)
    deadline = time.time() + 60
    while time.time() < deadline and len(read_jsonl(out)) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = read_jsonl(out)
    assert 3 <= len(partial) < 8
    with open(out, "a") as f:  # a half-written last line, as a kill during a write leaves
        f.write('{"key": "t0')
    calls = []
    resumed = run_sweep(tasks(8, 0.0), WORKER, out, workers=1, resume=True, progress=lambda d, t: calls.append(d))
    assert calls[0] == len(partial)  # nothing finished is recomputed
    fresh = run_sweep(tasks(8, 0.0), WORKER, tmp_path / "fresh.jsonl", workers=1)
    assert resumed == fresh
    assert [json.loads(l)["key"] for l in out.read_text().splitlines()] == [r["key"] for r in fresh]


def test_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="unique"):
        run_sweep([Task("a", {}), Task("a", {})], WORKER, tmp_path / "x.jsonl")
    with pytest.raises(InputError, match="backend"):
        run_sweep(tasks(1), WORKER, tmp_path / "x.jsonl", backend="slurm")
    with pytest.raises(InputError, match="module:function"):
        run_sweep(tasks(1), "nope", tmp_path / "x.jsonl")


@pytest.mark.ray
@pytest.mark.slow
def test_ray_backend_matches_the_process_backend(tmp_path):
    pytest.importorskip("ray")
    a = run_sweep(tasks(4), WORKER, tmp_path / "p.jsonl", workers=2)
    b = run_sweep(tasks(4), WORKER, tmp_path / "ray.jsonl", workers=2, backend="ray")
    assert a == b


# ---------------------------------------------------------------- in-memory maps (training's use)
def test_map_tasks_returns_results_in_task_order_from_every_backend():
    # The first tasks sleep longest, so with two workers they finish last.
    tasks = [(i, 0.2 * (5 - i) / 5) for i in range(6)]
    expected = [{"i": i, "value": 2.5 * i} for i in range(6)]
    inline = map_tasks(scaled, tasks, {"scale": 2.5}, workers=1)
    pooled = map_tasks(scaled, tasks, {"scale": 2.5}, workers=2, progress=True, desc="scaled")
    assert [{k: r[k] for k in ("i", "value")} for r in inline] == expected
    assert [{k: r[k] for k in ("i", "value")} for r in pooled] == expected
    assert {r["pid"] for r in inline} == {os.getpid()}  # one worker: inline, in this process
    assert os.getpid() not in {r["pid"] for r in pooled}
    assert map_tasks(scaled, [], {"scale": 1.0}, workers=2) == []


@pytest.mark.parametrize("workers", [1, 2])
def test_map_tasks_names_the_failing_task(workers):
    with pytest.raises(TaskError, match=r"^demo task 4 of 6 failed: ValueError: task value 3 is bad$") as err:
        map_tasks(fail_on, list(range(6)), 3, workers=workers, desc="demo")
    assert err.value.task == "demo task 4 of 6"
    assert isinstance(err.value.__cause__, ValueError)
    assert isinstance(err.value, NvpError)  # the CLI prints it as one line


def test_map_tasks_bad_backend():
    with pytest.raises(InputError, match="backend"):
        map_tasks(fail_on, [1], 0, backend="slurm")


def test_a_failing_sweep_task_is_named_and_what_finished_is_kept(tmp_path):
    ts = tasks(4)
    ts[2] = Task("t002", {**ts[2].payload, "fail": True})
    out = tmp_path / "f.jsonl"
    with pytest.raises(TaskError, match=r"sweep task 't002' failed: ValueError: x = 2 is not allowed"):
        run_sweep(ts, WORKER, out, workers=1)
    assert [r["key"] for r in read_jsonl(out)] == ["t000", "t001"]


def test_training_gives_the_same_tree_inline_and_in_worker_processes(tmp_path):
    db = ObjectDatabase.default(("handlebottle",)).subset(("handlebottle", "mug"))
    cfg = PerceptionConfig.tiny()
    saved = []
    for w in (1, 2):
        tree = train_vptree(db, cfg.templates, cfg.camera, cfg.features, cfg.vptree, seed=3, workers=w, progress=False)
        tree.save(tmp_path / f"w{w}.npz")
        saved.append(np.load(tmp_path / f"w{w}.npz"))
    a, b = saved
    assert a.files == b.files
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.ray
@pytest.mark.slow
def test_ray_map_matches_the_process_map():
    pytest.importorskip("ray")
    tasks = [(i, 0.0) for i in range(4)]
    a = map_tasks(scaled, tasks, {"scale": 3.0}, workers=2)
    b = map_tasks(scaled, tasks, {"scale": 3.0}, workers=2, backend="ray")
    assert [r["value"] for r in a] == [r["value"] for r in b] == [0.0, 3.0, 6.0, 9.0]
    with pytest.raises(TaskError, match="task 2 of 4 failed"):
        map_tasks(fail_on, [0, 1, 2, 3], 1, workers=2, backend="ray")


def test_a_script_without_a_main_guard_can_use_worker_processes(tmp_path):
    # Spawned workers would re-run such a script (and fail while bootstrapping) were it not
    # hidden from them: the task function lives in an importable module.
    script = tmp_path / "no_guard.py"
    script.write_text(
        f"import sys; sys.path[:0] = {[str(ROOT), str(ROOT / 'tests')]!r}\n"
        "from nvp.sweep import map_tasks\n"
        "from sweep_workers import scaled\n"
        "print([r['value'] for r in map_tasks(scaled, [(i, 0.0) for i in range(4)], {'scale': 2.0}, workers=2)])\n"
    )
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["[0.0, 2.0, 4.0, 6.0]"]


# ---------------------------------------------------------------- kept results (resumable training)
def _calls(d: Path) -> list[int]:
    return sorted(int(f.name.split("-")[0]) for f in d.iterdir()) if d.exists() else []


def _same(a, b):
    assert [r["task"] for r in a] == [r["task"] for r in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x["value"], y["value"])


@pytest.mark.parametrize("workers", [1, 2])
def test_an_interrupted_map_resumes_from_its_store_and_recomputes_only_the_missing_tasks(tmp_path, workers):
    store = tmp_path / "store"
    first, second, fresh = tmp_path / "calls1", tmp_path / "calls2", tmp_path / "calls0"
    with pytest.raises(TaskError, match="demo task 6 of 8 failed"):
        map_tasks(counted, list(range(8)), {"dir": str(first), "fail": 5}, workers=workers, desc="demo", store=store)
    kept = sorted(int(f.stem.split("-")[1]) for f in store.glob("task-*.pkl"))
    assert 5 not in kept and len(kept) >= 1
    if workers == 1:
        assert kept == [0, 1, 2, 3, 4]  # inline: every task before the failing one
    resumed = map_tasks(counted, list(range(8)), {"dir": str(second)}, workers=workers, desc="demo", store=store)
    assert _calls(second) == [i for i in range(8) if i not in kept]  # nothing kept is run again
    uninterrupted = map_tasks(counted, list(range(8)), {"dir": str(fresh)}, workers=workers, desc="demo")
    _same(resumed, uninterrupted)
    assert len(list(store.glob("task-*.pkl"))) == 8
    # A third run with the same store runs nothing.
    again = tmp_path / "calls3"
    _same(map_tasks(counted, list(range(8)), {"dir": str(again)}, workers=workers, desc="demo", store=store), resumed)
    assert _calls(again) == []


def test_a_store_of_other_tasks_is_cleared_with_a_warning_not_reused(tmp_path):
    store = tmp_path / "store"
    map_tasks(
        counted, list(range(4)), {"dir": str(tmp_path / "c0")}, workers=1, desc="demo", store=store, store_key="a"
    )
    for kwargs, label in (
        ({"store_key": "b", "desc": "demo"}, "c1"),  # another key
        ({"store_key": "b", "desc": "other"}, "c2"),  # another desc
    ):
        with pytest.warns(UserWarning, match="clearing its 4 results"):
            map_tasks(counted, list(range(4)), {"dir": str(tmp_path / label)}, workers=1, store=store, **kwargs)
        assert _calls(tmp_path / label) == [0, 1, 2, 3]
    with pytest.warns(UserWarning, match="clearing its 4 results"):  # another number of tasks
        map_tasks(counted, list(range(3)), {"dir": str(tmp_path / "c3")}, workers=1, desc="other", store=store)
    assert _calls(tmp_path / "c3") == [0, 1, 2]
    assert len(list(store.glob("task-*.pkl"))) == 3


@pytest.mark.ray
@pytest.mark.slow
def test_ray_map_resumes_from_its_store(tmp_path):
    pytest.importorskip("ray")
    store = tmp_path / "store"
    with pytest.raises(TaskError, match="task 4 of 6 failed"):
        map_tasks(
            counted, list(range(6)), {"dir": str(tmp_path / "c1"), "fail": 3}, workers=2, backend="ray", store=store
        )
    kept = sorted(int(f.stem.split("-")[1]) for f in store.glob("task-*.pkl"))
    assert 3 not in kept
    resumed = map_tasks(counted, list(range(6)), {"dir": str(tmp_path / "c2")}, workers=2, backend="ray", store=store)
    assert _calls(tmp_path / "c2") == [i for i in range(6) if i not in kept]
    _same(resumed, map_tasks(counted, list(range(6)), {"dir": str(tmp_path / "c0")}, workers=1))


def test_an_unreachable_ray_cluster_is_one_clear_error():
    pytest.importorskip("ray")
    with socket.socket() as s:  # a free port: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(InputError, match=rf"^cannot reach the Ray cluster at 127.0.0.1:{port}: "):
        map_tasks(fail_on, [1, 2], 0, backend="ray", ray_address=f"127.0.0.1:{port}")


def test_worker_processes_share_the_cores_among_their_blas_threads(monkeypatch):
    # Every worker's OpenBLAS used to start a thread per core; with two workers their threads
    # contended (planning steps of up to 1.3 s of CPU instead of 0.25 s, docs/planning.md).
    from nvp.sweep import THREAD_VARIABLES

    for k in THREAD_VARIABLES:
        monkeypatch.delenv(k, raising=False)
    per_worker = max(1, resolve_workers(None) // 2)  # the usable cores, shared by 2 workers
    results = map_tasks(thread_settings, [0, 1], None, workers=2)
    assert all(r["env"] == dict.fromkeys(THREAD_VARIABLES, str(per_worker)) for r in results), results
    assert all(r["openblas"] in (None, per_worker) for r in results), results
    assert all(k not in os.environ for k in THREAD_VARIABLES)  # the caller's environment is restored
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")  # the caller's own setting wins
    (r, _) = map_tasks(thread_settings, [0, 1], None, workers=2)
    assert r["env"]["OPENBLAS_NUM_THREADS"] == "3"  # (OpenBLAS itself caps its threads at the cores)
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3"

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from nvp.errors import InputError
from nvp.io import read_jsonl
from nvp.sweep import Task, run_sweep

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

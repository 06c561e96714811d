"""Resumable parallel sweeps: run many independent tasks, append each result as it finishes.

A sweep is a list of :class:`Task` (a unique key and a JSON-able payload) and a worker
function referenced by its import path (``"package.module:function"``), called as
``function(payload) -> dict`` in worker processes. Results go to a JSONL file, one line per
task, appended and flushed as soon as the task finishes: an interrupted sweep loses nothing,
and ``resume=True`` skips every task whose key is already in the file. Results are returned
ordered by task order, so a resumed sweep gives the same final result as an uninterrupted one.

Backends: ``process`` (a local process pool, ``workers`` processes, spawn start method so
every worker imports cleanly) and ``ray`` (Ray tasks on a local instance or a cluster at
``ray_address``; needs the ``ray`` extra). ``workers=1`` with the process backend runs inline.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nvp.errors import InputError, MissingDependencyError
from nvp.io import append_jsonl, read_jsonl


@dataclass(frozen=True)
class Task:
    """One unit of a sweep: ``key`` must be unique within the sweep."""

    key: str
    payload: dict


def resolve(path: str) -> Callable[[dict], dict]:
    """Imports ``"module:function"``."""
    module, _, name = path.partition(":")
    if not module or not name:
        raise InputError(f"worker must be given as 'module:function', got '{path}'")
    return getattr(importlib.import_module(module), name)


def _call(worker: str, key: str, payload: dict) -> dict:
    result = resolve(worker)(payload)
    return {"key": key, **result}


def _done_records(out: Path, keys: set[str]) -> dict[str, dict]:
    done = {}
    for rec in read_jsonl(out):
        if isinstance(rec, dict) and rec.get("key") in keys:
            done[rec["key"]] = rec
    return done


def run_sweep(
    tasks: Sequence[Task],
    worker: str,
    out: str | Path,
    workers: int | None = None,
    backend: str = "process",
    resume: bool = False,
    ray_address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Runs the tasks and returns their results in task order.

    Args:
        tasks: the tasks (unique keys).
        worker: ``"module:function"`` of a function ``payload -> dict`` (JSON-able).
        out: the JSONL results file (created; without ``resume`` it is started afresh).
        workers: parallel workers (default: the number of cores).
        backend: ``"process"`` or ``"ray"``.
        resume: keep the results already in ``out`` and run only the missing tasks.
        ray_address: address of a running Ray cluster (default: start a local instance).
        progress: called as ``progress(done, total)`` after every finished task.
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise InputError("sweep task keys must be unique")
    if backend not in ("process", "ray"):
        raise InputError(f"unknown backend '{backend}' (use process or ray)")
    resolve(worker)  # fail early on a bad worker path
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if resume:
        done = _done_records(out, set(keys))
        # Rewrite the file with only the valid records (drops a truncated last line).
        tmp = out.with_suffix(out.suffix + ".tmp")
        if tmp.exists():
            tmp.unlink()
        for k in keys:
            if k in done:
                append_jsonl(tmp, done[k])
        if tmp.exists():
            os.replace(tmp, out)
        elif out.exists():
            out.unlink()
    else:
        done = {}
        if out.exists():
            out.unlink()
    todo = [t for t in tasks if t.key not in done]
    total, finished = len(tasks), len(done)
    if progress:
        progress(finished, total)

    def record(rec: dict) -> None:
        nonlocal finished
        append_jsonl(out, rec)
        done[rec["key"]] = rec
        finished += 1
        if progress:
            progress(finished, total)

    workers = workers or os.cpu_count() or 1
    if backend == "ray":
        _run_ray(todo, worker, record, ray_address, workers)
    elif workers <= 1 or len(todo) <= 1:
        for t in todo:
            record(_call(worker, t.key, t.payload))
    else:
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
            pending = {pool.submit(_call, worker, t.key, t.payload) for t in todo}
            try:
                while pending:
                    finished_now, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in finished_now:
                        record(f.result())
            except BaseException:
                for f in pending:
                    f.cancel()
                raise
    return [done[k] for k in keys]


def _run_ray(
    todo: Sequence[Task], worker: str, record: Callable[[dict], None], address: str | None, workers: int
) -> None:
    try:
        import ray
    except ImportError as exc:
        raise MissingDependencyError(
            "the ray backend needs Ray: pip install 'nvp[ray]' (./run.sh setup installs it)"
        ) from exc
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if address:
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = workers
        # Workers must import this project: hand them the driver's sys.path.
        kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}}
        ray.init(**kwargs)
        started = True
    try:
        remote = ray.remote(_call)
        pending = [remote.remote(worker, t.key, t.payload) for t in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                record(ray.get(ref))
    finally:
        if started:
            ray.shutdown()

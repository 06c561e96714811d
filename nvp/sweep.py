"""The task engine: many independent tasks in worker processes (or on Ray), results in task order.

One engine, two entry points:

* :func:`map_tasks` — an in-memory map: ``fn(context, task)`` for every task, results returned
  in task order, with a tqdm progress bar. Training uses it (template renders, the nominal
  observation model, detector evaluation). ``context`` is what every task shares (meshes,
  configurations, a trained tree); it is pickled once and handed to every task. With a
  ``store`` directory every finished task's result is also written there (one pickle per task,
  atomically, as it arrives), and a re-run with the same store runs only the missing tasks:
  an interrupted training resumes where it stopped.
* :func:`run_sweep` — a resumable sweep: a list of :class:`Task` (a unique key and a JSON-able
  payload) and a worker function referenced by its import path (``"package.module:function"``),
  called as ``function(payload) -> dict``. Results go to a JSONL file, one line per task,
  appended and flushed as soon as the task finishes: an interrupted sweep loses nothing, and
  ``resume=True`` skips every task whose key is already in the file. Results are returned
  ordered by task order, so a resumed sweep gives the same final result as an uninterrupted
  one. The benchmarks use it.

Backends: ``process`` (a local process pool, ``workers`` processes, spawn start method so every
worker imports cleanly; each worker's BLAS / OpenMP pools get cores // workers threads unless the
environment sets ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` or ``MKL_NUM_THREADS``; the
caller's ``__main__`` script is hidden from the workers unless the task function lives there)
and ``ray`` (Ray tasks on a local instance or a cluster at ``ray_address``; needs the ``ray``
extra). One worker (or one task) with the process backend
runs inline, in this process. A task that raises stops the run with a :class:`TaskError`
naming the task; the worker's exception is its ``__cause__``.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import multiprocessing as mp
import os
import pickle
import socket
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from tqdm import tqdm

from nvp.errors import InputError, MissingDependencyError, NvpError
from nvp.io import append_jsonl, atomic_write_bytes, atomic_write_json, read_jsonl

C = TypeVar("C")
T = TypeVar("T")
R = TypeVar("R")
BACKENDS = ("process", "ray")


class TaskError(NvpError):
    """A task raised: the message names the task and the error; ``__cause__`` is the worker's exception.

    Attributes:
        task: What failed, e.g. ``"templates task 3 of 24"`` or ``"sweep task 't007'"``.
    """

    def __init__(self, task: str, cause: BaseException):
        super().__init__(f"{task} failed: {type(cause).__name__}: {cause}")
        self.task = task


@dataclass(frozen=True)
class Task:
    """One unit of a sweep: ``key`` must be unique within the sweep."""

    key: str
    payload: dict[str, Any]


def resolve(path: str) -> Callable[[dict[str, Any]], dict[str, Any]]:
    """Imports ``"module:function"``."""
    module, _, name = path.partition(":")
    if not module or not name:
        raise InputError(f"worker must be given as 'module:function', got '{path}'")
    fn = getattr(importlib.import_module(module), name)
    if not callable(fn):
        raise InputError(f"worker '{path}' is not a function")
    resolved: Callable[[dict[str, Any]], dict[str, Any]] = fn
    return resolved


def resolve_workers(workers: int | None) -> int:
    """The number of worker processes: ``workers`` itself, or the usable cores for None or 0."""
    if workers and workers > 0:
        return int(workers)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------- the engine
def _execute(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    on_done: Callable[[int, Any], None],
    describe: Callable[[int], str],
    workers: int,
    backend: str,
    ray_address: str | None,
    initializer: Callable[[], None] | None,
    hide_main: bool,
) -> None:
    """Calls ``fn(*calls[i])`` for every i and ``on_done(i, result)`` as each one finishes.

    Raises:
        TaskError: for the first call that raised (``describe(i)`` names it); the others are
            cancelled.
    """
    if backend == "ray":
        _execute_ray(fn, calls, on_done, describe, workers, ray_address, initializer)
    elif workers <= 1 or len(calls) <= 1:
        for i, args in enumerate(calls):
            try:
                result = fn(*args)
            except Exception as exc:
                raise TaskError(describe(i), exc) from exc
            on_done(i, result)
    else:
        ctx = mp.get_context("spawn")  # not fork: Open3D's and OMPL's threads do not survive a fork
        with (
            _main_module_hidden(hide_main),
            _threads_per_worker(min(workers, len(calls))),
            ProcessPoolExecutor(min(workers, len(calls)), mp_context=ctx, initializer=initializer) as pool,
        ):
            index: dict[Future[Any], int] = {pool.submit(fn, *args): i for i, args in enumerate(calls)}
            pending = set(index)
            try:
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in sorted(finished, key=index.__getitem__):
                        error = f.exception()
                        if isinstance(error, KeyboardInterrupt):  # Ctrl-C reached the workers too
                            raise KeyboardInterrupt
                        if error is not None:
                            raise TaskError(describe(index[f]), error) from error
                        on_done(index[f], f.result())
            except BaseException:
                for f in pending:
                    f.cancel()
                raise


THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _threads_per_worker(workers: int) -> Iterator[None]:
    """Worker processes share the machine's cores: each spawned worker's BLAS / OpenMP thread pools
    get cores // workers threads (at least 1), unless the caller's environment sets its own.

    Without it every worker's OpenBLAS starts a thread per core, and the workers' threads
    contend: a planning step of the occlusion planner (its backups are matrix products) took up to
    1.33 s of CPU with one competing process, against 0.25 s with one thread (docs/planning.md).
    The variables are read when a worker imports numpy, so they are set while the pool starts
    its workers and restored after.
    """
    n = str(max(1, resolve_workers(None) // max(1, workers)))  # resolve_workers(None): the usable cores
    saved = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    for k in THREAD_VARIABLES:
        os.environ.setdefault(k, n)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _main_module_hidden(hide: bool) -> Iterator[None]:
    """Keeps spawned workers from re-running the caller's script.

    A spawned worker normally re-imports ``__main__`` (so scripts need an
    ``if __name__ == "__main__"`` guard). When the task function lives in an importable
    module, the main module is hidden while the workers start.
    """
    main = sys.modules.get("__main__")
    if not hide or main is None:
        yield
        return
    saved = {k: getattr(main, k) for k in ("__file__", "__spec__") if hasattr(main, k)}
    try:
        for k in saved:
            if k == "__spec__":
                main.__spec__ = None
            else:
                delattr(main, k)
        yield
    finally:
        for k, v in saved.items():
            setattr(main, k, v)


def _lives_in_main(fn: Callable[..., Any]) -> bool:
    return getattr(fn, "__module__", None) == "__main__"


@contextlib.contextmanager
def ray_session(address: str | None, workers: int) -> Iterator[Any]:
    """The ``ray`` module, initialised (and shut down afterwards) unless it already was.

    Every map or sweep on the ray backend opens one; a caller running several of them opens
    one around them all, so Ray starts once (``workers``: the CPUs of a local instance; with
    ``address``, the cluster's CPUs are used).

    Raises:
        MissingDependencyError: Ray is not installed.
    """
    try:
        import ray  # optional: the ray extra
    except ImportError as exc:
        raise MissingDependencyError(
            "the ray backend needs Ray: pip install 'nvp[ray]' (./run.sh setup installs it)"
        ) from exc
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if address:
            kwargs["address"] = address
        else:  # a new instance of its own, even when a cluster runs on this machine
            kwargs["address"], kwargs["num_cpus"] = "local", workers
        # Workers must import this project: hand them the driver's sys.path.
        kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}}
        if address:
            _check_reachable(address)
        try:
            ray.init(**kwargs)
        except Exception as exc:  # Ray's own errors (a bad address, Ray Client without ray[client], ...)
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            error = MissingDependencyError if "ray[client]" in str(exc) else InputError
            raise error(f"cannot start or reach {where}: {type(exc).__name__}: {first}") from exc
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def _check_reachable(address: str) -> None:
    """Fails fast on a ``host:port`` nothing listens on (Ray itself would retry for minutes)."""
    host, _, port = address.rpartition(":")
    if "://" in address or not host or not port.isdigit():
        return  # "auto", a Ray Client URL or something Ray parses itself
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as exc:
        raise InputError(f"cannot reach the Ray cluster at {address}: {exc}") from exc


def _set_up_then_call(initializer: Callable[[], None], fn: Callable[..., Any], *args: Any) -> Any:
    """Ray task body when there is a per-process set-up (Ray reuses processes: it must be idempotent)."""
    initializer()
    return fn(*args)


def _execute_ray(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    on_done: Callable[[int, Any], None],
    describe: Callable[[int], str],
    workers: int,
    address: str | None,
    initializer: Callable[[], None] | None,
) -> None:
    with ray_session(address, workers) as ray:
        prefix: tuple[Any, ...] = ()
        if initializer is None:
            remote = ray.remote(fn)
        else:
            remote, prefix = ray.remote(_set_up_then_call), (initializer, fn)
        index = {remote.remote(*prefix, *args): i for i, args in enumerate(calls)}
        pending = list(index)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    i = index.pop(ref)  # dropping the reference lets Ray free its copy of the result
                    try:
                        result = ray.get(ref)
                    except Exception as exc:
                        raise TaskError(describe(i), exc) from exc
                    on_done(i, result)
        except BaseException:
            for ref in pending:
                ray.cancel(ref)
            raise


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise InputError(f"unknown backend '{backend}' (use process or ray)")


# ---------------------------------------------------------------- in-memory maps (training)
def _with_pickled_context(fn: Callable[[Any, Any], Any], context: bytes, task: Any) -> Any:
    """Process-pool task body: the shared context travels pickled once, as bytes."""
    return fn(pickle.loads(context), task)


class _TaskStore:
    """A directory of finished map tasks: ``task-000007.pkl`` per task, ``store.json`` its fingerprint.

    The fingerprint is the number of tasks, the map's ``desc`` and the caller's key; a store whose
    fingerprint differs (or is missing) is cleared before use, so stale results are never reused.
    """

    META = "store.json"

    def __init__(self, root: Path, n_tasks: int, desc: str, key: str):
        self.root = Path(root)
        self.fingerprint: dict[str, Any] = {"tasks": n_tasks, "desc": desc, "key": key}

    def _path(self, i: int) -> Path:
        return self.root / f"task-{i:06d}.pkl"

    def _task_files(self) -> list[Path]:
        return sorted(self.root.glob("task-*.pkl")) if self.root.is_dir() else []

    def open(self) -> dict[int, Any]:
        """Checks the fingerprint (clearing a mismatched store) and returns the stored results by index."""
        meta = self.root / self.META
        found: Any = None
        if meta.exists():
            try:
                found = json.loads(meta.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                found = None
        if found != self.fingerprint:
            files = self._task_files()
            if files or meta.exists():
                warnings.warn(
                    f"task store {self.root} holds results of other tasks ({found}, not {self.fingerprint}); "
                    f"clearing its {len(files)} results",
                    stacklevel=3,
                )
            for f in files:
                f.unlink(missing_ok=True)
            self.root.mkdir(parents=True, exist_ok=True)
            atomic_write_json(meta, self.fingerprint)
            return {}
        stored: dict[int, Any] = {}
        unreadable = 0
        for f in self._task_files():
            try:
                i = int(f.stem.removeprefix("task-"))
            except ValueError:
                continue
            if not 0 <= i < self.fingerprint["tasks"]:
                continue
            try:
                stored[i] = pickle.loads(f.read_bytes())
            except Exception:  # a result that no longer unpickles (changed code): run the task again
                unreadable += 1
        if unreadable:
            warnings.warn(f"task store {self.root}: {unreadable} unreadable results will be recomputed", stacklevel=3)
        return stored

    def put(self, i: int, result: Any) -> None:
        """Writes one finished task's result (temporary file, then a rename)."""
        atomic_write_bytes(self._path(i), pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))


def map_tasks(
    fn: Callable[[C, T], R],
    tasks: Sequence[T],
    context: C,
    workers: int | None = None,
    backend: str = "process",
    ray_address: str | None = None,
    progress: bool = False,
    desc: str = "",
    initializer: Callable[[], None] | None = None,
    store: Path | None = None,
    store_key: str = "",
) -> list[R]:
    """``[fn(context, t) for t in tasks]``, computed by the workers, in task order.

    Args:
        fn: A module-level (picklable) function ``(context, task) -> result``.
        tasks: The tasks (picklable).
        context: What every task shares (picklable), pickled once; each task unpickles it.
        workers: Parallel workers (None or 0: the usable cores; 1: inline, in this process).
        backend: ``"process"`` or ``"ray"``.
        ray_address: Address of a running Ray cluster (default: start a local instance).
        progress: Show a tqdm bar (``desc`` labels it).
        initializer: Set-up run in every worker process before its tasks (not inline).
        store: A directory that keeps every finished task's result (pickled, one file per task,
            written atomically as it arrives). A re-run with the same store loads them and runs
            only the missing tasks. The caller deletes it once the results are safe elsewhere.
        store_key: What identifies the tasks besides their number and ``desc`` (e.g. a hash of
            the configuration): a store made under another key, count or desc is cleared, with
            a warning, instead of reused.

    Returns:
        The results, ``results[i]`` for ``tasks[i]``.

    Raises:
        TaskError: a task raised (the message says which, e.g. "templates task 3 of 24"); with a
            store, what finished before is kept there.
    """
    _check_backend(backend)
    n = resolve_workers(workers)
    kept = _TaskStore(store, len(tasks), desc, store_key) if store is not None else None
    results: dict[int, R] = kept.open() if kept is not None else {}
    todo = [i for i in range(len(tasks)) if i not in results]
    bar = tqdm(total=len(tasks), initial=len(results), desc=desc, disable=not progress, unit="task", leave=False)

    def done(j: int, result: R) -> None:
        if kept is not None:
            kept.put(todo[j], result)
        results[todo[j]] = result
        bar.update()

    def describe(j: int) -> str:
        return f"{desc + ' ' if desc else ''}task {todo[j] + 1} of {len(tasks)}"

    try:
        if not todo:
            pass
        elif backend == "process" and (n <= 1 or len(todo) <= 1):
            _execute(fn, [(context, tasks[i]) for i in todo], done, describe, 1, backend, None, None, False)
        elif backend == "process":
            blob = pickle.dumps(context, protocol=pickle.HIGHEST_PROTOCOL)
            pickled = [(fn, blob, tasks[i]) for i in todo]
            _execute(
                _with_pickled_context, pickled, done, describe, n, backend, None, initializer, not _lives_in_main(fn)
            )
        else:
            with ray_session(ray_address, n) as ray:
                shared = ray.put(context)  # once in the object store; resolved for every task
                calls = [(shared, tasks[i]) for i in todo]
                _execute(fn, calls, done, describe, n, backend, ray_address, initializer, False)
    finally:
        bar.close()
    return [results[i] for i in range(len(tasks))]


# ---------------------------------------------------------------- resumable sweeps (benchmarks)
def _call(worker: str, key: str, payload: dict[str, Any]) -> dict[str, Any]:
    result = resolve(worker)(payload)
    return {"key": key, **result}


def _done_records(out: Path, keys: set[str]) -> dict[str, dict[str, Any]]:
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
) -> list[dict[str, Any]]:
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

    Raises:
        TaskError: a task raised (the message names its key); what finished before is kept.
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise InputError("sweep task keys must be unique")
    _check_backend(backend)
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

    def record(_i: int, rec: dict[str, Any]) -> None:
        nonlocal finished
        append_jsonl(out, rec)
        done[rec["key"]] = rec
        finished += 1
        if progress:
            progress(finished, total)

    def describe(i: int) -> str:
        return f"sweep task '{todo[i].key}'"

    calls = [(worker, t.key, t.payload) for t in todo]
    hide_main = worker.partition(":")[0] != "__main__"
    _execute(_call, calls, record, describe, resolve_workers(workers), backend, ray_address, None, hide_main)
    return [done[k] for k in keys]

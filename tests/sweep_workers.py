"""Tiny task-engine workers for tests (importable by worker processes)."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np


def square_noise(payload: dict[str, Any]) -> dict[str, Any]:
    rng = np.random.default_rng(payload["seed"])
    if payload.get("sleep"):
        time.sleep(payload["sleep"])
    if payload.get("fail"):
        raise ValueError(f"x = {payload['x']} is not allowed")
    return {"value": payload["x"] ** 2 + float(rng.normal())}


def scaled(context: dict[str, float], task: tuple[int, float]) -> dict[str, Any]:
    """(i, sleep) → i scaled by the shared context, after sleeping (finishing out of order)."""
    i, sleep = task
    time.sleep(sleep)
    return {"i": i, "value": context["scale"] * i, "pid": os.getpid()}


def fail_on(context: int, task: int) -> int:
    if task == context:
        raise ValueError(f"task value {task} is bad")
    return task


def counted(context: dict[str, Any], task: int) -> dict[str, Any]:
    """Touches a file per call in ``context["dir"]`` (calls are counted), fails on ``context["fail"]``."""
    calls = Path(context["dir"])
    calls.mkdir(parents=True, exist_ok=True)
    (calls / f"{task}-{os.getpid()}-{time.monotonic_ns()}").touch()
    if task == context.get("fail"):
        raise ValueError(f"task value {task} is bad")
    return {"task": task, "value": np.random.default_rng(task).normal(size=3)}


def thread_settings(context: None, task: int) -> dict[str, Any]:
    """The worker's BLAS / OpenMP thread variables and the threads its OpenBLAS uses."""
    from nvp.sweep import THREAD_VARIABLES

    return {"env": {k: os.environ.get(k) for k in THREAD_VARIABLES}, "openblas": _openblas_threads()}


def _openblas_threads() -> int | None:
    import ctypes
    import glob

    import numpy

    libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), "..", "scipy_openblas*", "lib", "*.so*"))
    libs += glob.glob(os.path.join(os.path.dirname(numpy.__file__), "..", "numpy.libs", "*openblas*.so*"))
    for path in libs:
        lib = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_", "openblas_get_num_threads"):
            if hasattr(lib, name):
                return int(getattr(lib, name)())
    return None

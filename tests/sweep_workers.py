"""Tiny task-engine workers for tests (importable by worker processes)."""

from __future__ import annotations

import os
import time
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

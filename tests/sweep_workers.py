"""Tiny sweep workers for tests (importable by worker processes)."""

import time

import numpy as np


def square_noise(payload: dict) -> dict:
    rng = np.random.default_rng(payload["seed"])
    if payload.get("sleep"):
        time.sleep(payload["sleep"])
    return {"value": payload["x"] ** 2 + float(rng.normal())}

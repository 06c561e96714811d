"""Observation-model benchmark: the h° build's speed and its faithfulness to the crop-by-crop build.

``python -m bench observation_model``. For a few models of the default database (both objects of
interest and two clutter objects; every model's tasks and seeds are independent of the others, so
these rows are the rows of the whole build) it builds the nominal counts four ways and compares
the smoothed h° rows per (v, c, ψ) by their total-variation distance TV = ½ Σ_z |h₁ − h₂|:

* the original build (the detector on each crop, counts under the intended state), seeds 0 and 1
  — their distance is the yardstick: what the sensor noise alone changes;
* the shared build with counts under the intended state (seed 0) — what sharing the work changes;
* the default build (shared, counts under the measured state), seeds 0 and 1.

The VP-Tree comes from the cache (it is not what is measured). The whole-database build time, the
first-run figure and the training table are in the perception benchmark.
"""

from __future__ import annotations

import os
import resource
import time
from dataclasses import replace

import numpy as np

from bench.common import usable_cores

MODELS = ("handlebottle", "watercan", "mug", "cerealbox")


def smoothed(counts: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """(rows h, observed) from counts (..., |Z| + 1): h° smoothed as the model does; observed: n > 0."""
    from perception.observation_model import smooth_counts  # perception is imported only when a bench runs

    return smooth_counts(counts, alpha), counts[..., :-1].sum(axis=-1) > 0


def mean_tv(a: np.ndarray, b: np.ndarray, alpha: float, states: int = 15) -> tuple[float, float, int]:
    """(mean TV, 95th percentile, rows compared) over the (v, c, ψ < full) rows observed in both."""
    ha, oa = smoothed(a[:, :, :states], alpha)
    hb, ob = smoothed(b[:, :, :states], alpha)
    both = oa & ob
    tv = 0.5 * np.abs(ha - hb).sum(axis=-1)[both]
    return float(tv.mean()), float(np.percentile(tv, 95)), int(both.sum())


def run() -> str:
    from perception.nominal_model import nominal_counts
    from perception.objects import ObjectDatabase
    from perception.pipeline import PerceptionConfig, load_or_train

    db = ObjectDatabase.default(("handlebottle", "watercan"))
    cfg = PerceptionConfig()
    tree = load_or_train(db, cfg, progress=False, vptree_only=True)[0]
    models = [db.index(n) for n in MODELS]
    workers = usable_cores()
    base = cfg.observation
    variants = {
        "original, seed 0": (replace(base, crop_features="per-crop", file_under="intended"), 0),
        "original, seed 1": (replace(base, crop_features="per-crop", file_under="intended"), 1),
        "shared, intended state, seed 0": (replace(base, file_under="intended"), 0),
        "default (shared, measured state), seed 0": (base, 0),
        "default (shared, measured state), seed 1": (base, 1),
    }
    counts: dict[str, np.ndarray] = {}
    times: dict[str, tuple[float, float]] = {}
    for name, (ocfg, seed) in variants.items():
        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        s0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        counts[name] = nominal_counts(tree, db, cfg.camera, cfg.features, ocfg, seed, workers, False, models)[0]
        wall = time.perf_counter() - t0
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        s1 = resource.getrusage(resource.RUSAGE_SELF)
        cpu = sum(getattr(c1, f) - getattr(c0, f) + getattr(s1, f) - getattr(s0, f) for f in ("ru_utime", "ru_stime"))
        times[name] = (wall, cpu)
    alpha = base.smoothing
    pairs = [
        ("original, seed 0", "original, seed 1", "yardstick: the original build, two seeds"),
        ("original, seed 0", "shared, intended state, seed 0", "sharing the work (same renders)"),
        ("original, seed 0", "default (shared, measured state), seed 0", "sharing + the measured state (same renders)"),
        (
            "default (shared, measured state), seed 0",
            "default (shared, measured state), seed 1",
            "the default build, two seeds",
        ),
    ]
    n_tasks = len(models) * base.n_fine_views // 4
    lines = [
        f"{len(models)} models ({', '.join(MODELS)}) × {base.n_fine_views} fine views × "
        f"{base.renders_per_view} renders × 15 crops, {workers} worker processes; "
        f"1-minute load average {os.getloadavg()[0]:.1f} at the end.",
        "",
        "| build | wall | CPU | CPU per task |",
        "| --- | --- | --- | --- |",
    ]
    for name, (wall, cpu) in times.items():
        lines.append(f"| {name} | {wall:.1f} s | {cpu:.0f} s | {cpu / n_tasks:.2f} s |")
    orig = times["original, seed 0"][1]
    new = times["default (shared, measured state), seed 0"][1]
    lines += [
        "",
        f"Speed-up in CPU time: {orig / new:.1f}× (the original build's CPU time over the default's, same tasks).",
        "",
        "| h° rows compared (ψ partial, observed in both) | mean TV | p95 TV | rows |",
        "| --- | --- | --- | --- |",
    ]
    for a, b, label in pairs:
        m, p95, n = mean_tv(counts[a], counts[b], alpha)
        lines.append(f"| {label} | {m:.3f} | {p95:.3f} | {n} |")
    return "\n".join(lines) + "\n"

"""The occlusion-aware and joint planners' planning steps on cluttered tables (issue 16).

Target (issue 16): a planning step — the occlusion prediction for the object under evaluation and
its policy's step (for the joint planner also the other objects' value) — fits the time a
measurement takes, ≤ 1 s on 2 cores. Measured the way the cluttered-table benchmark runs: whole
episodes of Algorithm 1 on the simulated PR2 with the default models, two at a time (2 workers on
the 2 cores, ``nvp.sweep``), every step's CPU and wall time as the episode records them
(``Episode.plan_cpu_s``, ``Episode.plan_s``). The verdict is on the longest step, CPU and wall.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import Timing, usable_cores, verdict

SETUPS = 4  # the first set-ups of the benchmark's 12 tables, one repetition each
TARGET_S = 1.0
WORKERS = 2


def step_line(planner: str, cpu: list[float], wall: list[float]) -> str:
    """One planner's steps: CPU and wall median / p95 / max, how many over the target, the verdict."""
    c, w = Timing.of(cpu), Timing.of(wall)
    over_cpu, over_wall = sum(x > TARGET_S for x in cpu), sum(x > TARGET_S for x in wall)
    return (
        f"| {planner} | {c.n} | {c.median:.3f} / {c.p95:.3f} / {max(cpu):.3f} | "
        f"{w.median:.3f} / {w.p95:.3f} / {max(wall):.3f} | {over_cpu} / {over_wall} | "
        f"{verdict(over_cpu + over_wall == 0)} |"
    )


def run() -> str:
    from nvp.sweep import run_sweep
    from planning.studies.tabletop import TabletopConfig, tabletop_tasks

    cfg = TabletopConfig(planner="both")
    tasks = [
        t
        for t in tabletop_tasks(cfg)
        if t.payload["planner"] != "sequential" and t.payload["setup"] < SETUPS and t.payload["rep"] == 0
    ]
    workers = min(WORKERS, usable_cores())
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        records = run_sweep(tasks, "planning.studies.tabletop:tabletop_worker", Path(tmp) / "r.jsonl", workers)
        wall_s = time.perf_counter() - t0
    lines = [
        "## Planning steps of the occlusion-aware and joint planners (issue 16)",
        "",
        f"`python -m bench planning`: the cluttered-table episodes of set-ups 0–{SETUPS - 1} (repetition 0, "
        f"default models, simulated PR2) for each planner, {workers} at a time ({workers} workers, "
        f"{len(records)} episodes in {wall_s:.0f} s including start-up). A step is the occlusion "
        "prediction and the policy's step (the joint planner: and the other objects' value), as "
        "`Episode.plan_cpu_s` / `plan_s` time it. Target: every step ≤ 1 s (CPU and wall).",
        "",
        "| planner | steps | CPU s: median / p95 / max | wall s: median / p95 / max | over 1 s: CPU / wall | target |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for planner in ("occlusion", "joint"):
        rs = [r for r in records if r["planner"] == planner]
        cpu = [float(s) for r in rs for s in r["plan_cpu_s"]]
        wall = [float(s) for r in rs for s in r["plan_s"]]
        lines.append(step_line(planner, cpu, wall) if cpu else f"| {planner} | 0 | – | – | – | no steps |")
    episode_s = np.array([r["summary"]["wall_s"] for r in records], dtype=float)
    lines += ["", f"Episode wall time: median {np.median(episode_s):.1f} s ({workers} at a time)."]
    return "\n".join(lines) + "\n"

"""Episode benchmarks (issue 5): nvp episode wall time and memory, one measurement step,
Table I sweep throughput. Needs the default models trained (they are cached after the
first ``nvp episode``)."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import Timing, time_calls


def _run(cmd: list[str], env: dict) -> tuple[float, float]:
    """Wall time and peak RSS (MiB) of a child command."""
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(peak, before) / 1024.0


def run() -> str:
    from nvp.scene import Table
    from perception.camera import DepthCamera
    from planning.episode.detection_stack import load_detection_stack, open_database
    from planning.episode.scenes import default_scene
    from planning.episode.single_object import object_cloud
    from planning.model.belief import update_checked
    from planning.motion.rig import FreeCameraRig
    from robot.ik import camera_pose_for

    nvp = str(Path(sys.executable).with_name("nvp"))
    env = dict(os.environ)
    lines = ["## Episodes and experiments (issue 5)", ""]
    # Models must be cached: train/solve once, outside the timings.
    db = open_database(None, None)
    stack = load_detection_stack(db, progress=False)
    stack.ensure_solved()

    with tempfile.TemporaryDirectory() as tmp:
        walls, peaks = [], []
        for seed in range(3):
            w, m = _run([nvp, "episode", "--seed", str(seed), "--out", f"{tmp}/ep{seed}"], env)
            walls.append(w)
            peaks.append(m)
        inner = [json.loads(Path(f"{tmp}/ep{s}/episode.json").read_text())["summary"]["wall_s"] for s in range(3)]
    t = Timing.of(walls)
    lines += [
        f"- `nvp episode` (default scene, NVP, simulated PR2, models cached), whole command including start-up "
        f"and figures: {t.s()}; the episode loop itself {Timing.of(inner).s()}. Target ≤ 60 s: "
        f"{'met' if t.median <= 60 else 'NOT met'}.",
        f"- Peak memory of `nvp episode`: {max(peaks):.0f} MiB (max over 3 runs). Target ≤ 2 GB: "
        f"{'met' if max(peaks) <= 2048 else 'NOT met'}.",
    ]

    # The NVP solve on the trained model's problem: bounds over time (reward = −cost).
    from planning.episode.simulate import sweep
    from planning.solver.point_based import SolverConfig, solve

    res = solve(stack.problem.to_momdp(), SolverConfig(time_limit_s=60.0, trace_every_s=0.5))
    picks = []
    for t_mark in (1.0, 10.0, 60.0):
        before = [p for p in res.trace if p.time_s <= t_mark]
        if before:
            picks.append((t_mark, before[-1]))
    sizes = (
        f"{len(stack.directions)} viewpoints, {len(stack.hypotheses)} hypotheses, "
        f"|Z| = {stack.observation_model.n_observations}"
    )
    lines += [
        "",
        f"NVP solve of the default problem with the trained observation model ({sizes}), bounds in reward = −cost:",
        "",
        "| time | lower | upper | gap (% of |lower|) | vectors |",
        "| --- | --- | --- | --- | --- |",
    ]
    for t_mark, p in picks:
        lines.append(
            f"| {t_mark:g} s | {p.lower:.2f} | {p.upper:.2f} | {100 * (p.upper - p.lower) / abs(p.lower):.1f} % "
            f"| {p.alpha_vectors} |"
        )
    from planning.policies.nvp import NvpPolicy

    tc = sweep(stack.problem, {"nvp": NvpPolicy(stack.problem, res.policy)}, 100, seed=0).to_json()
    tc = tc["policies"]["nvp"]["total_cost"]
    t_last, last = picks[-1]  # the solve traces from its start, so the 1-s mark always exists
    gap = (last.upper - last.lower) / abs(last.lower)
    lines += [
        "",
        f'Solver goal "gap within 5 % of the value in ≤ 60 s" on this (the trained default) problem: '
        f"{'met' if gap <= 0.05 else 'NOT met'} ({100 * gap:.1f} % at {t_last:g} s). "
        f"Stopped by {res.reason} after {res.time_s:.0f} s. Model-sampled mean total cost of this policy "
        f"(700 episodes, model-sampled): {tc['mean']:.2f} ± {tc['ci95']:.2f}, beside the cost bounds from the "
        f"solve: at most {-res.lower_bound:.2f} (lower bound) and at least {-res.upper_bound:.2f} (upper "
        f"bound) (rendered-cloud results: docs/results.md)",
        "",
    ]

    # One measurement step: capture + segment + VP-Tree + occlusion state + likelihood + Bayes update.
    scene = default_scene(db)
    c = scene.objects[0].position
    rng = np.random.default_rng(0)
    rig = FreeCameraRig(
        scene,
        db,
        DepthCamera(stack.config.perception.camera),
        rng,
        camera_pose_for(c, np.array([-0.6, -0.3, 0.74]), 0.5),
    )
    belief = stack.problem.prior.copy()

    def step():
        cap = rig.capture()
        pts = object_cloud(cap.points_world, c, Table())
        off = cap.camera_pose[:3, 3] - c
        obs = stack.detector.observe(pts, cap.camera_pose, c)
        update_checked(belief, stack.likelihood(off / np.linalg.norm(off), obs.z, obs.psi))

    t = time_calls(step, 50, warmup=3)
    lines.append(f"- One measurement step (render, segment, features, VP-Tree, ψ, likelihood, Bayes update): {t.ms()}.")

    # Table I throughput with 2 workers on a small sweep (all four methods).
    with tempfile.TemporaryDirectory() as tmp:
        w, _ = _run(
            [nvp, "benchmark", "simulation", "--scenes", "1", "--reps", "6", "--workers", "2", "--out", f"{tmp}/sim"],
            env,
        )
        n = len(Path(f"{tmp}/sim/results.jsonl").read_text().splitlines())
    rate = n / (w / 60.0)
    full = 70 * 50 * 4
    lines.append(
        f"- Table I sweep, 2 workers: {n} episodes in {w:.0f} s including start-up = {rate:.0f} episodes/min; "
        f"the full study ({full} episodes) would take about {full / rate:.0f} min at that rate. "
        f"Target ≤ 30 min: {'met' if full / rate <= 30 else 'NOT met'}."
    )
    return "\n".join(lines) + "\n"

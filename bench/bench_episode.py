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
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.common import Timing, time_calls, usable_cores

# Targets (issue 5, and issue 4 for the solver goal).
EPISODE_S = 60.0  # whole `nvp episode`, median
EPISODE_MIB = 2048.0  # peak memory of `nvp episode`
STUDY_MIN = 30.0  # the full Table I study
GAP_GOAL = 0.05  # gap / |lower| ...
GAP_S = 60.0  # ... within this solve time
EPISODE_RUNS = 3
SWEEP_EPISODES_PER_HYPOTHESIS = 100


@dataclass(frozen=True)
class SarsopReference:
    """C++ SARSOP on the POMDPX export of the trained default problem, measured elsewhere.

    Attributes:
        lower, upper: Bounds after ``after_s`` (reward = −cost). sizes: (observed states incl. the terminal
            one, hidden states, actions, observations) of the problem it was run on. source: where from.
    """

    lower: float
    upper: float
    after_s: float
    sizes: tuple[int, int, int, int]
    source: str


SARSOP_TRAINED = SarsopReference(
    -4.74,
    -2.88,
    60.0,
    (43, 7, 49, 59),
    "the project's reference sheet (`../shared/reference/parameters.md`): C++ SARSOP, 2 cores of this machine "
    "kind, on `nvp solve --default --export-pomdpx` of main a263c47; not re-run here",
)


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall time and peak RSS (MiB) of a child command."""
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(peak, before) / 1024.0


def episode_lines(walls: Sequence[float], loops: Sequence[float], peaks_mib: Sequence[float]) -> list[str]:
    """`nvp episode` wall time and memory lines from the measured runs."""
    t = Timing.of(list(walls))
    return [
        f"- `nvp episode` (default scene, NVP, simulated PR2, models cached), whole command including start-up "
        f"and figures: {t.s()}; the episode loop itself {Timing.of(list(loops)).s()}. Target ≤ {EPISODE_S:g} s: "
        f"{_verdict(t.median <= EPISODE_S)}.",
        f"- Peak memory of `nvp episode`: {max(peaks_mib):.0f} MiB (max over {len(peaks_mib)} runs). "
        f"Target ≤ {EPISODE_MIB / 1024:g} GB: {_verdict(max(peaks_mib) <= EPISODE_MIB)}.",
    ]


def solver_lines(
    marks: Sequence[tuple[float, float, float]],
    reason: str,
    solve_s: float,
    episodes: int,
    cost_mean: float,
    cost_ci95: float,
    lower: float,
    upper: float,
    discount: float,
    sizes: tuple[int, int, int, int],
) -> list[str]:
    """The goal verdicts and the model-sampled cost, from what was measured.

    Args:
        marks: (time s, lower, upper) of the solve's trace, in reward; the last is the goal's mark.
        reason, solve_s: Why and when the solve stopped. episodes, cost_mean, cost_ci95: The
            model-sampled sweep of the policy. lower, upper: The solve's final bounds (reward).
        discount: γ. sizes: (observed states incl. terminal, hidden states, actions, observations).
    """
    t_last, lo_last, up_last = marks[-1]
    gap = (up_last - lo_last) / abs(lo_last)
    ref = SARSOP_TRAINED
    at10 = [lo for t, lo, _ in marks if t <= 10.0]
    if sizes != ref.sizes:
        sarsop = (
            f"C++ SARSOP reference figures ({ref.source}) were for a problem of sizes {ref.sizes}, not this "
            f"one {sizes}: no comparison."
        )
    elif not at10:
        sarsop = "No trace point at or before 10 s: the comparison with the C++ SARSOP reference is not made."
    else:
        better = at10[-1] > ref.lower
        sarsop = (
            f"C++ SARSOP reference figure (measured elsewhere: {ref.source}): {ref.lower:.2f} / {ref.upper:.2f} "
            f'after {ref.after_s:g} s on a problem of the same sizes. Goal "a better lower bound in 10 s than '
            f'the C++ SARSOP in {ref.after_s:g} s": {_verdict(better)} ({at10[-1]:.2f} at 10 s here; the '
            "reference was not re-run on this commit's export)."
        )
    return [
        "",
        f'Solver goal "gap within {100 * GAP_GOAL:g} % of the value in ≤ {GAP_S:g} s" on this (the trained '
        f"default) problem: {_verdict(gap <= GAP_GOAL)} ({100 * gap:.1f} % at {t_last:g} s). "
        f"Stopped by {reason} after {solve_s:.0f} s. {sarsop}",
        "",
        f"Model-sampled mean total cost of this policy ({episodes} episodes): {cost_mean:.2f} ± {cost_ci95:.2f}. "
        f"The solve bounds another quantity, the POMDP's discounted (γ = {discount:g}) expected cost from the "
        f"start distribution: between {-upper:.2f} and {-lower:.2f}. They do not compare: the simulator "
        "measures once at the start viewpoint for g₀ before asking the policy, while the POMDP starts without "
        "an observation and pays a move (or a stay) for its first one, the sample mean is undiscounted, and "
        "this total (the Table I columns) leaves out the stay surcharge (rendered-cloud results: docs/results.md).",
        "",
    ]


def sweep_line(workers: int, episodes: int, wall_s: float, full: int) -> str:
    """Table I throughput from a small sweep of ``episodes`` in ``wall_s``; ``full``: the full study's size."""
    rate = episodes / (wall_s / 60.0)
    return (
        f"- Table I sweep, {workers} workers: {episodes} episodes in {wall_s:.0f} s including start-up = "
        f"{rate:.0f} episodes/min; the full study ({full} episodes) would take about {full / rate:.0f} min at "
        f"that rate. Target ≤ {STUDY_MIN:g} min: {_verdict(full / rate <= STUDY_MIN)}."
    )


def run() -> str:
    from nvp.scene import Table
    from perception.camera import DepthCamera
    from planning.episode.detection_stack import load_detection_stack, open_database
    from planning.episode.scenes import default_scene
    from planning.episode.simulate import sweep
    from planning.episode.single_object import object_cloud
    from planning.model.belief import update_checked
    from planning.motion.rig import FreeCameraRig
    from planning.policies.nvp import NvpPolicy
    from planning.solver.point_based import SolverConfig, solve
    from planning.studies.simulation import StudyConfig, study_tasks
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
        for seed in range(EPISODE_RUNS):
            w, m = _run([nvp, "episode", "--seed", str(seed), "--out", f"{tmp}/ep{seed}"], env)
            walls.append(w)
            peaks.append(m)
        inner = [
            json.loads(Path(f"{tmp}/ep{s}/episode.json").read_text())["summary"]["wall_s"] for s in range(EPISODE_RUNS)
        ]
    lines += episode_lines(walls, inner, peaks)

    # The NVP solve on the trained model's problem: bounds over time (reward = −cost).
    problem = stack.problem
    momdp = problem.to_momdp()
    res = solve(momdp, SolverConfig(time_limit_s=GAP_S, trace_every_s=0.5))
    marks = []  # the solve traces from its start, so the 1-s mark always exists
    for t_mark in (1.0, 10.0, GAP_S):
        before = [p for p in res.trace if p.time_s <= t_mark]
        if before:
            marks.append((t_mark, before[-1]))
    sizes = f"{len(stack.directions)} viewpoints, {len(stack.hypotheses)} hypotheses, |Z| = {problem.n_observations}"
    lines += [
        "",
        f"NVP solve of the default problem with the trained observation model ({sizes}), bounds in reward = −cost:",
        "",
        "| time | lower | upper | gap (% of |lower|) | vectors |",
        "| --- | --- | --- | --- | --- |",
    ]
    for t_mark, p in marks:
        lines.append(
            f"| {t_mark:g} s | {p.lower:.2f} | {p.upper:.2f} | {100 * (p.upper - p.lower) / abs(p.lower):.1f} % "
            f"| {p.alpha_vectors} |"
        )
    tc = sweep(problem, {"nvp": NvpPolicy(problem, res.policy)}, SWEEP_EPISODES_PER_HYPOTHESIS, seed=0).to_json()
    nvp_json = tc["policies"]["nvp"]
    lines += solver_lines(
        [(t, p.lower, p.upper) for t, p in marks],
        res.reason,
        res.time_s,
        nvp_json["episodes"],
        nvp_json["total_cost"]["mean"],
        nvp_json["total_cost"]["ci95"],
        res.lower_bound,
        res.upper_bound,
        problem.discount,
        (momdp.n_x, momdp.n_y, momdp.n_a, momdp.n_z),
    )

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
    belief = problem.prior.copy()

    def step() -> None:
        cap = rig.capture()
        pts = object_cloud(cap.points_world, c, Table())
        off = cap.camera_pose[:3, 3] - c
        obs = stack.detector.observe(pts, cap.camera_pose, c)
        update_checked(belief, stack.likelihood(off / np.linalg.norm(off), obs.z, obs.psi))

    t = time_calls(step, 50, warmup=3)
    lines.append(f"- One measurement step (render, segment, features, VP-Tree, ψ, likelihood, Bayes update): {t.ms()}.")

    # Table I throughput on a small sweep (all four methods), one worker per usable core.
    workers = usable_cores()
    with tempfile.TemporaryDirectory() as tmp:
        w, _ = _run(
            [
                *(nvp, "benchmark", "simulation", "--scenes", "1", "--reps", "6"),
                *("--workers", str(workers), "--out", f"{tmp}/sim"),
            ],
            env,
        )
        n = len(Path(f"{tmp}/sim/results.jsonl").read_text().splitlines())
    study = StudyConfig()
    full = len(study_tasks(study, len(stack.hypotheses) * study.scenes_per_hypothesis))
    lines.append(sweep_line(workers, n, w, full))
    return "\n".join(lines) + "\n"

"""Robot-stack benchmarks per shipped arm (pr2, panda, ur5): IK, OMPL planning, collision checks,
the reachability sweep and the base-placement search (``python -m bench robot``).

Every arm at its profile's default base, the table only, the object at the default position
(0.55, −0.30, 0.72) m; the 42 planning viewpoints of the upper viewsphere. Targets (issue 13,
for every shipped arm): IK ≤ 20 ms median, OMPL ≤ 100 ms median; the verdicts are computed.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from bench.common import Timing

PROFILES = ("pr2", "panda", "ur5")
CENTER = (0.55, -0.30, 0.72)
IK_RADII = (0.3, 0.5, 0.8)  # the adaptive radius's range ends and the working radius
IK_REPEATS = 3
PLAN_RADIUS = 0.5  # the working radius
IK_TARGET_S = 0.020
OMPL_TARGET_S = 0.100
SWEEP_RADII = (0.3, 0.4, 0.5, 0.6, 0.8)


@dataclass(frozen=True)
class ArmBench:
    """One arm's measurements."""

    name: str
    dof: int
    ik_by_radius: dict[float, tuple[float, Timing, Timing | None]]  # success %, all calls, successful calls
    ik_all: Timing
    ik_success: float
    moves: int
    plan_default: tuple[float, Timing, int]  # success %, planning time, straight segments
    plan_rrt: tuple[float, Timing]
    checks_per_s: float
    sweep: Timing
    rebuild: Timing
    move: Timing
    place_s: float
    place_poses: int
    place_best: float
    place_default: float


def verdict(median_s: float, target_s: float) -> str:
    return "met" if median_s <= target_s else "**not met**"


def bench_arm(name: str) -> ArmBench:
    # heavy (Pinocchio, MuJoCo, mink, OMPL, pybullet): only when the benchmark runs
    from nvp.scene import Scene, Table
    from nvp.sphere import planning_directions
    from planning.motion.arm_motion import ArmMotionPlanner, MotionPlanConfig
    from planning.motion.arm_stack import build_arm_stack
    from planning.motion.base_placement import PlacementConfig, move_base, search_base
    from planning.motion.reachability import reachability_at
    from robot.description import robot_config
    from robot.ik import CameraIK

    config = robot_config(name)
    center = np.array(CENTER)
    dirs = planning_directions()
    stack = build_arm_stack(Scene(Table()), robot=config)
    ready = config.profile.ready_q

    # IK: a fresh solver per repetition, warm start from the previous success (as an episode does).
    by_radius: dict[float, tuple[float, Timing, Timing | None]] = {}
    all_t: list[float] = []
    ok_all = 0
    for rho in IK_RADII:
        ts, tok, ok = [], [], 0
        for rep in range(IK_REPEATS):
            ik = CameraIK(stack.kinematics, stack.ik.obstacles)
            q = ready
            for d in dirs:
                t0 = time.perf_counter()
                r = ik.solve_viewpoint(center, d, rho, q_start=q, rng=np.random.default_rng(rep))
                dt = time.perf_counter() - t0
                ts.append(dt)
                if r.success:
                    ok += 1
                    tok.append(dt)
                    q = r.q
        all_t += ts
        ok_all += ok
        by_radius[rho] = (100 * ok / (IK_REPEATS * len(dirs)), Timing.of(ts), Timing.of(tok) if tok else None)

    # OMPL between consecutive reachable (collision-free) viewpoints at the working radius.
    qs = []
    q = ready
    for d in dirs:
        r = stack.ik.solve_viewpoint(center, d, PLAN_RADIUS, q_start=q)
        if r.success and not stack.world.in_collision(r.q):
            qs.append(r.q)
            q = r.q
    results = []
    for cfg in (MotionPlanConfig(), MotionPlanConfig(try_direct=False)):
        planner = ArmMotionPlanner(stack.world, stack.kinematics, cfg)
        ts, ok, direct = [], 0, 0
        for a, b in zip(qs[:-1], qs[1:]):
            plan = planner.plan(a, b)
            ts.append(plan.planning_time_s)
            ok += plan.success
            direct += plan.planner == "direct"
        results.append(
            (100 * ok / max(1, len(ts)), Timing.of(ts) if ts else Timing(float("nan"), float("nan"), 0), direct)
        )

    # Collision checks at random configurations.
    rng = np.random.default_rng(0)
    Q = np.array([stack.kinematics.random_configuration(rng) for _ in range(1000)])
    t0 = time.perf_counter()
    for qq in Q:
        stack.world.in_collision(qq)
    rate = len(Q) / (time.perf_counter() - t0)

    # Reachability sweep: one position × 42 viewpoints × 5 radii, IK + collision check each.
    sweep, rebuild = [], []
    for rep in range(3):
        t0 = time.perf_counter()
        s2 = build_arm_stack(Scene(Table()), robot=config)
        rebuild.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        reachability_at(s2, center, dirs, SWEEP_RADII, True, np.random.default_rng(rep))
        sweep.append(time.perf_counter() - t0)
        s2.close()

    # Moving the base of a built stack (what --place does per candidate) against rebuilding it.
    moves = []
    x0, y0, yaw0, _ = config.base
    for k in range(10):
        t0 = time.perf_counter()
        move_base(stack, x0 - 0.05 * (k % 2), y0, yaw0)
        moves.append(time.perf_counter() - t0)
    move_base(stack, x0, y0, yaw0)

    # The base-placement search with its defaults (nvp reachability --place's, radii 0.3, 0.4 first).
    place = PlacementConfig(warm_radii=(0.3, 0.4))
    t0 = time.perf_counter()
    placement = search_base(stack, Table(), center, dirs, place)
    place_s = time.perf_counter() - t0
    stack.close()
    return ArmBench(
        name,
        config.dof,
        by_radius,
        Timing.of(all_t),
        100 * ok_all / len(all_t),
        len(qs) - 1,
        results[0],
        results[1][:2],
        rate,
        Timing.of(sweep),
        Timing.of(rebuild),
        Timing.of(moves),
        place_s,
        len(placement.candidates) + 1,
        placement.best.reach_percent,
        placement.default.reach_percent,
    )


def run() -> str:
    load0 = os.getloadavg()[0]
    arms = [bench_arm(name) for name in PROFILES]
    load1 = os.getloadavg()[0]
    lines = [
        "## Robot stack per arm (issues 2 and 13)",
        "",
        "`python -m bench robot`. Each shipped profile at its default base (pr2: the world origin, facing +x; "
        "panda: (0.25, −0.30) on a 0.65 m pedestal; ur5: (0.20, −0.30) on a 0.65 m pedestal), the table only, "
        f"the object at {CENTER} m, the 42 planning viewpoints. Targets for every shipped arm (issue 13): "
        "IK ≤ 20 ms median, OMPL ≤ 100 ms median. The machine was shared: load average "
        f"{load0:.1f} at the start, {load1:.1f} at the end (2 cores).",
        "",
        "### Summary",
        "",
        "| arm | DOF | IK success (%) | IK median (p95) | IK ≤ 20 ms | OMPL success (%) | OMPL median (p95) "
        "| OMPL ≤ 100 ms | RRTConnect only: median (p95) | ≤ 100 ms |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for a in arms:
        ok, t, direct = a.plan_default
        ok2, t2 = a.plan_rrt
        lines.append(
            f"| {a.name} | {a.dof} | {a.ik_success:.1f} | {1e3 * a.ik_all.median:.2f} ms ({1e3 * a.ik_all.p95:.1f}) "
            f"| {verdict(a.ik_all.median, IK_TARGET_S)} | {ok:.0f} ({direct}/{a.moves} straight) "
            f"| {1e3 * t.median:.1f} ms ({1e3 * t.p95:.1f}) | {verdict(t.median, OMPL_TARGET_S)} "
            f"| {1e3 * t2.median:.1f} ms ({1e3 * t2.p95:.1f}), {ok2:.0f} % | {verdict(t2.median, OMPL_TARGET_S)} |"
        )
    lines += [
        "",
        f"IK: every viewpoint at ρ = {', '.join(f'{r:g}' for r in IK_RADII)} m, {IK_REPEATS} repetitions with a "
        "fresh solver, each warm-started from the previous success (as an episode does); the median is over all "
        "calls, failed ones included (a failure runs every restart). OMPL: moves between consecutive reachable, "
        f"collision-free viewpoints at ρ = {PLAN_RADIUS:g} m; the default planner checks the straight joint "
        "segment first, then RRTConnect; the last columns switch the straight check off (RRTConnect on every "
        "move). The target applies to the default planner; the RRTConnect-only verdict is given for completeness.",
        "",
        "### IK by radius",
        "",
        "| arm | ρ (m) | success (%) | time per viewpoint | time per successful viewpoint |",
        "| --- | --- | --- | --- | --- |",
    ]
    for a in arms:
        for rho, (ok, t, tok) in a.ik_by_radius.items():
            lines.append(f"| {a.name} | {rho:g} | {ok:.1f} | {t.ms()} | {tok.ms() if tok else '-'} |")
    lines += [
        "",
        "### Collision checks, reachability sweep, base placement",
        "",
        "| arm | collision checks / s | sweep: 42 viewpoints × 5 radii | build the arm stack | move its base "
        "| `--place` search (poses) | best / default base at 0.5 m |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for a in arms:
        lines.append(
            f"| {a.name} | {a.checks_per_s:.0f} ({1e3 / a.checks_per_s:.2f} ms each) | {a.sweep.s()} "
            f"| {a.rebuild.ms()} | {a.move.ms()} | {a.place_s:.1f} s ({a.place_poses}) "
            f"| {a.place_best:.1f} % / {a.place_default:.1f} % |"
        )
    lines += [
        "",
        "Collision checks: random configurations in the joint limits, self + body + table + pedestal. The "
        "sweep is `nvp reachability`'s per-radius report for one position (IK + collision check each; the "
        "issue-2 target ≤ 60 s: "
        + ", ".join(f"{a.name} {verdict(a.sweep.median, 60.0)}" for a in arms)
        + "). The search is `nvp reachability --place`'s default grid (0.2 m steps, 0.6 m around the table's "
        "near side and sides, heading to the object, radii 0.3 and 0.4 m warm-starting the IK before 0.5 m) "
        "plus the default base; it moves the base of one built stack per pose instead of rebuilding it.",
        "",
    ]
    return "\n".join(lines)

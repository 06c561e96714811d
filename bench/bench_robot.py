"""Robot-stack benchmarks: IK, OMPL planning, collision checks, reachability sweep."""

from __future__ import annotations

import time

import numpy as np

from bench.common import Timing


def run() -> str:
    from nvp.scene import Scene, Table
    from nvp.sphere import planning_directions
    from planning.motion.arm_motion import ArmMotionPlanner, MotionPlanConfig
    from planning.motion.arm_stack import build_arm_stack
    from planning.motion.reachability import reachability_at
    from robot.profile import load_profile

    READY_Q = load_profile().ready_q
    from robot.ik import CameraIK

    center = np.array([0.55, -0.30, 0.72])
    dirs = planning_directions()
    stack = build_arm_stack(Scene(Table()))
    lines = [
        "## Robot stack (issue 2)",
        "",
        f"Object at ({center[0]}, {center[1]}, {center[2]}) m, torso 0.30 m, table only; 42 planning viewpoints.",
        "",
    ]

    # IK: a fresh solver per repetition, warm start from the previous success (as an episode does).
    lines += [
        "### IK onto the viewsphere (mink)",
        "",
        "| radius (m) | success (%) | time per viewpoint | time per successful viewpoint |",
        "| --- | --- | --- | --- |",
    ]
    all_t = []
    for rho in (0.6, 0.8, 1.0):
        ts, tok, ok = [], [], 0
        for rep in range(3):
            ik = CameraIK(stack.kinematics, stack.ik.obstacles)
            q = READY_Q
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
        lines.append(
            f"| {rho} | {100 * ok / (3 * len(dirs)):.1f} | {Timing.of(ts).ms()} | "
            f"{Timing.of(tok).ms() if tok else '-'} |"
        )
    med = Timing.of(all_t).median
    lines += [
        "",
        f"All three radii together: {Timing.of(all_t).ms()} — target median ≤ 20 ms: "
        f"{'met' if med <= 0.020 else 'NOT met'}.",
        "",
    ]

    # OMPL between consecutive reachable viewpoints at 0.4 m.
    qs = []
    q = READY_Q
    for d in dirs:
        r = stack.ik.solve_viewpoint(center, d, 0.4, q_start=q)
        if r.success and not stack.world.in_collision(r.q):
            qs.append(r.q)
            q = r.q
    lines += ["### Arm motion planning (OMPL, validity in pybullet)", ""]
    for label, cfg in (
        ("RRTConnect after a direct-segment check (default)", MotionPlanConfig()),
        ("RRTConnect only (direct check off)", MotionPlanConfig(try_direct=False)),
    ):
        planner = ArmMotionPlanner(stack.world, stack.kinematics, cfg)
        ts, ok, direct, lengths = [], 0, 0, []
        for a, b in zip(qs[:-1], qs[1:]):
            plan = planner.plan(a, b)
            ts.append(plan.planning_time_s)
            ok += plan.success
            direct += plan.planner == "direct"
            if plan.success:
                lengths.append(plan.joint_path_length)
        t = Timing.of(ts)
        lines.append(
            f"- {label}: {len(ts)} moves between consecutive reachable viewpoints at 0.4 m; success "
            f"{100 * ok / len(ts):.0f} % ({direct} straight); planning time {t.ms()}; mean joint path "
            f"{np.mean(lengths):.2f} rad. Target median ≤ 100 ms: {'met' if t.median <= 0.1 else 'NOT met'}."
        )
    lines.append("")

    # Collision checks.
    rng = np.random.default_rng(0)
    Q = np.array([stack.kinematics.random_configuration(rng) for _ in range(2000)])
    t0 = time.perf_counter()
    for q in Q:
        stack.world.in_collision(q)
    rate = len(Q) / (time.perf_counter() - t0)
    lines += [
        "### Collision checks (pybullet)",
        "",
        f"{rate:.0f} configuration checks per second ({1e3 / rate:.2f} ms each; random configurations, "
        "self + body + table, SRDF-filtered pairs).",
        "",
    ]

    # Reachability sweep: one position × 42 viewpoints × 5 radii, with collision checks.
    ts = []
    for rep in range(3):
        s2 = build_arm_stack(Scene(Table()))
        t0 = time.perf_counter()
        reachability_at(s2, center, dirs, (0.3, 0.4, 0.5, 0.6, 0.8), True, np.random.default_rng(rep))
        ts.append(time.perf_counter() - t0)
        s2.close()
    t = Timing.of(ts)
    lines += [
        "### Reachability report",
        "",
        f"One position × 42 viewpoints × 5 radii (IK + collision check each): {t.s()} — target ≤ 60 s: "
        f"{'met' if t.median <= 60 else 'NOT met'}.",
        "",
    ]
    stack.close()
    return "\n".join(lines)

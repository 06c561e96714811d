"""Point-based solver benchmark: Tiger, the default active-detection problem, scaling, policy cost.

Run with ``python -m bench solver`` (about 6 minutes on 2 cores). Every problem except Tiger
uses the seeded **synthetic** observation model (planning.model.synthetic), so the numbers are for
*our* synthetic instances, not the one the C++ SARSOP figures of the issue were measured on.
"""

from __future__ import annotations

import time
from pathlib import Path

from bench.common import Timing, peak_rss_mb

TIGER = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "pomdp" / "tiger.pomdp"
SARSOP_CPP = {10: (-4.73, -2.47), 131: (-4.48, -2.79)}  # the C++ SARSOP run, another synthetic instance


def _at(trace, t: float) -> tuple[float, float]:
    """Bounds at time t from a trace (the last point at or before t)."""
    best = trace[0]
    for tp in trace:
        if tp.time_s <= t + 1e-9:
            best = tp
    return best.lower, best.upper


def _problem(n_yaw: int = 6, n_roll: int = 1, n_viewpoints: int = 42):
    from planning.model.hypotheses import HypothesisConfig
    from planning.model.problem import ProblemConfig, default_problem

    return default_problem(
        config=ProblemConfig(n_viewpoints=n_viewpoints, hypotheses=HypothesisConfig(n_yaw=n_yaw, n_roll=n_roll))
    )


def _solve(problem, seconds: float):
    from planning.solver.point_based import SolverConfig, solve

    return solve(problem.to_momdp(), SolverConfig(time_limit_s=seconds, target_gap=1e-3, trace_every_s=0.25))


def _gap_pct(lo: float, up: float) -> float:
    return 100.0 * (up - lo) / max(abs(lo), 1e-12)


def tiger_section() -> str:
    from planning.formats.cassandra import read_pomdp
    from planning.solver.point_based import SolverConfig, solve

    model = read_pomdp(TIGER).to_momdp()
    to_target, finals = [], []
    for _ in range(5):
        res = solve(model, SolverConfig(target_gap=1e-3, time_limit_s=10.0, trace_every_s=0.0))
        hit = [tp.time_s for tp in res.trace if tp.lower >= 19.3]
        to_target.append(hit[0] if hit else float("inf"))
        finals.append(res)
    t = Timing.of(to_target)
    last = finals[-1]
    ok = t.p95 <= 1.0
    return (
        "### Tiger (`tests/fixtures/pomdp/tiger.pomdp`, 2 states / 3 actions / 2 observations, γ = 0.95)\n\n"
        "| measure | value |\n| --- | --- |\n"
        f"| time until the lower bound ≥ 19.3 | median {t.median:.2f} s, p95 {t.p95:.2f} s (n = {t.n}) |\n"
        f"| final bounds (target gap 0.001) | {last.lower_bound:.4f} / {last.upper_bound:.4f} after "
        f"{last.time_s:.2f} s, {last.alpha_vectors} vectors |\n"
        "| C++ SARSOP (reference) | 19.37 / 19.38 in < 0.1 s |\n\n"
        f"Target: lower bound ≥ 19.3 within ≤ 1 s — **{'met' if ok else 'not met'}** (p95 {t.p95:.2f} s).\n"
    )


def default_section() -> tuple[str, object, object]:
    problem = _problem()
    res = _solve(problem, 60.0)
    rows = ["| time | lower (reward) | upper (reward) | gap | gap / |lower| |", "| --- | --- | --- | --- | --- |"]
    for t in (1, 10, 60):
        lo, up = _at(res.trace, t)
        rows.append(f"| {t} s | {lo:.3f} | {up:.3f} | {up - lo:.3f} | {_gap_pct(lo, up):.0f} % |")
    lo10, _ = _at(res.trace, 10)
    lo60, up60 = _at(res.trace, 60)
    text = (
        "### Default active-detection problem (42 viewpoints, 6 yaws + null, 57 observations, γ = 0.99)\n\n"
        f"Observation model: {problem.source}; start viewpoint uniform over the 42; costs g = gcd + 1 "
        "(staying 3), wrong decision 75; values as reward = −cost. "
        f"{res.backups} backups, {res.alpha_vectors} alpha vectors, {res.upper_points} upper-bound points.\n\n"
        + "\n".join(rows)
        + "\n\n"
        "C++ SARSOP on *another* synthetic instance of the same size (the issue's figures, not re-run "
        "here): −4.73 / −2.47 after 10 s, −4.48 / −2.79 after 131 s (gap 38 %). The two instances differ, "
        "so only the relative gaps compare; to compare on the same instance run `pomdpsol` on "
        "`nvp solve --default --export-pomdpx default.pomdpx` (same discount and costs).\n\n"
        f'Goal "gap within 5 % of the value in ≤ 60 s": **not met** (gap {_gap_pct(lo60, up60):.0f} % '
        f"at 60 s). The lower bound at 10 s is {lo10:.3f}; whether it beats the C++ SARSOP at 60 s on our "
        "POMDPX could not be measured here (no `pomdpsol` on this machine).\n"
    )
    return text, problem, res


def scaling_section() -> str:
    rows = [
        "| hypotheses | viewpoints | lower / upper at 1 s | at 10 s | at 30 s | gap at 30 s | backups |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    cases = [(6, 1, 42), (6, 4, 42), (7, 7, 42), (6, 1, 12), (6, 1, 24), (6, 1, 80)]
    for n_yaw, n_roll, nx in cases:
        problem = _problem(n_yaw, n_roll, nx)
        res = _solve(problem, 30.0)
        cells = [f"{lo:.2f} / {up:.2f}" for lo, up in (_at(res.trace, t) for t in (1, 10, 30))]
        lo, up = _at(res.trace, 30)
        rows.append(
            f"| {problem.n_hypotheses} | {nx} | {' | '.join(cells)} | {_gap_pct(lo, up):.0f} % | {res.backups} |"
        )
    return (
        "### Bounds over time as the problem grows (reward = −cost, synthetic models)\n\n"
        "Hypotheses 7 = 6 yaws + null, 25 = 6 yaws × 4 rolls + null, 50 = 7 yaws × 7 rolls + null.\n\n"
        + "\n".join(rows)
        + "\n"
    )


def policy_section(problem, res) -> str:
    from planning.episode.simulate import sweep
    from planning.policies.factory import make_policy

    pols = {n: make_policy(n, problem, res.policy) for n in ("static", "random", "gmi", "nvp")}
    t0 = time.perf_counter()
    sw = sweep(problem, pols, episodes_per_hypothesis=200, seed=2024)
    elapsed = time.perf_counter() - t0
    nvp = sw.summaries["nvp"]
    return (
        "### Policies on the default problem (model-sampled)\n\n"
        f"{sw.summaries['nvp'].episodes} episodes per policy (200 per true hypothesis, random start "
        f"viewpoints, the same episodes for every policy), observations drawn from the synthetic model; "
        f"{elapsed:.1f} s for the whole sweep. NVP uses the 60-s policy above.\n\n"
        + sw.to_markdown().split("\n", 2)[2]
        + "\n"
        f"NVP's simulated cost as the POMDP counts it (stay surcharge included, undiscounted): "
        f"{nvp.model_cost_mean:.2f}; its lower bound promises an expected discounted cost of at most "
        f"{-res.lower_bound:.2f}, and the upper bound says no policy can do better than "
        f"{-res.upper_bound:.2f}.\n"
    )


def run() -> str:
    parts = [tiger_section()]
    text, problem, res = default_section()
    parts += [text, policy_section(problem, res), scaling_section()]
    parts.append(f"Peak memory of the benchmark process: {peak_rss_mb():.0f} MiB.\n")
    return "## Solver (`bench/bench_solver.py`)\n\n" + "\n".join(parts)

"""Point-based solver benchmark: loading, Tiger, the default active-detection problem, scaling, policy cost.

Run with ``python -m bench solver`` (several minutes); the load part alone with
``python -c "from bench.bench_solver import load_section; print(load_section())"`` (seconds).
Every problem except Tiger uses the seeded **synthetic** observation model
(planning.model.synthetic), so the numbers are for *our* synthetic instances, not the one the C++
SARSOP reference figures were measured on.

The C++ SARSOP figures below are **reference figures measured elsewhere** (this bench never runs
``pomdpsol``); each carries its source. Every verdict is computed from what this bench measured.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bench.common import Timing, peak_rss_mb, time_calls

if TYPE_CHECKING:
    from planning.model.pomdp import ActiveDetectionPomdp, Momdp
    from planning.solver.config import SolveResult, TracePoint

TIGER = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "pomdp" / "tiger.pomdp"

# Targets (issue 4, "Targets (bench, 2 cores)").
TIGER_LOWER = 19.3  # lower bound to reach on Tiger ...
TIGER_SECONDS = 1.0  # ... within this wall time (p95 over the repeats)
GAP_GOAL = 0.05  # gap / |lower| ...
GAP_SECONDS = 60.0  # ... within this wall time, on the default problem
EARLY_SECONDS, SARSOP_SECONDS = 10.0, 60.0  # our lower bound then vs the C++ SARSOP's at SARSOP_SECONDS
LOAD_SECONDS = 1.0  # issue 12: a file of the standard problems' size loads in ≤ 1 s (p95 here)


@dataclass(frozen=True)
class Reference:
    """A C++ SARSOP result measured elsewhere, with where it comes from.

    Attributes:
        lower, upper: Bounds (reward convention). after: Wall time as reported there (text).
        source: Where the figure was measured and recorded.
    """

    lower: float
    upper: float
    after: str
    source: str

    def gap_pct(self) -> float:
        return _gap_pct(self.lower, self.upper)


TIGER_SARSOP = Reference(
    19.37,
    19.38,
    "< 0.1 s",
    "C++ SARSOP on Tiger, 2 cores of this machine kind, from the project's reference sheet "
    "(`../shared/reference/parameters.md`; issue 4 quotes the lower bound 19.37); not re-run here",
)
_SYNTHETIC_SOURCE = (
    "issue 4 (solver targets): C++ SARSOP on *another* synthetic instance of the default size "
    "(42 viewpoints, 6 yaws + null, 57 observations, the paper's costs, γ = 0.99); the instance and the "
    "machine are not recorded beyond that; not re-run here"
)
SYNTHETIC_SARSOP = (
    Reference(-4.73, -2.47, "10 s", _SYNTHETIC_SOURCE),
    Reference(-4.48, -2.79, "131 s", _SYNTHETIC_SOURCE),
)


def _at(trace: Sequence[TracePoint], t: float) -> tuple[float, float]:
    """Bounds at time t from a trace (the last point at or before t)."""
    best = trace[0]
    for tp in trace:
        if tp.time_s <= t + 1e-9:
            best = tp
    return best.lower, best.upper


def _problem(n_yaw: int = 6, n_roll: int = 1, n_viewpoints: int = 42) -> ActiveDetectionPomdp:
    from planning.model.hypotheses import HypothesisConfig
    from planning.model.problem import ProblemConfig, default_problem

    return default_problem(
        config=ProblemConfig(n_viewpoints=n_viewpoints, hypotheses=HypothesisConfig(n_yaw=n_yaw, n_roll=n_roll))
    )


def _solve(problem: ActiveDetectionPomdp, seconds: float) -> SolveResult:
    from planning.solver.point_based import SolverConfig, solve

    return solve(problem.to_momdp(), SolverConfig(time_limit_s=seconds, target_gap=1e-3, trace_every_s=0.25))


@dataclass(frozen=True)
class Effort:
    """What a timed solve got from the machine: CPU seconds of this process and the 1-minute load
    average before and after (the machine is shared, so a wall-clock limit buys varying CPU)."""

    cpu_s: float
    load_before: float
    load_after: float

    def text(self) -> str:
        return f"{self.cpu_s:.1f} s CPU, load {self.load_before:.1f}–{self.load_after:.1f}"


def _timed(run: Callable[[], SolveResult]) -> tuple[SolveResult, Effort]:
    """Runs a solve and records its CPU time and the load around it."""
    load0, cpu0 = os.getloadavg()[0], time.process_time()
    res = run()
    return res, Effort(time.process_time() - cpu0, load0, os.getloadavg()[0])


def _gap_pct(lo: float, up: float) -> float:
    return 100.0 * (up - lo) / max(abs(lo), 1e-12)


def _verdict(ok: bool) -> str:
    return "met" if ok else "not met"


def _sizes(problem: ActiveDetectionPomdp) -> str:
    """The problem's sizes, costs and discount, read from the problem itself."""
    n_null = sum(1 for label in problem.labels if label == "null")
    hyps = f"{problem.n_hypotheses - n_null} orientations" + (" + null" if n_null else "")
    return (
        f"{problem.n_viewpoints} viewpoints, {problem.n_hypotheses} hypotheses ({hyps}), "
        f"{problem.n_observations} observations, γ = {problem.discount:g}"
    )


def _start(problem: ActiveDetectionPomdp) -> str:
    """The start-viewpoint distribution in words, read from the problem."""
    if problem.start is None:
        return "start viewpoint not set"
    support = np.flatnonzero(problem.start > 0)
    kind = "uniform" if np.allclose(problem.start[support], 1.0 / len(support)) else "distributed"
    if len(support) == problem.n_viewpoints:
        return f"start viewpoint {kind} over the {problem.n_viewpoints}"
    return f"start viewpoint {kind} over {len(support)} of the {problem.n_viewpoints}"


def load_text(rows: Sequence[tuple[str, str, int, str, Timing, Timing]]) -> str:
    """The load section from (problem, file, bytes, sizes, read timing, read + solver set-up timing) rows."""
    table = [
        "| problem | file | size | states / actions / observations | read | read + solver set-up |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, file, size, sizes, read, ready in rows:
        table.append(f"| {name} | {file} | {size / 1e3:.0f} kB | {sizes} | {read.ms()} | {ready.ms()} |")
    worst = max(ready.p95 for *_, ready in rows)
    return (
        "### Loading (the file read, then the solver set up: bounds initialised, before the first trial)\n\n"
        + "\n".join(table)
        + "\n\n"
        f"Target: a file of the standard problems' size ready to solve in ≤ {LOAD_SECONDS:g} s — "
        f"**{_verdict(worst <= LOAD_SECONDS)}** (worst p95 {worst:.2f} s). The Tag-like file is generated "
        "(`planning/formats/tag.py`: Tag of Pineau et al. 2003 on its 29-cell map, TagAvoid's sizes, one "
        "single entry per line); the default problem is the synthetic one exported with `write_pomdpx`.\n"
    )


def _set_up(read: Callable[[Path], Momdp], path: Path) -> object:
    """Reads a file and sets the solver up on it (bounds initialised, no trial yet)."""
    from planning.solver.point_based import Solver, SolverConfig

    return Solver(read(path), SolverConfig())


def load_section(repeats: int = 7) -> str:
    """Median and p95 of reading Tiger, the exported default problem and the generated Tag problem."""
    from planning.formats.cassandra import read_pomdp
    from planning.formats.flat import write_pomdp
    from planning.formats.pomdpx import read_pomdpx, write_pomdpx
    from planning.formats.tag import tag_problem

    def flat(path: Path) -> Momdp:
        return read_pomdp(path).to_momdp()

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tag = write_pomdp(tag_problem(), Path(tmp) / "tag.pomdp", "Tag (Pineau et al. 2003), planning/formats/tag.py")
        default = write_pomdpx(_problem(), Path(tmp) / "default.pomdpx")
        cases = [
            ("Tiger", TIGER, "`tests/fixtures/pomdp/tiger.pomdp`", flat),
            ("default active-detection problem", default, "exported `.pomdpx` (synthetic model)", read_pomdpx),
            ("Tag-like (29-cell Tag map)", tag, "generated `.pomdp`", flat),
        ]
        for name, path, label, read in cases:
            model = read(path)
            read_t = time_calls(partial(read, path), repeats)
            ready_t = time_calls(partial(_set_up, read, path), repeats)
            states = f"{model.n_y}" if model.n_x == 1 else f"{model.n_x} × {model.n_y}"
            sizes = f"{states} / {model.n_a} / {model.n_z}"
            rows.append((name, label, path.stat().st_size, sizes, read_t, ready_t))
    return load_text(rows)


def tiger_text(
    to_target: Timing,
    final_lower: float,
    final_upper: float,
    final_s: float,
    vectors: int,
    sizes: str,
    first_s: float,
) -> str:
    """The Tiger section from its measurements (times in s, bounds in reward); ``first_s`` the process's
    first solve, before the timed ones (it compiles the solver's numba kernels, or loads them from the cache)."""
    ok = to_target.p95 <= TIGER_SECONDS
    ref = TIGER_SARSOP
    return (
        f"### Tiger (`tests/fixtures/pomdp/tiger.pomdp`, {sizes})\n\n"
        "| measure | value |\n| --- | --- |\n"
        f"| time until the lower bound ≥ {TIGER_LOWER:g} | median {to_target.median:.2f} s, "
        f"p95 {to_target.p95:.2f} s (n = {to_target.n}; after the first solve below) |\n"
        f"| the process's first solve, to the same target gap (untimed above) | {first_s:.2f} s: it compiles "
        "the solver's numba kernels on the first solve after an install, or loads them from the cache |\n"
        f"| final bounds (target gap 0.001) | {final_lower:.4f} / {final_upper:.4f} after "
        f"{final_s:.2f} s, {vectors} vectors |\n"
        f"| C++ SARSOP (reference figure, measured elsewhere) | {ref.lower:.2f} / {ref.upper:.2f} in {ref.after} |\n\n"
        f"Reference source: {ref.source}.\n\n"
        f"Target: lower bound ≥ {TIGER_LOWER:g} within ≤ {TIGER_SECONDS:g} s — **{_verdict(ok)}** "
        f"(p95 {to_target.p95:.2f} s).\n"
    )


def tiger_section(repeats: int = 5) -> str:
    from planning.formats.cassandra import read_pomdp
    from planning.solver.point_based import SolverConfig, solve

    model = read_pomdp(TIGER).to_momdp()
    config = SolverConfig(target_gap=1e-3, time_limit_s=10.0, trace_every_s=0.0)
    t0 = time.perf_counter()
    solve(model, config)
    first_s = time.perf_counter() - t0
    to_target, finals = [], []
    for _ in range(repeats):
        res = solve(model, config)
        hit = [tp.time_s for tp in res.trace if tp.lower >= TIGER_LOWER]
        to_target.append(hit[0] if hit else float("inf"))
        finals.append(res)
    last = finals[-1]
    sizes = (
        f"{model.n_y} states / {model.n_a} actions / {model.n_z} observations, γ = {model.discount:g}"
        if model.n_x == 1
        else f"{model.n_x} × {model.n_y} states / {model.n_a} actions / {model.n_z} observations, "
        f"γ = {model.discount:g}"
    )
    return tiger_text(
        Timing.of(to_target), last.lower_bound, last.upper_bound, last.time_s, last.alpha_vectors, sizes, first_s
    )


def default_text(
    description: str,
    marks: Sequence[tuple[float, float, float]],
    pomdpsol: str | None,
) -> str:
    """The default-problem section: ``marks`` are (time s, lower, upper) in reward, the last at GAP_SECONDS."""
    rows = ["| time | lower (reward) | upper (reward) | gap | gap / |lower| |", "| --- | --- | --- | --- | --- |"]
    for t, lo, up in marks:
        rows.append(f"| {t:g} s | {lo:.3f} | {up:.3f} | {up - lo:.3f} | {_gap_pct(lo, up):.0f} % |")
    t_goal, lo_goal, up_goal = marks[-1]
    gap = _gap_pct(lo_goal, up_goal)
    refs = ", ".join(
        f"{r.lower:.2f} / {r.upper:.2f} after {r.after} (gap {r.gap_pct():.0f} %)" for r in SYNTHETIC_SARSOP
    )
    compare = (
        "could not be measured here (no `pomdpsol` on PATH)"
        if pomdpsol is None
        else f"is not measured by this bench (`pomdpsol` is at {pomdpsol}; run it by hand on the export)"
    )
    return (
        description + "\n\n" + "\n".join(rows) + "\n\n"
        f"C++ SARSOP reference figures (measured elsewhere, on a different instance): {refs}. "
        f"Source: {SYNTHETIC_SARSOP[0].source}. The two instances differ, so only the relative gaps compare; "
        "to compare on the same instance run `pomdpsol` on `nvp solve --default --model synthetic "
        "--export-pomdpx default.pomdpx` (same discount and costs).\n\n"
        f'Goal "gap within {100 * GAP_GOAL:g} % of the value in ≤ {GAP_SECONDS:g} s": '
        f"**{_verdict(gap <= 100 * GAP_GOAL)}** (gap {gap:.0f} % at {t_goal:g} s). Whether the lower bound "
        f"at {EARLY_SECONDS:g} s beats the C++ SARSOP at {SARSOP_SECONDS:g} s on our POMDPX {compare}.\n"
    )


def default_section() -> tuple[str, ActiveDetectionPomdp, SolveResult]:
    problem = _problem()
    res, effort = _timed(partial(_solve, problem, GAP_SECONDS))
    marks = [(t, *_at(res.trace, t)) for t in (*(t for t in (1.0, EARLY_SECONDS) if t < GAP_SECONDS), GAP_SECONDS)]
    g = problem.move_cost
    description = (
        f"### Default active-detection problem ({_sizes(problem)})\n\n"
        f"Observation model: {problem.source}; {_start(problem)}; "
        f"costs g = gcd + {problem.g0:g} (staying {g[0, 0]:g}), wrong decision {problem.decision_cost.max():g}; "
        f"values as reward = −cost. {res.backups} backups, {res.alpha_vectors} alpha vectors, "
        f"{res.upper_points} upper-bound points; the solve got {effort.text()}."
    )
    return default_text(description, marks, shutil.which("pomdpsol")), problem, res


def scaling_section(seconds: float = 30.0) -> str:
    marks = (*(t for t in (1.0, 10.0) if t < seconds), seconds)
    rows = [
        f"| hypotheses | viewpoints | lower / upper at {marks[0]:g} s | "
        + "".join(f"at {t:g} s | " for t in marks[1:])
        + f"gap at {seconds:g} s | backups |",
        "| --- | --- | " + "--- | " * len(marks) + "--- | --- |",
    ]
    cases = [(6, 1, 42), (6, 4, 42), (7, 7, 42), (6, 1, 12), (6, 1, 24), (6, 1, 80)]
    kinds: dict[int, str] = {}
    for n_yaw, n_roll, nx in cases:
        problem = _problem(n_yaw, n_roll, nx)
        res = _solve(problem, seconds)
        cells = [f"{lo:.2f} / {up:.2f}" for lo, up in (_at(res.trace, t) for t in marks)]
        lo, up = _at(res.trace, seconds)
        kinds[problem.n_hypotheses] = f"{n_yaw} yaws" + (f" × {n_roll} rolls" if n_roll > 1 else "") + " + null"
        rows.append(
            f"| {problem.n_hypotheses} | {nx} | {' | '.join(cells)} | {_gap_pct(lo, up):.0f} % | {res.backups} |"
        )
    legend = ", ".join(f"{m} = {k}" for m, k in sorted(kinds.items()))
    return (
        "### Bounds over time as the problem grows (reward = −cost, synthetic models)\n\n"
        f"Hypotheses {legend}.\n\n" + "\n".join(rows) + "\n"
    )


def policy_text(
    episodes: int,
    per_hypothesis: int,
    elapsed_s: float,
    policy_s: float,
    table: str,
    nvp_model_cost: float,
    lower: float,
    upper: float,
    discount: float,
) -> str:
    """The policy section from its measurements (``lower``/``upper``: the solve's bounds, reward)."""
    return (
        "### Policies on the default problem (model-sampled)\n\n"
        f"{episodes} episodes per policy ({per_hypothesis} per true hypothesis, random start "
        f"viewpoints, the same episodes for every policy), observations drawn from the synthetic model; "
        f"{elapsed_s:.1f} s for the whole sweep. NVP uses the {policy_s:.0f}-s policy above.\n\n" + table + "\n"
        f"NVP's model-sampled mean cost as the POMDP counts it (stay surcharge included, undiscounted): "
        f"{nvp_model_cost:.2f}. The solve's bounds are on another quantity, the POMDP's discounted "
        f"(γ = {discount:g}) expected cost from the start distribution: between {-upper:.2f} and {-lower:.2f}. "
        "The two do not compare: the simulator measures once at the start viewpoint for g₀ before asking "
        "the policy, while the POMDP starts without an observation and pays a move (or a stay) for its "
        "first one; and the sample mean is undiscounted.\n"
    )


def policy_section(problem: ActiveDetectionPomdp, res: SolveResult, per_hypothesis: int = 200) -> str:
    from planning.episode.simulate import sweep
    from planning.policies.factory import make_policy

    pols = {n: make_policy(n, problem, res.policy) for n in ("static", "random", "gmi", "nvp")}
    t0 = time.perf_counter()
    sw = sweep(problem, pols, episodes_per_hypothesis=per_hypothesis, seed=2024)
    elapsed = time.perf_counter() - t0
    nvp = sw.summaries["nvp"]
    return policy_text(
        nvp.episodes,
        per_hypothesis,
        elapsed,
        res.time_s,
        sw.to_markdown().split("\n", 2)[2],
        nvp.model_cost_mean,
        res.lower_bound,
        res.upper_bound,
        problem.discount,
    )


BOUNDS_AT_S = (1.0, 10.0, 60.0)
# Reference figure measured elsewhere: C++ SARSOP's 60-s lower bound on APPL's TagAvoid.pomdp, issue 12's
# table ("measured side by side with a C++ SARSOP built here"). Our Tag file is generated from the published
# description (planning/formats/tag.py), not APPL's file, so the comparison is indicative only.
SARSOP_TAGAVOID_LOWER_60S = -6.20


def bounds_text(
    rows: Sequence[tuple[str, str, Sequence[tuple[float, float]], int, Effort]], times: Sequence[float]
) -> str:
    """A table of the bounds at ``times`` (s) for each (problem, sizes, bounds, backups, effort) row."""
    head = " | ".join(f"lower / upper at {t:g} s" for t in times)
    lines = [
        "### Bounds over time on five problems (issue 12's benchmark)",
        "",
        f"Bounds after {', '.join(f'{t:g}' for t in times)} s of one solve each (reward convention:",
        "higher is better; the default problem's rewards are −costs). The machine is shared: the last",
        "column says how much CPU the solve got and the 1-minute load average before and after it.",
        "",
        f"| problem | states (observed × hidden) / actions / observations | {head} | backups | CPU, load |",
        "| --- | --- | " + " | ".join("---" for _ in times) + " | --- | --- |",
    ]
    for name, sizes, bounds, backups, effort in rows:
        cells = " | ".join(f"{lo:.3f} / {up:.3f}" for lo, up in bounds)
        lines.append(f"| {name} | {sizes} | {cells} | {backups} | {effort.text()} |")
    for tag_name, tag in ((n, b) for n, _, b, *_ in rows if n.startswith("Tag")):
        if times[-1] != 60.0:
            break
        lo60, up60 = tag[-1]
        reach = (
            f"Our instance's own upper bound at {times[-1]:g} s, {up60:.2f}, is below that figure: no policy "
            "on this instance reaches it, so the two problems differ (the default generator moves the "
            "opponent away more often than the original Tag code does; docs/planning.md) and the figure is no "
            "target for this file."
            if up60 < SARSOP_TAGAVOID_LOWER_60S
            else ""
        )
        lines += [
            "",
            f"{tag_name}: lower bound at {times[-1]:g} s {lo60:.2f}; reference figure measured elsewhere: "
            f"C++ SARSOP {SARSOP_TAGAVOID_LOWER_60S:.2f} on APPL's TagAvoid.pomdp at 60 s "
            "(issue 12; another file of the same domain, so indicative only)"
            f": {'at or above' if lo60 >= SARSOP_TAGAVOID_LOWER_60S else 'below'} it. {reach}".rstrip(),
        ]
    return "\n".join(lines) + "\n"


def bounds_section(seconds: float = BOUNDS_AT_S[-1]) -> str:
    """Solves Tiger, the default problem, the two Tag problems and RockSample(5, 5) for ``seconds`` each."""
    from planning.formats.cassandra import read_pomdp
    from planning.formats.pomdpx import read_pomdpx
    from planning.formats.rocksample import rocksample_pomdpx
    from planning.formats.tag import tag_problem
    from planning.solver.point_based import SolverConfig, solve

    with tempfile.TemporaryDirectory() as tmp:
        rock = Path(tmp) / "rocksample-5-5.pomdpx"
        rock.write_text(rocksample_pomdpx(5, 5))
        cases: list[tuple[str, Momdp]] = [
            ("Tiger", read_pomdp(TIGER).to_momdp()),
            ("default active-detection problem (synthetic model)", _problem().to_momdp()),
            ("Tag-like (29-cell Tag map)", tag_problem().to_momdp()),
            (
                'Tag with the original code\'s opponent rule (29-cell map, `tag_problem(opponent="axes")`)',
                tag_problem(opponent="axes").to_momdp(),
            ),
            ("RockSample(5, 5), factored POMDPX", read_pomdpx(rock)),
        ]
    times = [t for t in BOUNDS_AT_S if t <= seconds] or [seconds]
    rows = []
    for name, model in cases:
        config = SolverConfig(time_limit_s=seconds, target_gap=1e-6, trace_every_s=0.25)
        res, effort = _timed(partial(solve, model, config))
        sizes = f"{model.n_x} × {model.n_y} / {model.n_a} / {model.n_z}"
        rows.append((name, sizes, [_at(res.trace, t) for t in times], res.backups, effort))
    return bounds_text(rows, times)


def trained_text(rows: Sequence[tuple[str, str, Sequence[tuple[float, float]], int, Effort]]) -> str:
    """Issue 12 item 7's table: (roots, sizes, bounds at EARLY_SECONDS and GAP_SECONDS, backups, effort) rows."""
    lines = [
        "### Default problem with the trained observation model (issue 12 item 7)\n",
        "What `nvp solve --default` solves (42 viewpoints, 6 yaws + null, the trained detector's VP-Tree "
        "observations), with its roots (x, p₀) and from the first measurement as the episodes start "
        "(`to_momdp(first_measurement=True)`), each for "
        f"{GAP_SECONDS:g} s of wall time with `nvp solve`'s settings (reward = −cost; the gap in % of |lower|). "
        "The machine is shared: the CPU the solve got and the 1-minute load average before and after it are "
        "given, and backups per CPU-second is the step rate.\n",
        f"| roots | states / actions / observations | lower / upper at {EARLY_SECONDS:g} s | "
        f"lower / upper at {GAP_SECONDS:g} s | gap at {GAP_SECONDS:g} s | backups | backups per CPU-s | CPU, load |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    verdicts = []
    for name, sizes, marks, backups, effort in rows:
        (l1, u1), (l2, u2) = marks
        gap = _gap_pct(l2, u2)
        lines.append(
            f"| {name} | {sizes} | {l1:.4f} / {u1:.4f} | {l2:.4f} / {u2:.4f} | {gap:.2f} % | {backups} | "
            f"{backups / max(effort.cpu_s, 1e-9):.1f} | {effort.text()} |"
        )
        verdicts.append(f"{name}: {_verdict(gap <= 100 * GAP_GOAL)} ({gap:.2f} %)")
    goal = f"gap ≤ {100 * GAP_GOAL:g} % of the value in {GAP_SECONDS:g} s"
    lines.append(f'\nGoal "{goal}" at this load: ' + "; ".join(verdicts) + ".")
    return "\n".join(lines) + "\n"


def trained_section(seconds: float = GAP_SECONDS) -> str:
    """Solves the trained default problem (trained and cached on first use, as `nvp solve --default`) twice."""
    from dataclasses import replace

    from launch_scripts.cmd_solve import default_problem
    from planning.episode.detection_stack import database_and_config, load_detection_stack
    from planning.solver.point_based import SolverConfig, solve

    db, cfg = database_and_config(None, None, False, 1)  # as `nvp solve --default --yaws 6 --viewpoints 42`
    h = load_detection_stack(db, replace(cfg, n_yaw=6, n_viewpoints=42), progress=False).problem.h
    problem = default_problem(h)  # the command's own problem (6 yaws, 1 roll, 42 viewpoints)
    rows = []
    for name, first in (("(x, p₀), as `nvp solve --default`", False), ("the first measurement, as the episodes", True)):
        model = problem.to_momdp(first_measurement=first)
        solver_config = SolverConfig(time_limit_s=seconds, trace_every_s=0.25)  # `nvp solve`'s target gap 0.05
        res, effort = _timed(partial(solve, model, solver_config))
        sizes = f"{model.n_x} × {model.n_y} / {model.n_a} / {model.n_z}"
        rows.append((name, sizes, [_at(res.trace, EARLY_SECONDS), _at(res.trace, seconds)], res.backups, effort))
    return trained_text(rows)


def run() -> str:
    parts = [load_section(), tiger_section()]
    text, problem, res = default_section()
    parts += [text, policy_section(problem, res), trained_section(), scaling_section(), bounds_section()]
    parts.append(f"Peak memory of the benchmark process: {peak_rss_mb():.0f} MiB.\n")
    return "## Solver (`bench/bench_solver.py`)\n\n" + "\n".join(parts)

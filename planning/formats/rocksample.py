"""RockSample(n, k) (Smith & Simmons 2004) written as a factored POMDPX document (tests, benchmarks).

The rover's cell ``rover`` (n·n cells ``s<row*n+col>`` plus ``exit``) is fully observed; each rock's
quality ``rock<i>`` (good, bad) is hidden. Actions: north, south, east, west, sample, check1…checkk.
Moving east off the grid gives +10 and ends the episode (``exit`` is absorbing); other moves into a
wall stay. Sampling a rock's cell gives +10 if the rock is good, −10 if bad, and leaves it bad;
sampling elsewhere does nothing. check<i> reads ``sensor`` ∈ {none, good, bad}: right with
probability η = (1 + 2^(−d/d₀))/2 at Euclidean distance d from rock i. One reward variable for the
exit and one per rock.
"""

from __future__ import annotations

import numpy as np

HALF_EFFICIENCY = 2.0  # d₀


def rock_positions(n: int, k: int, seed: int = 0) -> list[tuple[int, int]]:
    """k distinct (row, col) cells of the n × n grid."""
    cells = np.random.default_rng(seed).choice(n * n, size=k, replace=False)
    return [(int(c) // n, int(c) % n) for c in cells]


def _cond(var: str, parents: str, entries: list[tuple[str, str]]) -> str:
    body = "".join(f"<Entry><Instance>{i}</Instance><ProbTable>{t}</ProbTable></Entry>\n" for i, t in entries)
    return (
        f"<CondProb><Var>{var}</Var><Parent>{parents}</Parent><Parameter type='TBL'>\n{body}</Parameter></CondProb>\n"
    )


def _func(var: str, parents: str, entries: list[tuple[str, str]]) -> str:
    body = "".join(f"<Entry><Instance>{i}</Instance><ValueTable>{t}</ValueTable></Entry>\n" for i, t in entries)
    return f"<Func><Var>{var}</Var><Parent>{parents}</Parent><Parameter type='TBL'>\n{body}</Parameter></Func>\n"


def rocksample_pomdpx(n: int, k: int, seed: int = 0, discount: float = 0.95) -> str:
    """The POMDPX text of RockSample(n, k) with rocks at :func:`rock_positions` (start: cell (n//2, 0))."""
    rocks = rock_positions(n, k, seed)
    cells = [f"s{i}" for i in range(n * n)]
    acts = ["north", "south", "east", "west", "sample"] + [f"check{i + 1}" for i in range(k)]
    out = [f"<?xml version='1.0'?>\n<pomdpx version='0.1' id='rocksample_{n}_{k}'>\n<Discount>{discount}</Discount>\n"]
    out.append("<Variable>\n<StateVar vnamePrev='rover_0' vnameCurr='rover_1' fullyObs='true'><ValueEnum>")
    out.append(" ".join(cells + ["exit"]) + "</ValueEnum></StateVar>\n")
    for i in range(k):
        out.append(
            f"<StateVar vnamePrev='rock{i + 1}_0' vnameCurr='rock{i + 1}_1'>"
            "<ValueEnum>good bad</ValueEnum></StateVar>\n"
        )
    out.append("<ObsVar vname='sensor'><ValueEnum>none good bad</ValueEnum></ObsVar>\n")
    out.append(f"<ActionVar vname='act'><ValueEnum>{' '.join(acts)}</ValueEnum></ActionVar>\n")
    out.append("<RewardVar vname='r_exit'/>" + "".join(f"<RewardVar vname='r_rock{i + 1}'/>" for i in range(k)))
    out.append("\n</Variable>\n<InitialStateBelief>\n")
    out.append(_cond("rover_0", "null", [(f"s{(n // 2) * n}", "1")]))
    out += [_cond(f"rock{i + 1}_0", "null", [("-", "uniform")]) for i in range(k)]
    out.append("</InitialStateBelief>\n<StateTransitionFunction>\n")
    moves = []
    for c in range(n * n):
        r, col = divmod(c, n)
        dest = {"north": (min(r + 1, n - 1), col), "south": (max(r - 1, 0), col), "west": (r, max(col - 1, 0))}
        for a, (r2, c2) in dest.items():
            moves.append((f"{a} s{c} s{r2 * n + c2}", "1"))
        moves.append((f"east s{c} " + (f"s{c + 1}" if col < n - 1 else "exit"), "1"))
    rest = [(f"{a} - -", "identity") for a in acts[4:]]
    out.append(_cond("rover_1", "act rover_0", moves + rest + [("* exit exit", "1")]))
    for i, (r, col) in enumerate(rocks):
        entries = [("* * - -", "identity"), (f"sample s{r * n + col} - -", "0 1 0 1")]
        out.append(_cond(f"rock{i + 1}_1", f"act rover_0 rock{i + 1}_0", entries))
    out.append("</StateTransitionFunction>\n<ObsFunction>\n")
    parents = "act rover_1 " + " ".join(f"rock{i + 1}_1" for i in range(k))
    entries = [(" ".join(["*"] * (k + 2)) + " -", "1 0 0")]
    for i, (r, col) in enumerate(rocks):
        for c in range(n * n):
            d = float(np.hypot(c // n - r, c % n - col))
            e = 0.5 * (1 + 2 ** (-d / HALF_EFFICIENCY))
            inst = ["-" if j == i else "*" for j in range(k)]
            entries.append(
                (f"check{i + 1} s{c} {' '.join(inst)} -", f"0 {e:.10g} {1 - e:.10g} 0 {1 - e:.10g} {e:.10g}")
            )
    out.append(_cond("sensor", parents, entries))
    out.append("</ObsFunction>\n<RewardFunction>\n")
    out.append(_func("r_exit", "act rover_0", [(f"east s{r * n + n - 1}", "10") for r in range(n)]))
    for i, (r, col) in enumerate(rocks):
        out.append(_func(f"r_rock{i + 1}", f"act rover_0 rock{i + 1}_0", [(f"sample s{r * n + col} -", "10 -10")]))
    out.append("</RewardFunction>\n</pomdpx>\n")
    return "".join(out)

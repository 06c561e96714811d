"""A Tag-like problem (Pineau, Gordon & Thrun 2003), generated, and its Cassandra ``.pomdp`` text.

Tag: a robot and an opponent on a grid of free cells. The robot moves N/S/E/W (a move into a
wall or off the map leaves it in place) or *tags*. The opponent moves away from the robot (the
robot's cell before its move), by one of two rules:

* ``opponent="away"`` (the default): with probability ``away`` (0.8) it takes one of the moves
  N/S/E/W that strictly increase its Manhattan distance to the robot, uniformly among them; it
  stays otherwise (and always when no move takes it away);
* ``opponent="axes"``, the rule of the original Tag code as TagPOMDPProblem.jl's
  ``orig_transition`` describes it: ``away``/2 of the probability goes to the north–south axis
  and ``away``/2 to the east–west axis, each split over that axis's directions that point away
  from the robot by coordinates (both when they share the row or column), walls ignored — a move
  into a wall leaves the opponent in place; it stays with the rest.

The second rule leaves the opponent in place far more often (on the Tag map, mean P(stay) over
the robot-apart states 0.52 against 0.28), and the problem is much easier (docs/planning.md,
Known limitations). Rewards: −1 per move, +10 for a tag
in the opponent's cell (the opponent is then *tagged*: an absorbing, zero-reward state), −10 for
a tag elsewhere (the opponent then moves as after a move). The robot observes its own cell, or
``seen`` when it shares the opponent's cell.

States (robot cell r, opponent cell o or ``tagged``): on the 29-cell Tag map 29 × 30 = 870
states, 5 actions, 30 observations (29 cells + ``seen``) — the sizes of APPL's TagAvoid. The
start: robot and opponent uniform over the cells (not tagged). ``γ`` = 0.95.

:func:`tag_problem` builds the model's arrays; :func:`~planning.formats.cassandra.pomdp_text`
writes it as a Cassandra file with one entry per line and only the non-zero entries (the form of
the published Tag file), so a reader meets the entry forms such files use.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from nvp.errors import ConfigError
from planning.formats.flat import FlatPomdp

# The Tag map (Pineau et al. 2003, Fig. 2): rows top to bottom; '#' a free cell, '.' a wall.
TAG_MAP = (
    ".....###..",
    ".....###..",
    ".....###..",
    "##########",
    "##########",
)
ACTIONS = ("north", "south", "east", "west", "tag")
_MOVES = ((-1, 0), (1, 0), (0, 1), (0, -1))  # (row, column) steps of north, south, east, west
MOVE_REWARD, TAG_REWARD, MISS_REWARD = -1.0, 10.0, -10.0


def rectangle(rows: int, cols: int) -> tuple[str, ...]:
    """A rows × cols map with every cell free."""
    if rows < 1 or cols < 1 or rows * cols < 2:
        raise ConfigError(f"a Tag grid needs at least 2 cells, got {rows} × {cols}")
    return tuple("#" * cols for _ in range(rows))


def _cells(grid: Sequence[str]) -> list[tuple[int, int]]:
    cells = [(i, j) for i, row in enumerate(grid) for j, c in enumerate(row) if c == "#"]
    if len(cells) < 2:
        raise ConfigError("a Tag map needs at least 2 free cells ('#')")
    return cells


def tag_problem(
    grid: Sequence[str] = TAG_MAP, away: float = 0.8, discount: float = 0.95, opponent: str = "away"
) -> FlatPomdp:
    """The Tag problem on ``grid`` (see the module doc).

    Args:
        grid: Rows of the map, ``'#'`` free and anything else a wall (default: the Tag map).
        away: Probability that the opponent moves away from the robot.
        discount: γ.
        opponent: ``"away"`` or ``"axes"``: the opponent's rule (module doc).

    Returns:
        A FlatPomdp with S = C·(C + 1) states for C free cells (state ``r·(C+1) + o``,
        o = C the tagged opponent), 5 actions, C + 1 observations (z = C: ``seen``).
    """
    if not 0.0 <= away <= 1.0:
        raise ConfigError(f"away must be a probability, got {away}")
    if opponent not in ("away", "axes"):
        raise ConfigError(f"opponent must be 'away' or 'axes', got {opponent!r}")
    cells = _cells(grid)
    index = {c: k for k, c in enumerate(cells)}
    nc = len(cells)
    no = nc + 1  # opponent cells + tagged
    ns = nc * no
    step = np.array([[index.get((r + dr, c + dc), k) for dr, dc in _MOVES] for k, (r, c) in enumerate(cells)])

    def dist(a: int, b: int) -> int:
        return abs(cells[a][0] - cells[b][0]) + abs(cells[a][1] - cells[b][1])

    # opp[r, o, o']: where the opponent goes from o with the robot at r.
    opp = np.zeros((nc, nc, nc))
    for r in range(nc):
        for o in range(nc):
            if opponent == "axes":
                (ri, rj), (oi, oj) = cells[r], cells[o]
                ways = (ri >= oi, ri <= oi, rj <= oj, rj >= oj)  # north, south, east, west point away
                per_axis = (ways[0] + ways[1], ways[2] + ways[3])
                for d, w in enumerate(ways):
                    if w:
                        opp[r, o, step[o, d]] += away / 2 / per_axis[d // 2]  # a wall: step[o, d] = o
                opp[r, o, o] += 1.0 - opp[r, o].sum()
                continue
            away_cells = [int(n) for n in step[o] if dist(int(n), r) > dist(o, r)]
            opp[r, o, o] += 1.0 - (away if away_cells else 0.0)
            for n in away_cells:
                opp[r, o, n] += away / len(away_cells)
    trans = np.zeros((len(ACTIONS), ns, ns))
    reward = np.zeros((len(ACTIONS), ns))
    for r in range(nc):
        tagged = r * no + nc
        trans[:, tagged, tagged] = 1.0  # absorbing, zero reward
        for o in range(nc):
            s = r * no + o
            for a in range(len(ACTIONS)):
                r2 = int(step[r, a]) if a < 4 else r
                if a == 4 and o == r:
                    trans[a, s, tagged] = 1.0
                    reward[a, s] = TAG_REWARD
                    continue
                trans[a, s, r2 * no : r2 * no + nc] = opp[r, o]
                reward[a, s] = MOVE_REWARD if a < 4 else MISS_REWARD
    obs = np.zeros((len(ACTIONS), ns, nc + 1))
    for r in range(nc):
        for o in range(no):
            obs[:, r * no + o, nc if o == r else r] = 1.0
    start = np.zeros(ns)
    for r in range(nc):
        start[r * no : r * no + nc] = 1.0 / (nc * nc)
    names = tuple(f"r{r}_{'tagged' if o == nc else f'o{o}'}" for r in range(nc) for o in range(no))
    return FlatPomdp(
        names,
        ACTIONS,
        (*(f"at{r}" for r in range(nc)), "seen"),
        trans,
        obs,
        reward,
        discount,
        start,
    )

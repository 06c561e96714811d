"""Factored POMDPX files: several fully observed and hidden state variables, several observation
and reward variables, conditional tables over parents, read into the MOMDP and solved."""

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from helpers_tiger import P, references, tiger

from launch_scripts.cli import main
from nvp.errors import ModelFileError
from planning.formats.cassandra import read_pomdp
from planning.formats.pomdpx import read_pomdpx, read_pomdpx_indexed
from planning.formats.rocksample import rock_positions, rocksample_pomdpx
from planning.model.pomdp import TERMINAL
from planning.solver.point_based import SolverConfig, solve

DATA = Path(__file__).parent / "data"
ROVER = DATA / "rover_2x2_two_rocks.pomdpx"
TIGER_X = DATA / "tiger_flat.pomdpx"
TIGER = Path(__file__).parent / "fixtures" / "pomdp" / "tiger.pomdp"

# The rover of tests/data/rover_2x2_two_rocks.pomdpx, written again as plain Python.
ACTIONS = ("north", "south", "east", "west", "sample", "check1", "check2")
ROCKS = ((0, 0), (1, 1))  # (row, column) of rock 1 and rock 2
OUT = 2  # the column off the grid
EFFICIENCY = {0: 0.95, 1: 0.8, 2: 0.65}  # by Manhattan distance to the rock


def step(row, col, q, a):
    """(next row, next col, next qualities, reward, P over (sense1, sense2)) of one step; q: 0 good, 1 bad."""
    q = list(q)
    p = np.zeros((3, 3))
    p[0, 0] = 1.0
    if col == OUT:
        return row, col, tuple(q), 0.0, p
    name, reward = ACTIONS[a], 0.0
    if name == "north":
        row = 1
    elif name == "south":
        row = 0
    elif name == "east":
        reward = 10.0 if col == 1 else 0.0
        col += 1
    elif name == "west":
        col = 0
    elif name == "sample":
        for k, at in enumerate(ROCKS):
            if (row, col) == at:
                reward = 10.0 if q[k] == 0 else -10.0
                q[k] = 1
    else:
        k = 0 if name == "check1" else 1
        e = EFFICIENCY[abs(row - ROCKS[k][0]) + abs(col - ROCKS[k][1])]
        right, wrong = 1 + q[k], 2 - q[k]  # sense value "good" = 1, "bad" = 2
        p[0, 0] = 0.0
        idx_r = (right, 0) if k == 0 else (0, right)
        idx_w = (wrong, 0) if k == 0 else (0, wrong)
        p[idx_r], p[idx_w] = e, 1 - e
    return row, col, tuple(q), reward, p


CELLS = [(r, c) for r in range(2) for c in range(2)]  # the non-terminal observed states, file order
QUALITIES = list(itertools.product(range(2), range(2)))  # (rock 1, rock 2), rock 1 slowest
# MOMDP actions: the file's, split where the hidden transition or the observation depends on x.
COLUMNS = [(n, ACTIONS.index(n), CELLS) for n in ("north", "south", "east", "west")]
for act in ("sample", "check1", "check2"):
    # sample changes a rock only at it; check reads with three efficiencies: three groups each.
    for g in ([(0, 0)], [(0, 1), (1, 0)], [(1, 1)]):
        suffix = f"@r{g[0][0]},c{g[0][1]}" + (f"+{len(g) - 1}" if len(g) > 1 else "")
        COLUMNS.append((act + suffix, ACTIONS.index(act), g))


def hand_built():
    """The MOMDP arrays of the rover, built from :func:`step`."""
    nx, na, ny = len(CELLS), len(COLUMNS), len(QUALITIES)
    reward, avail = np.zeros((nx, na, ny)), np.zeros((nx, na), bool)
    next_x = np.full((nx, na), TERMINAL)
    trans, obs = np.zeros((na, ny, ny)), np.zeros((na, ny, 9))
    obs[:, :, 0] = 1.0  # the sensors say (none, none) unless a check says otherwise (rows no step reaches too)
    for c, (_, a, members) in enumerate(COLUMNS):
        for x, (row, col) in enumerate(CELLS):
            if (row, col) not in members:
                continue
            avail[x, c] = True
            for y, q in enumerate(QUALITIES):
                r2, c2, q2, rew, p = step(row, col, q, a)
                reward[x, c, y] = rew
                next_x[x, c] = CELLS.index((r2, c2)) if c2 != OUT else TERMINAL
                if c2 != OUT:
                    trans[c, y] = np.eye(ny)[QUALITIES.index(q2)]
                    obs[c, QUALITIES.index(q2)] = p.ravel()
    return reward, avail, next_x, trans, obs


def test_factored_rover_equals_the_hand_built_momdp():
    m = read_pomdpx(ROVER)
    reward, avail, next_x, trans, obs = hand_built()
    assert m.x_names == ("r0,c0", "r0,c1", "r1,c0", "r1,c1")
    assert m.y_names == ("good,good", "good,bad", "bad,good", "bad,bad")
    assert m.z_names[:4] == ("none,none", "none,good", "none,bad", "good,none")
    assert m.a_names == tuple(c[0] for c in COLUMNS)
    np.testing.assert_array_equal(m.available, avail)
    np.testing.assert_array_equal(m.next_x, next_x)
    np.testing.assert_allclose(m.reward, reward, atol=1e-12)
    np.testing.assert_allclose(m.transition, trans, atol=1e-12)
    np.testing.assert_allclose(m.observation, obs, atol=1e-12)
    np.testing.assert_allclose(m.initial_x, [1, 0, 0, 0])
    np.testing.assert_allclose(m.initial_belief, [0.35, 0.15, 0.35, 0.15])
    assert m.discount == 0.95 and m.value_sign == 1.0


def flat_rover_text() -> str:
    """The same rover as a flat Cassandra POMDP: state (row, col, rocks), observation (x', sensors)."""
    states = [(r, c, q) for r in range(2) for c in range(3) for q in QUALITIES]
    names = [f"r{row}c{col}q{q[0]}{q[1]}" for row, col, q in states]
    start = [0.35, 0.15, 0.35, 0.15] + [0.0] * (len(states) - 4)
    lines = [
        "discount: 0.95",
        "values: reward",
        "states: " + " ".join(names),
        "actions: " + " ".join(ACTIONS),
        "observations: " + " ".join(f"o{i}" for i in range(6 * 9)),
        "start: " + " ".join(map(str, start)),
    ]
    for a, name in enumerate(ACTIONS):
        for s, (row, col, q) in enumerate(states):
            r2, c2, q2, rew, _ = step(row, col, q, a)
            lines.append(f"T: {name} : {names[s]} : {names[states.index((r2, c2, q2))]} 1.0")
            lines.append(f"R: {name} : {names[s]} : * : * {rew!r}")
            # The sensors at the end state s: checks read there (they do not move); others say none.
            p = step(row, col, q, a)[4] if name.startswith("check") else np.eye(9)[0]
            z0 = (3 * row + col) * 9
            lines += [f"O: {name} : {names[s]} : o{z0 + z} {float(v)!r}" for z, v in enumerate(p.ravel()) if v]
    return "\n".join(lines) + "\n"


def test_factored_rover_solves_to_the_value_of_its_flat_cassandra_version(tmp_path):
    (tmp_path / "rover.pomdp").write_text(flat_rover_text())
    flat = read_pomdp(tmp_path / "rover.pomdp").to_momdp()
    cfg = SolverConfig(target_gap=1e-3, time_limit_s=30)
    a, b = solve(read_pomdpx(ROVER), cfg), solve(flat, cfg)
    assert a.upper_bound - a.lower_bound <= 1e-3 and b.upper_bound - b.lower_bound <= 1e-3
    # Both bracket the one optimal value.
    assert a.lower_bound <= b.upper_bound + 1e-9 and b.lower_bound <= a.upper_bound + 1e-9
    assert a.lower_bound > 10.0  # better than walking straight out (10 · 0.95)


def test_nvp_solve_reports_a_factored_file_in_rewards(capsys):
    assert main(["solve", str(ROVER), "--json", "--time-limit", "10", "--target-gap", "0.001"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["convention"] == "reward" and out["observed_states"] == 4 and out["hidden_states"] == 4
    assert out["actions"] == len(COLUMNS) and out["observations"] == 9
    ref = solve(read_pomdpx(ROVER), SolverConfig(target_gap=1e-3, time_limit_s=10))
    assert out["lower_bound"] <= ref.upper_bound + 1e-9 and ref.lower_bound <= out["upper_bound"] + 1e-9


def test_flat_pomdpx_tiger_matches_the_cassandra_tiger():
    m, c = read_pomdpx(TIGER_X), read_pomdp(TIGER).to_momdp()
    assert m.n_x == 1 and (m.n_y, m.n_a, m.n_z) == (c.n_y, c.n_a, c.n_z)
    np.testing.assert_allclose(m.reward, c.reward)
    np.testing.assert_allclose(m.observation, c.observation)
    np.testing.assert_allclose(m.transition, c.transition)
    cfg = SolverConfig(target_gap=1e-3, time_limit_s=20)
    a, b = solve(m, cfg), solve(c, cfg)
    assert a.lower_bound == pytest.approx(b.lower_bound, abs=2e-3)
    assert a.upper_bound == pytest.approx(b.upper_bound, abs=2e-3)


def test_joint_initial_belief_and_rewards_on_next_state_read_alike(tmp_path):
    text = ROVER.read_text()
    # One joint table over both rocks instead of two independent ones.
    start = text.index("  <CondProb>\n   <Var>rock1_0</Var>")
    end = text.index("</InitialStateBelief>")
    joint = (
        "  <CondProb><Var>rock1_0 rock2_0</Var><Parent>null</Parent><Parameter type='TBL'>"
        "<Entry><Instance>- -</Instance><ProbTable>0.35 0.15 0.35 0.15</ProbTable></Entry>"
        "</Parameter></CondProb>\n "
    )
    # The exit reward written on the column after the step ("out") with the column before it.
    text = text[:start] + joint + text[end:]
    text = text.replace(
        '<Parent>act col_0</Parent>\n   <Parameter type="TBL">\n    <Entry><Instance>east c1</Instance>',
        '<Parent>act col_0 col_1</Parent>\n   <Parameter type="TBL">\n    <Entry><Instance>east c1 out</Instance>',
    )
    path = tmp_path / "joint.pomdpx"
    path.write_text(text)
    a, b = read_pomdpx(ROVER), read_pomdpx(path)
    np.testing.assert_allclose(b.initial_belief, a.initial_belief)
    np.testing.assert_allclose(b.reward, a.reward)
    np.testing.assert_array_equal(b.next_x, a.next_x)


def test_reward_on_a_hidden_next_value_is_its_expectation(tmp_path):
    # Pay 1 when rock 1 is bad after sampling on the grid: sampling it at (r0, c0) makes it bad for sure.
    text = ROVER.read_text().replace(
        '  <RewardVar vname="sample_reward"/>', '  <RewardVar vname="sample_reward"/><RewardVar vname="bad"/>'
    )
    text = text.replace(
        "</RewardFunction>",
        "<Func><Var>bad</Var><Parent>act col_0 rock1_1</Parent><Parameter type='TBL'><Entry>"
        "<Instance>sample - bad</Instance><ValueTable>1 1 0</ValueTable></Entry></Parameter></Func></RewardFunction>",
    )
    path = tmp_path / "bad_reward.pomdpx"
    path.write_text(text)
    a, b = read_pomdpx(ROVER), read_pomdpx(path)
    extra = b.reward - a.reward
    sample_here = a.a_names.index("sample@r0,c0")
    np.testing.assert_allclose(extra[0, sample_here], 1.0)  # every rock-1 quality ends bad
    elsewhere = a.a_names.index("sample@r0,c1+1")  # rock 1 stays as it was
    np.testing.assert_allclose(extra[[1, 2], elsewhere], np.tile([0, 0, 1, 1], (2, 1)))
    assert np.all(extra[:, a.a_names.index("north")] == 0)


ROW1 = "<Entry><Instance>north r0 * -</Instance><ProbTable>0 1</ProbTable></Entry>"
COL1_PARENT = '<Parent>act col_0</Parent>\n   <Parameter type="TBL">\n    <Entry><Instance>* - -</Instance>'
BAD = [
    # (replace, with, message parts besides the file)
    (
        "<Entry><Instance>sample r0 c0 * -</Instance><ProbTable>0 1</ProbTable>",
        "<Entry><Instance>sample r0 c0 * -</Instance><ProbTable>0.3 0.5</ProbTable>",
        ["P(rock1_1 | act=sample, row_0=r0, col_0=c0, rock1_0=good) sums to 0.8"],
    ),
    ("<ProbTable>1 0 0</ProbTable>", "<ProbTable>1 0 0.2</ProbTable>", ["ObsFunction", "P(sense2 |", "sums to 1.2"]),
    ("<ProbTable>0.7 0.3</ProbTable>", "<ProbTable>0.7 0.4</ProbTable>", ["P(rock2_0) sums to 1.1"]),
    (
        "<Parent>act row_0 col_0 rock2_0</Parent>",
        "<Parent>act row_0 col_0 rock9_0</Parent>",
        ["unknown variable 'rock9_0'"],
    ),
    (ROW1, ROW1.replace("north r0", "north r7"), ["unknown value 'r7' of variable row_0"]),
    ("check1 r0 c1 - -", "peek r0 c1 - -", ["unknown value 'peek' of variable act"]),
    ('<RewardVar vname="exit_reward"/>', "", ["undeclared variable 'exit_reward'"]),
    (ROW1, ROW1.replace("0 1", "0.5 0.5"), ["row_1 does not move deterministically", "act=north", "MOMDP needs"]),
    (
        "<Parent>act row_1 col_1 rock1_1</Parent>",
        "<Parent>act row_1 col_1 rock1_0</Parent>",
        ["sense1 depends on rock1_0"],
    ),
    (
        '<Parameter type="TBL">\n    <Entry><Instance>* - -',
        '<Parameter type="DD">\n    <Entry><Instance>* - -',
        ["col_1", "TBL"],
    ),
    (
        "<ProbTable>0 0.8 0.2  0 0.2 0.8</ProbTable>",
        "<ProbTable>0 0.8 0.2 0.2 0.8</ProbTable>",
        ["sense1", "needs 6 numbers"],
    ),
    ("<Discount>0.95</Discount>", "", ["<Discount>"]),
]


def _cut(text, start, stop):
    i = text.index(start)
    return text[:i] + text[text.index(stop, i) + len(stop) :]


def _variants():
    text = ROVER.read_text()
    for old, new, parts in BAD:
        assert old in text, old
        yield text.replace(old, new, 1), parts
    yield _cut(text, "<ObsFunction>", "</ObsFunction>"), ["missing <ObsFunction>"]
    yield _cut(text, "<RewardFunction>", "</RewardFunction>"), ["missing <RewardFunction>"]
    yield _cut(text, "<InitialStateBelief>", "</InitialStateBelief>"), ["missing <InitialStateBelief>"]
    yield (
        _cut(text, "  <CondProb>\n   <Var>rock2_1</Var>", "</CondProb>"),
        ["StateTransitionFunction: no table of rock2_1"],
    )
    yield _cut(text, "  <CondProb>\n   <Var>col_0</Var>", "</CondProb>"), ["InitialStateBelief: no table of col_0"]
    yield text.replace("</pomdpx>", ""), ["cannot parse"]
    # The rover's column depending on a rock.
    col1 = text.replace(COL1_PARENT, COL1_PARENT.replace("act col_0", "act rock1_0 col_0").replace("* - -", "* * - -"))
    for inst in ("east - -", "west c1 c0", "west c1 c1"):
        col1 = col1.replace(f"<Instance>{inst}</Instance>", f"<Instance>{inst.replace(' ', ' * ', 1)}</Instance>")
    yield col1, ["table of col_1 depends on rock1_0", "MOMDP needs a fully observed variable's next value"]
    # Rock 2's initial quality depending on the rover's start row, which is itself uncertain.
    corr = text.replace(
        "<Instance>-</Instance><ProbTable>1 0</ProbTable>", "<Instance>-</Instance><ProbTable>0.5 0.5</ProbTable>"
    )
    corr = corr.replace(
        '<Var>rock2_0</Var>\n   <Parent>null</Parent>\n   <Parameter type="TBL">\n    '
        "<Entry><Instance>-</Instance><ProbTable>0.7 0.3</ProbTable></Entry>",
        '<Var>rock2_0</Var>\n   <Parent>row_0</Parent>\n   <Parameter type="TBL">\n    '
        "<Entry><Instance>- -</Instance><ProbTable>0.7 0.3 0.2 0.8</ProbTable></Entry>",
    )
    yield corr, ["InitialStateBelief", "depends on the fully observed ones", "MOMDP needs them independent"]


@pytest.mark.parametrize("k", range(len(BAD) + 8))
def test_bad_factored_file_is_one_line_naming_file_and_variable(k, tmp_path, capsys):
    text, parts = list(_variants())[k]
    path = tmp_path / f"bad{k}.pomdpx"
    path.write_text(text)
    with pytest.raises(ModelFileError):
        read_pomdpx(path)
    assert main(["solve", str(path), "--time-limit", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"nvp solve: error: {path}: "), err
    for part in parts:
        assert part in err[0], (part, err[0])


def test_default_export_round_trips_through_nvp_solve(tmp_path, capsys):
    path = tmp_path / "default.pomdpx"
    assert main(["solve", "--default", "--model", "synthetic", "--export-pomdpx", str(path)]) == 0
    capsys.readouterr()
    assert main(["solve", str(path), "--time-limit", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["convention"] == "reward" and out["lower_bound"] <= out["upper_bound"] < 0


def test_episodic_tiger_file_is_the_exactly_solved_tiger_and_its_bounds_bracket_v_star():
    m, ref = read_pomdpx(DATA / "tiger_episodic.pomdpx"), tiger()
    assert m.x_names == ("on",) and m.y_names == ("s0", "s1") and m.a_names == ("listen", "say-left", "say-right")
    for field in ("reward", "available", "next_x", "observation", "initial_x", "initial_belief"):
        np.testing.assert_allclose(getattr(m, field), getattr(ref, field), err_msg=field)
    assert m.transition is None and m.discount == ref.discount
    lower, upper = references()
    half = int(np.argmin(np.abs(P - 0.5)))
    res = solve(m, SolverConfig(target_gap=1e-3, time_limit_s=20))
    assert res.lower_bound <= upper[half] + 1e-9 and res.upper_bound >= lower[half] - 1e-9
    assert res.upper_bound - res.lower_bound <= 1e-3


def test_generated_rocksample_reads_with_sample_and_checks_split_by_position(tmp_path):
    n, k = 3, 2
    path = tmp_path / "rocksample.pomdpx"
    path.write_text(rocksample_pomdpx(n, k))
    m = read_pomdpx(path)
    rocks = rock_positions(n, k)
    assert (m.n_x, m.n_y, m.n_z) == (n * n, 2**k, 3) and m.x_names[0] == "s0"  # exit is the terminal state
    names = m.a_names
    assert sum(a.startswith("sample@") for a in names) == k + 1  # at each rock, elsewhere
    for i, (r, c) in enumerate(rocks):
        dists = {round(float(np.hypot(x // n - r, x % n - c)), 9) for x in range(n * n)}
        assert sum(a.startswith(f"check{i + 1}@") for a in names) == len(dists)
    east = names.index("east")
    assert all(m.next_x[r * n + n - 1, east] == TERMINAL and m.reward[r * n + n - 1, east, 0] == 10 for r in range(n))
    at_rock = names.index(f"sample@s{rocks[0][0] * n + rocks[0][1]}")
    np.testing.assert_allclose(m.reward[rocks[0][0] * n + rocks[0][1], at_rock], [10, 10, -10, -10])
    res = solve(m, SolverConfig(target_gap=0.01, time_limit_s=20))
    assert res.lower_bound >= 10 * 0.95 ** (n - 1) - 1e-9  # at least walking straight out east
    assert res.lower_bound <= res.upper_bound <= res.lower_bound + 0.01 + 1e-9


def _random_factored(rng):
    """A random factored problem: (POMDPX text, its tables as Python functions for brute force)."""
    nv = {"x1": 2, "x2": 3, "y1": 2, "y2": 2, "z1": 2, "z2": 3, "a": 3}

    def cpt(*shape):
        t = rng.random(shape) + 0.05
        return t / t.sum(axis=-1, keepdims=True)

    f1 = rng.integers(0, 2, (3, 2, 3))  # x1' = f1[a, x1, x2]
    f2 = rng.integers(0, 3, (3, 3))  # x2' = f2[a, x2]
    ty1, ty2 = cpt(3, 2, 2, 2, 2), cpt(3, 2, 2)  # P(y1' | a, x1, y1, y2), P(y2' | x2', y2)
    oz1, oz2 = cpt(3, 2, 2, 2), cpt(3, 2, 2, 3, 3)  # P(z1 | a, y1', x1'), P(z2 | a, y2', y1', x2)
    # r1(a, x1, y1) (kept away from 0: no absorbing states), r2(a, y2, y2'), r3(a, x2')
    r1, r2, r3 = rng.normal(size=(3, 2, 2)) + 5, rng.normal(size=(3, 2, 2)), rng.normal(size=(3, 3))
    ix1, iy1, iy2 = cpt(2), cpt(2), cpt(2)
    var = {"x1": ("x1_0", "x1_1"), "x2": ("x2_0", "x2_1"), "y1": ("y1_0", "y1_1"), "y2": ("y2_0", "y2_1")}

    def table(tag, var_, parents, arr, value="ProbTable"):
        rows = []
        for idx in itertools.product(*[range(n) for n in arr.shape[:-1]]):
            inst = " ".join(f"{q.split('_')[0]}v{i}" if q != "act" else f"a{i}" for q, i in zip(parents, idx))
            numbers = " ".join(map(repr, arr[idx].tolist()))
            rows.append(f"<Entry><Instance>{inst} -</Instance><{value}>{numbers}</{value}></Entry>")
        head = f"<{tag}><Var>{var_}</Var><Parent>{' '.join(parents) or 'null'}</Parent>"
        return head + f"<Parameter type='TBL'>{''.join(rows)}</Parameter></{tag}>"

    def onehot(f, n):
        return np.eye(n)[f]

    values = {k: " ".join(f"{k}v{i}" for i in range(n)) for k, n in nv.items() if k != "a"}
    xml = ["<pomdpx><Discount>0.9</Discount><Variable>"]
    for k in ("x1", "x2", "y1", "y2"):
        obs = "true" if k[0] == "x" else "false"
        xml.append(
            f"<StateVar vnamePrev='{var[k][0]}' vnameCurr='{var[k][1]}' fullyObs='{obs}'>"
            f"<ValueEnum>{values[k]}</ValueEnum></StateVar>"
        )
    xml += [f"<ObsVar vname='{z}'><ValueEnum>{values[z]}</ValueEnum></ObsVar>" for z in ("z1", "z2")]
    xml.append("<ActionVar vname='act'><ValueEnum>a0 a1 a2</ValueEnum></ActionVar>")
    xml.append("<RewardVar vname='r1'/><RewardVar vname='r2'/><RewardVar vname='r3'/></Variable>")
    xml.append("<InitialStateBelief>")
    xml.append(table("CondProb", "x1_0", [], ix1))
    xml.append(
        "<CondProb><Var>x2_0</Var><Parent>null</Parent><Parameter><Entry><Instance>x2v1</Instance><ProbTable>1</ProbTable></Entry></Parameter></CondProb>"
    )
    xml += [table("CondProb", "y1_0", [], iy1), table("CondProb", "y2_0", [], iy2), "</InitialStateBelief>"]
    xml.append("<StateTransitionFunction>")
    xml.append(table("CondProb", "x1_1", ["act", "x1_0", "x2_0"], onehot(f1, 2)))
    xml.append(table("CondProb", "x2_1", ["act", "x2_0"], onehot(f2, 3)))
    xml.append(table("CondProb", "y1_1", ["act", "x1_0", "y1_0", "y2_0"], ty1))
    xml.append(table("CondProb", "y2_1", ["x2_1", "y2_0"], ty2))
    xml.append("</StateTransitionFunction><ObsFunction>")
    xml.append(table("CondProb", "z1", ["act", "y1_1", "x1_1"], oz1))
    xml.append(table("CondProb", "z2", ["act", "y2_1", "y1_1", "x2_0"], oz2))
    xml.append("</ObsFunction><RewardFunction>")
    xml.append(table("Func", "r1", ["act", "x1_0", "y1_0"], r1, "ValueTable"))
    xml.append(table("Func", "r2", ["act", "y2_0", "y2_1"], r2, "ValueTable"))
    xml.append(table("Func", "r3", ["act", "x2_1"], r3, "ValueTable"))
    xml.append("</RewardFunction></pomdpx>")

    def brute(a, x1, x2):
        n1, n2 = int(f1[a, x1, x2]), int(f2[a, x2])
        ys = list(itertools.product(range(2), range(2)))
        t = np.array([[ty1[a, x1, y1, y2, u1] * ty2[n2, y2, u2] for u1, u2 in ys] for y1, y2 in ys])
        zs = list(itertools.product(range(2), range(3)))
        o = np.array([[oz1[a, u1, n1, z1] * oz2[a, u2, u1, x2, z2] for z1, z2 in zs] for u1, u2 in ys])
        r = np.array([r1[a, x1, y1] + ty2[n2, y2] @ r2[a, y2] + r3[a, n2] for y1, y2 in ys])
        return (n1, n2), t, o, r

    return "".join(xml), brute, (ix1, iy1, iy2)


@pytest.mark.parametrize("seed", range(3))
def test_random_factored_file_equals_its_brute_force_enumeration(seed, tmp_path):
    text, brute, (ix1, iy1, iy2) = _random_factored(np.random.default_rng(seed))
    path = tmp_path / "random.pomdpx"
    path.write_text(text)
    m = read_pomdpx(path)
    assert m.n_x == 6 and m.n_y == 4 and m.n_z == 6
    np.testing.assert_allclose(m.initial_x, np.outer(ix1, [0, 1, 0]).ravel())
    np.testing.assert_allclose(m.initial_belief, np.outer(iy1, iy2).ravel())
    for x, (x1, x2) in enumerate(itertools.product(range(2), range(3))):
        for a in range(3):
            (cols,) = np.flatnonzero(m.available[x] & np.array([n.split("@")[0] == f"a{a}" for n in m.a_names]))
            (n1, n2), t, o, r = brute(a, x1, x2)
            assert m.next_x[x, cols] == 3 * n1 + n2
            trans = np.eye(4) if m.transition is None else m.transition[cols]
            np.testing.assert_allclose(trans, t, atol=1e-12)
            np.testing.assert_allclose(m.observation[cols], o, atol=1e-12)
            np.testing.assert_allclose(m.reward[x, cols], r, atol=1e-12)


def test_file_index_maps_momdp_states_and_split_actions_back_to_the_file():
    m, index = read_pomdpx_indexed(ROVER)
    assert index.x_shape == (2, 3) and index.actions == ACTIONS
    np.testing.assert_array_equal(index.x_index, [0, 1, 3, 4])  # (r0, out) and (r1, out) are terminal
    assert [ACTIONS[a] for a in index.action_index] == [c[0].split("@")[0] for c in COLUMNS]
    assert len(index.action_index) == m.n_a

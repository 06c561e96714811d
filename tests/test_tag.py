import numpy as np
import pytest

from nvp.errors import ConfigError
from planning.formats.cassandra import parse_pomdp
from planning.formats.flat import pomdp_text
from planning.formats.tag import ACTIONS, TAG_MAP, rectangle, tag_problem


def test_the_tag_map_has_the_sizes_of_tag_avoid():
    m = tag_problem()
    assert sum(row.count("#") for row in TAG_MAP) == 29
    assert (len(m.states), len(m.actions), len(m.observations)) == (870, 5, 30)
    assert m.actions == ACTIONS and m.observations[-1] == "seen"
    np.testing.assert_allclose(m.transition.sum(axis=2), 1.0)
    np.testing.assert_allclose(m.observation.sum(axis=2), 1.0)
    assert m.start.sum() == pytest.approx(1.0) and np.count_nonzero(m.start) == 29 * 29


def test_moves_tags_and_the_opponent_on_a_corridor():
    m = tag_problem(rectangle(1, 4))  # cells 0 1 2 3 in a row; state r·5 + o, o = 4 tagged
    north, south, east, west, tag = range(5)
    s = 1 * 5 + 2  # robot in 1, opponent in 2: the opponent's only move away is east, to 3
    assert m.transition[east, s, 2 * 5 + 3] == pytest.approx(0.8)  # robot to 2, opponent to 3
    assert m.transition[east, s, 2 * 5 + 2] == pytest.approx(0.2)  # ... or it stays
    assert m.transition[north, s, 1 * 5 + 3] == pytest.approx(0.8)  # a move into the wall stays put
    assert m.reward[east, s] == -1 and m.reward[tag, s] == -10  # a tag in the wrong cell
    here = 2 * 5 + 2
    assert m.transition[tag, here, 2 * 5 + 4] == 1.0 and m.reward[tag, here] == 10  # tagged
    assert m.transition[west, 2 * 5 + 4, 2 * 5 + 4] == 1.0 and m.reward[west, 2 * 5 + 4] == 0  # absorbing
    cornered = 2 * 5 + 3  # the opponent in the last cell cannot move away: it stays
    assert m.transition[west, cornered, 1 * 5 + 3] == 1.0
    assert m.observation[0, here, 4] == 1.0 and m.observation[0, s, 1] == 1.0  # seen / own cell


def test_the_axes_opponent_of_the_original_tag_code():
    m = tag_problem(rectangle(1, 4), opponent="axes")  # state r·5 + o, as above
    east = 2
    s = 1 * 5 + 2  # robot in 1, opponent in 2: east points away (0.4); north and south too, into walls
    assert m.transition[east, s, 2 * 5 + 3] == pytest.approx(0.4)
    assert m.transition[east, s, 2 * 5 + 2] == pytest.approx(0.6)  # walls and the rest: it stays
    g = tag_problem(rectangle(3, 3), opponent="axes")  # cells k = 3·row + column, state r·10 + o
    tag = 4
    s = 4 * 10 + 1  # robot in the centre, opponent above it: north (a wall) 0.4, east and west 0.2 each
    assert g.transition[tag, s, 4 * 10 + 1] == pytest.approx(0.6)
    assert g.transition[tag, s, 4 * 10 + 0] == pytest.approx(0.2) == g.transition[tag, s, 4 * 10 + 2]
    assert g.transition[tag, 4 * 10 + 0, 4 * 10 + 0] == 1.0  # cornered by walls on both axes
    default = tag_problem(rectangle(3, 3))
    assert default.transition[tag, s, 4 * 10 + 1] == pytest.approx(0.2)  # the default rule moves it
    np.testing.assert_allclose(tag_problem(opponent="axes").transition.sum(axis=2), 1.0)


def test_the_written_file_reads_back_to_the_same_problem():
    m = tag_problem(rectangle(2, 3))
    back = parse_pomdp(pomdp_text(m))
    assert back.states == m.states and back.observations == m.observations
    for field in ("transition", "observation", "reward", "start"):
        np.testing.assert_array_equal(getattr(back, field), getattr(m, field))


def test_bad_grids_are_refused():
    with pytest.raises(ConfigError, match="at least 2"):
        rectangle(1, 1)
    with pytest.raises(ConfigError, match="free cells"):
        tag_problem(("#..",))
    with pytest.raises(ConfigError, match="probability"):
        tag_problem(away=1.5)
    with pytest.raises(ConfigError, match="opponent"):
        tag_problem(opponent="towards")


def test_the_full_tag_file_reads_back_to_the_same_arrays():
    m = tag_problem()
    text = pomdp_text(m)
    assert 400_000 < len(text) < 1_000_000  # the size of the standard problems' files
    back = parse_pomdp(text)
    for field in ("transition", "observation", "reward"):
        np.testing.assert_array_equal(getattr(back, field), getattr(m, field))
    np.testing.assert_allclose(back.start, m.start, rtol=1e-15)  # the reader renormalises b₀ (1 ulp)

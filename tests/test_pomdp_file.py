from pathlib import Path

import numpy as np
import pytest

from nvp.errors import ModelFileError
from planning.formats.cassandra import parse_pomdp, read_pomdp
from planning.formats.flat import pomdp_text

FIX = Path(__file__).parent / "fixtures" / "pomdp"


def test_tiger_names_identity_uniform_and_wildcards():
    m = read_pomdp(FIX / "tiger.pomdp")
    assert m.states == ("tiger-left", "tiger-right") and m.actions == ("listen", "open-left", "open-right")
    assert m.discount == 0.95 and m.value_sign == 1.0
    np.testing.assert_allclose(m.transition[0], np.eye(2))
    np.testing.assert_allclose(m.transition[1], 0.5)
    np.testing.assert_allclose(m.observation[0], [[0.85, 0.15], [0.15, 0.85]])
    np.testing.assert_allclose(m.observation[2], 0.5)
    np.testing.assert_allclose(m.reward, [[-1, -1], [-100, 10], [10, -100]])
    np.testing.assert_allclose(m.start, [0.5, 0.5])


def test_counts_rows_matrix_rewards_and_costs():
    m = read_pomdp(FIX / "counts_rows.pomdp")
    assert m.states == ("0", "1", "2") and len(m.actions) == 2 and len(m.observations) == 2
    assert m.value_sign == -1.0  # values: cost → rewards are −costs
    np.testing.assert_allclose(m.start, [0.5, 0.25, 0.25])
    np.testing.assert_allclose(m.transition[0], [[0.8, 0.2, 0], [0, 0.8, 0.2], [0.2, 0, 0.8]])
    np.testing.assert_allclose(m.transition[1], 1 / 3)
    np.testing.assert_allclose(m.observation[1], [[0.9, 0.1], [0.5, 0.5], [0.1, 0.9]])
    np.testing.assert_allclose(m.reward, [[-1, -1, -1], [0, 0, -5]])


def test_single_entries_overwrite_in_order_and_full_rewards_are_expected_over_s_and_z():
    m = read_pomdp(FIX / "entries_wildcards.pomdp")
    np.testing.assert_allclose(m.start, [0, 1, 0])  # start by state name
    np.testing.assert_allclose(m.transition[1], [[0, 1, 0], [0, 0, 1], [0.5, 0, 0.5]])
    np.testing.assert_allclose(m.observation[1, 2], [0, 1])
    np.testing.assert_allclose(m.observation[0, 2], [0.5, 0.5])
    # R(stay, mid) = Σ_z O(z | mid) R(stay, mid, mid, z) = 0.5·1 + 0.5·3
    np.testing.assert_allclose(m.reward, [[0, 2, 0], [0, 0, -1]])


def test_matrix_forms_identity_observation_and_uniform_start():
    m = read_pomdp(FIX / "matrix_identity.pomdp")
    np.testing.assert_allclose(m.transition[0], [[0.9, 0.1], [0.3, 0.7]])
    np.testing.assert_allclose(m.observation[0], np.eye(2))
    np.testing.assert_allclose(m.start, [0.5, 0.5])


def test_start_include_and_exclude():
    np.testing.assert_allclose(read_pomdp(FIX / "start_include.pomdp").start, [0, 0.5, 0, 0.5])
    np.testing.assert_allclose(read_pomdp(FIX / "start_exclude.pomdp").start, [0, 1 / 3, 1 / 3, 1 / 3])


@pytest.mark.parametrize(
    "name, line, words",
    [
        ("bad_row_sum.pomdp", 8, "sums to 1.4"),
        ("bad_unknown_state.pomdp", 8, "unknown state 's2'"),
        ("bad_too_few.pomdp", 7, "expected 4 numbers"),
        ("bad_number.pomdp", 8, "expected a number"),
        ("bad_preamble.pomdp", 2, "reward or cost"),
    ],
)
def test_malformed_files_name_the_line(name, line, words):
    with pytest.raises(ModelFileError) as exc:
        read_pomdp(FIX / name)
    assert exc.value.line == line and exc.value.path.endswith(name)
    assert words in str(exc.value) and f"{name}:{line}:" in str(exc.value)


def test_missing_row_and_missing_preamble():
    with pytest.raises(ModelFileError, match="never given"):
        read_pomdp(FIX / "bad_missing_row.pomdp")
    with pytest.raises(ModelFileError, match="discount"):
        parse_pomdp("states: 2\nactions: 1\nobservations: 1\nT: 0 identity\n")
    with pytest.raises(ModelFileError, match="cannot read"):
        read_pomdp(FIX / "does_not_exist.pomdp")


def test_flat_pomdp_is_a_momdp_with_one_observed_state():
    mo = read_pomdp(FIX / "tiger.pomdp").to_momdp()
    assert (mo.n_x, mo.n_y, mo.n_a, mo.n_z) == (1, 2, 3, 2)
    assert np.all(mo.next_x == 0) and mo.n_keys == 3


def test_names_over_several_lines_with_comments_and_tabs():
    m = read_pomdp(FIX / "multiline_names.pomdp")
    assert m.states == ("good", "worn", "broken") and m.actions == ("wait", "fix")
    assert m.observations == ("0", "1")
    np.testing.assert_allclose(m.transition[0, 1], [0, 0.8, 0.2])
    np.testing.assert_allclose(m.observation[0, 2], [0, 1])
    np.testing.assert_allclose(m.reward, [[0, 0, -10], [-3, -3, -3]])  # costs → rewards


# -- the batched reader of single-entry lines -------------------------------------------------------------
_HEAD = "discount: 0.9\nvalues: reward\nstates: a b c\nactions: go stay\nobservations: x y\n"


def test_single_entries_overwrite_in_file_order_across_wildcards_and_rows():
    text = _HEAD + (
        "T: go : a : b 0.3\n"
        "T: go : a : * 0.2\n"  # a wildcard after a batched entry overwrites it ...
        "T: go : a : b 0.6\n"  # ... and a later single entry overwrites the wildcard
        "T: go : b\n0 0 1\n"  # a row between single entries
        "T: go : b : a 0.5\nT: go : b : c 0.5\n"
        "T: go : c : c 0.4\nT: go : c : c 1.0\n"  # the last entry wins
        "T: stay identity\n"
        "O: * : * : x 1.0\nO: go : a : x 0.25\nO: go : a : y 0.75\n"
        "R: go : a : * : * 1\nR: go : a : * : * 2\nR: * : c : * : * -1\nR: stay : c : * : * 5\n"
    )
    m = parse_pomdp(text)
    np.testing.assert_array_equal(m.transition[0], [[0.2, 0.6, 0.2], [0.5, 0, 0.5], [0, 0, 1]])
    np.testing.assert_array_equal(m.transition[1], np.eye(3))
    np.testing.assert_array_equal(m.observation[0], [[0.25, 0.75], [1, 0], [1, 0]])
    np.testing.assert_array_equal(m.reward, [[2, 0, -1], [0, 0, 5]])


def test_batched_rewards_are_replayed_when_a_later_reward_depends_on_the_end_state():
    text = _HEAD + (
        "T: * : * : a 1.0\nO: * : * : x 0.5\nO: * : * : y 0.5\n"
        "R: go : b : * : * 4\n"  # batched, then needed again in the full R(a, s, s', z) table
        "R: go : b : a : x 2\n"  # R(go, b) = Σ_z O(z | a) R(go, b, a, z) = 0.5·2 + 0.5·4
    )
    np.testing.assert_allclose(parse_pomdp(text).reward[0], [0, 3, 0])


@pytest.mark.parametrize(
    "entry, words",
    [
        ("T: go : a : d 1.0", "unknown state 'd'"),
        ("T: go : a : b one", "expected a number but found 'one'"),
        ("T: go : a : b nan", "is not finite"),
        ("O: go : a : b 1.0", "unknown observation 'b'"),
        ("R: jump : a : * : * 1", "unknown action 'jump'"),
    ],
)
def test_a_bad_single_entry_names_its_own_line(entry, words):
    body = "T: * : * : a 1.0\nO: * : * : x 1.0\nT: go : b : a 1.0\n" + entry + "\nT: go : c : a 1.0\n"
    with pytest.raises(ModelFileError) as exc:
        parse_pomdp(_HEAD + body, "f.pomdp")
    assert exc.value.line == 9 and words in str(exc.value)


def test_a_row_that_does_not_sum_to_one_is_reported_at_its_last_single_entry():
    body = "T: * : * : a 1.0\nO: * : * : x 1.0\nT: go : b : a 0.5\nT: go : b : b 0.2\n"
    with pytest.raises(ModelFileError, match="start state 'b' sums to 0.7") as exc:
        parse_pomdp(_HEAD + body, "f.pomdp")
    assert exc.value.line == 9


@pytest.mark.parametrize("name", ["tiger.pomdp", "counts_rows.pomdp", "entries_wildcards.pomdp", "start_include.pomdp"])
def test_written_text_reads_back_to_the_same_arrays(name):
    m = read_pomdp(FIX / name)
    back = parse_pomdp(pomdp_text(m, "round trip"))
    assert (back.states, back.actions, back.observations) == (m.states, m.actions, m.observations)
    assert back.discount == m.discount and back.value_sign == m.value_sign
    for field in ("transition", "observation", "reward", "start"):
        np.testing.assert_array_equal(getattr(back, field), getattr(m, field))

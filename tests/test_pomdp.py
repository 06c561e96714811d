"""planning.model.pomdp: the Momdp's checks and derived fields, and the active-detection problem's
checks and its Momdp (moves, decisions, masks)."""

import numpy as np
import pytest

from nvp.errors import ConfigError, InputError
from planning.model.pomdp import TERMINAL, ActiveDetectionPomdp, Momdp, build_active_detection


def momdp(**over: object) -> Momdp:
    """Two observed states, three actions (0: go to x=1, 1: stay, 2: end), two hidden states."""
    kw: dict = {
        "reward": np.array([[[-1.0, -2.0], [-0.5, -0.5], [5.0, -5.0]], [[-1.0, -1.0], [-0.5, -0.5], [-5.0, 5.0]]]),
        "available": np.array([[True, True, True], [False, True, True]]),
        "next_x": np.array([[1, 0, TERMINAL], [0, 1, TERMINAL]]),
        "observation": np.array([[[0.9, 0.1], [0.2, 0.8]], [[0.5, 0.5], [0.5, 0.5]], [[0.5, 0.5], [0.5, 0.5]]]),
        "transition": None,
        "discount": 0.9,
        "initial_x": np.array([0.5, 0.5]),
        "initial_belief": np.array([0.25, 0.75]),
    }
    kw.update(over)
    return Momdp(**kw)


def test_momdp_derived_fields() -> None:
    m = momdp()
    assert (m.n_x, m.n_a, m.n_y, m.n_z) == (2, 3, 2, 2)
    np.testing.assert_array_equal(m.terminal, [[False, False, True], [False, False, True]])
    assert m.reward_range() == (-5.0, 5.0)
    # one key per (action, successor) pair of the non-terminal available actions
    assert sorted(zip(m.key_action.tolist(), m.key_next.tolist())) == [(0, 1), (1, 0), (1, 1)]
    for x, a in [(0, 0), (0, 1), (1, 1)]:
        k = m.key_of[x, a]
        assert (m.key_action[k], m.key_next[k]) == (a, m.next_x[x, a])
    assert m.key_of[1, 0] == -1 and m.key_of[0, 2] == -1
    assert m.x_names == ("0", "1") and m.z_names == ("0", "1")
    with pytest.raises(ValueError):
        m.reward[0, 0, 0] = 1.0  # frozen arrays


def test_identity_transitions_are_static_and_others_predict() -> None:
    eye = np.stack([np.eye(2)] * 3)
    assert momdp(transition=eye).transition is None
    swap = eye.copy()
    swap[0] = [[0.0, 1.0], [1.0, 0.0]]
    m = momdp(transition=swap)
    np.testing.assert_array_equal(m.static_actions, [False, True, True])
    np.testing.assert_array_equal(m.predict(0, np.array([0.2, 0.8])), [0.8, 0.2])
    np.testing.assert_array_equal(m.predict(1, np.array([0.2, 0.8])), [0.2, 0.8])


@pytest.mark.parametrize(
    "over, message",
    [
        ({"reward": np.zeros((2, 3))}, "reward must be"),
        ({"available": np.ones((2, 2), bool)}, "available and next_x"),
        ({"observation": np.full((3, 2, 2, 1), 0.5)}, "observation must be"),
        ({"discount": 1.0}, "discount"),
        ({"discount": 0.0}, "discount"),
        ({"next_x": np.array([[1, 0, TERMINAL], [0, 2, TERMINAL]])}, "next_x entries"),
        ({"available": np.array([[True, True, True], [False, False, False]])}, "no available action"),
        ({"observation": np.array([[[0.9, 0.2], [0.2, 0.8]], [[0.5, 0.5]] * 2, [[0.5, 0.5]] * 2])}, "sum to 1"),
        ({"initial_belief": np.array([np.nan, 1.0])}, "finite probabilities"),
        ({"initial_x": np.array([1.0, 0.0, 0.0])}, "initial_x must be"),
        ({"initial_belief": np.array([2.0, 2.0])}, "initial_belief rows must sum to 1"),
        ({"transition": np.ones((3, 2, 2))}, "transition rows"),
        ({"transition": np.ones((2, 2, 2))}, "transition must be"),
    ],
)
def test_momdp_checks(over: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        momdp(**over)


def test_unavailable_actions_may_hold_anything() -> None:
    r = momdp().reward.copy()
    r[1, 0] = np.nan  # action 0 is not available in x = 1
    momdp(reward=r)
    r = r.copy()
    r[0, 0, 0] = np.inf
    with pytest.raises(ConfigError, match="finite"):
        momdp(reward=r)


def problem(**over: object) -> ActiveDetectionPomdp:
    h = np.array([[[0.7, 0.3], [0.4, 0.6]], [[0.2, 0.8], [0.5, 0.5]], [[0.5, 0.5], [0.9, 0.1]]])  # (X=3, M=2, Z=2)
    g = np.array([[3.0, 2.0, 4.0], [2.0, 3.0, 1.5], [4.0, 1.5, 3.0]])
    kw: dict = {"h": h, "move_cost": g, "decision_cost": np.array([[0.0, 75.0], [60.0, 0.0]]), "discount": 0.95}
    kw.update(over)
    return build_active_detection(**kw)


def test_active_detection_defaults() -> None:
    p = problem()
    np.testing.assert_array_equal(p.prior, [0.5, 0.5])
    np.testing.assert_array_equal(p.start, np.full(3, 1 / 3))
    np.testing.assert_array_equal(p.mask, [True, True, True])
    # g_M = g − g₀ off the diagonal, 0 on it
    np.testing.assert_array_equal(p.movement, [[0.0, 1.0, 3.0], [1.0, 0.0, 0.5], [3.0, 0.5, 0.0]])
    assert p.labels == ("H0", "H1")
    s = problem(start=2).start
    np.testing.assert_array_equal(s, [0.0, 0.0, 1.0])
    assert p.describe_action(p.move_action(2)) == ("move", 2)
    assert p.describe_action(p.decide_action(1)) == ("decide", 1)


def test_to_momdp_moves_decisions_and_mask() -> None:
    p = problem(mask=np.array([True, False, True]), prior=np.array([3.0, 1.0]))
    m = p.to_momdp()
    assert (m.n_x, m.n_a, m.n_y) == (3, 5, 2) and m.value_sign == -1.0
    np.testing.assert_array_equal(m.reward[0, :3, 0], -p.move_cost[0])  # a move costs g(x, x')
    np.testing.assert_array_equal(m.reward[2, 3:, :], -p.decision_cost)  # a decision costs λJ_D
    np.testing.assert_array_equal(m.available[:, :3], [[True, False, True]] * 3)
    assert m.available[:, 3:].all()
    np.testing.assert_array_equal(m.next_x[:, :3], [[0, 1, 2]] * 3)
    assert np.all(m.next_x[:, 3:] == TERMINAL)
    np.testing.assert_array_equal(m.observation[:3], p.h)  # a move to x' observes with h[x']
    np.testing.assert_array_equal(m.initial_belief, [0.75, 0.25])
    np.testing.assert_array_equal(m.initial_x, [0.5, 0.0, 0.5])  # starts only where reachable
    assert m.a_names == ("move_v0", "move_v1", "move_v2", "decide_H0", "decide_H1")


def test_with_mask_and_prior() -> None:
    p = problem(start=np.array([0.2, 0.3, 0.5]))
    q = p.with_mask(np.array([False, True, True]))
    np.testing.assert_array_equal(q.mask, [False, True, True])
    np.testing.assert_allclose(q.start, [0.0, 0.375, 0.625])
    only0 = problem(start=0).with_mask(np.array([False, True, True]))  # the start is masked: uniform
    np.testing.assert_array_equal(only0.start, [0.0, 0.5, 0.5])
    np.testing.assert_array_equal(p.with_mask(None).mask, [True, True, True])
    r = p.with_prior(np.array([1.0, 4.0]))
    np.testing.assert_array_equal(r.prior, [0.2, 0.8])
    np.testing.assert_array_equal(r.h, p.h)
    np.testing.assert_array_equal(r.start, p.start)


@pytest.mark.parametrize(
    "over, message",
    [
        ({"h": np.full((3, 2), 0.5)}, "must be \\(X, M, Z\\)"),
        ({"h": np.array([[[1.0, 0.0], [0.5, 0.5]]] * 3)}, "no zero entries"),
        ({"h": np.full((3, 2, 2), 0.4)}, "sum to 1"),
        ({"move_cost": np.ones((2, 2))}, "move_cost must be \\(3, 3\\)"),
        ({"decision_cost": np.ones((3, 3))}, "decision_cost must be \\(2, 2\\)"),
        ({"decision_cost": np.array([[0.0, -1.0], [1.0, 0.0]])}, "finite and >= 0"),
        ({"mask": np.zeros(3, bool)}, "at least one reachable"),
        ({"move_cost": np.zeros((3, 3))}, "finite and > 0"),
        ({"prior": np.array([0.5, 0.5, 0.0])}, "prior must be"),
        ({"start": np.array([0.0, 0.0, 0.0])}, "start must be"),
        ({"labels": ("a",)}, "need 2 hypothesis labels"),
    ],
)
def test_active_detection_checks(over: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        problem(**over)


def test_unreachable_viewpoints_may_have_infinite_move_costs() -> None:
    g = np.array([[3.0, np.inf, 4.0], [np.inf, 3.0, np.inf], [4.0, np.inf, 3.0]])
    p = problem(move_cost=g, mask=np.array([True, False, True]))
    assert np.isinf(p.movement[0, 1]) and p.movement[0, 2] == 3.0
    m = p.to_momdp()
    assert not m.available[:, 1].any() and np.all(np.isfinite(m.reward))


def test_building_a_problem_leaves_the_callers_arrays_writable():
    from planning.model.problem import ProblemConfig, default_problem

    p = default_problem(config=ProblemConfig())
    h, g, jd, prior = (np.array(a) for a in (p.h, p.move_cost, p.decision_cost, p.prior))
    q = ActiveDetectionPomdp(h, g, jd, prior, g0=p.g0)
    assert h.flags.writeable and g.flags.writeable and jd.flags.writeable
    assert not q.h.flags.writeable
    h[0, 0, 0] = -1.0  # the problem holds its own copy
    assert q.h[0, 0, 0] != -1.0
    m = q.to_momdp()
    assert all(not v.flags.writeable for v in vars(m).values() if isinstance(v, np.ndarray))

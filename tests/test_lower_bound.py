"""planning.solver.lower_bound on a problem solved exactly (tests/helpers_tiger.py): every value is the
value of a real plan, so never above V*; vectors of better plans raise it to V*; pruning keeps the
values at the beliefs it keeps vectors for."""

import numpy as np
import pytest
from helpers_tiger import DECIDE, GAMMA, GRID, LISTEN, X0, listen_continuation, plan_vectors, references, tiger

from planning.solver.lower_bound import LowerBound

LISTEN_KEY = 0  # the only continuation key: (listen, back to the one observed state)


@pytest.fixture(scope="module")
def refs() -> tuple[np.ndarray, np.ndarray]:
    return references()


def test_initial_vectors_are_the_plans_known_without_search(refs: tuple[np.ndarray, np.ndarray]) -> None:
    _, upper = refs
    lb = LowerBound(tiger())
    assert tiger().n_keys == 1
    init = {tuple(v) for v in lb.init_vectors[0]}
    assert init == {tuple(DECIDE[0]), tuple(DECIDE[1]), (LISTEN / (1 - GAMMA),) * 2}  # decide, or listen forever
    v = lb.values(X0, GRID)
    # decide now, or listen once and then take the best known plan (which is blind)
    decide = (GRID @ DECIDE.T).max(axis=1)
    expected = np.maximum(decide, LISTEN + GAMMA * np.maximum(decide, LISTEN / (1 - GAMMA)))
    np.testing.assert_allclose(v, expected)
    assert np.all(v <= upper + 1e-9)


def test_action_values_are_reward_plus_continuation() -> None:
    lb = LowerBound(tiger())
    q = lb.action_values(X0[:3], GRID[[0, 1000, 2000]])
    np.testing.assert_allclose(q[:, 1:], GRID[[0, 1000, 2000]] @ DECIDE.T)
    cont = lb.continuation(GRID[[0, 1000, 2000]])
    assert cont.shape == (3, 1)
    np.testing.assert_allclose(q[:, 0], LISTEN + cont[:, 0])


def test_plan_vectors_raise_the_bound_to_v_star_and_never_above(refs: tuple[np.ndarray, np.ndarray]) -> None:
    lower, upper = refs
    lb = LowerBound(tiger())
    plans = plan_vectors()
    first = prev = lb.values(X0, GRID)
    # continuation vectors of "listen, then the best plan for each observation"
    for choice in [(i, j) for i in range(len(plans)) for j in range(len(plans))]:
        lb.add(LISTEN_KEY, listen_continuation(plans, np.array(choice)))
        now = lb.values(X0, GRID)
        assert np.all(now >= prev - 1e-12)  # adding a plan never lowers the bound
        assert np.all(now <= upper + 1e-9)  # ... and it never passes V*
        prev = now
    np.testing.assert_allclose(prev, lower, atol=1e-9)  # with the plans' own backups, it is the reference
    # at b = (½, ½): from "listen once, then listen forever" (−20) to V* ≈ 3.77
    assert first[1000] == pytest.approx(LISTEN + GAMMA * LISTEN / (1 - GAMMA))
    assert prev[1000] == pytest.approx(lower[1000]) and prev[1000] > 3.0


def test_argmax_alpha_gives_the_exact_vector_of_the_best_plan() -> None:
    lb = LowerBound(tiger())
    plans = plan_vectors()
    for i in range(len(plans)):
        for j in range(len(plans)):
            lb.add(LISTEN_KEY, listen_continuation(plans, np.array([i, j])))
    b = GRID[::100]
    vals, alphas = lb.argmax_alpha(X0[: len(b)], b)
    exact = lb.values(X0[: len(b)], b)
    np.testing.assert_allclose(np.einsum("ny,ny->n", b, alphas), exact, atol=1e-9)
    np.testing.assert_allclose(vals, exact, rtol=1e-5, atol=1e-4)  # chosen in float32


def test_values_scale_with_an_unnormalised_belief() -> None:
    lb = LowerBound(tiger())
    b = GRID[[300, 1700]]
    np.testing.assert_allclose(lb.values(X0[:2], 3.0 * b), 3.0 * lb.values(X0[:2], b))


def test_prune_keeps_the_vectors_best_somewhere() -> None:
    lb = LowerBound(tiger())
    plans = plan_vectors()
    for i in range(len(plans)):
        for j in range(len(plans)):
            lb.add(LISTEN_KEY, listen_continuation(plans, np.array([i, j])))
    dominated = lb.vectors()[0].min(axis=0) - 1.0  # below every other vector everywhere
    lb.add(LISTEN_KEY, dominated)
    beliefs = GRID[::10]
    before = lb.values(X0[: len(beliefs)], beliefs)
    n = lb.n_vectors
    removed = lb.prune(beliefs)
    assert removed >= 1 and lb.n_vectors == n - removed
    np.testing.assert_allclose(lb.values(X0[: len(beliefs)], beliefs), before)
    flat, keys = lb.vectors()
    assert not any(np.array_equal(v, dominated) for v in flat) and np.all(keys == LISTEN_KEY)
    assert lb.prune(beliefs) == 0  # what is left is needed
    assert lb.prune(beliefs[:0]) == 0

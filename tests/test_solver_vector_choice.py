"""The lower bound's vector choice (planning.solver.vector_choice) gives what scoring every vector at
every belief gives: the best action and the vector attaining it, also for a belief set seen again
after vectors were added or pruned."""

import numpy as np

from planning.formats.tag import rectangle, tag_problem
from planning.model.pomdp import Momdp
from planning.solver.lower_bound import LowerBound
from planning.solver.vector_choice import VectorChoice


def _brute(
    sets: list[np.ndarray], b: np.ndarray, off: np.ndarray, q0: np.ndarray, a0: np.ndarray, key_action: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(value, action, vector) by scoring everything; ties to the lowest action, then the earliest vector."""
    n, ny = b.shape
    value, act, vec = q0.copy(), a0.copy(), np.zeros((n, ny))
    for i in range(n):
        for k in np.argsort(key_action, kind="stable"):
            if off[i, k] == -np.inf or not len(sets[k]):
                continue
            q = off[i, k] + sets[k] @ b[i]
            j = int(np.argmax(q))
            a = int(key_action[k])
            if q[j] > value[i] or (q[j] == value[i] and a < act[i]):
                value[i], act[i], vec[i] = q[j], a, sets[k][j]
    return value, act, vec


def _problem(
    rng: np.random.Generator, n_keys: int = 5, ny: int = 7, n: int = 40
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    sets = [rng.normal(-5.0, 3.0, (int(rng.integers(1, 60)), ny)) for _ in range(n_keys)]
    sets[1] = np.vstack([sets[1], sets[1][:3]])  # exact duplicates: the earlier copy wins
    b = rng.dirichlet(np.ones(ny) * 0.5, n)
    off = rng.normal(-1.0, 1.0, (n, n_keys))
    off[rng.random((n, n_keys)) < 0.2] = -np.inf  # keys not available at a belief's state
    off[0] = -np.inf  # a belief where only the keyless action is available
    q0 = rng.normal(-12.0, 2.0, n)
    a0 = np.full(n, n_keys + 1)
    return sets, b, off, q0, a0, np.arange(n_keys)


def _same(got: tuple[np.ndarray, ...], want: tuple[np.ndarray, ...]) -> None:
    np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)  # the dot products' rounding may differ
    np.testing.assert_array_equal(got[1], want[1])
    np.testing.assert_array_equal(got[2], want[2])


def _ids(sets: list[np.ndarray]) -> list[np.ndarray]:
    sizes = [len(s) for s in sets]
    return list(np.split(np.arange(sum(sizes)), np.cumsum(sizes)[:-1]))


def test_the_choice_is_the_brute_force_argmax_also_after_vectors_are_added() -> None:
    rng = np.random.default_rng(3)
    sets, b, off, q0, a0, key_action = _problem(rng)
    choice = VectorChoice(b.shape[1], key_action)
    choice.reset(sets, _ids(sets))
    got = choice.choose(b, off, q0, a0, b"x")
    _same(got, _brute(sets, b, off, q0, a0, key_action))
    assert len(np.unique(got[1])) > 2  # several actions win somewhere
    next_id = sum(len(s) for s in sets)
    for _ in range(30):  # the same beliefs again: only the new vectors are scored
        k = int(rng.integers(len(sets)))
        v = rng.normal(-3.0, 3.0, b.shape[1])
        sets[k] = np.vstack([sets[k], v])
        choice.add(k, v, next_id)
        next_id += 1
        _same(choice.choose(b, off, q0, a0, b"x"), _brute(sets, b, off, q0, a0, key_action))
    fresh = rng.dirichlet(np.ones(b.shape[1]), len(b))  # new beliefs: the index, and the vectors added after it
    _same(choice.choose(fresh, off, q0, a0, b"x"), _brute(sets, fresh, off, q0, a0, key_action))
    keep = [s[::2] for s in sets]  # pruned: a reset forgets every remembered answer
    choice.reset(keep, [i[::2] for i in _ids(sets)])
    _same(choice.choose(b, off, q0, a0, b"x"), _brute(keep, b, off, q0, a0, key_action))


def _tag_with_vectors() -> tuple[Momdp, LowerBound, np.random.Generator]:
    model = tag_problem(rectangle(2, 3)).to_momdp()  # 42 hidden states: the exact choice
    rng = np.random.default_rng(0)
    lb = LowerBound(model)
    for _ in range(200):
        lb.add(int(rng.integers(model.n_keys)), rng.normal(-5.0, 3.0, model.n_y))
    return model, lb, rng


def test_argmax_alpha_attains_the_best_value_of_every_vector() -> None:
    model, lb, rng = _tag_with_vectors()
    b = rng.dirichlet(np.ones(model.n_y), 50)
    xs = np.zeros(50, dtype=np.int64)
    values, alphas = lb.argmax_alpha(xs, b)
    best = lb.values(xs, b)  # float64, every vector scored
    np.testing.assert_allclose(values, best, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ny,ny->n", b, alphas), best, rtol=0, atol=1e-12)

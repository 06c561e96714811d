"""planning.solver.alpha_policy: μ(x, b) from continuation vectors, and its npz file."""

import json
from pathlib import Path

import numpy as np
import pytest
from helpers_tiger import DECIDE, GRID, LISTEN, listen_continuation, plan_vectors, references, tiger

from nvp.errors import ModelFileError
from nvp.io import load_npz, save_npz_atomic
from planning.solver.alpha_policy import AlphaPolicy


@pytest.fixture(scope="module")
def policy() -> AlphaPolicy:
    """The tiger's policy from every "listen, then a plan per observation" continuation."""
    plans = plan_vectors()
    vecs = [listen_continuation(plans, np.array([i, j])) for i in range(len(plans)) for j in range(len(plans))]
    return AlphaPolicy.from_model(tiger(), np.array(vecs), np.zeros(len(vecs), np.int64), {"source": "tiger"})


def test_q_values_are_reward_plus_the_best_continuation(policy: AlphaPolicy) -> None:
    for b in GRID[::250]:
        q = policy.q_values(0, b)
        np.testing.assert_allclose(q[1:], DECIDE @ b)  # decisions end the episode: R·b alone
        assert q[0] == pytest.approx(LISTEN + (policy.vectors @ b).max())
        assert policy.action(0, b) == int(np.argmax(q)) and policy.value(0, b) == pytest.approx(q.max())


def test_the_policy_is_the_optimal_tiger_policy(policy: AlphaPolicy) -> None:
    lower, _ = references()
    values = np.array([policy.value(0, b) for b in GRID])
    np.testing.assert_allclose(values, lower, atol=1e-9)
    assert policy.action(0, np.array([0.5, 0.5])) == 0  # unsure: listen
    assert policy.action(0, np.array([0.999, 0.001])) == 1  # sure of y = 0: decide it
    assert policy.action(0, np.array([0.001, 0.999])) == 2


def test_allowed_restricts_the_choice(policy: AlphaPolicy) -> None:
    b = np.array([0.5, 0.5])
    q = policy.q_values(0, b, allowed=np.array([False, True, True]))
    assert q[0] == -np.inf and np.isfinite(q[1:]).all()
    assert policy.action(0, b, np.array([False, True, True])) in (1, 2)
    with pytest.raises(ValueError, match="no allowed action"):
        policy.action(0, b, np.zeros(3, bool))


def test_save_and_load_round_trip(policy: AlphaPolicy, tmp_path: Path) -> None:
    path = tmp_path / "tiger.npz"
    policy.save(path)
    back = AlphaPolicy.load(path)
    for f in ("vectors", "keys", "reward", "available", "key_of"):
        np.testing.assert_array_equal(getattr(back, f), getattr(policy, f))
    assert back.available.dtype == bool
    assert (back.discount, back.a_names, back.y_names, back.meta) == (
        policy.discount,
        policy.a_names,
        policy.y_names,
        {"source": "tiger"},
    )
    for b in GRID[::100]:
        assert back.action(0, b) == policy.action(0, b)


def rewrite(path: Path, **changes: object) -> None:
    data = load_npz(path)
    data.update({k: np.asarray(v) for k, v in changes.items()})
    save_npz_atomic(path, **data)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"header": json.dumps({"format": "other", "version": 1})}, "not an nvp policy file"),
        ({"header": json.dumps({"format": "nvp-alpha-policy", "version": 99})}, "not an nvp policy file"),
        ({"header": "{not json"}, "not an nvp policy file"),
        ({"vectors": np.zeros((3, 5))}, "inconsistent shapes"),
        ({"keys": np.zeros(1, np.int64)}, "inconsistent shapes"),
    ],
)
def test_a_bad_file_is_a_model_file_error_naming_it(
    policy: AlphaPolicy, tmp_path: Path, change: dict, message: str
) -> None:
    path = tmp_path / "p.npz"
    policy.save(path)
    rewrite(path, **change)
    with pytest.raises(ModelFileError, match=message) as err:
        AlphaPolicy.load(path)
    assert str(path) in str(err.value)


def test_a_file_without_a_field_or_not_an_npz(policy: AlphaPolicy, tmp_path: Path) -> None:
    path = tmp_path / "p.npz"
    policy.save(path)
    data = load_npz(path)
    del data["key_of"]
    save_npz_atomic(path, **data)
    with pytest.raises(ModelFileError, match="not an nvp policy file"):
        AlphaPolicy.load(path)
    path.write_bytes(b"garbage")
    with pytest.raises(ModelFileError, match="cannot read the policy"):
        AlphaPolicy.load(path)

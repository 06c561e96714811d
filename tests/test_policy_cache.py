import numpy as np
import pytest

import planning.solver.policy_cache as policy_cache
from planning.model.hypotheses import HypothesisConfig
from planning.model.problem import ProblemConfig, default_problem
from planning.solver.point_based import SolverConfig, solve
from planning.solver.policy_cache import solve_cached


@pytest.fixture(scope="module")
def problem():
    return default_problem(config=ProblemConfig(n_viewpoints=12, hypotheses=HypothesisConfig(n_yaw=4)))


def counting_solver(monkeypatch) -> list:
    """Replaces the cache's solver by one that records each problem it is asked to solve."""
    calls: list = []

    def counted(model, config):
        calls.append(model)
        return solve(model, config)

    monkeypatch.setattr(policy_cache, "solve", counted)
    return calls


def assert_same_policy(a, b) -> None:
    for field in ("vectors", "keys", "reward", "available", "key_of"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert (a.discount, a.a_names, a.y_names, a.meta) == (b.discount, b.a_names, b.y_names, b.meta)


def test_solved_policies_are_cached_and_rebuilt_when_corrupt(problem, tmp_path, monkeypatch):
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path))
    calls = counting_solver(monkeypatch)
    cfg = SolverConfig(max_trials=3)
    first = solve_cached(problem, cfg)
    assert len(calls) == 1
    files = list((tmp_path / "policies").glob("policy-*.npz"))
    assert len(files) == 1 and first.meta["source"] == problem.source
    again = solve_cached(problem, cfg)
    assert len(calls) == 1  # read from the file, not solved again
    np.testing.assert_array_equal(again.vectors, first.vectors)
    assert_same_policy(again, first)
    files[0].write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="solving again"):
        rebuilt = solve_cached(problem, cfg)
    assert len(calls) == 2
    assert rebuilt.n_vectors == first.n_vectors
    assert_same_policy(solve_cached(problem, cfg), rebuilt)  # the rebuilt file is read back
    assert len(calls) == 2
    other = solve_cached(problem.with_mask(np.arange(12) < 6), cfg)  # another problem, another file
    assert len(list((tmp_path / "policies").glob("policy-*.npz"))) == 2 and other is not None
    assert len(calls) == 3  # a different problem misses the cache
    assert not other.available[:, 6:12].any() and first.available[:, :12].all()


def test_the_cached_file_is_what_is_returned(problem, tmp_path, monkeypatch):
    """A policy planted under the key is returned as is: the cache is read, not re-solved."""
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path))
    cfg = SolverConfig(max_trials=3)
    stored = solve_cached(problem, cfg)
    (path,) = (tmp_path / "policies").glob("policy-*.npz")
    planted = policy_cache.AlphaPolicy(
        stored.vectors[:1] + 1.0,
        stored.keys[:1],
        stored.reward,
        stored.available,
        stored.key_of,
        stored.discount,
        stored.a_names,
        stored.y_names,
        {**(stored.meta or {}), "planted": True},
    )
    planted.save(path)

    def no_solve(model, config):
        raise AssertionError("the cache was not read")

    monkeypatch.setattr(policy_cache, "solve", no_solve)
    assert_same_policy(solve_cached(problem, cfg), planted)
    # refresh=True solves again even with a readable file
    with pytest.raises(AssertionError, match="not read"):
        solve_cached(problem, cfg, refresh=True)


def test_other_settings_miss_the_cache(problem, tmp_path, monkeypatch):
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path))
    calls = counting_solver(monkeypatch)
    solve_cached(problem, SolverConfig(max_trials=3))
    solve_cached(problem, SolverConfig(max_trials=4))  # another solver setting
    solve_cached(problem.with_prior(np.array([0.4, 0.15, 0.15, 0.15, 0.15])), SolverConfig(max_trials=3))
    assert len(calls) == 3
    assert len(list((tmp_path / "policies").glob("policy-*.npz"))) == 3
    solve_cached(problem, SolverConfig(max_trials=4))
    assert len(calls) == 3

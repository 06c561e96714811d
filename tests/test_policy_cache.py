import numpy as np
import pytest

from planning.model.hypotheses import HypothesisConfig
from planning.model.problem import ProblemConfig, default_problem
from planning.solver.point_based import SolverConfig
from planning.solver.policy_cache import solve_cached


@pytest.fixture(scope="module")
def problem():
    return default_problem(config=ProblemConfig(n_viewpoints=12, hypotheses=HypothesisConfig(n_yaw=4)))


def test_solved_policies_are_cached_and_rebuilt_when_corrupt(problem, tmp_path, monkeypatch):
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path))
    cfg = SolverConfig(max_trials=3)
    first = solve_cached(problem, cfg)
    files = list((tmp_path / "policies").glob("policy-*.npz"))
    assert len(files) == 1 and first.meta["source"] == problem.source
    again = solve_cached(problem, cfg)
    np.testing.assert_array_equal(again.vectors, first.vectors)
    files[0].write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="solving again"):
        rebuilt = solve_cached(problem, cfg)
    assert rebuilt.n_vectors == first.n_vectors
    other = solve_cached(problem.with_mask(np.arange(12) < 6), cfg)  # another problem, another file
    assert len(list((tmp_path / "policies").glob("policy-*.npz"))) == 2 and other is not None

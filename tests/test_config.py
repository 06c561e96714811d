"""planning.solver.config: the solver's settings and what a solve reports."""

import numpy as np
import pytest

from nvp.errors import ConfigError
from planning.solver.alpha_policy import AlphaPolicy
from planning.solver.config import SolverConfig, SolveResult, TracePoint


def test_defaults_are_the_authors_settings() -> None:
    c = SolverConfig()
    assert (c.target_gap, c.broadcast, c.max_trials) == (0.05, "improving", None)


@pytest.mark.parametrize(
    "kw",
    [
        {"target_gap": -0.1},
        {"target_gap": float("nan")},
        {"time_limit_s": 0.0},
        {"time_limit_s": float("nan")},
        {"broadcast": "all"},
        {"trial_gap_fraction": 1.0},
        {"trial_gap_fraction": -0.1},
        {"max_depth": 0},
        {"prune_growth": 1.0},
        {"rollout_every": -1},
    ],
)
def test_bad_settings(kw: dict) -> None:
    with pytest.raises(ConfigError):
        SolverConfig(**kw)


def result(lower: float, upper: float) -> SolveResult:
    pol = AlphaPolicy(
        np.zeros((0, 2)),
        np.zeros(0, np.int64),
        np.zeros((1, 1, 2)),
        np.ones((1, 1), bool),
        -np.ones((1, 1), np.int64),
        0.9,
    )
    return SolveResult(
        pol,
        lower,
        upper,
        1.5,
        0,
        (TracePoint(0.0, lower, upper, 0, 0),),
        "time_limit",
        3,
        7,
        2,
        np.array([lower]),
        np.array([upper]),
    )


def test_summary_in_rewards_and_in_costs() -> None:
    r = result(-12.0, -10.0)
    assert r.gap == 2.0
    s = r.summary()
    assert (s["lower_bound"], s["upper_bound"], s["gap"]) == (-12.0, -10.0, 2.0)
    assert (s["time_s"], s["trials"], s["backups"], s["upper_points"], s["reason"]) == (1.5, 3, 7, 2, "time_limit")
    c = r.summary(sign=-1.0)  # costs: the reward's upper bound is the cost's lower bound
    assert (c["lower_bound"], c["upper_bound"], c["gap"]) == (10.0, 12.0, 2.0)

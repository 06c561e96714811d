"""Solved policies cached under ``cache_dir("policies")``, keyed by the problem and solver settings.

The key hashes every array of the problem (h, costs, prior, mask, start, discount) and the
:class:`~planning.solver.point_based.SolverConfig`, so a changed model or setting never reuses a stale
policy. Files are npz written atomically (no pickle); a corrupt one is rebuilt with a warning.
"""

from __future__ import annotations

import hashlib
import warnings

import numpy as np

from nvp.errors import ModelFileError
from nvp.io import config_hash
from nvp.paths import cache_dir
from planning.model.pomdp import ActiveDetectionPomdp
from planning.solver.alpha_policy import AlphaPolicy
from planning.solver.point_based import SolverConfig, solve


def problem_digest(problem: ActiveDetectionPomdp) -> str:
    """A stable digest of everything that defines the problem."""
    h = hashlib.sha256()
    for arr in (problem.h, problem.move_cost, problem.decision_cost, problem.prior, problem.mask, problem.start):
        a = np.ascontiguousarray(arr)
        h.update(str((a.shape, a.dtype.str)).encode())
        h.update(a.tobytes())
    h.update(repr((problem.discount, problem.labels)).encode())
    return h.hexdigest()[:16]


def solve_cached(
    problem: ActiveDetectionPomdp,
    config: SolverConfig = SolverConfig(),
    refresh: bool = False,
    first_measurement: bool = False,
) -> AlphaPolicy:
    """The problem's NVP policy: from the cache when present, else solved and cached.

    Args:
        problem: The active-detection problem.
        config: Solver settings (part of the key).
        refresh: Solve again even if a cached policy exists.
        first_measurement: Solve from where the episodes start, after their first measurement
            (:meth:`planning.model.pomdp.ActiveDetectionPomdp.to_momdp`); part of the key.

    Returns:
        The policy; ``policy.meta`` holds the bounds (reward convention), time and source.
    """
    key = config_hash(problem_digest(problem), config, *(("first_measurement",) if first_measurement else ()))
    path = cache_dir("policies") / f"policy-{key}.npz"
    if path.exists() and not refresh:
        try:
            return AlphaPolicy.load(path)
        except ModelFileError as exc:
            warnings.warn(f"cached policy {path} is unusable ({exc}); solving again", stacklevel=2)
    res = solve(problem.to_momdp(first_measurement), config)
    meta = {
        "lower_bound": res.lower_bound,
        "upper_bound": res.upper_bound,
        "time_s": res.time_s,
        "reason": res.reason,
        "source": problem.source,
        "key": key,
        "first_measurement": first_measurement,
    }
    nx = problem.n_viewpoints  # the start states of ``first_measurement`` are never consulted: dropped
    policy = AlphaPolicy(
        res.policy.vectors,
        res.policy.keys,
        res.policy.reward[:nx],
        res.policy.available[:nx],
        res.policy.key_of[:nx],
        res.policy.discount,
        res.policy.a_names,
        res.policy.y_names,
        meta,
    )
    policy.save(path)
    return policy

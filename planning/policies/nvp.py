"""The non-myopic policy: the solver's alpha vectors, with masks for unreachable viewpoints."""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from nvp.errors import ConfigError, InputError
from planning.model.pomdp import ActiveDetectionPomdp
from planning.policies.base import Action, allowed_viewpoints, checked_belief, choose
from planning.solver.alpha_policy import AlphaPolicy
from planning.solver.config import SolverConfig
from planning.solver.point_based import solve


class NvpPolicy:
    """The non-myopic policy μ(x, p) from the solver's lower-bound vectors.

    Args:
        problem: The problem the policy was solved for.
        policy: Its :class:`AlphaPolicy` (from :func:`planning.solver.point_based.solve` on ``problem.to_momdp()``).
        on_mask_change: ``"restrict"`` (default) or ``"resolve"`` (see the module doc).
        resolve_time_s: Time limit of a re-solve.
    """

    name = "nvp"

    def __init__(
        self,
        problem: ActiveDetectionPomdp,
        policy: AlphaPolicy,
        on_mask_change: str = "restrict",
        resolve_time_s: float = 10.0,
    ):
        if on_mask_change not in ("restrict", "resolve"):
            raise ConfigError(f"on_mask_change must be 'restrict' or 'resolve', got {on_mask_change!r}")
        n_act = problem.n_viewpoints + problem.n_hypotheses
        if policy.reward.shape[:2] != (problem.n_viewpoints, n_act):
            raise InputError(
                f"the policy was solved for {policy.reward.shape[0]} viewpoints and "
                f"{policy.reward.shape[1]} actions, not this problem's {problem.n_viewpoints} and {n_act}"
            )
        self.problem, self.policy = problem, policy
        self.on_mask_change, self.resolve_time_s = on_mask_change, resolve_time_s
        self._solved: dict[bytes, AlphaPolicy] = {problem.mask.tobytes(): policy}

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def _policy_for(self, mask: np.ndarray) -> AlphaPolicy:
        key = mask.tobytes()
        if key not in self._solved:
            res = solve(self.problem.with_mask(mask).to_momdp(), SolverConfig(time_limit_s=self.resolve_time_s))
            self._solved[key] = res.policy
        return self._solved[key]

    def act(self, x: int, belief: np.ndarray, visited: Collection[int], mask: np.ndarray | None) -> Action:
        nx = self.problem.n_viewpoints
        allowed_x = allowed_viewpoints(self.problem, mask) & self.problem.mask
        pol = self.policy
        if mask is not None and self.on_mask_change == "resolve" and not np.array_equal(allowed_x, self.problem.mask):
            pol = self._policy_for(allowed_x)
        allowed = np.concatenate([allowed_x, np.ones(self.problem.n_hypotheses, dtype=bool)])
        q = pol.q_values(int(x), checked_belief(self.problem, belief), allowed)
        return choose(q, nx)

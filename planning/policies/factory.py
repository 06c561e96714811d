"""Policies by name (the CLI's and the studies' ``--policy``)."""

from __future__ import annotations

from typing import Any

from nvp.errors import ConfigError, InputError
from planning.model.pomdp import ActiveDetectionPomdp
from planning.policies.base import Policy
from planning.policies.baselines import GreedyMIPolicy, RandomWalkPolicy, StaticPolicy
from planning.policies.nvp import NvpPolicy
from planning.solver.alpha_policy import AlphaPolicy

POLICY_NAMES = ("static", "random", "gmi", "nvp")


def make_policy(
    name: str, problem: ActiveDetectionPomdp, alpha_policy: AlphaPolicy | None = None, **kwargs: Any
) -> Policy:
    """A policy by name: ``static``, ``random``, ``gmi`` or ``nvp`` (which needs ``alpha_policy``)."""
    if name == "static":
        return StaticPolicy(problem)
    if name == "random":
        return RandomWalkPolicy(problem, **kwargs)
    if name == "gmi":
        return GreedyMIPolicy(problem, **kwargs)
    if name == "nvp":
        if alpha_policy is None:
            raise ConfigError(
                "the nvp policy needs the solver's policy (planning.solver.point_based.solve(problem.to_momdp()))"
            )
        return NvpPolicy(problem, alpha_policy, **kwargs)
    raise InputError(f"unknown policy {name!r}; known: static, random, gmi, nvp")

"""Settings and results of the point-based solver (:mod:`planning.solver.point_based`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from nvp.errors import ConfigError
from nvp.typing import FloatArray
from planning.solver.alpha_policy import AlphaPolicy


@dataclass(frozen=True)
class SolverConfig:
    """Solver settings.

    Attributes:
        target_gap: Stop when upper − lower at the root ≤ this (absolute; the authors gave
            SARSOP 0.05).
        time_limit_s: Wall-clock limit (the authors allowed 900 s).
        max_trials: Upper limit on trials (None: none).
        max_depth: Deepest node a trial visits.
        trial_gap_fraction: A trial aims at ε = max(target_gap, fraction × current root gap).
        broadcast: ``"improving"`` adds a backup's continuation vector for every key it improves
            (all viewpoints benefit); ``"best"`` only for the backed-up node's best action.
        prune_growth: Prune lower-bound vectors whenever their number grew by this factor.
        trace_every_s: Minimum time between two recorded points of the bounds trace.
        cheap_mass: Per action, the least likely observations whose probabilities sum to at most
            this are bounded cheaply (FIB above, the search-free plans below) instead of by the
            full bounds; the error this adds to a backed-up value is at most cheap_mass × (bound
            range) and the bounds stay valid. 0 evaluates every observation fully.
        rollout_every: Every n-th search step follows the lower-bound policy with sampled
            observations instead of a SARSOP trial (0: never).
        seed: Seed of the sampled observations of rollouts.
    """

    target_gap: float = 0.05
    time_limit_s: float = 60.0
    max_trials: int | None = None
    max_depth: int = 200
    trial_gap_fraction: float = 0.5
    broadcast: str = "improving"
    prune_growth: float = 1.5
    trace_every_s: float = 0.0
    cheap_mass: float = 1e-3
    rollout_every: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.target_gap >= 0 or not self.time_limit_s > 0:
            raise ConfigError(f"need target_gap >= 0 and time_limit_s > 0, got {self.target_gap}, {self.time_limit_s}")
        if self.broadcast not in ("improving", "best"):
            raise ConfigError(f"broadcast must be 'improving' or 'best', got {self.broadcast!r}")
        if (
            not 0 <= self.trial_gap_fraction < 1
            or self.max_depth < 1
            or self.prune_growth <= 1
            or self.rollout_every < 0
        ):
            raise ConfigError("need 0 <= trial_gap_fraction < 1, max_depth >= 1, prune_growth > 1, rollout_every >= 0")


@dataclass(frozen=True)
class TracePoint:
    """Bounds at the root after some time (reward convention)."""

    time_s: float
    lower: float
    upper: float
    alpha_vectors: int
    backups: int


@dataclass(frozen=True)
class SolveResult:
    """What a solve produced. Bounds in the reward convention (reward = −cost).

    Attributes:
        policy: μ(x, b) from the lower-bound vectors.
        lower_bound, upper_bound: Bounds on the optimal value at the root(s).
        time_s: Solve time. alpha_vectors: Number of lower-bound vectors in the policy.
        trace: Bounds over time (lower never falls, upper never rises).
        reason: Why it stopped: ``"target_gap"``, ``"time_limit"`` or ``"max_trials"``.
        root_lower, root_upper: (X,) bounds at (x, b₀) for every start state (nan elsewhere).
    """

    policy: AlphaPolicy
    lower_bound: float
    upper_bound: float
    time_s: float
    alpha_vectors: int
    trace: tuple[TracePoint, ...]
    reason: str
    trials: int
    backups: int
    upper_points: int
    root_lower: FloatArray = field(repr=False)
    root_upper: FloatArray = field(repr=False)

    @property
    def gap(self) -> float:
        return self.upper_bound - self.lower_bound

    def summary(self, sign: float = 1.0) -> dict[str, float | str]:
        """JSON-ready summary; ``sign = -1`` reports costs (then lower/upper swap meaning)."""
        lo, up = (self.lower_bound, self.upper_bound) if sign > 0 else (-self.upper_bound, -self.lower_bound)
        return {
            "lower_bound": lo,
            "upper_bound": up,
            "gap": self.gap,
            "time_s": self.time_s,
            "alpha_vectors": self.alpha_vectors,
            "upper_points": self.upper_points,
            "trials": self.trials,
            "backups": self.backups,
            "reason": self.reason,
        }

"""Hypotheses H(c, r) about one object and the decision cost J_D (paper: "Problem Formulation").

A hypothesis is a class c ∈ I (an object of interest) with a discrete orientation
r ∈ R(c) ⊂ SO(3), or the dummy H(c∅, r∅): "the object is not of interest".

**Hypothesis order** (the axis of every belief p and of the observation model
h[x, hypothesis, z]): the objects of interest in the order given, each with its
orientations in the order of :func:`orientation_set` (yaw-major, then roll), and the
dummy hypothesis H(c∅) **last**. With the paper's simulation set-up (one object of
interest, 6 yaws) that is H(0°), H(60°), …, H(300°), H(∅) — the order of its Table I.

Decision cost (rows = decided hypothesis (ĉ, r̂), columns = true hypothesis (c, r))::

    J_D(ĉ, r̂, c, r) = K(r̂, r)  if ĉ = c
                      K₊       if ĉ ∈ I, c ∉ I        (false positive)
                      K₋       if ĉ ≠ c, c ∈ I        (false negative / wrong class)

with K(r̂, r) = 0 for r̂ = r and K_r otherwise (or, with ``orientation_cost="angle"``,
K_r · d(r̂, r) / π with d the geodesic angle). The planner pays λ·J_D. Defaults are the
paper's experiments (0 when right, 75 otherwise, λ = 1); the authors' code used 130.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from nvp.errors import ConfigError
from nvp.geometry import rotation_angle, rotation_from_euler
from nvp.typing import FloatArray

NULL_LABEL = "null"


@dataclass(frozen=True)
class Hypothesis:
    """One hypothesis H(c, r).

    Attributes:
        cls: Class name c ∈ I, or None for the dummy class c∅.
        orientation: Index of r in R(c); -1 for r∅.
        yaw, pitch, roll: The orientation r as the paper's (α, β, γ), radians (0 for r∅).
    """

    cls: str | None
    orientation: int = -1
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    @property
    def is_null(self) -> bool:
        return self.cls is None

    @property
    def rotation(self) -> FloatArray:
        """(3, 3) float64 rotation R = Rz(yaw)·Ry(pitch)·Rx(roll) of the object (identity for r∅)."""
        return rotation_from_euler(self.yaw, self.pitch, self.roll)

    @property
    def label(self) -> str:
        """Short readable name, e.g. ``handlebottle@yaw60`` or ``handlebottle@yaw60,roll90`` or ``null``."""
        if self.is_null:
            return NULL_LABEL
        parts = [f"yaw{np.degrees(self.yaw):.0f}"]
        if abs(self.pitch) > 1e-12:
            parts.append(f"pitch{np.degrees(self.pitch):.0f}")
        if abs(self.roll) > 1e-12:
            parts.append(f"roll{np.degrees(self.roll):.0f}")
        return f"{self.cls}@{','.join(parts)}"


def orientation_set(n_yaw: int = 6, n_roll: int = 1, pitch: float = 0.0) -> list[tuple[float, float, float]]:
    """The discrete orientations R(c): yaw bins, optionally × roll bins.

    Args:
        n_yaw: Number of yaw bins, yaw = i·2π/n_yaw (the paper: 6, i.e. every 60°).
        n_roll: Number of roll bins, roll = j·2π/n_roll (the paper's orientation study: 4).
        pitch: Fixed pitch (the paper keeps it 0).

    Returns:
        List of (yaw, pitch, roll) in radians, yaw-major.
    """
    if n_yaw < 1 or n_roll < 1:
        raise ConfigError(f"need at least one yaw and one roll bin, got n_yaw={n_yaw}, n_roll={n_roll}")
    return [(2 * np.pi * i / n_yaw, float(pitch), 2 * np.pi * j / n_roll) for i in range(n_yaw) for j in range(n_roll)]


@dataclass(frozen=True)
class HypothesisConfig:
    """The hypothesis set: objects of interest I and the orientation bins R(c) of each.

    Defaults are the paper's simulation study: one object of interest, 6 yaw bins (+ null).
    """

    interest: tuple[str, ...] = ("handlebottle",)
    n_yaw: int = 6
    n_roll: int = 1
    pitch: float = 0.0


@dataclass(frozen=True)
class HypothesisSet:
    """The ordered hypotheses A = {(c, r)} ∪ {(c∅, r∅)} (dummy last); M = len(self)."""

    hypotheses: tuple[Hypothesis, ...]

    def __post_init__(self) -> None:
        nulls = [i for i, h in enumerate(self.hypotheses) if h.is_null]
        if nulls != [len(self.hypotheses) - 1]:
            raise ConfigError("a hypothesis set needs exactly one dummy hypothesis H(c∅), in the last position")

    @staticmethod
    def from_config(config: HypothesisConfig = HypothesisConfig()) -> HypothesisSet:
        if len(set(config.interest)) != len(config.interest):
            raise ConfigError(f"objects of interest must be distinct, got {config.interest}")
        hyps: list[Hypothesis] = []
        for c in config.interest:
            for k, (yaw, pitch, roll) in enumerate(orientation_set(config.n_yaw, config.n_roll, config.pitch)):
                hyps.append(Hypothesis(c, k, yaw, pitch, roll))
        hyps.append(Hypothesis(None))
        return HypothesisSet(tuple(hyps))

    @staticmethod
    def from_orientations(
        interest: Sequence[str], orientations: Sequence[Sequence[tuple[float, float, float]]]
    ) -> HypothesisSet:
        """Arbitrary R(c) per class: ``orientations[i]`` is a list of (yaw, pitch, roll) for ``interest[i]``."""
        if len(interest) != len(orientations):
            raise ConfigError("need one orientation list per object of interest")
        hyps = [Hypothesis(c, k, *map(float, r)) for c, rs in zip(interest, orientations) for k, r in enumerate(rs)]
        hyps.append(Hypothesis(None))
        return HypothesisSet(tuple(hyps))

    def __len__(self) -> int:
        return len(self.hypotheses)

    def __getitem__(self, i: int) -> Hypothesis:
        return self.hypotheses[i]

    def __iter__(self) -> Iterator[Hypothesis]:
        return iter(self.hypotheses)

    @property
    def null_index(self) -> int:
        """Index of H(c∅) (the last one)."""
        return len(self.hypotheses) - 1

    @property
    def interest(self) -> tuple[str, ...]:
        """The objects of interest I, in order of first appearance."""
        return tuple(dict.fromkeys(h.cls for h in self.hypotheses if h.cls is not None))

    @property
    def labels(self) -> list[str]:
        return [h.label for h in self.hypotheses]

    def index(self, cls: str | None, orientation: int = -1) -> int:
        """Index of H(cls, orientation); ``cls=None`` gives the dummy hypothesis."""
        for i, h in enumerate(self.hypotheses):
            if h.cls == cls and (cls is None or h.orientation == orientation):
                return i
        raise ConfigError(f"no hypothesis ({cls}, {orientation}); known: {self.labels}")

    def nearest(self, cls: str, rotation: npt.ArrayLike) -> int:
        """Index of the hypothesis of class ``cls`` whose rotation is nearest ``rotation`` (3, 3)
        (the dummy hypothesis when ``cls`` has none): the orientation bin of a continuous pose."""
        cands = [i for i, h in enumerate(self.hypotheses) if h.cls == cls and cls is not None]
        if not cands:
            return self.null_index
        R = np.asarray(rotation, dtype=float)
        return min(cands, key=lambda i: rotation_angle(self.hypotheses[i].rotation, R))

    def rotations(self) -> FloatArray:
        """(M, 3, 3) float64 rotations of the hypotheses (identity for the dummy one)."""
        rs: FloatArray = np.stack([h.rotation for h in self.hypotheses])
        return rs


@dataclass(frozen=True)
class DecisionCostConfig:
    """Costs of deciding H(ĉ, r̂) when H(c, r) is true; the planner pays λ·J_D.

    Attributes:
        k_orientation: K(r̂, r) for r̂ ≠ r with the right class (paper: 75).
        k_false_positive: K₊, deciding an object of interest when it is not one (paper: 75).
        k_false_negative: K₋, missing an object of interest or naming the wrong class (paper: 75).
        lam: λ ≥ 0, weight of decisions against movement (paper: 1 with the costs above; the
            authors' code effectively used 130 for every wrong decision).
        orientation_cost: ``"constant"`` (K_r for any wrong orientation, the paper) or ``"angle"``
            (K_r · d(r̂, r)/π, d the geodesic angle between the two orientations).
    """

    k_orientation: float = 75.0
    k_false_positive: float = 75.0
    k_false_negative: float = 75.0
    lam: float = 1.0
    orientation_cost: Literal["constant", "angle"] = "constant"

    def __post_init__(self) -> None:
        for name in ("k_orientation", "k_false_positive", "k_false_negative", "lam"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ConfigError(f"decision cost {name} must be a finite number >= 0, got {v}")
        if self.orientation_cost not in ("constant", "angle"):
            raise ConfigError(f"orientation_cost must be 'constant' or 'angle', got {self.orientation_cost!r}")


def orientation_cost(r_hat: Hypothesis, r: Hypothesis, config: DecisionCostConfig = DecisionCostConfig()) -> float:
    """K(r̂, r) for two hypotheses of the same class."""
    if r_hat.orientation == r.orientation:
        return 0.0
    if config.orientation_cost == "constant":
        return config.k_orientation
    return config.k_orientation * rotation_angle(r_hat.rotation, r.rotation) / np.pi


def decision_cost_matrix(hypotheses: HypothesisSet, config: DecisionCostConfig = DecisionCostConfig()) -> FloatArray:
    """J_D as an (M, M) float64 matrix, rows = decision (ĉ, r̂), columns = truth (c, r). Not scaled by λ."""
    m = len(hypotheses)
    jd = np.zeros((m, m))
    for i, dec in enumerate(hypotheses):
        for j, tru in enumerate(hypotheses):
            if dec.cls == tru.cls:
                jd[i, j] = 0.0 if tru.is_null else orientation_cost(dec, tru, config)
            elif tru.is_null:
                jd[i, j] = config.k_false_positive
            else:
                jd[i, j] = config.k_false_negative
    return jd


def weighted_decision_cost(hypotheses: HypothesisSet, config: DecisionCostConfig = DecisionCostConfig()) -> FloatArray:
    """λ·J_D, (M, M) float64 (rows = decision, columns = truth): what the planner pays."""
    return config.lam * decision_cost_matrix(hypotheses, config)


def expected_decision_costs(belief: npt.ArrayLike, cost: npt.ArrayLike) -> FloatArray:
    """Σ_{c,r} λJ_D(ĉ, r̂, c, r) p(c, r) for every decision: (M,) float64, from p (M,) and λJ_D (M, M)."""
    e: FloatArray = np.asarray(cost, dtype=float) @ np.asarray(belief, dtype=float)
    return e


TIE = 1e-9  # relative: expected costs this close are the same decision cost


def break_decision_tie(i: int, expected: npt.ArrayLike) -> int:
    """Decision ``i`` (a least-cost one of ``expected`` (M,), the dummy hypothesis last), or the dummy
    H(c∅) when it costs the same.

    With no evidence either way no object is declared of interest: at the uniform prior every
    decision of the default problem has the same expected cost (λJ_D is 75 for every mistake), and
    the first least-cost one is H(c, 0°) — an object never measured informatively would otherwise be
    reported as an object of interest at yaw 0.
    """
    e = np.asarray(expected, dtype=float)
    null = len(e) - 1
    return null if e[null] <= e[i] + TIE * max(1.0, abs(float(e[i]))) else int(i)


def best_decision(belief: npt.ArrayLike, cost: npt.ArrayLike) -> tuple[int, float]:
    """The terminal cost J_τ(p) = min over decisions of the expected λJ_D, and its argmin (ties go
    to the dummy hypothesis, :func:`break_decision_tie`).

    Returns:
        (decision index, expected cost).
    """
    e = expected_decision_costs(belief, cost)
    i = break_decision_tie(int(np.argmin(e)), e)
    return i, float(e[i])

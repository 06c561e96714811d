"""Fast **model-sampled** evaluation of view-selection policies.

Observations are drawn from the observation model h itself (z ~ h[x, true hypothesis, ·]),
not rendered through the perception stack — so the results say how a policy does *on the
model*, which is what unit tests and quick sweeps need (NVP is optimal for the model it is
evaluated on). Every result carries ``label = "model-sampled"``; the paper-table benchmark
with rendered clouds lives in the experiments layer.

One episode follows the paper's protocol for one object: measure at the start viewpoint x₁,
update the belief, then ask the policy until it decides — the
:class:`~planning.episode.episode.Episode` loop with :class:`ModelSampledObservations` as its
observation source and no rig (the sensor is wherever the policy says). Reported per episode (the paper's
Table I columns): measurements Σ g₀, movement Σ g_M(x_{t−1}, x_t) (great-circle on the unit
sphere by default), decision cost λJ_D, their total, and the decided hypothesis; also the
cost the POMDP itself charges (``model_cost``: Σ g including the stay surcharge, + λJ_D).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nvp.errors import InputError
from planning.episode.episode import Episode
from planning.episode.evaluation import ObjectEvaluation
from planning.model.pomdp import ActiveDetectionPomdp
from planning.policies.base import Policy

LABEL = "model-sampled"
OBJECT = 0  # the id of the one object


@dataclass(frozen=True)
class EpisodeResult:
    """One model-sampled episode."""

    true_hypothesis: int
    start: int
    decided: int
    measurements: int
    movement: float
    decision_cost: float
    total: float
    model_cost: float
    path: tuple[int, ...]
    forced: bool = False
    label: str = LABEL


class ModelSampledObservations:
    """Observations drawn from the observation model: z ~ h[x, true hypothesis, ·] (model-sampled).

    The viewpoint of a measurement is the one the policy moved to.

    Args:
        problem: the model (h).
        true_hypothesis: index of the true H(c, r).
        rng: the source of the observations.
    """

    label = LABEL

    def __init__(self, problem: ActiveDetectionPomdp, true_hypothesis: int, rng: np.random.Generator) -> None:
        self.h, self.rng = problem.h, rng
        self.cdf = np.cumsum(problem.h[:, true_hypothesis, :], axis=1)

    def draw(self, x: int) -> int:
        """z ~ h[x, true hypothesis, ·] (inverse-CDF sampling, one uniform draw)."""
        nz = self.cdf.shape[1]
        return int(min(np.searchsorted(self.cdf[x], self.rng.random() * self.cdf[x, -1], side="right"), nz - 1))

    def sense(self, episode: Episode) -> None:
        ev = episode.evaluation(OBJECT)
        if ev.decided is not None or ev.target is None:
            return
        x = ev.target
        episode.update_belief(ev, x, self.h[x, :, self.draw(x)])

    def centroid(self, oid: int) -> np.ndarray:
        """The model has no geometry: the origin."""
        return np.zeros(3)

    def view_radius(self, oid: int, rho: float) -> float:
        """No geometry, no camera: the preferred radius."""
        return rho

    def explore(self, episode: Episode) -> str | None:
        return "object decided"

    def conclude(self, episode: Episode, evaluation: ObjectEvaluation) -> None:
        """Nothing to add to a model-sampled decision."""


def simulate_episode(
    problem: ActiveDetectionPomdp,
    policy: Policy,
    true_hypothesis: int,
    start: int,
    rng: np.random.Generator,
    max_steps: int = 100,
    mask: np.ndarray | None = None,
) -> EpisodeResult:
    """Runs one episode with observations drawn from h.

    Args:
        problem: The model (h, costs, prior).
        policy: Any :class:`~planning.policies.base.Policy`; reset with ``rng`` first.
        true_hypothesis: Index of the true H(c, r).
        start: Start viewpoint x₁.
        rng: Source of the observations (and of the policy's own randomness).
        max_steps: After this many measurements the least-expected-cost decision is forced.
        mask: (X,) reachable viewpoints passed to the policy (None: all).

    Raises:
        InputError: a bad hypothesis or start index, or a policy moving to a masked viewpoint.
    """
    nx, m, _ = problem.h.shape
    if not 0 <= true_hypothesis < m or not 0 <= start < nx:
        raise InputError(f"true hypothesis must be in [0, {m}) and start in [0, {nx})")
    movement = problem.movement
    assert movement is not None  # filled in by ActiveDetectionPomdp
    episode = Episode(
        ModelSampledObservations(problem, true_hypothesis, rng),
        problem,
        lambda: policy,
        rng,
        movement,
        max_iterations=max(max_steps, 1),
        max_measurements=max_steps,
        mask=mask,
        log_steps=False,
    )
    ev = episode.assign(OBJECT)
    ev.target = int(start)
    episode.run()
    assert ev.decided is not None
    path = tuple(ev.path)
    model_cost = float(problem.g0)  # Σ g including the stay surcharge
    for a, b in zip(path[:-1], path[1:]):
        model_cost += float(problem.move_cost[a, b])
    dcost = float(problem.decision_cost[ev.decided, true_hypothesis])
    total = len(path) * problem.g0 + ev.movement + dcost
    return EpisodeResult(
        true_hypothesis,
        int(start),
        ev.decided,
        len(path),
        ev.movement,
        dcost,
        total,
        model_cost + dcost,
        path,
        bool(ev.forced),
    )


@dataclass(frozen=True)
class PolicySummary:
    """Averages over a sweep for one policy (model-sampled)."""

    name: str
    episodes: int
    total_mean: float
    total_ci95: float
    measurements_mean: float
    movement_mean: float
    decision_mean: float
    model_cost_mean: float
    accuracy: float
    confusion: np.ndarray = field(repr=False)  # (M, M) % predicted (rows) given true (columns)
    label: str = LABEL


@dataclass(frozen=True)
class SweepResult:
    """Model-sampled comparison of policies on identical (true hypothesis, start) pairs."""

    summaries: dict[str, PolicySummary]
    episodes: dict[str, list[EpisodeResult]]
    labels: tuple[str, ...]
    label: str = LABEL

    def paired_difference(self, a: str, b: str) -> tuple[float, float]:
        """Mean and 95 % half-width of total(a) − total(b) over the paired episodes."""
        d = np.array([ea.total - eb.total for ea, eb in zip(self.episodes[a], self.episodes[b])])
        return float(d.mean()), float(1.96 * d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("inf")

    def to_markdown(self) -> str:
        rows = [
            f"Policies compared on observations sampled from the observation model ({LABEL}).",
            "",
            "| policy | episodes | measurements | movement | decision cost | total cost (95 % CI) | accuracy |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for s in self.summaries.values():
            rows.append(
                f"| {s.name} | {s.episodes} | {s.measurements_mean:.2f} | {s.movement_mean:.2f} | "
                f"{s.decision_mean:.2f} | {s.total_mean:.2f} ± {s.total_ci95:.2f} | {100 * s.accuracy:.1f} % |"
            )
        return "\n".join(rows) + "\n"

    def to_json(self) -> dict[str, Any]:
        return {
            "label": LABEL,
            "hypotheses": list(self.labels),
            "policies": {
                k: {
                    "episodes": s.episodes,
                    "total_cost": {"mean": s.total_mean, "ci95": s.total_ci95},
                    "measurements": s.measurements_mean,
                    "movement": s.movement_mean,
                    "decision_cost": s.decision_mean,
                    "model_cost": s.model_cost_mean,
                    "accuracy": s.accuracy,
                    "confusion_percent": s.confusion.tolist(),
                }
                for k, s in self.summaries.items()
            },
        }


def summarize(name: str, results: list[EpisodeResult], n_hypotheses: int) -> PolicySummary:
    """Averages and the confusion matrix of one policy's episodes."""
    tot = np.array([r.total for r in results])
    conf = np.zeros((n_hypotheses, n_hypotheses))
    for r in results:
        conf[r.decided, r.true_hypothesis] += 1
    conf = 100 * conf / np.maximum(conf.sum(axis=0, keepdims=True), 1)
    return PolicySummary(
        name,
        len(results),
        float(tot.mean()),
        float(1.96 * tot.std(ddof=1) / np.sqrt(len(tot))) if len(tot) > 1 else float("inf"),
        float(np.mean([r.measurements for r in results])),
        float(np.mean([r.movement for r in results])),
        float(np.mean([r.decision_cost for r in results])),
        float(np.mean([r.model_cost for r in results])),
        float(np.mean([r.decided == r.true_hypothesis for r in results])),
        conf,
    )


def sweep(
    problem: ActiveDetectionPomdp,
    policies: dict[str, Policy] | list[Policy],
    episodes_per_hypothesis: int,
    seed: int = 0,
    starts: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    max_steps: int = 100,
) -> SweepResult:
    """Runs every policy on the same (true hypothesis, start viewpoint, seed) triples.

    Args:
        problem: The model. policies: by name, or a list (their ``name`` is used).
        episodes_per_hypothesis: Episodes for each true hypothesis.
        seed: Master seed; episode k of every policy uses the same derived seed.
        starts: Candidate start viewpoints (default: the problem's start distribution's support).
        mask: Reachable viewpoints passed to the policies.
    """
    if not isinstance(policies, dict):
        policies = {p.name: p for p in policies}
    master = np.random.default_rng(seed)
    assert problem.start is not None  # filled in by ActiveDetectionPomdp
    cand = np.flatnonzero(problem.start > 0) if starts is None else np.asarray(starts, dtype=int)
    m = problem.n_hypotheses
    plan = [
        (y, int(master.choice(cand)), int(master.integers(2**63 - 1)))
        for y in range(m)
        for _ in range(episodes_per_hypothesis)
    ]
    episodes = {
        name: [simulate_episode(problem, pol, y, x0, np.random.default_rng(s), max_steps, mask) for y, x0, s in plan]
        for name, pol in policies.items()
    }
    return SweepResult({k: summarize(k, v, m) for k, v in episodes.items()}, episodes, problem.labels)

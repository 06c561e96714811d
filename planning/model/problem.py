"""The default active-detection problem (the paper's simulation set-up) in one call.

42 planning viewpoints, one object of interest with 6 yaw hypotheses + H(c∅), the paper's
costs (g = gcd + 1, staying 1 + 2, wrong decision 75), discount 0.99, uniform prior and a
uniformly random start viewpoint. The observation model is the perception layer's when the
caller passes it; otherwise the seeded synthetic model of :mod:`planning.model.synthetic` — the
problem's ``source`` says which.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from nvp.errors import InputError
from nvp.typing import FloatArray
from planning.model.hypotheses import DecisionCostConfig, HypothesisConfig, HypothesisSet, weighted_decision_cost
from planning.model.motion_graph import MotionGraph, MotionGraphConfig
from planning.model.pomdp import ActiveDetectionPomdp, build_active_detection
from planning.model.synthetic import SyntheticModelConfig, synthetic_observation_model
from planning.model.viewsphere import planning_viewpoints


@dataclass(frozen=True)
class ProblemConfig:
    """Everything that defines an active-detection problem except the observation model."""

    n_viewpoints: int = 42
    hypotheses: HypothesisConfig = field(default_factory=HypothesisConfig)
    costs: DecisionCostConfig = field(default_factory=DecisionCostConfig)
    motion: MotionGraphConfig = field(default_factory=MotionGraphConfig)
    discount: float = 0.99
    synthetic: SyntheticModelConfig = field(default_factory=SyntheticModelConfig)


def default_problem(
    observation_h: npt.ArrayLike | None = None,
    config: ProblemConfig = ProblemConfig(),
    mask: npt.ArrayLike | None = None,
    start: int | FloatArray | None = None,
    prior: npt.ArrayLike | None = None,
) -> ActiveDetectionPomdp:
    """The default active-detection POMDP.

    Args:
        observation_h: (X, M, Z) planning observation model from the perception layer, with X =
            ``config.n_viewpoints`` and M hypotheses in :mod:`planning.model.hypotheses` order. None: the
            synthetic model (``source`` then starts with ``"synthetic"``).
        config: Sizes and costs.
        mask: (X,) reachable viewpoints. start: start viewpoint or distribution (default uniform).
        prior: (M,) p₀ (default uniform).
    """
    dirs = planning_viewpoints(config.n_viewpoints)
    hyps = HypothesisSet.from_config(config.hypotheses)
    if observation_h is None:
        h = synthetic_observation_model(dirs, hyps, config.synthetic)
        source = f"synthetic(seed={config.synthetic.seed})"
    else:
        h = np.asarray(observation_h, dtype=float)
        if h.ndim != 3 or h.shape[:2] != (len(dirs), len(hyps)):
            raise InputError(f"observation model must be ({len(dirs)}, {len(hyps)}, Z) for this problem, got {h.shape}")
        source = "perception"
    graph = MotionGraph.build(dirs, config.motion)
    return build_active_detection(
        h,
        graph.cost,
        weighted_decision_cost(hyps, config.costs),
        prior,
        config.discount,
        mask,
        start,
        graph.path_length,
        tuple(hyps.labels),
        source,
        config.motion.g0,
    )

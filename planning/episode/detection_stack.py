"""The trained models an episode needs, built once and cached: detector, observation model,
hypotheses, the active-detection POMDP and its solved NVP policy.

``load_detection_stack(db, config)`` trains (or loads from the cache) the VP-Tree and the
observation model (``perception.pipeline.load_or_train``), maps the observation model onto
the planning viewpoints and hypotheses (h[x, m, z]), builds the POMDP with the paper's costs
and solves it with the point-based solver; the solved policy is cached by a hash of the
problem, so later episodes start at once.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import InputError
from nvp.sphere import planning_directions
from perception.detector import Detector
from perception.objects import ObjectDatabase
from perception.observation_model import ObservationModel
from perception.pipeline import PerceptionConfig, load_or_train
from planning.model.hypotheses import (
    DecisionCostConfig,
    HypothesisConfig,
    HypothesisSet,
    decision_cost_matrix,
    weighted_decision_cost,
)
from planning.model.motion_graph import MotionGraph, MotionGraphConfig
from planning.model.pomdp import ActiveDetectionPomdp, build_active_detection
from planning.policies.base import Policy
from planning.policies.factory import make_policy
from planning.solver.alpha_policy import AlphaPolicy
from planning.solver.point_based import SolverConfig
from planning.solver.policy_cache import solve_cached


@dataclass(frozen=True)
class DetectionConfig:
    """What defines the detection and planning models (defaults: the paper's values).

    Attributes:
        perception: detector, templates, observation model.
        n_yaw, n_roll: orientation bins R(c) of every object of interest (paper: 6 yaws).
        costs: J_D and λ.
        motion: g = g_M + g₀ (and re-measuring in place).
        discount: the POMDP's discount (authors: 0.99).
        n_viewpoints: planning viewpoints in the upper hemisphere (paper: 42).
        solver_time_s, solver_target_gap: the NVP solve's limits.
        solve_from_first_measurement: solve the POMDP from where episodes start — after the
            measurement they take at their start viewpoint (its roots at the post-measurement
            beliefs, its bounds on the episode's whole cost); False: from (x, p₀).
    """

    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    n_yaw: int = 6
    n_roll: int = 1
    costs: DecisionCostConfig = field(default_factory=DecisionCostConfig)
    motion: MotionGraphConfig = field(default_factory=MotionGraphConfig)
    discount: float = 0.99
    n_viewpoints: int = 42
    solver_time_s: float = 60.0
    solver_target_gap: float = 0.05
    solve_from_first_measurement: bool = True


@dataclass
class DetectionStack:
    """Everything trained, for one object database.

    Attributes:
        db: the object database (names, meshes, objects of interest).
        detector: VP-Tree detector (z, ψ from a segmented cloud).
        observation_model: nominal h° and the mapping to planning viewpoints.
        hypotheses: the M hypotheses (objects of interest × orientations, then H(c∅)).
        directions: (X, 3) planning viewpoint directions.
        problem: the active-detection POMDP (h[x, m, z] for ψ∅).
        decision_cost: (M, M) J_D (rows: decided, columns: true), before λ.
        alpha: the solved NVP policy (None until :meth:`policy` asks for ``nvp``).
    """

    db: ObjectDatabase
    detector: Detector
    observation_model: ObservationModel
    hypotheses: HypothesisSet
    directions: np.ndarray
    problem: ActiveDetectionPomdp
    decision_cost: np.ndarray
    config: DetectionConfig
    alpha: AlphaPolicy | None = None
    solve_info: dict[str, Any] = field(default_factory=dict)

    @property
    def hypothesis_tuples(self) -> list[tuple[str | None, np.ndarray]]:
        return [(h.cls, h.rotation) for h in self.hypotheses]

    def likelihood(self, direction: np.ndarray, z: int | None, psi: int) -> np.ndarray:
        """(M,) h_z(x, c, r, ψ) over the hypotheses for a measurement from ``direction``."""
        return self.observation_model.likelihood(direction, z, psi, self.hypothesis_tuples)

    def ensure_solved(self, progress: bool = False) -> AlphaPolicy:
        """Solves the POMDP for the NVP policy (or loads the cached solution)."""
        if self.alpha is None:
            cfg = SolverConfig(time_limit_s=self.config.solver_time_s, target_gap=self.config.solver_target_gap)
            if progress:
                print(
                    f"nvp: the NVP policy for {self.problem.n_viewpoints} viewpoints × {self.problem.n_hypotheses} "
                    f"hypotheses is solved once (≤ {cfg.time_limit_s:.0f} s) and cached",
                    file=sys.stderr,
                    flush=True,
                )
            self.alpha = solve_cached(self.problem, cfg, first_measurement=self.config.solve_from_first_measurement)
            self.solve_info = dict(self.alpha.meta or {})
        return self.alpha

    def policy(self, name: str) -> Policy:
        """A fresh policy by name: static, random, gmi or nvp."""
        if name == "nvp":
            return make_policy("nvp", self.problem, self.ensure_solved())
        return make_policy(name, self.problem)


def load_detection_stack(
    db: ObjectDatabase,
    config: DetectionConfig | None = None,
    progress: bool = True,
    workers: int = 0,
    backend: str = "process",
    ray_address: str | None = None,
) -> DetectionStack:
    """Trains or loads everything for ``db`` (the NVP policy is solved lazily, on first use).

    ``backend`` and ``ray_address`` say where training's tasks run (:func:`load_or_train`).
    """
    config = config or DetectionConfig()
    tree, model = load_or_train(
        db, config.perception, progress=progress, workers=workers, backend=backend, ray_address=ray_address
    )
    detector = Detector(tree, db, config.perception.features, config.perception.observation.occlusion)
    hyps = HypothesisSet.from_config(HypothesisConfig(tuple(db.interest), config.n_yaw, config.n_roll))
    dirs = planning_directions(config.n_viewpoints)
    h = model.planning_model(dirs, [(hy.cls, hy.rotation) for hy in hyps], psi=0)
    graph = MotionGraph.build(dirs, config.motion)
    problem = build_active_detection(
        h,
        graph.cost,
        weighted_decision_cost(hyps, config.costs),
        None,
        config.discount,
        None,
        None,
        graph.path_length,
        tuple(hyps.labels),
        "perception",
        config.motion.g0,
    )
    return DetectionStack(db, detector, model, hyps, dirs, problem, decision_cost_matrix(hyps, config.costs), config)


def open_database(
    objects: str | Path | None, interest: str | tuple[str, ...] | None, units: str = "m"
) -> ObjectDatabase:
    """The object database: the shipped one, or a directory of meshes (clear errors for bad input).

    Args:
        objects: a directory of object meshes (None: the shipped database).
        interest: the objects of interest I, by name (comma-separated or a tuple); required with
            a directory (default for the shipped database: handlebottle).
        units: the directory's file units, "m", "cm" or "mm" (its objects.toml may scale models
            one by one); the shipped database is in metres.

    Raises:
        InputError: the directory does not exist, or no object of interest is named for it.
    """
    if objects is not None:
        if not Path(objects).is_dir():
            raise InputError(f"object meshes {objects}: no such directory")
        if not interest:
            raise InputError(
                f"object meshes {objects}: name the objects of interest among them (NAME[,NAME], file stems)"
            )
        return ObjectDatabase.from_directory(objects, interest, units=units)
    if units != "m":
        raise InputError(f"units '{units}' apply to a directory of meshes; the shipped database is in metres")
    return ObjectDatabase.default(interest or ("handlebottle",))


def detection_config(quick: bool = False, n_roll: int = 1) -> DetectionConfig:
    """The default configuration, or with ``quick`` small models that train in seconds (smoke tests)."""
    if not quick:
        return DetectionConfig(n_roll=n_roll)
    return DetectionConfig(perception=PerceptionConfig.tiny(), n_roll=n_roll, solver_time_s=10.0)


def database_and_config(
    objects: str | Path | None,
    interest: str | tuple[str, ...] | None,
    quick: bool,
    n_roll: int = 1,
    units: str = "m",
) -> tuple[ObjectDatabase, DetectionConfig]:
    """The object database (:func:`open_database`) and the detection configuration (:func:`detection_config`)."""
    return open_database(objects, interest, units), detection_config(quick, n_roll)

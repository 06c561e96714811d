"""Algorithm 1 on a whole table: observations from rendered (or real) clouds.

:class:`TableObservations` is the :class:`~planning.episode.episode.ObservationSource` of a
table episode:

* sense (lines 7–18): cluster the capture (table-plane removal + Euclidean clustering) and
  update the table occupancy grid (data association); for every undecided object j seen, turn
  the sensor to face its centroid (a separate capture, as the observation model was trained
  facing centroids), ρ ← distance, v^j ← nearest planning viewpoint, VP-Tree observation z^j
  and occlusion state ψ^j, and fold them into p^j. An object never measured before whose turn
  fails (or whose turned capture misses it) is measured from the capture it was seen in
  (``measure_unturned``), so that it enters pq.
* view radius: an object is viewed from ρ, or from farther when its observed extent does not fit
  the view at ρ (``perception.viewing``).
* explore (lines 23–27): move the sensor over an unexplored part of the table; stop when the
  table is explored (or the exploration budget is spent).
* conclude: after a decision of an object of interest, align its accumulated surfaces with the
  decided model by ICP (``perception.refine``); when the alignment converges, the final estimate
  is the decided class at the orientation bin of the refined pose (``ObjectEvaluation.estimate``).
* predicted occlusion (the ``occlusion`` planner, issue 16): ψ̂ of every planning viewpoint of an
  object from the perceived scene — its accumulated cloud, the other objects' clouds and the grid's
  occupied cells (``perception.occlusion_prediction``), never the true scene.
* value of the others (the ``joint`` planner, issue 16): for every planning viewpoint of the current
  object, the expected risk reduction of the other undecided objects its capture would frame
  (``planning.episode.joint_planning``), from the same perceived scene.

:func:`run_episode` builds the :class:`~planning.episode.episode.Episode` and runs it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from nvp.errors import InputError
from nvp.scene import Table
from nvp.sphere import great_circle_distances, nearest_direction
from perception.occlusion_prediction import OcclusionPredictionConfig, predict_in_grid
from perception.refine import ModelSurface, model_surface, refine_pose
from perception.segmentation import Cluster, TableOccupancyGrid, segment
from perception.viewing import bounding_radius, viewing_radius
from planning.episode.detection_stack import DetectionStack
from planning.episode.episode import Episode, EpisodeConfig, EpisodeLog, Reporter
from planning.episode.evaluation import ObjectEvaluation
from planning.episode.joint_planning import value_of_others
from planning.episode.occlusion_planning import joint_policy, occlusion_models, occlusion_policy
from planning.motion.rig import Rig
from planning.policies.base import Policy
from robot.arm_interface import Capture

EXPLORE_DIRECTIONS = np.array([[-0.5, 0.0, 0.866], [0.0, 0.0, 1.0], [-0.64, -0.35, 0.68], [-0.64, 0.35, 0.68]])
EXPLORE_DIRECTIONS.setflags(write=False)
GIVE_UP_RADIUS = 0.15  # m: an unreachable exploration target marks the table around it explored
PLANNERS = ("sequential", "occlusion", "joint")


class TableObservations:
    """Observations of the objects on a table, through segmentation, the grid and the VP-Tree.

    Args:
        rig: the sensor.
        stack: the detector and the observation model.
        table: the table (segmentation, occupancy grid).
        config: the episode's configuration.

    Attributes:
        grid: the table occupancy grid (objects' points, explored cells).
    """

    def __init__(self, rig: Rig, stack: DetectionStack, table: Table, config: EpisodeConfig) -> None:
        self.rig, self.stack, self.table, self.config = rig, stack, table, config
        self.grid = TableOccupancyGrid(table)
        self._surfaces: dict[str, ModelSurface] = {}
        self.prediction = OcclusionPredictionConfig()

    def centroid(self, oid: int) -> np.ndarray:
        return self.grid.object_centroid(oid)

    def view_radius(self, oid: int, rho: float) -> float:
        """The class is unknown: the viewing rule applied to the object's observed extent (the
        bounding sphere of its accumulated points about its centroid estimate), never below ρ."""
        extent = bounding_radius(self.grid.object_points(oid), self.grid.object_centroid(oid))
        return viewing_radius(extent, self.stack.config.perception.camera, base=rho)

    def eyes(self, oid: int) -> np.ndarray:
        """(X, 3) the sensor positions of object ``oid``'s planning viewpoints at its viewing radius."""
        return self.grid.object_centroid(oid) + self.view_radius(oid, self.config.rho) * self.stack.directions

    def predicted_occlusion(self, oid: int) -> np.ndarray:
        """(X,) ψ̂ of object ``oid`` from each planning viewpoint at its viewing radius, predicted
        from the perceived scene (``perception.occlusion_prediction``)."""
        camera, occlusion = self.stack.config.perception.camera, self.stack.detector.occlusion
        centroid = self.grid.object_centroid(oid)
        return predict_in_grid(self.grid, oid, centroid, self.eyes(oid), camera, occlusion, self.prediction)

    def value_of_others(self, episode: Episode, oid: int, viewpoints: np.ndarray) -> np.ndarray:
        """(K,) for each of the planning viewpoints ``viewpoints`` (K,) of object ``oid``, Σ (ΔR − g₀) of
        the other undecided objects its capture would frame (``planning.episode.joint_planning``)."""
        known = set(self.grid.object_ids())
        others = [(j, ev.belief) for j, ev in episode.tracks.items() if j != oid and ev.decided is None and j in known]
        stack = self.stack
        return value_of_others(
            self.grid,
            others,
            self.grid.object_centroid(oid),
            self.eyes(oid)[np.asarray(viewpoints, dtype=np.int64)],
            stack.directions,
            occlusion_models(stack),
            stack.problem.decision_cost,
            stack.config.perception.camera,
            stack.detector.occlusion,
            self.prediction,
            measurement_cost=float(stack.problem.g0),
        )

    def clusters(self, capture: Capture) -> list[tuple[int, Cluster]]:
        """Line 8: the capture's clusters with their object ids; the grid is updated (data
        association, cells seen) and the rig told what it perceives."""
        cam = self.stack.config.perception.camera
        found = [c for c in segment(capture.points_world, self.table) if c.size >= self.config.min_cluster_points]
        ids = self.grid.associate(found)
        self.grid.mark_seen(capture.camera_pose, cam.fov_x_deg, cam.fov_y_deg, self.config.camera_far)
        self.rig.perceive(self.grid)
        return [(i, c) for i, c in zip(ids, found) if i >= 0]

    def sense(self, episode: Episode) -> None:
        """Lines 7–18 for one capture; the object the sensor faces (i) is measured first."""
        facing = episode.current
        capture = self.rig.capture()
        by_id: dict[int, list[Cluster]] = {}
        for oid, c in self.clusters(capture):
            by_id.setdefault(oid, []).append(c)
        for oid in sorted(by_id, key=lambda k: (k != facing, k)):
            ev = episode.evaluation(oid)
            if ev.decided is not None:
                continue
            pts = np.concatenate([c.points_world for c in by_id[oid]])
            if oid == facing or not self.config.turn_to_objects:
                self.measure(episode, ev, pts, capture.camera_pose, "measure")
                continue
            turn = self.rig.look_at(self.grid.object_centroid(oid))
            episode.joint_path_length += turn.joint_path_length
            if turn.success:
                cap = self.rig.capture()
                sub = [c for i, c in self.clusters(cap) if i == oid]
                if sub:
                    self.measure(
                        episode, ev, np.concatenate([c.points_world for c in sub]), cap.camera_pose, "measure_turned"
                    )
                    continue
                episode.record("turned_unseen", object=oid)
            else:
                episode.record("turn_failed", object=oid, reason=turn.reason)
            if ev.measurements == 0:
                # Never measured, so not in pq: without this measurement (from the capture it was seen
                # in, as turn_to_objects=False measures) an object whose turn fails, or whose turned
                # capture misses it, was left undecided if no later capture framed it again.
                self.measure(episode, ev, pts, capture.camera_pose, "measure_unturned")

    def measure(
        self, episode: Episode, ev: ObjectEvaluation, points: np.ndarray, camera_pose: np.ndarray, kind: str
    ) -> None:
        """Lines 11–15: ρ, v^j, (z^j, ψ^j) from the object's points, and the Bayes update.

        Args:
            episode: the episode.
            ev: the object's evaluation.
            points: (N, 3) the object's points in the world frame.
            camera_pose: (4, 4) the pose they were captured from.
            kind: the step record's kind.
        """
        t0 = time.perf_counter()
        centroid = self.grid.object_centroid(ev.oid)
        offset = camera_pose[:3, 3] - centroid
        rho = float(np.linalg.norm(offset))
        direction = offset / rho
        v = nearest_direction(self.stack.directions, direction)
        obs = self.stack.detector.observe(points, camera_pose, centroid)
        informative = episode.update_belief(ev, v, self.stack.likelihood(direction, obs.z, obs.psi))
        episode.record(
            kind,
            object=ev.oid,
            rho=rho,
            viewpoint=v,
            z=obs.z,
            psi=int(obs.psi),
            model=obs.model,
            template_view=obs.template_view,
            score=round(float(obs.score), 5),
            points=int(obs.n_points),
            informative=bool(informative),
            belief=ev.belief.round(6).tolist(),
            measurements=ev.measurements,
            movement=round(ev.movement, 6),
            measure_s=round(time.perf_counter() - t0, 4),
        )

    def explore(self, episode: Episode) -> str | None:
        """Lines 23–27: moves over an unexplored part of the table (None), or why the episode stops."""
        cfg, grid = self.config, self.grid
        while cfg.explore and episode.explore_moves < cfg.max_explore_moves:
            target = grid.unexplored_target()
            if target is None:
                break
            episode.explore_moves += 1
            for d in EXPLORE_DIRECTIONS:
                move = self.rig.move_to_viewpoint(target, d / np.linalg.norm(d), cfg.explore_radius)
                episode.joint_path_length += move.joint_path_length
                if move.success:
                    episode.record("explore", target=target.round(4).tolist())
                    return None
            # Nothing reaches it: give the area up so the next target is elsewhere.
            near = np.linalg.norm(grid.cell_centers() - target[:2], axis=-1) < GIVE_UP_RADIUS
            grid.explored[near] = True
            episode.record("explore_unreachable", target=target.round(4).tolist())
        return "table explored" if grid.is_explored() else "exploration limit"

    def conclude(self, episode: Episode, ev: ObjectEvaluation) -> None:
        """ICP-refines the pose of an object decided to be of interest (never fatal)."""
        if ev.decided is None or not self.config.refine:
            return
        hyp = self.stack.hypotheses[ev.decided]
        if hyp.cls is None:
            return
        if hyp.cls not in self._surfaces:
            self._surfaces[hyp.cls] = model_surface(self.stack.db.mesh(hyp.cls))
        try:
            res = refine_pose(self.grid.object_points(ev.oid), self._surfaces[hyp.cls], hyp.rotation)
            ev.pose = res.pose
            if res.converged:
                ev.estimate = self.stack.hypotheses.nearest(hyp.cls, res.pose[:3, :3])
            ev.refine_info = {
                "fitness": res.fitness,
                "rmse": res.inlier_rmse,
                "converged": res.converged,
                "reason": getattr(res, "reason", ""),
            }
        except Exception as exc:  # refinement must never lose the episode
            ev.refine_info = {"converged": False, "reason": f"{type(exc).__name__}: {exc}"}


def run_episode(
    rig: Rig,
    stack: DetectionStack,
    table: Table,
    config: EpisodeConfig = EpisodeConfig(),
    rng: np.random.Generator | None = None,
    reporter: Reporter | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> EpisodeLog:
    """Runs Algorithm 1 until the table is explored and every object seen is decided.

    Args:
        rig: the sensor (``planning.motion.rig.FreeCameraRig`` or ``ArmRig``).
        stack: the trained detection models and the POMDP.
        table: the table (segmentation, occupancy grid).
        config: :class:`~planning.episode.episode.EpisodeConfig`.
        rng: randomness of the policies (the random walk).
        reporter: optional progress sink.
        on_step: called with every step record as it is made (progress bars).
    """
    t_start = time.perf_counter()
    rng = rng or np.random.default_rng(0)
    source = TableObservations(rig, stack, table, config)
    if config.planner not in PLANNERS:
        raise InputError(f"unknown planner '{config.planner}'; choose one of {', '.join(PLANNERS)}")
    occlusion = config.planner in ("occlusion", "joint")
    if occlusion and config.policy != "nvp":
        raise InputError(f"the {config.planner} planner adapts the nvp policy, not '{config.policy}' (--policy nvp)")
    factories: dict[str, Callable[[], Policy]] = {
        "sequential": lambda: stack.policy(config.policy),
        "occlusion": lambda: occlusion_policy(stack),
        "joint": lambda: joint_policy(stack),
    }
    episode = Episode(
        source,
        stack.problem,
        factories[config.planner],
        rng,
        great_circle_distances(stack.directions),
        rig=rig,
        directions=stack.directions,
        rho=config.rho,
        max_iterations=config.max_iterations,
        max_measurements=config.max_measurements,
        mask=np.ones(len(stack.directions), dtype=bool),
        hypotheses=stack.hypotheses,
        reporter=reporter,
        on_step=on_step,
        predict_occlusion=source.predicted_occlusion if occlusion else None,
        value_of_others=source.value_of_others if config.planner == "joint" else None,
        decide_in_passing=config.planner == "joint",
    )
    episode.run()
    return EpisodeLog(
        episode.steps,
        episode.tracks,
        source.grid,
        time.perf_counter() - t_start,
        episode.joint_path_length,
        episode.explore_moves,
        episode.stop_reason,
    )

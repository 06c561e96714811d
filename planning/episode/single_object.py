"""The paper's single-object protocol (simulation study, orientation study).

One object under test at a known position c (the paper assumes segmentation gives accurate
object positions). The sensor is brought to a start viewpoint x₁; then the
:class:`~planning.episode.episode.Episode` loop runs on that one object with
:class:`KnownObject` as its observation source: a rendered noisy cloud, segmented, the cluster
at c through the VP-Tree (z and ψ), the belief updated, the policy asked to move or decide.
Observations always come from rendered clouds through the real detector, never from the
observation model.

With ``occlusion=True`` (the occlusion-aware planner, issue 16) the source also keeps an occupancy
grid of every cluster its captures segment — the object under test and the occluders around it, as
perceived — and predicts from it the occlusion state ψ̂ of every planning viewpoint before each
step of the policy (``perception.occlusion_prediction``, as the table episode does). Without it
nothing of that is built and the protocol is the paper's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.errors import InputError
from nvp.scene import Table
from nvp.sphere import great_circle_distances
from perception.detector import Observation
from perception.occlusion import NONE
from perception.occlusion_prediction import OcclusionPredictionConfig, predict_in_grid
from perception.segmentation import Cluster, TableOccupancyGrid, segment
from perception.viewing import model_bounding_radius, viewing_radius
from planning.episode.detection_stack import DetectionStack
from planning.episode.episode import Episode, OcclusionPlanner
from planning.episode.evaluation import ObjectEvaluation
from planning.episode.recording import CaptureRecorder
from planning.model.hypotheses import best_decision
from planning.motion.rig import Rig
from planning.policies.base import Policy

ASSOCIATION_RADIUS = 0.08  # m: the cluster whose centroid is nearest c within this is the object
OBJECT = 0  # the id of the one object


@dataclass
class SingleObjectResult:
    """One run on one object.

    Attributes:
        decided: hypothesis index decided; measurements; movement (great-circle, unit sphere).
        path: viewpoints measured, in order; zs, psis: the observations.
        unreachable: viewpoints the rig could not reach (arm only).
        joint_path_length: Σ‖Δq‖ of the arm's motions (arm only), rad.
        beliefs: the belief after each measurement.
        forced: why the decision was not the policy's ("" when it was).
        wall_s: wall time of the run, s.
        points: (N, 3) every measured cloud (with ``keep_points``).
        steps: the step records (with a ``recorder``: what the viewer replays; else empty).
        plan_s, plan_cpu_s: wall and CPU seconds of every planning step (prediction + policy) of
            the occlusion-aware planner (empty without it).
    """

    decided: int
    measurements: int
    movement: float
    path: list[int] = field(default_factory=list)
    zs: list[int | None] = field(default_factory=list)
    psis: list[int] = field(default_factory=list)
    unreachable: list[int] = field(default_factory=list)
    joint_path_length: float = 0.0
    beliefs: list[np.ndarray] = field(default_factory=list)
    forced: str = ""
    wall_s: float = 0.0
    points: list[np.ndarray] = field(default_factory=list, repr=False)
    steps: list[dict[str, Any]] = field(default_factory=list, repr=False)
    plan_s: list[float] = field(default_factory=list)
    plan_cpu_s: list[float] = field(default_factory=list)


def nearest_cluster(clusters: list[Cluster], center: np.ndarray) -> int | None:
    """Index of the cluster whose centroid is nearest ``center`` in (x, y), within the association radius."""
    best, best_d = None, ASSOCIATION_RADIUS
    for i, c in enumerate(clusters):
        d = float(np.linalg.norm(c.centroid[:2] - center[:2]))
        if d < best_d:
            best, best_d = i, d
    return best


def object_cloud(points_world: np.ndarray, center: np.ndarray, table: Table) -> np.ndarray:
    """(N, 3) the segmented cluster whose centroid is nearest ``center`` in (x, y) (empty if none)."""
    clusters = segment(points_world, table)
    best = nearest_cluster(clusters, center)
    return np.zeros((0, 3)) if best is None else clusters[best].points_world


class KnownObject:
    """Observations of one object at a known centre c: the cluster at c through the VP-Tree.

    The viewpoint of a measurement is the one the sensor was sent to. The object is viewed from
    the preferred ρ, or from its own viewing radius when it is too large for the view at ρ
    (``perception.viewing`` on the known model's bounding sphere).

    Args:
        rig: the sensor.
        stack: the detector and the observation model.
        table: the table (segmentation).
        center: (3,) the object's centroid c.
        keep_points: keep every measured cloud (for ICP refinement afterwards).
        model: the name of the object's model in ``stack.db`` (None: unknown, viewed from ρ).
        perceive: keep an occupancy grid of every cluster the captures segment (needed by
            :meth:`predicted_occlusion`).
        rho: the preferred viewsphere radius, m (the prediction's viewpoints are at the viewing radius).

    Attributes:
        zs, psis: every observation (z, ψ), in order.
        points: the measured clouds (with ``keep_points``; empty ones are left out).
        grid: the perceived scene (with ``perceive``; else None).
        grid_id: the grid's id of the object under test (None until a capture segments it).
    """

    def __init__(
        self,
        rig: Rig,
        stack: DetectionStack,
        table: Table,
        center: np.ndarray,
        keep_points: bool = False,
        model: str | None = None,
        perceive: bool = False,
        rho: float = WORKING_RADIUS,
    ) -> None:
        self.rig, self.stack, self.table = rig, stack, table
        self.center = np.asarray(center, dtype=float)
        self.keep_points = keep_points
        self.extent = None if model is None else model_bounding_radius(stack.db, model)
        self.zs: list[int | None] = []
        self.psis: list[int] = []
        self.points: list[np.ndarray] = []
        self.grid = TableOccupancyGrid(table) if perceive else None
        self.grid_id: int | None = None
        self.rho = rho
        self.prediction = OcclusionPredictionConfig()

    def centroid(self, oid: int) -> np.ndarray:
        return self.center

    def view_radius(self, oid: int, rho: float) -> float:
        """The known model's viewing radius (never below ρ); ρ when the model is not given."""
        if self.extent is None:
            return rho
        return viewing_radius(self.extent, self.stack.config.perception.camera, base=rho)

    def sense(self, episode: Episode) -> None:
        ev = episode.evaluation(OBJECT)
        if ev.decided is not None or ev.target is None:
            return
        cap = self.rig.capture()
        if self.grid is None:
            pts = object_cloud(cap.points_world, self.center, self.table)
        else:
            pts = self.perceive(cap.points_world)
        offset = cap.camera_pose[:3, 3] - self.center
        direction = offset / np.linalg.norm(offset)
        obs = self.stack.detector.observe(pts, cap.camera_pose, self.center)
        viewpoint = ev.target
        informative = episode.update_belief(ev, viewpoint, self.stack.likelihood(direction, obs.z, obs.psi))
        if episode.log_steps:  # the viewer's replay keeps step records; the studies do not
            self._record_measure(episode, ev, viewpoint, obs, offset, len(pts), informative)
        self.zs.append(obs.z)
        self.psis.append(int(obs.psi))
        if self.keep_points and len(pts):
            self.points.append(pts)

    def perceive(self, points_world: np.ndarray) -> np.ndarray:
        """Segments a capture, adds every cluster to the grid (data association) and returns the
        object's cluster, (N, 3) (empty if none), as :func:`object_cloud` does."""
        assert self.grid is not None
        clusters = segment(points_world, self.table)
        ids = self.grid.associate(clusters)
        best = nearest_cluster(clusters, self.center)
        if best is None:
            return np.zeros((0, 3))
        if ids[best] >= 0:
            self.grid_id = ids[best]
        return clusters[best].points_world

    def predicted_occlusion(self, oid: int) -> np.ndarray:
        """(X,) ψ̂ of the object from each planning viewpoint at its viewing radius, predicted from the
        perceived scene (its accumulated cloud, the occluders' clouds and grid cells; the centre c is
        known); ψ∅ everywhere while no capture has segmented the object."""
        n = len(self.stack.directions)
        if self.grid is None or self.grid_id is None:
            return np.full(n, NONE, dtype=np.int64)
        eyes = self.center + self.view_radius(oid, self.rho) * self.stack.directions
        camera, occlusion = self.stack.config.perception.camera, self.stack.detector.occlusion
        return predict_in_grid(self.grid, self.grid_id, self.center, eyes, camera, occlusion, self.prediction)

    @staticmethod
    def _record_measure(
        episode: Episode,
        ev: ObjectEvaluation,
        viewpoint: int,
        obs: Observation,
        offset: np.ndarray,
        n_points: int,
        informative: bool,
    ) -> None:
        """The step record of a measurement (the fields of the table episode's)."""
        episode.record(
            "measure",
            object=OBJECT,
            rho=float(np.linalg.norm(offset)),
            viewpoint=int(viewpoint),
            z=obs.z,
            psi=int(obs.psi),
            points=int(n_points),
            informative=bool(informative),
            belief=ev.belief.round(6).tolist(),
            measurements=ev.measurements,
            movement=round(ev.movement, 6),
        )

    def explore(self, episode: Episode) -> str | None:
        return "object decided"

    def conclude(self, episode: Episode, evaluation: ObjectEvaluation) -> None:
        """The study refines poses itself (from ``points``)."""

    def approach(self, episode: Episode, ev: ObjectEvaluation, start: int, rho: float) -> bool:
        """Brings the sensor to the start viewpoint x₁ (not part of the costs), or to the nearest
        reachable one; False when none is reachable (each unreachable one is masked)."""
        dirs = self.stack.directions
        order = [int(start)] + [int(i) for i in np.argsort(great_circle_distances(dirs)[start])[1:]]
        view = self.view_radius(OBJECT, rho)
        floor = view if view > rho else None
        for cand in order:
            move = self.rig.move_to_viewpoint(self.center, dirs[cand], view, floor)
            episode.joint_path_length += move.joint_path_length
            if move.success:
                ev.target = cand
                episode.record("approach", object=OBJECT, viewpoint=int(cand), rho=move.radius)
                return True
            ev.mark_unreachable(cand)
            episode.record("unreachable", object=OBJECT, viewpoint=int(cand), reason=move.reason)
        return False


def run_single_object(
    rig: Rig,
    stack: DetectionStack,
    table: Table,
    center: np.ndarray,
    start: int,
    policy: Policy,
    rng: np.random.Generator,
    rho: float = WORKING_RADIUS,
    max_measurements: int = 15,
    keep_points: bool = False,
    model: str | None = None,
    recorder: CaptureRecorder | None = None,
    occlusion: bool = False,
) -> SingleObjectResult:
    """Runs one policy on one object from the start viewpoint ``start``.

    Args:
        rig: a camera rig (free camera or arm).
        stack: detector, observation model, POMDP.
        table: the table (segmentation).
        center: (3,) the object's centroid c.
        start: index of the start viewpoint in ``stack.directions``.
        policy: a fresh policy (reset here).
        rng: the policy's randomness.
        rho: viewsphere radius, m (a ``model`` too large for the view at ρ is viewed from its own
            viewing radius, ``perception.viewing``).
        max_measurements: decide (least expected cost) after this many measurements.
        keep_points: keep every measured cloud (for ICP refinement afterwards).
        model: the object's model name in ``stack.db`` (the protocol knows the object under test).
        recorder: keeps the captures and the step records for the viewer (``nvp view BENCH
            --episode KEY``): it wraps ``rig``, and the episode records its steps (the start
            viewpoint's approach, the measurements, the moves, the decision); nothing drawn
            from ``rng`` changes.
        occlusion: plan with the occlusion states predicted from the perceived scene (issue 16):
            ``policy`` must then take them (an :class:`~planning.episode.episode.OcclusionPlanner`,
            ``planning.episode.occlusion_planning.occlusion_policy``).

    Raises:
        InputError: ``occlusion`` with a policy that cannot plan with predicted occlusion states.
    """
    t0 = time.perf_counter()
    if recorder is not None:
        rig = recorder.wrap(rig)
    if occlusion and not isinstance(policy, OcclusionPlanner):
        raise InputError(f"occlusion-aware planning needs a policy that takes predicted occlusions, not {policy.name}")
    source = KnownObject(rig, stack, table, center, keep_points, model, perceive=occlusion, rho=rho)
    episode = Episode(
        source,
        stack.problem,
        lambda: policy,
        rng,
        great_circle_distances(stack.directions),
        rig=rig,
        directions=stack.directions,
        rho=rho,
        max_iterations=max_measurements + 1,
        max_measurements=max_measurements,
        mask=np.ones(len(stack.directions), dtype=bool),
        hypotheses=stack.hypotheses if recorder is not None else None,
        log_steps=recorder is not None,
        on_step=recorder.on_step if recorder is not None else None,
        predict_occlusion=source.predicted_occlusion if occlusion else None,
    )
    ev = episode.assign(OBJECT)
    if source.approach(episode, ev, start, rho):
        episode.run()
    else:
        episode.decide(ev, best_decision(ev.belief, stack.problem.decision_cost)[0], "no reachable viewpoint")
    return SingleObjectResult(
        decided=-1 if ev.decided is None else ev.decided,
        measurements=ev.measurements,
        movement=ev.movement,
        path=ev.path,
        zs=source.zs,
        psis=source.psis,
        unreachable=ev.unreachable,
        joint_path_length=episode.joint_path_length,
        beliefs=ev.beliefs,
        forced=ev.forced,
        wall_s=time.perf_counter() - t0,
        points=source.points,
        steps=episode.steps,
        plan_s=episode.plan_s,
        plan_cpu_s=episode.plan_cpu_s,
    )

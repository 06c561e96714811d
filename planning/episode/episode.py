"""Algorithm 1 of the paper: view planning for active object detection on a whole table.

Loop (one iteration per capture):

1. Obtain a point cloud from the current sensor pose; cluster it (table-plane removal +
   Euclidean clustering) and update the table occupancy grid (data association).
2. For every undecided object j seen: turn the sensor to face its centroid (a separate
   capture, as the observation model was trained facing centroids), ρ ← distance,
   v^j ← nearest planning viewpoint, VP-Tree observation z^j and occlusion state ψ^j,
   Bayes update p^j ← T(p^j, v^j, z^j, ψ^j); insert j into the priority queue by
   P(j ∈ I) = 1 − p^j(c∅).
3. If no object is being worked on, pop the most promising one; with an empty queue, move
   to an unexplored part of the table, or stop when the table is explored.
4. x_{t+1} ← μ̂(v^i, p^i): decide (then the next object, without a new capture), or move
   the sensor there (an unreachable viewpoint is masked for this object and the policy asked
   again).

After a decision of an object of interest, its accumulated surfaces are aligned with the
decided model by ICP (``perception.refine``). Costs per object follow the paper: g₀ per
measurement incorporated into its belief, the great-circle length of the policy's moves for
it, and λ·J_D of its decision against the truth when the truth is known.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.scene import Table
from nvp.sphere import great_circle_distances, nearest_direction
from perception.refine import model_surface, refine_pose
from perception.segmentation import TableOccupancyGrid, segment
from planning.episode.detection_stack import DetectionStack
from planning.model.belief import update_checked
from planning.model.hypotheses import best_decision

EXPLORE_DIRECTIONS = np.array([[-0.5, 0.0, 0.866], [0.0, 0.0, 1.0], [-0.64, -0.35, 0.68], [-0.64, 0.35, 0.68]])


@dataclass(frozen=True)
class EpisodeConfig:
    """Configuration of an episode.

    Attributes:
        policy: view-selection policy: static, random, gmi or nvp.
        rho: preferred viewsphere radius, m (the arm adapts it when needed).
        turn_to_objects: physically turn to every visible undecided object before measuring it
            (the paper); False measures it from the current pose in a virtual frame facing it.
        max_iterations: captures per episode (a safety bound).
        max_measurements: measurements of one object before its decision is forced.
        explore: move to unexplored parts of the table when the queue is empty.
        max_explore_moves: exploration attempts per episode.
        explore_radius: radius of an exploration view, m.
        refine: ICP-refine the pose of objects decided to be of interest.
        min_cluster_points: clusters with fewer points are not measured.
        camera_far: depth used to mark table cells as seen, m.
    """

    policy: str = "nvp"
    rho: float = WORKING_RADIUS
    turn_to_objects: bool = True
    max_iterations: int = 120
    max_measurements: int = 12
    explore: bool = True
    max_explore_moves: int = 8
    explore_radius: float = 0.6
    refine: bool = True
    min_cluster_points: int = 40
    camera_far: float = 1.6


@dataclass
class Track:
    """What the episode knows about one object."""

    oid: int
    belief: np.ndarray
    mask: np.ndarray
    visited: list[int] = field(default_factory=list)
    viewpoint: int | None = None
    measurements: int = 0
    movement: float = 0.0
    decided: int | None = None
    beliefs: list[list[float]] = field(default_factory=list)
    path: list[int] = field(default_factory=list)
    unreachable: list[int] = field(default_factory=list)
    pose: np.ndarray | None = None
    refine_info: dict = field(default_factory=dict)
    policy: Any = None


class Reporter:
    """Receives progress: status updates, decisions and marker states (the ROS node publishes them)."""

    def status(self, info: dict) -> None: ...

    def decision(self, info: dict) -> None: ...

    def markers(self, objects: list[dict]) -> None: ...


@dataclass
class EpisodeLog:
    """Raw output of :func:`run_episode` (``planning.episode.report`` turns it into JSON)."""

    steps: list[dict]
    tracks: dict[int, Track]
    grid: TableOccupancyGrid
    wall_s: float
    joint_path_length: float
    explore_moves: int
    stop_reason: str


def _step_record(t: int, kind: str, rig, **kw) -> dict:
    rec = {"t": t, "kind": kind, "camera_pose": rig.camera_pose.round(6).tolist()}
    q = getattr(getattr(rig, "arm", None), "configuration", None)
    if q is not None:
        rec["q"] = np.round(q(), 6).tolist()
    rec.update(kw)
    return rec


def run_episode(
    rig,
    stack: DetectionStack,
    table: Table,
    config: EpisodeConfig = EpisodeConfig(),
    rng: np.random.Generator | None = None,
    reporter: Reporter | None = None,
    on_step: Callable[[dict], None] | None = None,
) -> EpisodeLog:
    """Runs Algorithm 1 until the table is explored and every object seen is decided.

    Args:
        rig: a camera rig (``planning.motion.rig.FreeCameraRig`` or ``ArmRig``).
        stack: the trained detection models and the POMDP.
        table: the table (segmentation, occupancy grid).
        config: :class:`EpisodeConfig`.
        rng: randomness of the policies (the random walk).
        reporter: optional progress sink.
        on_step: called with every step record as it is made (progress bars).
    """
    t_start = time.perf_counter()
    rng = rng or np.random.default_rng(0)
    reporter = reporter or Reporter()
    dirs = stack.directions
    gcd = great_circle_distances(dirs)
    n_x = len(dirs)
    grid = TableOccupancyGrid(table)
    tracks: dict[int, Track] = {}
    queue: list[tuple[float, int, int]] = []
    queued: set[int] = set()
    steps: list[dict] = []
    surfaces: dict[str, Any] = {}
    state = {"joint": 0.0, "explore": 0, "t": 0}
    cam = stack.config.perception.camera

    def emit(rec: dict) -> None:
        steps.append(rec)
        if on_step is not None:
            on_step(rec)

    def markers(current: int | None) -> None:
        out = []
        for tr in tracks.values():
            state_name = (
                "evaluating"
                if tr.oid == current
                else (
                    "undecided"
                    if tr.decided is None
                    else ("interest" if not stack.hypotheses[tr.decided].is_null else "not_interest")
                )
            )
            label = f"object {tr.oid}: " + ("?" if tr.decided is None else stack.hypotheses[tr.decided].label)
            out.append(
                {
                    "id": tr.oid,
                    "centroid": grid.object_centroid(tr.oid).tolist(),
                    "state": state_name,
                    "label": label,
                    "pose": None if tr.pose is None else tr.pose.tolist(),
                }
            )
        reporter.markers(out)

    def track(oid: int) -> Track:
        if oid not in tracks:
            tracks[oid] = Track(oid, stack.problem.prior.copy(), np.ones(n_x, dtype=bool))
        return tracks[oid]

    def clusters_of(capture) -> list[tuple[int, Any]]:
        clusters = [c for c in segment(capture.points_world, table) if c.size >= config.min_cluster_points]
        ids = grid.associate(clusters)
        grid.mark_seen(capture.camera_pose, cam.fov_x_deg, cam.fov_y_deg, config.camera_far)
        rig.perceive(grid)
        return [(i, c) for i, c in zip(ids, clusters) if i >= 0]

    def measure(tr: Track, points: np.ndarray, camera_pose: np.ndarray, kind: str) -> None:
        t0 = time.perf_counter()
        centroid = grid.object_centroid(tr.oid)
        offset = camera_pose[:3, 3] - centroid
        rho = float(np.linalg.norm(offset))
        direction = offset / rho
        v = nearest_direction(dirs, direction)
        obs = stack.detector.observe(points, camera_pose, centroid)
        lik = stack.likelihood(direction, obs.z, obs.psi)
        tr.belief, informative = update_checked(tr.belief, lik)
        tr.viewpoint = v
        tr.measurements += 1
        if v not in tr.visited:
            tr.visited.append(v)
        tr.path.append(v)
        tr.beliefs.append(tr.belief.round(6).tolist())
        emit(
            _step_record(
                state["t"],
                kind,
                rig,
                object=tr.oid,
                rho=rho,
                viewpoint=v,
                z=obs.z,
                psi=int(obs.psi),
                model=obs.model,
                template_view=obs.template_view,
                score=round(float(obs.score), 5),
                points=int(obs.n_points),
                informative=bool(informative),
                belief=tr.belief.round(6).tolist(),
                measurements=tr.measurements,
                movement=round(tr.movement, 6),
                measure_s=round(time.perf_counter() - t0, 4),
            )
        )
        if tr.oid not in queued and tr.decided is None:
            queued.add(tr.oid)
            heapq.heappush(queue, (-(1.0 - tr.belief[stack.hypotheses.null_index]), tr.oid, tr.oid))

    def process(capture, facing: int | None) -> None:
        """Step 2 of the loop for one capture; ``facing`` is the object the sensor faces."""
        seen = clusters_of(capture)
        by_id: dict[int, list] = {}
        for oid, c in seen:
            by_id.setdefault(oid, []).append(c)
        for oid in sorted(by_id, key=lambda k: (k != facing, k)):
            tr = track(oid)
            if tr.decided is not None:
                continue
            pts = np.concatenate([c.points_world for c in by_id[oid]])
            if oid == facing or not config.turn_to_objects:
                measure(tr, pts, capture.camera_pose, "measure")
                continue
            turn = rig.look_at(grid.object_centroid(oid))
            state["joint"] += turn.joint_path_length
            if not turn.success:
                emit(_step_record(state["t"], "turn_failed", rig, object=oid, reason=turn.reason))
                continue
            cap = rig.capture()
            sub = [c for i, c in clusters_of(cap) if i == oid]
            if sub:
                measure(tr, np.concatenate([c.points_world for c in sub]), cap.camera_pose, "measure_turned")

    def decide(tr: Track, index: int, forced: str = "") -> None:
        tr.decided = int(index)
        hyp = stack.hypotheses[tr.decided]
        if config.refine and not hyp.is_null:
            if hyp.cls not in surfaces:
                surfaces[hyp.cls] = model_surface(stack.db.mesh(hyp.cls))
            try:
                res = refine_pose(grid.object_points(tr.oid), surfaces[hyp.cls], hyp.rotation)
                tr.pose = res.pose
                tr.refine_info = {
                    "fitness": res.fitness,
                    "rmse": res.inlier_rmse,
                    "converged": res.converged,
                    "reason": getattr(res, "reason", ""),
                }
            except Exception as exc:  # refinement must never lose the episode
                tr.refine_info = {"converged": False, "reason": f"{type(exc).__name__}: {exc}"}
        info = {
            "object": tr.oid,
            "decision": hyp.label,
            "interest": not hyp.is_null,
            "forced": forced,
            "measurements": tr.measurements,
            "movement": tr.movement,
            "centroid": grid.object_centroid(tr.oid).tolist(),
            "pose": None if tr.pose is None else tr.pose.tolist(),
        }
        emit(_step_record(state["t"], "decide", rig, **info))
        reporter.decision(info)

    def next_object() -> int | None:
        while queue:
            _, _, oid = heapq.heappop(queue)
            if tracks[oid].decided is None:
                return oid
        return None

    def explore() -> bool:
        """Moves the sensor over an unexplored part of the table; False when there is none."""
        while config.explore and state["explore"] < config.max_explore_moves:
            target = grid.unexplored_target()
            if target is None:
                return False
            state["explore"] += 1
            for d in EXPLORE_DIRECTIONS:
                move = rig.move_to_viewpoint(target, d / np.linalg.norm(d), config.explore_radius)
                state["joint"] += move.joint_path_length
                if move.success:
                    emit(_step_record(state["t"], "explore", rig, target=target.round(4).tolist()))
                    return True
            # Nothing reaches it: give the area up so the next target is elsewhere.
            centers = grid.cell_centers()
            grid.explored[np.linalg.norm(centers - target[:2], axis=-1) < 0.15] = True
            emit(_step_record(state["t"], "explore_unreachable", rig, target=target.round(4).tolist()))
        return False

    current: int | None = None
    stop = "iteration limit"
    capture = rig.capture()
    for it in range(config.max_iterations):
        state["t"] = it
        process(capture, current)
        moved = False
        while not moved:
            if current is None:
                current = next_object()
                if current is not None:
                    tracks[current].policy = stack.policy(config.policy)
                    tracks[current].policy.reset(rng)
            if current is None:
                if explore():
                    moved = True
                    break
                stop = "table explored" if grid.is_explored() else "exploration limit"
                break
            tr = tracks[current]
            reporter.status(
                {
                    "object": current,
                    "belief": tr.belief.tolist(),
                    "labels": stack.hypotheses.labels,
                    "viewpoint": tr.viewpoint,
                    "measurements": tr.measurements,
                }
            )
            markers(current)
            if tr.viewpoint is None:  # never measured (e.g. lost from view): decide from the prior
                decide(tr, best_decision(tr.belief, stack.problem.decision_cost)[0], "no measurement")
                current = None
                continue
            if tr.measurements >= config.max_measurements:
                decide(tr, best_decision(tr.belief, stack.problem.decision_cost)[0], "measurement limit")
                current = None
                continue
            action = tr.policy.act(tr.viewpoint, tr.belief, set(tr.visited), tr.mask)
            if action.kind == "decide":
                decide(tr, action.index)
                current = None
                continue
            centroid = grid.object_centroid(current)
            t_move = time.perf_counter()
            move = rig.move_to_viewpoint(centroid, dirs[action.index], config.rho)
            move_s = round(time.perf_counter() - t_move, 4)
            state["joint"] += move.joint_path_length
            if not move.success:
                tr.mask[action.index] = False
                tr.unreachable.append(int(action.index))
                emit(
                    _step_record(
                        it,
                        "unreachable",
                        rig,
                        object=current,
                        viewpoint=int(action.index),
                        reason=move.reason,
                        move_s=move_s,
                    )
                )
                continue
            tr.movement += float(gcd[tr.viewpoint, action.index])
            emit(
                _step_record(
                    it,
                    "move",
                    rig,
                    object=current,
                    action=f"move to viewpoint {action.index}",
                    viewpoint=int(action.index),
                    rho=move.radius,
                    joint_path_length=move.joint_path_length,
                    radii_tried=list(move.radii_tried),
                    movement=round(tr.movement, 6),
                    move_s=move_s,
                )
            )
            moved = True
        if not moved:
            break
        capture = rig.capture()
    # Objects still undecided at the end (iteration limit) get the least-cost decision.
    for tr in tracks.values():
        if tr.decided is None and tr.measurements > 0:
            decide(tr, best_decision(tr.belief, stack.problem.decision_cost)[0], "episode end")
    markers(None)
    return EpisodeLog(steps, tracks, grid, time.perf_counter() - t_start, state["joint"], state["explore"], stop)

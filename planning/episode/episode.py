"""Algorithm 1 of the paper: view planning for active object detection, as one loop.

Loop (one iteration t per capture), with :class:`Episode`'s methods named after its steps:

1. :meth:`~Episode.sense` (lines 7–18): obtain observations from the current sensor pose; for
   every undecided object j seen, measure it — v^j and (z^j, ψ^j) — and
   :meth:`~Episode.update_belief`: p^j ← T(p^j, v^j, z^j, ψ^j), and insert j into the priority
   queue by P(j ∈ I) = 1 − p^j(c∅).
2. :meth:`~Episode.select_object` (lines 19–21): with no current object i, pop the most
   promising one; with an empty queue, :meth:`~Episode.explore` an unexplored part of the
   scene, or stop when it is explored (lines 23–27).
3. :meth:`~Episode.act` (lines 29–32): x_{t+1} ← μ̂(v^i, p^i); :meth:`~Episode.decide` (then
   the next object, without a new capture) or :meth:`~Episode.move` the sensor there (an
   unreachable viewpoint is masked for this object and the policy asked again; so is, for a policy
   that does not plan with occlusion states, a viewpoint whose capture did not measure it). A move is made at
   the object's viewing radius: the preferred ρ, or more for an object too large for the view at
   ρ (``perception.viewing``; the arm then adapts the radius only outwards from there).

Where observations come from is an :class:`ObservationSource`: rendered clouds through
segmentation, the occupancy grid and the VP-Tree on a whole table
(``planning.episode.table``), the cluster at a known centre (the single-object protocol,
``planning.episode.single_object``), or z ~ h (``planning.episode.simulate``, model-sampled).
How the camera moves is a :class:`~planning.motion.rig.Rig` (a free camera or an arm), or
nothing at all in the model-sampled mode (the sensor is wherever the policy says).

Costs per object follow the paper: g₀ per measurement incorporated into its belief, the
length of the policy's moves for it (``movement``: great-circle on the unit sphere), and λ·J_D
of its decision against the truth when the truth is known.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from nvp.defaults import WORKING_RADIUS
from perception.occlusion import FULL
from perception.segmentation import TableOccupancyGrid
from planning.episode.evaluation import ObjectEvaluation
from planning.model.hypotheses import HypothesisSet, best_decision
from planning.model.pomdp import ActiveDetectionPomdp
from planning.motion.rig import Rig
from planning.policies.base import Action, Policy

NULL = -1  # H(c∅) is the last hypothesis of every hypothesis set


@dataclass(frozen=True)
class EpisodeConfig:
    """Configuration of a table episode.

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
        planner: ``sequential`` (the paper's: each object's policy plans with ψ = ψ∅),
            ``occlusion`` (the occlusion state of every viewpoint predicted from the perceived
            scene before each step, and planned with: ``planning.policies.occlusion_aware``;
            needs the nvp policy) or ``joint`` (the occlusion planner's moves scored with the
            expected risk reduction, less the measurement each is charged, of the other undecided
            objects each view would show: ``planning.policies.joint``; and every other object
            measured decided as soon as its own policy would stop: :meth:`Episode.decide_in_passing`;
            needs the nvp policy).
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
    planner: str = "sequential"


@runtime_checkable
class OcclusionPlanner(Protocol):
    """A policy that plans with the predicted occlusion state of every viewpoint (issue 16)."""

    def set_occlusion(self, psi: np.ndarray | None) -> None: ...


@runtime_checkable
class JointPlanner(Protocol):
    """A policy whose moves also count the other undecided objects each viewpoint would show (issue 16)."""

    others: np.ndarray | None
    last_own: Action | None

    def set_others(self, value_at: Callable[[np.ndarray], np.ndarray] | None) -> None: ...


class Reporter(Protocol):
    """Receives progress: status updates, decisions and marker states (the ROS node publishes them)."""

    def status(self, info: dict[str, Any]) -> None: ...

    def decision(self, info: dict[str, Any]) -> None: ...

    def markers(self, objects: list[dict[str, Any]]) -> None: ...


@dataclass
class EpisodeLog:
    """Raw output of a table episode (``planning.episode.report`` turns it into JSON)."""

    steps: list[dict[str, Any]]
    tracks: dict[int, ObjectEvaluation]
    grid: TableOccupancyGrid
    wall_s: float
    joint_path_length: float
    explore_moves: int
    stop_reason: str


class ObservationSource(Protocol):
    """Where an episode's observations come from, and what it knows of where its objects are."""

    def sense(self, episode: Episode) -> None:
        """Lines 7–18: observes from the current sensor pose and folds every measurement of an
        undecided object into its belief with :meth:`Episode.update_belief`."""
        ...

    def centroid(self, oid: int) -> np.ndarray:
        """(3,) the centre of object ``oid``'s viewsphere."""
        ...

    def view_radius(self, oid: int, rho: float) -> float:
        """The radius to view object ``oid`` from, m: the viewing rule (``perception.viewing``)
        applied to what is known of the object, never below the preferred ``rho``."""
        ...

    def explore(self, episode: Episode) -> str | None:
        """Lines 23–27: moves the sensor over an unexplored part of the scene; returns None after
        a move, or why the episode stops (nothing left to explore)."""
        ...

    def conclude(self, episode: Episode, evaluation: ObjectEvaluation) -> None:
        """Adds what the source knows to a decision just made (e.g. an ICP-refined pose)."""
        ...


class Episode:
    """Algorithm 1; its state is its fields.

    Args:
        source: where observations come from.
        problem: the POMDP (p₀ and λ·J_D are read from it).
        make_policy: a fresh policy μ̂ for each object assigned.
        rng: the policies' randomness (``reset`` with it when an object is assigned).
        movement: (X, X) the distance charged for a move between two viewpoints.
        rig: how the sensor moves (None: the model-sampled mode, the sensor is wherever the
            policy says and moves always succeed).
        directions: (X, 3) planning viewpoint directions (needed with a rig).
        rho: preferred viewsphere radius of the rig's moves, m (an object the source says needs
            more is viewed from its own radius, ``ObservationSource.view_radius``).
        max_iterations: captures per episode (a safety bound).
        max_measurements: measurements of one object before its decision is forced.
        mask: (X,) bool viewpoints offered to the policies at the start of every object
            (None: all, and the policy is given None).
        hypotheses: the hypothesis set, for decisions' labels and the reporter.
        reporter: optional progress sink.
        log_steps: keep a record of every step (needs a rig: its pose goes into each record).
        on_step: called with every step record as it is made (progress bars).
        predict_occlusion: object id ↦ (X,) predicted occlusion state ψ̂ of every viewpoint, given
            before each step to a policy that plans with it (:class:`OcclusionPlanner`), with ψ = full
            where a capture from there did not measure the object (``unseen``); None: no prediction
            (the paper's ψ = ψ∅).
        value_of_others: (episode, object id i, (K,) viewpoints) ↦ (K,) the value of each of those
            viewpoints of i for the other undecided objects it would show, handed with ψ̂ to a
            policy that counts it (:class:`JointPlanner`); None: nothing counted.
        decide_in_passing: after every capture, ask the solved policy of each other undecided object
            the capture measured whether it would stop at its belief now, and decide it then if so
            (:meth:`Episode.decide_in_passing`; the ``joint`` planner) instead of when its turn
            comes, so that it is not measured again while the camera serves other objects.

    Attributes:
        tracks: every object seen, by id.
        queue: the priority queue pq of (−P(j ∈ I), j, j).
        queued: objects ever inserted into pq (each is inserted once).
        current: i, the object being evaluated (None: unassigned).
        t: the iteration.
        steps: the step records.
        joint_path_length: Σ‖Δq‖ of every rig motion, rad.
        explore_moves: exploration moves tried.
        stop_reason: why the loop ended.
        plan_s, plan_cpu_s: wall and CPU seconds of every occlusion prediction + policy step (with
            ``predict_occlusion``; the step records carry them too).
        unseen: per object, the viewpoints the sensor reached for it whose capture did not measure
            it (with ``predict_occlusion``: their ψ is taken as full, whatever the prediction says;
            other policies are no longer offered them, :meth:`note_unseen`).
        passing_policy: the policy asked whether an object measured in passing would stop
            (``decide_in_passing``; None without).
    """

    def __init__(
        self,
        source: ObservationSource,
        problem: ActiveDetectionPomdp,
        make_policy: Callable[[], Policy],
        rng: np.random.Generator,
        movement: np.ndarray,
        rig: Rig | None = None,
        directions: np.ndarray | None = None,
        rho: float = WORKING_RADIUS,
        max_iterations: int = 120,
        max_measurements: int = 12,
        mask: np.ndarray | None = None,
        hypotheses: HypothesisSet | None = None,
        reporter: Reporter | None = None,
        log_steps: bool = True,
        on_step: Callable[[dict[str, Any]], None] | None = None,
        predict_occlusion: Callable[[int], np.ndarray] | None = None,
        value_of_others: Callable[[Episode, int, np.ndarray], np.ndarray] | None = None,
        decide_in_passing: bool = False,
    ) -> None:
        self.source, self.problem, self.make_policy, self.rng = source, problem, make_policy, rng
        self.movement, self.rig, self.directions, self.rho = movement, rig, directions, rho
        self.max_iterations, self.max_measurements = max_iterations, max_measurements
        self.mask, self.hypotheses, self.reporter = mask, hypotheses, reporter
        self.log_steps = log_steps and rig is not None
        self.on_step = on_step
        self.tracks: dict[int, ObjectEvaluation] = {}
        self.queue: list[tuple[float, int, int]] = []
        self.queued: set[int] = set()
        self.current: int | None = None
        self.t = 0
        self.steps: list[dict[str, Any]] = []
        self.joint_path_length = 0.0
        self.explore_moves = 0
        self.stop_reason = "iteration limit"
        self.predict_occlusion = predict_occlusion
        self.value_of_others = value_of_others
        self.passing_policy: Policy | None = make_policy() if decide_in_passing else None
        if self.passing_policy is not None:
            self.passing_policy.reset(np.random.default_rng(0))  # its own: the episode's rng stays the policies'
        self.plan_s: list[float] = []
        self.plan_cpu_s: list[float] = []
        self._plan_info: dict[str, Any] = {}
        self.unseen: dict[int, set[int]] = {}
        self._sent: tuple[int, int, int] | None = None

    # ------------------------------------------------------------------------------ the loop

    def run(self) -> None:
        """Iterates until every object is decided and the scene explored (or the iteration limit);
        objects still undecided at the end get the decision of least expected cost."""
        for t in range(self.max_iterations):
            self.t = t
            self.sense()
            if not self.act():
                break
        self._plan_info = {}  # the decisions forced at the end were planned by no policy step
        for ev in self.tracks.values():
            if ev.decided is None and ev.measurements > 0:
                self.decide(ev, best_decision(ev.belief, self.problem.decision_cost)[0], "episode end")
        self.report_markers(None)

    def sense(self) -> None:
        """Lines 7–18: the observation source measures every undecided object it sees (then, with
        ``decide_in_passing``, the others measured are decided if their policies would stop)."""
        if self.passing_policy is None:
            self.source.sense(self)
            return
        before = {oid: (ev.measurements, ev.belief.copy()) for oid, ev in self.tracks.items()}
        self.source.sense(self)
        for oid, ev in list(self.tracks.items()):
            if oid == self.current or ev.decided is not None:
                continue
            n, belief = before.get(oid, (0, self.problem.prior))
            # only on evidence: a measurement that left the belief as it was (nothing measurable in
            # view, no observation) gives no reason to stop, so the object waits for its turn
            if ev.measurements > n and not np.allclose(ev.belief, belief, rtol=0.0, atol=1e-12):
                self.decide_in_passing(ev)

    def decide_in_passing(self, ev: ObjectEvaluation) -> bool:
        """Decides an object that is not the current one when its own policy would stop now.

        Algorithm 1 measures every undecided object in view at every capture, and decides an object
        only when its turn comes; by then a clutter object has been measured several times while the
        camera served others, each measurement charged to it (g₀) though its policy would have stopped
        after the first. Here the solved policy μ(v^j, p^j) is asked right after a measurement of j
        that changed p^j (:meth:`sense`; one that left it as it was, e.g. ψ = full, asks nothing) — the
        step j would take if it were the current object now, without a prediction of its occlusions
        (that would cost a prediction per object measured; it mostly lowers the moves' values, so
        the solved policy tends to stop later, not sooner) — and a decision (or the measurement
        limit) is taken at once.

        Returns:
            True when ``ev`` was decided.
        """
        assert self.passing_policy is not None and ev.viewpoint is not None  # called after a measurement of ev
        action, forced = ev.next_action(self.problem.decision_cost, self.max_measurements, self.passing_policy)
        if action.kind != "decide":
            return False
        self._plan_info = {"in_passing": True, "serving": self.current}
        self.decide(ev, action.index, forced)
        self._plan_info = {}
        return True

    def evaluation(self, oid: int) -> ObjectEvaluation:
        """The evaluation of object ``oid`` (a new one, at the prior p₀, when first seen)."""
        if oid not in self.tracks:
            mask = None if self.mask is None else self.mask.copy()
            self.tracks[oid] = ObjectEvaluation(oid, self.problem.prior.copy(), mask)
        return self.tracks[oid]

    def update_belief(self, ev: ObjectEvaluation, viewpoint: int, likelihood: np.ndarray) -> bool:
        """Lines 15–18: p^j ← T(p^j, v^j, z^j, ψ^j); j enters pq by 1 − p^j(c∅) if it never did.

        Args:
            ev: the object's evaluation.
            viewpoint: v^j.
            likelihood: (M,) h_z(v^j, c, r, ψ^j) of the observation.

        Returns:
            False when the observation carried no usable evidence.
        """
        informative = ev.incorporate(viewpoint, likelihood)
        if ev.oid not in self.queued and ev.decided is None:
            self.queued.add(ev.oid)
            heapq.heappush(self.queue, (-(1.0 - ev.belief[NULL]), ev.oid, ev.oid))
        return informative

    def assign(self, oid: int) -> ObjectEvaluation:
        """i ← ``oid`` with a fresh policy (reset with the episode's rng).

        The single-object protocols assign their object before the first capture; the table
        episode assigns what :meth:`select_object` pops.
        """
        ev = self.evaluation(oid)
        self.queued.add(oid)
        self.current = oid
        ev.policy = self.make_policy()
        ev.policy.reset(self.rng)
        return ev

    def select_object(self) -> ObjectEvaluation | None:
        """Lines 20–21: i ← pq.pop() (skipping objects decided meanwhile); None when pq is empty."""
        while self.queue:
            _, _, oid = heapq.heappop(self.queue)
            if self.tracks[oid].decided is None:
                return self.assign(oid)
        return None

    def explore(self) -> bool:
        """Lines 23–27: move to an unexplored area (True), or stop: the scene is explored (False)."""
        reason = self.source.explore(self)
        if reason is None:
            return True
        self.stop_reason = reason
        return False

    def act(self) -> bool:
        """Lines 19–32 for one iteration; True when the sensor moved (a new capture is due)."""
        while True:
            if self.current is None and self.select_object() is None:
                return self.explore()
            assert self.current is not None
            ev = self.tracks[self.current]
            self.report_status(ev)
            self.note_unseen(ev)
            t_plan, cpu_plan = time.perf_counter(), time.process_time()
            psi = self.predicted_occlusion(ev)
            action, forced = ev.next_action(self.problem.decision_cost, self.max_measurements)
            if psi is not None:
                self.plan_s.append(time.perf_counter() - t_plan)
                self.plan_cpu_s.append(time.process_time() - cpu_plan)
                self._plan_info = {
                    "predicted_psi": int(psi[action.index]) if action.kind == "move" else None,
                    "plan_s": round(self.plan_s[-1], 4),
                    "plan_cpu_s": round(self.plan_cpu_s[-1], 4),
                }
                serving = ev.policy if isinstance(ev.policy, JointPlanner) else None
                if serving is not None and serving.others is not None and serving.last_own is not None:
                    if action.kind == "move":  # the move i's own policy chose, and the view's worth to the others
                        self._plan_info["own_move"] = serving.last_own.index
                        self._plan_info["others_value"] = round(float(serving.others[action.index]), 4)
            if action.kind == "decide":
                self.decide(ev, action.index, forced)
                continue
            if self.move(ev, action.index):
                return True

    def note_unseen(self, ev: ObjectEvaluation) -> None:
        """If the sensor went to a viewpoint for object i and the capture there did not measure i,
        the viewpoint joins ``unseen[i]``: the occlusion planners take it as ψ = full; any other
        policy is no longer offered it (an ``unseen`` step; needs a mask), since with p^i and v^i
        unchanged it would choose the same move again, until the iteration limit."""
        sent, self._sent = self._sent, None
        if sent is None or sent[0] != ev.oid or sent[2] != ev.measurements:
            return
        if self.predict_occlusion is not None and isinstance(ev.policy, OcclusionPlanner):
            self.unseen.setdefault(ev.oid, set()).add(sent[1])
        elif ev.mask is not None:
            self.unseen.setdefault(ev.oid, set()).add(sent[1])
            ev.mask[sent[1]] = False
            self.record("unseen", object=ev.oid, viewpoint=sent[1])

    def predicted_occlusion(self, ev: ObjectEvaluation) -> np.ndarray | None:
        """ψ̂ of every viewpoint for object i, handed to its policy before it is asked (None: the
        episode predicts nothing, or the policy would not be asked)."""
        self._plan_info = {}
        if (
            self.predict_occlusion is None
            or not isinstance(ev.policy, OcclusionPlanner)
            or ev.viewpoint is None
            or ev.measurements >= self.max_measurements
        ):
            return None
        psi = np.array(self.predict_occlusion(ev.oid), dtype=np.int64)
        psi[sorted(self.unseen.get(ev.oid, ()))] = FULL
        ev.policy.set_occlusion(psi)
        if self.value_of_others is not None and isinstance(ev.policy, JointPlanner):
            value_of_others, oid = self.value_of_others, ev.oid
            ev.policy.set_others(lambda viewpoints: value_of_others(self, oid, viewpoints))
        return psi

    def decide(self, ev: ObjectEvaluation, hypothesis: int, forced: str = "") -> None:
        """Line 30: (ĉ^i, r̂^i) ← the hypothesis; i ← unassigned."""
        ev.decide(hypothesis, forced)
        self.source.conclude(self, ev)
        if self.current == ev.oid:
            self.current = None
        if self.hypotheses is None or (not self.log_steps and self.reporter is None):
            return
        hyp = self.hypotheses[int(hypothesis)]
        info = {
            "object": ev.oid,
            "decision": hyp.label,
            "interest": not hyp.is_null,
            "forced": forced,
            "measurements": ev.measurements,
            "movement": ev.movement,
            "centroid": self.source.centroid(ev.oid).tolist(),
            "pose": None if ev.pose is None else ev.pose.tolist(),
        }
        self.record("decide", **info, **self._plan_info)
        if self.reporter is not None:
            self.reporter.decision(info)

    def move(self, ev: ObjectEvaluation, target: int) -> bool:
        """Line 32: moves the sensor to viewpoint ``target`` of object i; False (and the viewpoint
        masked for this object) when the rig cannot reach it."""
        assert ev.viewpoint is not None
        distance = float(self.movement[ev.viewpoint, target])
        if self.rig is None or self.directions is None:  # model-sampled: the sensor is where the policy says
            ev.moved(target, distance)
            self._sent = (ev.oid, int(target), ev.measurements)
            return True
        t_move = time.perf_counter()
        # An object larger than the view at ρ is viewed from its own radius, and the arm adapts
        # only outwards from there; smaller objects keep ρ and the arm's whole range.
        rho = self.source.view_radius(ev.oid, self.rho)
        large = rho > self.rho
        move = self.rig.move_to_viewpoint(
            self.source.centroid(ev.oid), self.directions[target], rho, rho if large else None
        )
        move_s = round(time.perf_counter() - t_move, 4)
        self.joint_path_length += move.joint_path_length
        extra = {"view_radius": round(rho, 6)} if large else {}
        if not move.success:
            ev.mark_unreachable(target)
            self.record(
                "unreachable",
                object=ev.oid,
                viewpoint=int(target),
                reason=move.reason,
                move_s=move_s,
                **extra,
                **self._plan_info,
            )
            return False
        ev.moved(target, distance)
        self._sent = (ev.oid, int(target), ev.measurements)
        self.record(
            "move",
            object=ev.oid,
            action=f"move to viewpoint {target}",
            viewpoint=int(target),
            rho=move.radius,
            joint_path_length=move.joint_path_length,
            radii_tried=list(move.radii_tried),
            movement=round(ev.movement, 6),
            move_s=move_s,
            **extra,
            **self._plan_info,
        )
        return True

    # ------------------------------------------------------------------------- records, reports

    def record(self, kind: str, **fields: Any) -> None:
        """Appends a step record: t, kind, the rig's camera pose (and joints), then ``fields``."""
        if not self.log_steps or self.rig is None:
            return
        rec: dict[str, Any] = {"t": self.t, "kind": kind, "camera_pose": self.rig.camera_pose.round(6).tolist()}
        q = self.rig.configuration()
        if q is not None:
            rec["q"] = np.round(q, 6).tolist()
        rec.update(fields)
        self.steps.append(rec)
        if self.on_step is not None:
            self.on_step(rec)

    def report_status(self, ev: ObjectEvaluation) -> None:
        """The reporter's status of object i, and every object's marker."""
        if self.reporter is None or self.hypotheses is None:
            return
        self.reporter.status(
            {
                "object": ev.oid,
                "belief": ev.belief.tolist(),
                "labels": self.hypotheses.labels,
                "viewpoint": ev.viewpoint,
                "measurements": ev.measurements,
            }
        )
        self.report_markers(ev.oid)

    def report_markers(self, current: int | None) -> None:
        """Every object's marker: evaluating, undecided, interest or not_interest."""
        if self.reporter is None or self.hypotheses is None:
            return
        hyps = self.hypotheses
        out = []
        for ev in self.tracks.values():
            if ev.oid == current:
                state = "evaluating"
            elif ev.decided is None:
                state = "undecided"
            else:
                state = "not_interest" if hyps[ev.decided].is_null else "interest"
            label = f"object {ev.oid}: " + ("?" if ev.decided is None else hyps[ev.decided].label)
            out.append(
                {
                    "id": ev.oid,
                    "centroid": self.source.centroid(ev.oid).tolist(),
                    "state": state,
                    "label": label,
                    "pose": None if ev.pose is None else ev.pose.tolist(),
                }
            )
        self.reporter.markers(out)

"""The paper's real-world protocol in simulation (Table II): cluttered tables, the full Algorithm 1.

12 table set-ups, each with 2 instances of the object of interest (random yaw) and 8–10 other
objects; 10 repetitions per set-up (different sensor noise and policy randomness); the
simulated arm (a robot profile's, the PR2 by default) explores the table and decides every
object it sees with NVP. Per object the paper's costs; the table gives, per true hypothesis,
the predicted %, measurements, movement, decision and total cost.

``planner`` (issue 16): ``sequential`` (the paper's Algorithm 1, the default), ``occlusion`` (each
object's views planned with the occlusion states predicted from the perceived scene), ``joint`` (the
occlusion planner's moves scored with the value of each view for the other undecided objects it
shows), or ``both`` (every planner on the same set-ups, repetitions and seeds;
``planning.studies.planner_comparison`` compares them). Every object record carries both cost
accountings: the paper's (every measurement folded into its belief charged to it) and ours (only
the measurements taken while it was the object being evaluated, i.e. chosen for it:
``own_measurements``, ``own_total_cost``).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.sweep import Task
from perception.objects import ObjectDatabase
from planning.episode.detection_stack import DetectionStack, database_and_config, load_detection_stack
from planning.episode.episode import EpisodeConfig
from planning.episode.recording import CaptureRecorder
from planning.episode.run import SimulationSetup, simulate_episode
from planning.episode.scenes import TabletopScene, tabletop_layouts
from planning.episode.table import PLANNERS
from planning.motion.camera_motion import RadiusConfig
from planning.studies.report import aggregate, scene_counts
from robot.description import robot_config


@dataclass(frozen=True)
class TabletopConfig:
    setups: int = 12
    reps: int = 10
    method: str = "nvp"
    rho: float = WORKING_RADIUS
    seed: int = 0
    quick: bool = False
    objects: str | None = None
    interest: str = "handlebottle"
    free_camera: bool = False
    units: str = "m"  # the file units of ``objects`` (m, cm or mm)
    robot_profile: str = "pr2"  # a shipped profile's name or a profile file (unless free_camera)
    base: tuple[float, float, float] | None = None  # the arm's base (x, y, yaw); None: the profile's
    planner: str = "sequential"  # sequential, occlusion, joint or both (issue 16)


def planners_of(planner: str) -> tuple[str, ...]:
    """The planners a run's ``planner`` setting stands for (``both``: every one of :data:`PLANNERS`)."""
    return PLANNERS if planner == "both" else (planner,)


def tabletop_tasks(cfg: TabletopConfig) -> list[Task]:
    """One task per planner, set-up and repetition (the sequential planner's keys are ``SS-RR`` as
    before the planners existed, the others' ``PLANNER-SS-RR``); a set-up's repetition has the
    same seed under every planner."""
    base = asdict(cfg)
    return [
        Task(
            f"{s:02d}-{r:02d}" if planner == "sequential" else f"{planner}-{s:02d}-{r:02d}",
            {**base, "planner": planner, "setup": s, "rep": r},
        )
        for s in range(cfg.setups)
        for r in range(cfg.reps)
        for planner in planners_of(cfg.planner)  # interleaved: an interrupted run still holds pairs
    ]


@lru_cache(maxsize=2)
def _context(
    objects: str | None, interest: str, quick: bool, seed: int, setups: int, units: str = "m"
) -> tuple[ObjectDatabase, DetectionStack, list[TabletopScene]]:

    db, config = database_and_config(objects, interest, quick, units=units)
    stack = load_detection_stack(db, config, progress=False)
    stack.ensure_solved()
    return db, stack, tabletop_layouts(db, n_setups=setups, seed=seed)


def tabletop_episode(
    payload: dict, recorder: CaptureRecorder | None = None
) -> tuple[dict, TabletopScene, DetectionStack]:
    """One set-up, one repetition of the whole Algorithm 1: (results, the layout, the stack);
    ``recorder`` keeps the captures for the viewer (``nvp view BENCH --episode KEY`` replays it)."""
    db, stack, scenes = _context(
        payload["objects"],
        payload["interest"],
        payload["quick"],
        payload["seed"],
        payload["setups"],
        payload.get("units", "m"),
    )
    layout = scenes[payload["setup"]]
    robot = robot_config(payload.get("robot_profile", "pr2"), payload.get("base"))
    setup = SimulationSetup(use_arm=not payload["free_camera"], robot=robot, radii=RadiusConfig(rho=payload["rho"]))
    results, _ = simulate_episode(
        layout.scene,
        stack,
        EpisodeConfig(policy=payload["method"], rho=payload["rho"], planner=payload.get("planner", "sequential")),
        setup,
        seed=int(np.random.default_rng([payload["seed"], payload["setup"], payload["rep"]]).integers(2**31)),
        recorder=recorder,
    )
    return results, layout, stack


def tabletop_worker(payload: dict) -> dict:
    """One set-up, one repetition of the whole Algorithm 1."""
    results, layout, stack = tabletop_episode(payload)
    scene = layout.scene
    steps = results.get("steps", [])
    own = own_measurements(steps)
    g0 = float(stack.problem.g0)
    objects = [
        {k: o[k] for k in ("id", "decided_index", "measurements", "movement", "decision_cost", "total_cost")}
        | {
            "true": o["truth"]["index"] if o["truth"] else None,
            "true_name": o["truth"]["name"] if o["truth"] else None,
            "orientation_error_deg": o.get("orientation_error_deg"),
            "own_measurements": own.get(o["id"], 0),
            "own_total_cost": g0 * own.get(o["id"], 0) + o["movement"] + (o["decision_cost"] or 0.0),
            # the final estimate's orientation from the refined pose (report.episode_results)
            "estimate_index": o["estimate_index"],
            "estimate_total_cost": o["estimate_total_cost"],
            "own_estimate_total_cost": g0 * own.get(o["id"], 0) + o["movement"] + (o["estimate_decision_cost"] or 0.0),
        }
        for o in results["objects"]
    ]
    plan_s = [float(s["plan_s"]) for s in steps if "plan_s" in s]
    plan_cpu_s = [float(s["plan_cpu_s"]) for s in steps if "plan_cpu_s" in s]
    own_steps = [s for s in steps if s.get("kind") == "measure"]
    served = [s for s in steps if s.get("kind") == "move" and "own_move" in s]
    return {
        "setup": payload["setup"],
        "rep": payload["rep"],
        "planner": payload.get("planner", "sequential"),
        "plan_s": plan_s,
        "plan_cpu_s": plan_cpu_s,
        "own_psi": {str(k): int(v) for k, v in zip(*np.unique([int(s["psi"]) for s in own_steps], return_counts=True))},
        "own_no_observation": sum(s.get("z") is None for s in own_steps),
        "psi_predicted_measured": predicted_and_measured(steps),
        # the joint planner's moves: [moves, moves other than i's own policy's choice]
        "others_moves": [len(served), sum(int(s["own_move"]) != int(s["viewpoint"]) for s in served)],
        # the joint planner's objects decided while the camera served another (Episode.decide_in_passing)
        "in_passing": sum(bool(s.get("in_passing")) for s in steps if s.get("kind") == "decide"),
        "objects": objects,
        "missed": results["missed"],
        "summary": results["summary"],
        "totals": results["totals"],
        "objects_placed": len(scene.objects),
        "objects_asked": layout.interest_asked + layout.others_asked,
    }


def own_measurements(steps: list[dict]) -> dict[int, int]:
    """Per object id, the measurements taken while it was the object being evaluated (the camera
    sent there by its own policy: ``measure`` steps; ``measure_turned`` ones were taken for another
    object, or after exploration, and only turned to it)."""
    return dict(Counter(int(s["object"]) for s in steps if s.get("kind") == "measure"))


def predicted_and_measured(steps: list[dict]) -> list[list[int]]:
    """[ψ̂, ψ] pairs: the occlusion state predicted for each move's target and the one then measured
    there (moves of the occlusion planner followed by the object's measurement)."""
    pending: dict[int, int] = {}
    out = []
    for s in steps:
        if s.get("kind") == "move" and s.get("predicted_psi") is not None:
            pending[int(s["object"])] = int(s["predicted_psi"])
        elif s.get("kind") == "measure" and int(s["object"]) in pending:
            out.append([pending.pop(int(s["object"])), int(s["psi"])])
    return out


def aggregate_tabletop(records: list[dict], stack: DetectionStack) -> dict:
    """Table II: per true hypothesis over every object seen (objects with no truth match are
    listed apart), plus the objects of interest never seen."""

    per_object = []
    unmatched = 0
    for rec in records:
        for o in rec["objects"]:
            if o["true"] is None or o["decided_index"] is None:
                unmatched += 1
                continue
            per_object.append(
                {
                    "method": "nvp",
                    "true": o["true"],
                    "decided": o["decided_index"],
                    "measurements": o["measurements"],
                    "movement": o["movement"],
                    "decision_cost": o["decision_cost"],
                    "total_cost": o["total_cost"],
                    "orientation_error_deg": o.get("orientation_error_deg"),
                    "estimate": o.get("estimate_index"),
                }
            )
    agg = aggregate(per_object, stack.hypotheses.labels, ["nvp"])
    hyps = stack.hypotheses
    tp = [r for r in per_object if not hyps[r["true"]].is_null]
    tn = [r for r in per_object if hyps[r["true"]].is_null]
    missed = [m for rec in records for m in rec["missed"]]
    agg["true_positive_percent"] = 100.0 * np.mean([r["decided"] == r["true"] for r in tp]) if tp else None
    # with the orientation of the final estimate (the refined pose's bin); as the planner comparison,
    # only when every object has one (records from before the estimate, even mixed in by --resume: none)
    scored = bool(tp) and all(r["estimate"] is not None for r in tp)
    est_tp = 100.0 * np.mean([r["estimate"] == r["true"] for r in tp]) if scored else None
    agg["estimate_true_positive_percent"] = est_tp
    agg["class_detected_percent"] = 100.0 * np.mean([not hyps[r["decided"]].is_null for r in tp]) if tp else None
    agg["true_negative_percent"] = 100.0 * np.mean([hyps[r["decided"]].is_null for r in tn]) if tn else None
    agg["objects_evaluated"] = len(per_object)
    agg["objects_without_truth_match"] = unmatched
    agg["missed_objects"] = len(missed)
    agg["missed_objects_of_interest"] = sum(bool(m["interest"]) for m in missed)
    agg["episodes"] = len(records)
    agg["mean_episode_wall_s"] = float(np.mean([r["summary"]["wall_s"] for r in records]))
    agg["scene_objects"] = scene_counts(records, "setup", "objects_placed", "objects_asked")
    agg["mean_explored_fraction"] = float(np.mean([r["summary"]["explored_fraction"] for r in records]))
    return agg

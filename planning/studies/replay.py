"""One episode of a benchmark, replayed with its recording for the viewer (``nvp view BENCH --episode KEY``).

A benchmark keeps one line per episode (``results.jsonl``), not the episode's steps and clouds.
The same configuration and seed give the same episode, so an episode is run again from its
folder's ``config.json`` and its key (the line's ``key``) with a
:class:`~planning.episode.recording.CaptureRecorder`, and written as a run folder under
``BENCH/episodes/KEY/`` (kept: a second look starts at once). What the line recorded is
compared with the replay's (:attr:`Replay.matches`).

* ``tabletop`` (``SS-RR``: set-up, repetition; ``PLANNER-SS-RR`` for a planner other than the
  sequential one): the whole Algorithm 1 on a cluttered table, with the line's planner; the
  total cost is compared.
* ``simulation`` (Table I; ``SSS-RR-METHOD``: scene, repetition, method; ``PLANNER-SSS-RR-METHOD``
  for NVP with the occlusion planner, with the line's planner) and ``orientation``
  (``IIII-RR``: orientation, repetition): the single-object protocol; the decision, the
  measurements and the movement are compared, and the total cost (simulation) or the
  orientation error after ICP (orientation). Without ``--robot`` the camera moves freely:
  the run has no arm.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import InputError
from nvp.io import read_jsonl
from nvp.scene import Scene
from planning.episode.detection_stack import DetectionStack
from planning.episode.recording import VIEW_FILE, CaptureRecorder
from planning.episode.report import robot_record, true_hypothesis
from planning.episode.run import write_run
from planning.episode.single_object import OBJECT, SingleObjectResult
from planning.studies.orientation import orientation_episode
from planning.studies.simulation import simulation_episode
from planning.studies.tabletop import tabletop_episode
from robot.description import RobotConfig, robot_config

TOTAL_TOLERANCE = 1e-6  # the replay's costs match the recorded ones within this
STUDIES = ("tabletop", "simulation", "orientation")
KEY_FORMS = {
    "tabletop": "SS-RR or PLANNER-SS-RR",
    "simulation": "SSS-RR-METHOD or PLANNER-SSS-RR-METHOD",
    "orientation": "IIII-RR",
}
COMPARED = {  # what the replay is checked against in the study's line
    "tabletop": ("total_cost",),
    "simulation": ("total_cost", "decided", "measurements", "movement"),
    "orientation": ("decided", "measurements", "movement", "orientation_error_deg"),
}


@dataclass(frozen=True)
class Replay:
    """A benchmark episode as a run folder.

    Attributes:
        run_dir: the run folder (``episode.json``, ``view.npz``, figures).
        study: the benchmark's study.
        recorded: what the benchmark's line recorded (:data:`COMPARED` of the study).
        replayed: the same of the replay.
        reused: the folder was there already (not replayed now).
    """

    run_dir: Path
    study: str
    recorded: dict[str, Any]
    replayed: dict[str, Any]
    reused: bool

    @property
    def matches(self) -> bool:
        """Every compared value equal (numbers within :data:`TOTAL_TOLERANCE`)."""
        return all(_same(self.recorded.get(k), self.replayed.get(k)) for k in COMPARED[self.study])

    def describe(self) -> str:
        """The compared values, the replay's with the benchmark's in brackets where they differ."""
        parts = []
        for k in COMPARED[self.study]:
            mine, theirs = self.replayed.get(k), self.recorded.get(k)
            text = f"{k.replace('_', ' ')} {_fmt(mine)}"
            parts.append(text if _same(mine, theirs) else f"{text} (the benchmark recorded {_fmt(theirs)})")
        return ", ".join(parts) + ("; as the benchmark recorded" if self.matches else "")


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=TOTAL_TOLERANCE)
    return bool(a == b)


def _fmt(v: Any) -> str:
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def replay_episode(bench: Path, key: str) -> Replay:
    """The run folder of episode ``key`` of the benchmark in ``bench`` (replayed if not yet).

    Raises:
        InputError: not a benchmark folder, a study without viewable episodes, an unknown key
            (the message lists some of the known ones).
    """
    bench = Path(bench)
    config_path = bench / "config.json"
    if not config_path.is_file() or not (bench / "results.jsonl").is_file():
        raise InputError(f"{bench} is not a benchmark's folder (config.json and results.jsonl of nvp benchmark)")
    config: dict[str, Any] = json.loads(config_path.read_text())
    study = config.get("study")
    if study not in STUDIES:
        raise InputError(f"{bench} holds a study '{study}' whose episodes cannot be viewed; --episode views {STUDIES}")
    records = {r.get("key"): r for r in read_jsonl(bench / "results.jsonl")}
    if key not in records:
        known = sorted(k for k in records if k)
        raise InputError(
            f"--episode {key}: {bench} ({study}) has no such episode (keys {KEY_FORMS[study]}); "
            f"its episodes: {', '.join(known[:12])}{' ...' if len(known) > 12 else ''}"
        )
    line = records[key]
    recorded = _compared(study, line)
    out = bench / "episodes" / key
    if (out / VIEW_FILE).is_file() and (out / "episode.json").is_file():
        meta = json.loads((out / "episode.json").read_text()).get("meta", {})
        replayed = meta.get("replayed") or {"total_cost": recorded.get("total_cost")}
        return Replay(out, study, recorded, replayed, reused=True)
    payload = {k: v for k, v in config.items() if k != "study"}
    recorder = CaptureRecorder()
    planner = line.get("planner", config.get("planner", "sequential"))  # a --planner both folder: the line's
    if study == "tabletop":
        payload |= {"setup": line["setup"], "rep": line["rep"], "planner": planner}
        results, layout, stack = tabletop_episode(payload, recorder)
        scene, replayed = layout.scene, {"total_cost": float(results["totals"]["total_cost"])}
        policy, free_camera = config["method"], config["free_camera"]
    elif study == "simulation":
        payload |= {"scene": line["scene"], "rep": line["rep"], "method": line["method"], "planner": planner}
        mine, res, sim, stack = simulation_episode(payload, recorder)
        scene, replayed = sim.scene, _compared(study, mine)
        results = single_object_results(res, stack, scene, int(mine["true"]), _arm(payload))
        policy, free_camera = line["method"], not payload["robot"]
    else:
        payload |= {k: line[k] for k in ("index", "yaw_deg", "roll_deg", "rep")}
        mine, res, scene, stack, refined = orientation_episode(payload, recorder)
        replayed = _compared(study, mine)
        obj = scene.objects[0]
        truth = true_hypothesis(stack, obj.name, obj.pose)
        results = single_object_results(res, stack, scene, truth, _arm(payload), refined)
        policy, free_camera = payload["method"], not payload.get("robot", False)
    meta = {
        "command": f"nvp benchmark {study} (episode {key}, replayed)",
        "benchmark": str(bench),
        "study": study,
        "episode": key,
        "policy": policy,
        "free_camera": bool(free_camera),
        "robot": results["robot"],
        "quick": config["quick"],
        "rho": config["rho"],
        "database": stack.db.source,
        "units": config.get("units", "m"),
        "interest": list(stack.db.interest),
        "recorded": recorded,
        "replayed": replayed,
    }
    write_run(out, results, scene, stack, meta, recorder)
    return Replay(out, study, recorded, replayed, reused=False)


def _compared(study: str, line: dict[str, Any]) -> dict[str, Any]:
    """The values of a results line that a replay must reproduce."""
    if study == "tabletop":
        return {"total_cost": float(line["totals"]["total_cost"])}
    return {k: line.get(k) for k in COMPARED[study]}


def _arm(payload: dict[str, Any]) -> RobotConfig:
    """The arm of a single-object study's episode; for a free camera, the PR2 whose ready pose
    it starts from (``planning.studies.simulation.make_single_rig``)."""
    if not payload.get("robot", False):
        return RobotConfig()
    return robot_config(payload.get("robot_profile", "pr2"), payload.get("base"))


def single_object_results(
    res: SingleObjectResult,
    stack: DetectionStack,
    scene: Scene,
    truth: int,
    arm: RobotConfig,
    pose: np.ndarray | None = None,
) -> dict[str, Any]:
    """A single-object episode as the results of a run folder (what ``write_run`` and the
    viewer read): its one object (the scene's first, at its known centre), decided against the
    truth ``truth`` (a hypothesis index), its steps; ``pose`` the ICP-refined pose of a decision
    of interest (the orientation study's), drawn at its decision."""
    hyps, g0 = stack.hypotheses, float(stack.problem.g0)
    obj = scene.objects[0]
    interest = not hyps[res.decided].is_null
    steps = [dict(s) for s in res.steps]
    if pose is not None and interest:
        for s in steps:
            if s.get("kind") == "decide":
                s["pose"] = np.round(pose, 6).tolist()
    dc = float(stack.problem.decision_cost[res.decided, truth])
    total = g0 * res.measurements + res.movement + dc
    record = {
        "id": OBJECT,
        "centroid": np.round(obj.position, 4).tolist(),
        "decision": hyps[res.decided].label,
        "decided_index": res.decided,
        "interest": interest,
        "measurements": res.measurements,
        "measurement_cost": g0 * res.measurements,
        "movement": round(res.movement, 6),
        "path": res.path,
        "unreachable_viewpoints": res.unreachable,
        "beliefs": [np.round(b, 6).tolist() for b in res.beliefs],
        "pose": None if pose is None or not interest else np.round(pose, 6).tolist(),
        "refine": None,
        "truth": {"object_index": 0, "name": obj.name, "hypothesis": hyps[truth].label, "index": truth},
        "decision_cost": dc,
        "total_cost": total,
        "forced": res.forced,
    }
    results: dict[str, Any] = {
        "objects": [record],
        "missed": [],
        "totals": {
            "measurement_cost": g0 * res.measurements,
            "movement": float(res.movement),
            "decision_cost": dc,
            "total_cost": total,
            "measurements": res.measurements,
        },
        "summary": {
            "objects_seen": 1,
            "decided": 1,
            "decided_interest": int(interest),
            "correct": int(res.decided == truth),
            "with_truth": 1,
            "missed": 0,
            "wall_s": round(res.wall_s, 3),
            "joint_path_length": round(res.joint_path_length, 4),
            "stop_reason": "object decided",
        },
        "robot": robot_record(arm),
        "steps": steps,
    }
    qs = [s["q"] for s in steps if "q" in s]
    if qs:
        results["final_q"] = qs[-1]
    return results

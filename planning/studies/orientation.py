"""The paper's orientation-accuracy study ("Accuracy of the orientation estimates").

A watering can is the object of interest with 25 hypotheses (6 yaws × 4 rolls, every 60° and
90°, + H(c∅)). Its true yaw α and roll γ run over 0–360° in 7.5° steps (pitch 0): 48 × 48
orientations, each a scene with the can alone on the table (resting on whatever side the
roll puts down). NVP chooses the views; after a decision of the right class the accumulated
surfaces are ICP-aligned with the model from the decided hypothesis, and the error is the
paper's d(q₁, q₂) = arccos(2⟨q₁, q₂⟩² − 1) against the truth. A free camera placed exactly at
viewpoints by default (the paper's); ``robot=True`` moves a simulated arm (``robot_profile``,
``base``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.geometry import matrix_to_quaternion, quaternion_distance, rotation_from_euler
from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table, resting_pose
from nvp.sweep import Task
from perception.objects import ObjectDatabase
from perception.refine import ModelSurface, model_surface, refine_pose
from planning.episode.detection_stack import DetectionStack, database_and_config, load_detection_stack
from planning.episode.recording import CaptureRecorder
from planning.episode.scenes import check_fits
from planning.episode.single_object import SingleObjectResult, run_single_object
from planning.studies.report import mean_ci
from planning.studies.simulation import make_single_rig
from robot.description import robot_config


@dataclass(frozen=True)
class OrientationConfig:
    """Sizes of the orientation study (defaults: the paper's grid, one repetition each)."""

    step_deg: float = 7.5
    reps: int = 1
    n_yaw: int = 6
    n_roll: int = 4
    interest: str = "watercan"
    rho: float = WORKING_RADIUS
    seed: int = 0
    quick: bool = False
    objects: str | None = None
    method: str = "nvp"
    units: str = "m"  # the file units of ``objects`` (m, cm or mm)
    robot: bool = False  # move a simulated arm instead of placing the camera exactly
    robot_profile: str = "pr2"  # a shipped profile's name or a profile file (with robot=True)
    base: tuple[float, float, float] | None = None  # the arm's base (x, y, yaw); None: the profile's


def grid(cfg: OrientationConfig) -> list[tuple[float, float]]:
    """(yaw, roll) pairs in degrees."""
    n = int(round(360.0 / cfg.step_deg))
    angles = [i * cfg.step_deg for i in range(n)]
    return [(y, r) for y in angles for r in angles]


def orientation_tasks(cfg: OrientationConfig) -> list[Task]:
    base = asdict(cfg)
    return [
        Task(f"{i:04d}-{k:02d}", {**base, "index": i, "yaw_deg": y, "roll_deg": r, "rep": k})
        for i, (y, r) in enumerate(grid(cfg))
        for k in range(cfg.reps)
    ]


@lru_cache(maxsize=2)
def _context(
    objects: str | None, interest: str, quick: bool, n_yaw: int, n_roll: int, units: str = "m"
) -> tuple[ObjectDatabase, DetectionStack, ModelSurface]:

    db, config = database_and_config(objects, interest, quick, n_roll, units)
    config = replace(config, n_yaw=n_yaw)
    check_fits(db, Table(), interest)  # the can stands alone on the table: only its own size can fail
    stack = load_detection_stack(db, config, progress=False)
    stack.ensure_solved()
    return db, stack, model_surface(db.mesh(interest))


def orientation_worker(payload: dict) -> dict:
    """One true orientation, one repetition: NVP, then ICP; the error in degrees."""
    return orientation_episode(payload)[0]


def orientation_episode(
    payload: dict, recorder: CaptureRecorder | None = None
) -> tuple[dict, SingleObjectResult, Scene, DetectionStack, np.ndarray | None]:
    """One true orientation, one repetition: (the results line, the run, the scene, the stack,
    the ICP-refined pose or None); ``recorder`` keeps the captures and steps for the viewer."""
    db, stack, surface = _context(
        payload["objects"],
        payload["interest"],
        payload["quick"],
        payload["n_yaw"],
        payload["n_roll"],
        payload.get("units", "m"),
    )
    name = payload["interest"]
    table = Table()
    yaw, roll = np.radians(payload["yaw_deg"]), np.radians(payload["roll_deg"])
    pose = resting_pose(db.mesh(name)[0], table, *DEFAULT_INTEREST_XY, yaw=yaw, roll=roll)
    scene = Scene(table, (PlacedObject(name, pose),), f"orientation-{payload['index']:04d}")
    rng = np.random.default_rng([payload["seed"], payload["index"], payload["rep"]])
    start = int(rng.integers(len(stack.directions)))
    arm = robot_config(payload.get("robot_profile", "pr2"), payload.get("base"))
    rig, close = make_single_rig(stack, scene, rng, payload.get("robot", False), payload["rho"], arm)
    try:
        res = run_single_object(
            rig,
            stack,
            table,
            pose[:3, 3],
            start,
            stack.policy(payload["method"]),
            rng,
            payload["rho"],
            keep_points=True,
            model=name,
            recorder=recorder,
        )
    finally:
        close()
    hyp = stack.hypotheses[res.decided]
    true_R = rotation_from_euler(yaw, 0.0, roll)
    out = {
        "index": payload["index"],
        "rep": payload["rep"],
        "yaw_deg": payload["yaw_deg"],
        "roll_deg": payload["roll_deg"],
        "decided": hyp.label,
        "measurements": res.measurements,
        "movement": res.movement,
        "interest_decided": not hyp.is_null,
        "orientation_error_deg": None,
        "hypothesis_error_deg": None,
        "icp_converged": None,
    }
    refined = None
    if not hyp.is_null and res.points:
        pts = np.concatenate(res.points)
        out["hypothesis_error_deg"] = float(
            np.degrees(quaternion_distance(matrix_to_quaternion(true_R), matrix_to_quaternion(hyp.rotation)))
        )
        try:
            ref = refine_pose(pts, surface, hyp.rotation)
            out["orientation_error_deg"] = float(
                np.degrees(quaternion_distance(matrix_to_quaternion(true_R), matrix_to_quaternion(ref.pose[:3, :3])))
            )
            out["icp_converged"] = bool(ref.converged)
            refined = np.asarray(ref.pose, dtype=float)
        except Exception as exc:  # a failed refinement is reported, never fatal
            out["icp_error"] = f"{type(exc).__name__}: {exc}"
    return out, res, scene, stack, refined


def summarize(records: list[dict], cfg: OrientationConfig) -> dict:

    errs = [r["orientation_error_deg"] for r in records if r["orientation_error_deg"] is not None]
    hyp_errs = [r["hypothesis_error_deg"] for r in records if r["hypothesis_error_deg"] is not None]
    return {
        "config": asdict(cfg),
        "episodes": len(records),
        "orientation_error_deg": mean_ci(errs),
        "hypothesis_error_deg": mean_ci(hyp_errs),
        "detected_percent": 100.0 * np.mean([r["interest_decided"] for r in records]),
        "mean_measurements": float(np.mean([r["measurements"] for r in records])),
        "mean_movement": float(np.mean([r["movement"] for r in records])),
        "icp_converged_percent": 100.0
        * np.mean([bool(r["icp_converged"]) for r in records if r["icp_converged"] is not None] or [False]),
    }


def plot_orientation(records: list[dict], cfg: OrientationConfig, path: Path) -> None:
    """Like the paper's Fig. 6: the error over the (yaw, roll) grid, and averaged over roll vs yaw."""
    import matplotlib  # heavy: only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    n = int(round(360.0 / cfg.step_deg))
    E = np.full((n, n), np.nan)
    acc: dict[tuple[int, int], list[float]] = {}
    for r in records:
        if r["orientation_error_deg"] is None:
            continue
        i, j = int(round(r["yaw_deg"] / cfg.step_deg)), int(round(r["roll_deg"] / cfg.step_deg))
        acc.setdefault((i, j), []).append(r["orientation_error_deg"])
    for (i, j), v in acc.items():
        E[j, i] = np.mean(v)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7))
    im = a1.imshow(E, origin="lower", extent=(0, 360, 0, 360), aspect="auto", cmap="viridis", vmin=0, vmax=180)
    for k in range(cfg.n_yaw):
        a1.axvline(360 * k / cfg.n_yaw, color="r", ls=":", lw=0.8)
    for k in range(cfg.n_roll):
        a1.axhline(360 * k / cfg.n_roll, color="r", ls=":", lw=0.8)
    a1.set_xlabel("true yaw α (°)")
    a1.set_ylabel("true roll γ (°)")
    fig.colorbar(im, ax=a1, label="orientation error (°)")
    yaws = np.arange(n) * cfg.step_deg
    per_yaw = np.nanmean(E, axis=0)
    a2.plot(yaws, per_yaw, "-o", ms=3, label="error averaged over roll")
    for k in range(cfg.n_yaw):
        a2.axvline(360 * k / cfg.n_yaw, color="r", ls=":", lw=0.8)
    a2.axhline(np.nanmean(E), color="tab:red", label=f"average {np.nanmean(E):.1f}°")
    a2.set_xlabel("true yaw α (°) — dotted: hypothesised yaws")
    a2.set_ylabel("error (°)")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""What the episode viewer needs of a run, recorded beside ``episode.json`` in one ``view.npz``.

Per step record of ``episode.json`` (``results["steps"]``) the file keeps the arm's joint
configuration, the camera pose and which capture was the latest one; per capture the camera pose
it was taken from and the captured cloud, downsampled (at most :data:`MAX_CLOUD_POINTS` points,
and :data:`MAX_RUN_POINTS` in all, so that a run stays ≤ 20 MB; world frame, float16: 1 mm
resolution or better within 2 m of the origin); and the scene: the objects' names and true
poses, the table and the arm (``results["robot"]``, the
:func:`planning.episode.report.robot_record`). No pickles: strings are numpy unicode arrays and
the JSON parts JSON text. The beliefs, observations and costs are read from ``episode.json``.

``format`` is :data:`VIEW_FORMAT`; a reader refuses other versions with one line.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import CacheError, InputError
from nvp.io import load_npz, save_npz_atomic
from nvp.scene import Scene
from planning.motion.rig import PerceivedObjects, Rig, RigMove
from robot.arm_interface import Capture

VIEW_FORMAT = 1  # bump when the arrays' meaning changes
VIEW_FILE = "view.npz"
MAX_CLOUD_POINTS = 2500  # per capture: ~15 kB float16 before compression
MAX_RUN_POINTS = 1_500_000  # per run (9 MB float16 before compression): a run stays ≤ 20 MB
MAX_TRACK_POINTS = 400  # per perceived object and capture, kept for a live page (not written to view.npz)


def downsample(points: np.ndarray, cap: int = MAX_CLOUD_POINTS) -> np.ndarray:
    """(≤cap, 3) float16: evenly spaced rows of ``points`` (N, 3) (deterministic, no randomness
    drawn, so recording never changes an episode)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) > cap:
        pts = pts[np.linspace(0, len(pts) - 1, cap).astype(int)]
    return pts.astype(np.float16)


class CaptureRecorder:
    """A :class:`~planning.motion.rig.Rig` that passes everything to ``rig`` and keeps every
    capture's downsampled cloud and pose, and for every step record the latest capture.

    Use :meth:`on_step` as (or inside) the episode's step callback.

    Attributes:
        clouds: per capture (≤cap, 3) float16 world points.
        capture_poses: per capture (4, 4) the optical frame's pose.
        step_capture: per step record, the index of the latest capture (−1: none yet).
        tracks: per capture, the objects perceived after it (what the episode told the rig,
            :meth:`perceive`): per object id its accumulated points, downsampled to
            :data:`MAX_TRACK_POINTS` (float16, world frame); an empty dict for a capture the
            episode did not segment (the single-object protocols). A live page draws them.
    """

    def __init__(self, rig: Rig | None = None, cap: int = MAX_CLOUD_POINTS) -> None:
        self._rig = rig
        self.cap = cap
        self.clouds: list[np.ndarray] = []
        self.capture_poses: list[np.ndarray] = []
        self.step_capture: list[int] = []
        self.tracks: list[dict[int, np.ndarray]] = []

    def wrap(self, rig: Rig) -> CaptureRecorder:
        """Records the captures of ``rig`` (returns self)."""
        self._rig = rig
        return self

    @property
    def rig(self) -> Rig:
        if self._rig is None:
            raise RuntimeError("CaptureRecorder.wrap(rig) first")
        return self._rig

    def on_step(self, rec: dict[str, Any]) -> None:
        """Notes the latest capture for a step record just made."""
        self.step_capture.append(len(self.clouds) - 1)

    # -- the Rig protocol -----------------------------------------------------------------
    @property
    def camera_pose(self) -> np.ndarray:
        return self.rig.camera_pose

    def configuration(self) -> np.ndarray | None:
        return self.rig.configuration()

    def capture(self) -> Capture:
        cap = self.rig.capture()
        self.clouds.append(downsample(cap.points_world, self.cap))
        self.capture_poses.append(np.asarray(cap.camera_pose, dtype=float))
        self.tracks.append({})
        return cap

    def move_to_viewpoint(
        self, center: np.ndarray, direction: np.ndarray, rho: float, min_rho: float | None = None
    ) -> RigMove:
        return self.rig.move_to_viewpoint(center, direction, rho, min_rho)

    def look_at(self, point: np.ndarray) -> RigMove:
        return self.rig.look_at(point)

    def perceive(self, grid: PerceivedObjects) -> None:
        if self.tracks:  # the objects as perceived after the latest capture
            self.tracks[-1] = {
                int(oid): downsample(grid.object_points(oid), MAX_TRACK_POINTS) for oid in grid.object_ids()
            }
        self.rig.perceive(grid)


def write_view(
    path: Path,
    results: dict[str, Any],
    scene: Scene,
    recorder: CaptureRecorder,
    fov_deg: tuple[float, float],
    g0: float,
) -> None:
    """Writes ``view.npz`` (compressed, atomically) for a run's ``results`` (with ``steps``).

    Args:
        path: the file.
        results: the run's results (``steps``, ``robot``).
        scene: the true scene.
        recorder: the captures of the episode (its ``step_capture`` one per step record).
        fov_deg: the camera's (horizontal, vertical) field of view, degrees (the frustum).
        g0: the cost of one measurement.
    """
    steps = results.get("steps", [])
    if len(recorder.step_capture) != len(steps):
        raise ValueError(f"{len(recorder.step_capture)} recorded steps for {len(steps)} step records")
    n = len(results.get("robot", {}).get("joints", [])) or max((len(s.get("q", [])) for s in steps), default=0)
    q = np.full((len(steps), n), np.nan, dtype=np.float32)
    for k, s in enumerate(steps):
        if "q" in s and len(s["q"]) == n:
            q[k] = s["q"]
    cameras = np.array([s["camera_pose"] for s in steps], dtype=np.float32).reshape(-1, 4, 4)
    clouds = recorder.clouds
    total = sum(len(c) for c in clouds)
    if total > MAX_RUN_POINTS:  # a long cluttered episode: thin every cloud alike
        keep = MAX_RUN_POINTS / total
        clouds = [downsample(c, max(1, int(len(c) * keep))) for c in clouds]
    sizes = [len(c) for c in clouds]
    arrays: dict[str, np.ndarray] = {
        "format": np.array(VIEW_FORMAT, dtype=np.int32),
        "step_q": q,
        "step_camera": cameras,
        "step_capture": np.array(recorder.step_capture, dtype=np.int32),
        "cloud_points": (np.concatenate(clouds) if clouds else np.zeros((0, 3))).astype(np.float16),
        "cloud_offsets": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        "capture_pose": np.array(recorder.capture_poses, dtype=np.float32).reshape(-1, 4, 4),
        "object_names": np.array([o.name for o in scene.objects], dtype=str).reshape(-1),
        "object_poses": np.array([np.asarray(o.pose) for o in scene.objects], dtype=np.float64).reshape(-1, 4, 4),
        "scene_json": np.array(json.dumps(scene.to_json())),
        "robot_json": np.array(json.dumps(results.get("robot"))),
        "fov_deg": np.array(fov_deg, dtype=np.float64),
        "g0": np.array(g0, dtype=np.float64),
    }
    save_npz_atomic(path, **arrays)


@dataclass(frozen=True)
class ViewRecord:
    """A run as the viewer reads it.

    Attributes:
        run_dir: the run folder.
        episode: ``episode.json``.
        step_q: (S, n) float32 joint configurations (NaN rows: no arm).
        step_camera: (S, 4, 4) camera poses of the step records.
        step_capture: (S,) index of each step's latest capture (−1: none).
        clouds: per capture (m, 3) float32 world points.
        capture_pose: (C, 4, 4) the captures' camera poses.
        scene: the true scene.
        robot: the run's robot record (None: not recorded).
        fov_deg: the camera's (horizontal, vertical) field of view, degrees.
        g0: the cost of one measurement.
        tracks: per capture, per perceived object id its points (m, 3) float16 (a live page's;
            empty for a written run).
    """

    run_dir: Path
    episode: dict[str, Any]
    step_q: np.ndarray
    step_camera: np.ndarray
    step_capture: np.ndarray
    clouds: list[np.ndarray]
    capture_pose: np.ndarray
    scene: Scene
    robot: dict[str, Any] | None
    fov_deg: tuple[float, float]
    g0: float
    tracks: list[dict[int, np.ndarray]] = field(default_factory=list)

    @property
    def steps(self) -> list[dict[str, Any]]:
        return list(self.episode.get("steps", []))


def load_view(run_dir: Path) -> ViewRecord:
    """Reads a run folder (``episode.json`` + ``view.npz``); InputError naming what is wrong."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError(f"{run_dir} is not a folder: give a run folder written by nvp episode (runs/<id>/)")
    if not (run_dir / "episode.json").is_file():
        if (run_dir / "results.jsonl").is_file():
            raise InputError(
                f"{run_dir} is a benchmark's folder: pick one of its episodes with --episode KEY "
                "(the key of its line in results.jsonl)"
            )
        raise InputError(f"{run_dir} is not a run: it has no episode.json (a run folder of nvp episode is)")
    if not (run_dir / VIEW_FILE).is_file():
        raise InputError(
            f"{run_dir} is a run of an older format without {VIEW_FILE}: run the episode again with nvp episode"
        )
    try:
        episode = json.loads((run_dir / "episode.json").read_text())
        data = load_npz(run_dir / VIEW_FILE)
    except (OSError, ValueError, CacheError) as exc:
        raise InputError(f"{run_dir}: cannot read the run ({exc})") from None
    version = int(data["format"]) if "format" in data else -1
    if version != VIEW_FORMAT:
        raise InputError(
            f"{run_dir / VIEW_FILE} has view format {version}, this nvp reads format {VIEW_FORMAT}: "
            "run the episode again"
        )
    steps = episode.get("steps", [])
    if len(data["step_capture"]) != len(steps):
        raise InputError(f"{run_dir}: {VIEW_FILE} has {len(data['step_capture'])} steps, episode.json {len(steps)}")
    off = data["cloud_offsets"]
    pts = data["cloud_points"].astype(np.float32)
    robot = json.loads(str(data["robot_json"]))
    fx, fy = (float(v) for v in data["fov_deg"])
    return ViewRecord(
        run_dir=run_dir,
        episode=episode,
        step_q=data["step_q"],
        step_camera=data["step_camera"].astype(np.float64),
        step_capture=data["step_capture"],
        clouds=[pts[off[i] : off[i + 1]] for i in range(len(off) - 1)],
        capture_pose=data["capture_pose"].astype(np.float64),
        scene=Scene.from_json(json.loads(str(data["scene_json"]))),
        robot=robot or None,
        fov_deg=(fx, fy),
        g0=float(data["g0"]),
    )


def live_record(
    episode: dict[str, Any], recorder: CaptureRecorder, scene: Scene, fov_deg: tuple[float, float], g0: float
) -> ViewRecord:
    """The :class:`ViewRecord` of an episode still running (or just run, not yet written):
    ``episode`` is ``episode.json``'s content so far (``steps``, ``hypotheses``, ``viewpoints``,
    ``robot``, ``meta``; ``objects`` once known), the captures are ``recorder``'s."""
    steps = list(episode.get("steps", []))
    robot = episode.get("robot")
    n = len((robot or {}).get("joints", [])) or max((len(s.get("q", [])) for s in steps), default=0)
    q = np.full((len(steps), n), np.nan, dtype=np.float32)
    for k, s in enumerate(steps):
        if "q" in s and len(s["q"]) == n:
            q[k] = s["q"]
    return ViewRecord(
        run_dir=Path("<live>"),
        episode={**episode, "steps": steps},
        step_q=q,
        step_camera=np.array([s["camera_pose"] for s in steps], dtype=float).reshape(-1, 4, 4),
        step_capture=np.array(recorder.step_capture[: len(steps)], dtype=np.int32),
        clouds=[c.astype(np.float32) for c in recorder.clouds],
        capture_pose=np.array(recorder.capture_poses, dtype=float).reshape(-1, 4, 4),
        scene=scene,
        robot=robot,
        fov_deg=fov_deg,
        g0=g0,
        tracks=list(recorder.tracks),
    )

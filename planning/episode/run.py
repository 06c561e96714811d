"""Running whole episodes: on a simulated arm (a robot profile's) or a free camera, and writing ``runs/<id>/``."""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.errors import ConfigError
from nvp.io import atomic_write_json, to_jsonable
from nvp.scene import Scene, Table
from perception.camera import DepthCamera
from planning.episode.detection_stack import DetectionStack, database_and_config, load_detection_stack
from planning.episode.episode import EpisodeConfig, EpisodeLog, Reporter
from planning.episode.recording import VIEW_FILE, CaptureRecorder, write_view
from planning.episode.report import episode_results, plot_beliefs, plot_paths, render_scene_picture, robot_record
from planning.episode.table import run_episode
from planning.episode.viewer import LiveEpisode
from planning.episode.wire_rig import EpisodeStopped, RecordingReporter, WireArm, WireRig
from planning.motion.arm_stack import build_arm_stack
from planning.motion.camera_motion import RadiusConfig
from planning.motion.rig import ArmRig, FreeCameraRig, Rig
from robot.arm_interface import ArmInterface
from robot.description import RobotConfig
from robot.kinematics import ArmKinematics
from robot.sim_arm import SimulatedArm
from robot.world import PyBulletWorld


@dataclass(frozen=True)
class SimulationSetup:
    """How an episode is simulated.

    Attributes:
        use_arm: move the simulated arm (IK + OMPL + adaptive radius); False: a free camera.
        gui: show the pybullet GUI of the simulated arm.
        robot: the robot profile, held joints and base pose.
        start_q: the arm's start configuration (None: the profile's ready pose).
        radii: the viewsphere radius and its adaptation range (arm only).

    The free camera starts at the camera pose of the arm's start configuration.
    """

    use_arm: bool = True
    gui: bool = False
    robot: RobotConfig = field(default_factory=RobotConfig)
    start_q: tuple[float, ...] | None = None
    radii: RadiusConfig = field(default_factory=RadiusConfig)


def make_rig(
    scene: Scene, stack: DetectionStack, setup: SimulationSetup, rng: np.random.Generator
) -> tuple[FreeCameraRig | ArmRig, SimulatedArm | None]:
    """The rig and (for the arm) the simulated arm holding the truth (``rng``: the sensor noise,
    the IK's restarts)."""
    camera = DepthCamera(stack.config.perception.camera)
    q0 = setup.robot.profile.ready_q if setup.start_q is None else np.asarray(setup.start_q, float)
    if not setup.use_arm:
        pose = ArmKinematics(setup.robot).camera_pose(q0)
        return FreeCameraRig(scene, stack.db, camera, rng, pose), None
    planner_stack = build_arm_stack(Scene(scene.table, (), scene.name), robot=setup.robot, radii=setup.radii)
    try:
        check_start(planner_stack.world, q0, setup.robot, from_profile=setup.start_q is None)
        arm = SimulatedArm(scene, stack.db, camera, rng, q0, robot=setup.robot, gui=setup.gui)
    except BaseException:
        planner_stack.close()
        raise
    return ArmRig(arm, planner_stack, rng), arm


def check_start(world: PyBulletWorld, q0: np.ndarray, robot: RobotConfig, from_profile: bool = True) -> None:
    """ConfigError if the arm at ``q0`` (n,) collides in ``world`` (itself, its pedestal, the table,
    the objects): a ready pose that does not suit the base, or a base that puts the arm into the
    table (``from_profile``: q0 is the profile's ready pose, and the message names ready.q)."""
    contacts = world.contacts(q0)
    if contacts:
        c, p = contacts[0], robot.profile
        x, y, yaw, z = robot.base
        what = f"ready.q of robot profile {p.path or p.name}" if from_profile else "the start configuration"
        raise ConfigError(
            f"{what} is in collision with the base at ({x:.2f}, {y:.2f}, yaw {yaw:.2f}, z {z:.2f}): "
            f"{c.link} touches {c.other}: move the base or choose another ready pose"
        )


def simulate_episode(
    scene: Scene,
    stack: DetectionStack,
    config: EpisodeConfig,
    setup: SimulationSetup,
    seed: int,
    reporter: Reporter | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
    recorder: CaptureRecorder | None = None,
) -> tuple[dict[str, Any], EpisodeLog]:
    """Runs one episode on a simulated scene; returns (results JSON, the episode log).

    The results record the arm (``robot``: :func:`planning.episode.report.robot_record`; for a
    free camera, the arm whose ready pose it starts from).

    Args:
        scene: the true scene.
        stack: the trained detection models and the POMDP.
        config: the episode's configuration.
        setup: the arm or a free camera.
        seed: seeds the sensor noise, the IK and the policies (one generator).
        reporter: optional progress sink.
        on_step: called with every step record as it is made (progress bars).
        recorder: keeps the captures for the viewer (:func:`write_run` writes them to ``view.npz``).
    """
    rng = np.random.default_rng(seed)
    rig, arm = make_rig(scene, stack, setup, rng)
    step_sink = on_step
    if recorder is not None:
        rec = recorder

        def step_sink(step: dict[str, Any]) -> None:
            rec.on_step(step)
            if on_step is not None:
                on_step(step)

    try:
        sensor = rig if recorder is None else recorder.wrap(rig)
        log = run_episode(sensor, stack, scene.table, config, rng, reporter, step_sink)
        results = episode_results(log, stack, scene)
        results["robot"] = robot_record(setup.robot)
        if arm is not None:
            results["summary"]["execution_collisions"] = arm.collisions
            results["summary"]["trajectories_executed"] = arm.executed
            results["final_q"] = np.round(arm.configuration(), 6).tolist()
        results["steps"] = log.steps
        return results, log
    finally:
        if arm is not None:
            arm.close()
        if isinstance(rig, ArmRig):
            rig.stack.close()


def write_run(
    out: Path,
    results: dict[str, Any],
    scene: Scene,
    stack: DetectionStack,
    meta: dict[str, Any],
    recorder: CaptureRecorder | None = None,
) -> None:
    """``episode.json`` and the PNG figures of one run; with the episode's ``recorder``, also
    ``view.npz`` (what ``nvp view`` shows: :mod:`planning.episode.recording`)."""
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "meta": meta,
        "scene": scene.to_json(),
        "hypotheses": stack.hypotheses.labels,
        "viewpoints": stack.directions.round(6).tolist(),
        **results,
    }
    atomic_write_json(out / "episode.json", to_jsonable(doc))
    if recorder is not None:
        cam = stack.config.perception.camera
        write_view(out / VIEW_FILE, results, scene, recorder, (cam.fov_x_deg, cam.fov_y_deg), float(stack.problem.g0))
    plot_beliefs(results, stack.hypotheses.labels, out / "beliefs.png")
    plot_paths(results, stack.directions, out / "viewsphere_paths.png")
    render_scene_picture(
        results, scene, stack.db, out / "scene.png", np.asarray(results["final_q"]) if "final_q" in results else None
    )


def new_run_dir(root: Path, prefix: str = "episode") -> Path:
    """A fresh ``<root>/<prefix>-<time>`` directory name (not created)."""
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = root / f"{prefix}-{stamp}"
    k = 1
    while out.exists():
        out = root / f"{prefix}-{stamp}-{k}"
        k += 1
    return out


def ros_runner(
    arm: ArmInterface,
    reporter: Reporter,
    policy: str = "nvp",
    quick: bool = False,
    objects: str | None = None,
    interest: str | None = None,
    seed: int = 0,
    rho: float = WORKING_RADIUS,
    robot: RobotConfig | None = None,
    move_tries: int = 2,
    view_port: int | None = None,
    on_page: Callable[[LiveEpisode], None] | None = None,
) -> dict[str, Any]:
    """Algorithm 1 against an arm on the ROS 2 wire (``robot.ros.ros_arm.RosArm``).

    The planner knows the default table (its collision model plans around it and around the
    objects it perceives) and the arm (``robot``: profile, held joints, base; default the PR2),
    whose model it plans with; the truth is unknown, so the result has decisions but no costs of
    decisions. Returns a JSON-ready dict (``executed``: every commanded motion completed;
    ``status``: ``finished``, or why the episode stopped — ``arm_lost``, ``no_capture``,
    ``stop_requested`` —; ``faults``: the arm's fault counts by kind). On an arm that can say
    whether it is alive (``RosArm``), the rig tolerates the wire's faults
    (:class:`planning.episode.wire_rig.WireRig`: a missed arrival is re-planned from the reported
    state up to ``move_tries`` times in all, a lost arm is held for); the status is reported too.

    With ``view_port`` (0: any free port), the live page of ``nvp episode --view``
    (:class:`planning.episode.viewer.LiveEpisode`) shows the planner's own picture as the episode
    runs: the table, the objects as perceived (their points, coloured by state), the captured
    clouds, the arm at its reported configuration, beliefs and decisions; there is no truth.
    ``on_page`` is given the page once it is up (before the episode starts), and the page then
    outlives the runner (the caller stops it); without ``on_page`` it is stopped when the runner
    returns.
    """
    db, config = database_and_config(objects, interest, quick)
    stack = load_detection_stack(db, config, progress=False)
    if policy == "nvp":
        stack.ensure_solved()
    table = Table()
    arm_config = robot or RobotConfig()
    planner = build_arm_stack(Scene(table), robot=arm_config, radii=RadiusConfig(rho=rho))
    rng = np.random.default_rng(seed)
    recorder = RecordingReporter(reporter)
    faults = getattr(arm, "faults", {})
    captures = CaptureRecorder() if view_port is not None else None
    page = None
    on_step: Callable[[dict[str, Any]], None] | None = None
    try:
        if captures is not None and view_port is not None:
            page = live_page(stack, table, arm_config, rho, captures, view_port)
            if on_page is not None:
                on_page(page)
            on_step = _page_steps(captures, page)
        arm_rig = ArmRig(arm, planner, rng)
        rig: Rig = WireRig(arm_rig, arm, recorder, move_tries) if isinstance(arm, WireArm) else arm_rig
        sensor = rig if captures is None else captures.wrap(rig)
        log = run_episode(sensor, stack, table, EpisodeConfig(policy=policy, rho=rho), rng, recorder, on_step)
        results = episode_results(log, stack, None)
        if page is not None:
            page.finish({k: results[k] for k in ("objects", "totals", "summary")})
    except EpisodeStopped as stop:
        halt = getattr(arm, "stop", None)
        if stop.status != "stop_requested" and callable(halt):
            halt()  # hold where it is (or an empty trajectory if the state is stale): nothing moves on
        recorder.status({"phase": "stopped", "status": stop.status, "reason": stop.reason})
        return {
            "executed": False,
            "status": stop.status,
            "reason": stop.reason,
            "decisions": recorder.decisions,
            "faults": dict(faults),
        }
    finally:
        planner.close()
        if page is not None and on_page is None:
            page.stop()
    recorder.status({"phase": "finished", "status": "finished", "decisions": len(recorder.decisions)})
    failed = [
        s
        for s in log.steps
        if s["kind"] in ("unreachable", "turn_failed") and "did not complete" in s.get("reason", "")
    ]
    return {
        "executed": not failed,
        "status": "finished",
        "faults": dict(faults),
        "summary": results["summary"],
        "totals": results["totals"],
        "decisions": [
            {
                "id": o["id"],
                "decision": o["decision"],
                "centroid": o["centroid"],
                "pose": o["pose"],
                "measurements": o["measurements"],
                "movement": o["movement"],
            }
            for o in results["objects"]
        ],
    }


def live_page(
    stack: DetectionStack, table: Table, robot: RobotConfig, rho: float, captures: CaptureRecorder, port: int
) -> LiveEpisode:
    """The live page of an episode on an arm whose scene is unknown (the ROS runner's): the
    table, no true objects (``meta["truth"]`` False: the page says so), the captures of
    ``captures``."""
    cam = stack.config.perception.camera
    return LiveEpisode(
        Scene(table),
        stack.db,
        stack.hypotheses.labels,
        stack.directions,
        robot_record(robot),
        {"free_camera": False, "rho": rho, "database": stack.db.source, "truth": False},
        captures,
        (cam.fov_x_deg, cam.fov_y_deg),
        float(stack.problem.g0),
        port,
    )


def _page_steps(captures: CaptureRecorder, page: LiveEpisode) -> Callable[[dict[str, Any]], None]:
    """The step callback that feeds the live ``page`` (the captures noted first, as ``nvp episode`` does)."""

    def on_step(rec: dict[str, Any]) -> None:
        captures.on_step(rec)
        page.step(rec)

    return on_step

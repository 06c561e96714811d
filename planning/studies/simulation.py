"""The paper's simulation study (Table I): static, random walk, greedy MI and NVP compared.

70 scenes by default: the object of interest in the middle of the table, 10 scenes for each
of its 6 yaw hypotheses and 10 with a non-interest object instead (H(c∅)), 2–4 occluders
around; 50 repetitions per scene from different start viewpoints (the same starts and sensor
noise for every method: a paired comparison); every observation a rendered noisy cloud
through the VP-Tree. Default: a free camera placed exactly at viewpoints (the paper's
simulation); ``robot=True`` moves a simulated arm (IK + OMPL + adaptive radius): the robot
profile ``robot_profile`` (the PR2 by default) with its base at ``base`` (default: the profile's).

``planner`` (issue 16): ``sequential`` (the paper's planning with ψ = ψ∅, the default),
``occlusion`` (NVP planned with the occlusion states predicted from the perceived occluders,
``planning.episode.single_object``) or ``both`` (the two for NVP on the same scenes, starts and
seeds; the other methods run once, sequentially). With one object there is no other object in
view, so the ``joint`` planner of the tables would be the occlusion planner here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.errors import InputError
from nvp.scene import Scene
from nvp.sweep import Task
from perception.camera import DepthCamera
from perception.objects import ObjectDatabase
from planning.episode.detection_stack import DetectionStack, database_and_config, load_detection_stack
from planning.episode.occlusion_planning import occlusion_policy
from planning.episode.recording import CaptureRecorder
from planning.episode.run import check_start
from planning.episode.scenes import SimulationScene, simulation_scenes
from planning.episode.single_object import SingleObjectResult, run_single_object
from planning.motion.arm_stack import build_arm_stack
from planning.motion.camera_motion import RadiusConfig
from planning.motion.rig import ArmRig, FreeCameraRig, Rig
from planning.studies.report import true_index
from robot.description import RobotConfig, robot_config
from robot.kinematics import ArmKinematics
from robot.sim_arm import SimulatedArm

METHODS = ("static", "random", "gmi", "nvp")
PLANNERS = ("sequential", "occlusion")  # the single-object protocol's (one object: nothing else in view)


@dataclass(frozen=True)
class StudyConfig:
    """Sizes and settings of a single-object study (simulation or orientation)."""

    scenes_per_hypothesis: int = 10
    reps: int = 50
    methods: tuple[str, ...] = METHODS
    robot: bool = False
    rho: float = WORKING_RADIUS
    seed: int = 0
    quick: bool = False
    objects: str | None = None
    interest: str = "handlebottle"
    units: str = "m"  # the file units of ``objects`` (m, cm or mm)
    robot_profile: str = "pr2"  # a shipped profile's name or a profile file (with robot=True)
    base: tuple[float, float, float] | None = None  # the arm's base (x, y, yaw); None: the profile's
    planner: str = "sequential"  # sequential, occlusion or both (issue 16; occlusion is NVP's only)


def method_planners(cfg: StudyConfig, method: str) -> tuple[str, ...]:
    """The planners ``method`` runs with: NVP every one of ``cfg.planner`` (``both``: :data:`PLANNERS`),
    the other methods the paper's sequential planning only."""
    if method != "nvp":
        return ("sequential",)
    return PLANNERS if cfg.planner == "both" else (cfg.planner,)


def study_tasks(cfg: StudyConfig, n_scenes: int) -> list[Task]:
    """One task per (scene, repetition, method, planner), keyed so a resumed sweep can skip it (the
    sequential planner's keys ``SSS-RR-METHOD`` as before the planners existed, the others'
    ``PLANNER-SSS-RR-METHOD``); a scene's repetition has the same seed under every planner."""
    base = asdict(cfg)
    base["methods"] = list(cfg.methods)
    return [
        Task(
            f"{s:03d}-{r:02d}-{m}" if planner == "sequential" else f"{planner}-{s:03d}-{r:02d}-{m}",
            {**base, "scene": s, "rep": r, "method": m, "planner": planner},
        )
        for s in range(n_scenes)
        for r in range(cfg.reps)
        for m in cfg.methods
        for planner in method_planners(cfg, m)
    ]


def table_method(line: dict) -> str:
    """The row name of a results line in Table I: its method, with ``-occlusion`` for the occlusion planner."""
    planner = line.get("planner", "sequential")
    return line["method"] if planner == "sequential" else f"{line['method']}-{planner}"


@lru_cache(maxsize=2)
def _context(
    objects: str | None, interest: str, quick: bool, seed: int, per_hyp: int, n_roll: int = 1, units: str = "m"
) -> tuple[ObjectDatabase, DetectionStack, list[SimulationScene]]:
    """Per-process models and scenes (loaded from the cache the driver filled)."""

    db, config = database_and_config(objects, interest, quick, n_roll, units)

    stack = load_detection_stack(db, config, progress=False)
    stack.ensure_solved()
    scenes = simulation_scenes(db, n_yaws=config.n_yaw, per_hypothesis=per_hyp, seed=seed)
    return db, stack, scenes


def episode_rng(seed: int, scene: int, rep: int) -> np.random.Generator:
    return np.random.default_rng([seed, scene, rep])


def make_single_rig(
    stack: DetectionStack,
    scene: Scene,
    rng: np.random.Generator,
    robot: bool,
    rho: float,
    arm_config: RobotConfig | None = None,
) -> tuple[Rig, Callable[[], None]]:
    """A free camera or the simulated arm (``arm_config``, default the PR2) for one scene; returns (rig, closer)."""

    camera = DepthCamera(stack.config.perception.camera)
    if not robot:
        return FreeCameraRig(
            scene, stack.db, camera, rng, ArmKinematics().camera_pose(RobotConfig().profile.ready_q)
        ), lambda: None
    arm_config = arm_config or RobotConfig()
    meshes = {o.name: stack.db.mesh(o.name) for o in scene.objects}
    planner = build_arm_stack(scene, meshes, robot=arm_config, radii=RadiusConfig(rho=rho))
    try:
        check_start(planner.world, arm_config.profile.ready_q, arm_config)
        arm = SimulatedArm(scene, stack.db, camera, rng, arm_config.profile.ready_q, robot=arm_config)
    except BaseException:
        planner.close()
        raise
    rig = ArmRig(arm, planner, rng)

    def close() -> None:
        arm.close()
        planner.close()

    return rig, close


def simulation_worker(payload: dict) -> dict:
    """Runs one (scene, repetition, method) of the simulation study."""
    return simulation_episode(payload)[0]


def simulation_episode(
    payload: dict, recorder: CaptureRecorder | None = None
) -> tuple[dict, SingleObjectResult, SimulationScene, DetectionStack]:
    """One (scene, repetition, method): (the results line, the run, the scene, the stack);
    ``recorder`` keeps the captures and steps for the viewer (``nvp view BENCH --episode KEY``)."""
    db, stack, scenes = _context(
        payload["objects"],
        payload["interest"],
        payload["quick"],
        payload["seed"],
        payload["scenes_per_hypothesis"],
        units=payload.get("units", "m"),
    )
    sim = scenes[payload["scene"]]
    rng = episode_rng(payload["seed"], payload["scene"], payload["rep"])
    start = int(rng.integers(len(stack.directions)))
    arm_config = robot_config(payload.get("robot_profile", "pr2"), payload.get("base"))
    planner = payload.get("planner", "sequential")
    if planner not in PLANNERS or (planner != "sequential" and payload["method"] != "nvp"):
        raise InputError(f"planner {planner!r} for method {payload['method']!r}: occlusion planning is NVP's")
    occlusion = planner == "occlusion"
    policy = occlusion_policy(stack) if occlusion else stack.policy(payload["method"])
    rig, close = make_single_rig(stack, sim.scene, rng, payload["robot"], payload["rho"], arm_config)
    try:
        res = run_single_object(
            rig,
            stack,
            sim.scene.table,
            sim.scene.objects[0].position,
            start,
            policy,
            rng,
            payload["rho"],
            model=sim.scene.objects[0].name,
            recorder=recorder,
            occlusion=occlusion,
        )
    finally:
        close()
    t = true_index(stack, sim.true_class, sim.true_yaw_index)
    dc = float(stack.problem.decision_cost[res.decided, t])
    g0 = float(stack.problem.g0)
    line = {
        "scene": payload["scene"],
        "rep": payload["rep"],
        "method": payload["method"],
        "planner": planner,
        "true": t,
        "decided": res.decided,
        "measurements": res.measurements,
        "movement": res.movement,
        "decision_cost": dc,
        "total_cost": g0 * res.measurements + res.movement + dc,
        "unreachable": len(res.unreachable),
        "joint_path_length": res.joint_path_length,
        "forced": res.forced,
        "wall_s": res.wall_s,
        "occluders": sim.occluders_placed,
        "occluders_asked": sim.occluders_asked,
        "psis": res.psis,
        "plan_s": [round(v, 4) for v in res.plan_s],
        "plan_cpu_s": [round(v, 4) for v in res.plan_cpu_s],
    }
    return line, res, sim, stack

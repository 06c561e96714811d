"""Every shipped robot profile through the whole stack, a profile of an arm that does not ship,
and the profile errors a user can make (each one line naming the field).

Per shipped arm (pr2, panda, ur5): Pinocchio and MuJoCo agree on the camera pose, the IK puts
the camera on reachable viewpoints of the default object position looking at it, OMPL plans a
collision-free move between two of them, and a ``--quick`` episode decides its object.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from launch_scripts.cli import build_parser, main
from nvp.defaults import WORKING_RADIUS
from nvp.errors import ConfigError
from nvp.scene import PlacedObject, Scene, Table, resting_pose
from nvp.sphere import planning_directions
from planning.episode.detection_stack import DetectionStack, database_and_config, load_detection_stack
from planning.episode.episode import EpisodeConfig
from planning.episode.report import robot_from_record, robot_record
from planning.episode.run import SimulationSetup, simulate_episode, write_run
from planning.motion.arm_stack import ArmStack, build_arm_stack
from planning.motion.reachability import reachability_at, summarize, validate_position
from planning.motion.reachability_report import write_position_report
from planning.studies.orientation import OrientationConfig, orientation_tasks
from planning.studies.simulation import StudyConfig, study_tasks
from planning.studies.tabletop import TabletopConfig, tabletop_tasks
from robot.description import RobotConfig, resolved_urdf, robot_config
from robot.kinematics import ArmKinematics
from robot.mujoco_model import build_mujoco_arm, mujoco_frame_pose
from robot.obstacles import check_base
from robot.profile import PROFILE_DIR, SHIPPED, resolve_source
from robot.world import PyBulletWorld

CENTER = np.array([0.55, -0.30, 0.72])  # the default object position
MODELS = ("handlebottle", "mug", "cerealbox")
PANDA = (PROFILE_DIR / "panda.toml").read_text()


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


@pytest.fixture(scope="module", params=SHIPPED)
def arm(request: pytest.FixtureRequest) -> Iterator[tuple[RobotConfig, ArmStack]]:
    config = robot_config(request.param)
    stack = build_arm_stack(Scene(Table()), robot=config)
    yield config, stack
    stack.close()


@pytest.fixture(scope="module")
def views(arm: tuple[RobotConfig, ArmStack]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Two reachable, collision-free viewpoints of the default object at the working radius,
    as (direction (3,), configuration (n,)): the first found from the ready pose, top down, and
    one at least 60° away from it."""
    config, stack = arm
    dirs = planning_directions()
    found: list[tuple[np.ndarray, np.ndarray]] = []
    rng = np.random.default_rng(0)
    for i in np.argsort(-dirs[:, 2]):
        d = dirs[i]
        if found and angle_between(found[0][0], d) < np.radians(60):
            continue
        res = stack.ik.solve_viewpoint(CENTER, d, WORKING_RADIUS, q_start=config.profile.ready_q, rng=rng)
        if res.success and not stack.world.contacts(res.q):
            found.append((d, res.q))
            if len(found) == 2:
                return found
    raise AssertionError(f"{config.profile.name}: fewer than two reachable viewpoints 60° apart")


def test_pinocchio_and_mujoco_agree_on_the_camera_pose(arm: tuple[RobotConfig, ArmStack]) -> None:
    config, stack = arm
    mj = build_mujoco_arm(config)
    rng = np.random.default_rng(11)
    for _ in range(25):
        q = stack.kinematics.random_configuration(rng)
        A, B = stack.kinematics.camera_pose(q), mujoco_frame_pose(mj, q)
        assert np.linalg.norm(A[:3, 3] - B[:3, 3]) <= 1e-6
        assert angle_between(A[:3, 0], B[:3, 0]) <= 1e-6 and angle_between(A[:3, 2], B[:3, 2]) <= 1e-6


def test_ik_puts_the_camera_on_a_viewpoint_looking_at_the_object(
    arm: tuple[RobotConfig, ArmStack], views: list[tuple[np.ndarray, np.ndarray]]
) -> None:
    config, stack = arm
    tol = stack.ik.config
    for d, q in views:
        assert q.shape == (config.dof,) and stack.kinematics.limits.contains(q)
        T = stack.kinematics.camera_pose(q)
        assert np.linalg.norm(T[:3, 3] - (CENTER + WORKING_RADIUS * d)) <= tol.position_tolerance
        # the optical axis (z) passes through the object
        assert np.degrees(angle_between(T[:3, 2], CENTER - T[:3, 3])) <= tol.orientation_tolerance_deg
        assert stack.world.contacts(q) == []


def test_ompl_plans_a_collision_free_move_between_two_viewpoints(
    arm: tuple[RobotConfig, ArmStack], views: list[tuple[np.ndarray, np.ndarray]]
) -> None:
    _, stack = arm
    (_, qa), (_, qb) = views
    plan = stack.planner.plan(qa, qb)
    assert plan.success, plan.reason
    np.testing.assert_allclose(plan.path[0], qa)
    np.testing.assert_allclose(plan.path[-1], qb)
    assert all(stack.kinematics.limits.contains(q) for q in plan.path)
    for a, b in zip(plan.path[:-1], plan.path[1:]):  # re-checked finer than the planner did
        assert not stack.world.segment_in_collision(a, b, resolution=0.005)


# ----------------------------------------------------------------------------- quick episodes
@pytest.fixture(scope="module")
def detection(small_objects) -> DetectionStack:
    """The quick models of three objects (trained once per test session, as tests/test_episode.py's)."""
    db, cfg = database_and_config(str(small_objects(*MODELS)), "handlebottle", quick=True)
    stack = load_detection_stack(db, cfg, progress=False, workers=1)
    stack.ensure_solved()
    return stack


@pytest.mark.parametrize("name", SHIPPED)  # a few seconds each on 2 cores once the quick models are trained
def test_a_quick_episode_decides_its_object(detection: DetectionStack, name: str, tmp_path: Path) -> None:
    table = Table()
    pose = resting_pose(detection.db.mesh("handlebottle")[0], table, *CENTER[:2], np.radians(120))
    scene = Scene(table, (PlacedObject("handlebottle", pose),), "one")
    config = robot_config(name)
    results, _ = simulate_episode(scene, detection, EpisodeConfig(policy="nvp"), SimulationSetup(robot=config), seed=5)
    (obj,) = results["objects"]
    assert obj["decision"] is not None and obj["measurements"] >= 1
    assert obj["truth"]["name"] == "handlebottle"
    assert results["summary"]["execution_collisions"] == 0
    assert results["robot"]["profile"] == name and results["robot"]["spec"] == name
    assert len(results["final_q"]) == config.dof
    measures = [s for s in results["steps"] if s["kind"].startswith("measure")]
    assert measures and all(len(s["q"]) == config.dof for s in measures)
    write_run(tmp_path, results, scene, detection, {"robot": results["robot"]})
    assert (tmp_path / "scene.png").stat().st_size > 500
    assert json.loads((tmp_path / "episode.json").read_text())["robot"]["base"] == list(config.base)


def test_a_base_that_puts_the_ready_pose_into_the_table_is_one_line(detection: DetectionStack) -> None:
    table = Table()
    pose = resting_pose(detection.db.mesh("mug")[0], table, *CENTER[:2])
    scene = Scene(table, (PlacedObject("mug", pose),), "one")
    setup = SimulationSetup(robot=robot_config("pr2", (0.3, -0.3, 1.57)))  # beside the table, turned left
    check_base(setup.robot, table)  # the base itself is allowed: it stands on the floor
    with pytest.raises(ConfigError, match=r"ready.q of robot profile .*pr2.toml is in collision .*touches table"):
        simulate_episode(scene, detection, EpisodeConfig(policy="nvp"), setup, seed=5)


# ------------------------------------------------------------ an arm that does not ship as a profile
XARM7 = """
name = "xarm7"
description = "UFactory xArm 7 on a pedestal at the table's near edge, a depth camera on the flange"

[urdf]
source = "example-robot-data:xarm_description/urdf/xarm7.urdf"

[chain]
joints = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7"]

[camera]   # beside the flange, looking out of it (link7's z)
parent = "link7"
xyz = [0.07, 0.0, 0.03]
rpy = [0.0, -1.5707963267948966, 0.0]

[base]
xy = [0.25, -0.30]
yaw = 0.0
z = 0.65

[ready]    # the camera 0.5 m above the default object position, looking down (CameraIK)
q = [1.49, -0.63, -0.88, 1.57, -0.5, 1.95, -2.6]
"""


def test_a_profile_for_an_arm_that_does_not_ship_runs_a_reachability_report(tmp_path: Path) -> None:
    # Kinova's URDF in example-robot-data has COLLADA (.dae) collision meshes, which MuJoCo cannot
    # load (the next test); the xArm 7's are STL.
    path = tmp_path / "xarm7.toml"
    path.write_text(XARM7)
    config = robot_config(str(path))
    assert config.profile.name == "xarm7" and config.dof == 7
    check_base(config, Table())
    stack = build_arm_stack(Scene(Table()), robot=config)
    try:
        assert stack.world.contacts(config.profile.ready_q) == []
        dirs = planning_directions()[::6]  # 7 viewpoints keep it quick
        radii = [0.4, 0.5]
        center = validate_position(stack, Table(), CENTER, radii)
        rows = reachability_at(stack, center, dirs, radii)
        summary = summarize(rows, radii, len(dirs))
        write_position_report(tmp_path / "reach", rows, summary, center, "xarm7")
    finally:
        stack.close()
    assert len(rows) == len(dirs) * len(radii)
    assert summary["reach_percent_by_radius"]["0.5"] > 0  # the top viewpoints at least
    assert all(not r.reachable or r.position_error_mm <= 5.0 for r in rows)
    doc = json.loads((tmp_path / "reach" / "reachability.json").read_text())
    assert doc["summary"]["viewpoints"] == len(dirs)
    assert (tmp_path / "reach" / "viewsphere.png").stat().st_size > 500


def _kinova(tmp_path: Path) -> Path:
    path = tmp_path / "kinova.toml"
    path.write_text(
        XARM7.replace("xarm_description/urdf/xarm7.urdf", "kinova_description/robots/kinova.urdf")
        .replace(
            '"joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7"',
            ", ".join(f'"j2s6s200_joint_{i}"' for i in range(1, 7)),
        )
        .replace('parent = "link7"', 'parent = "j2s6s200_link_6"')
        .replace(
            "xyz = [0.07, 0.0, 0.03]\nrpy = [0.0, -1.5707963267948966, 0.0]",
            "xyz = [0.07, 0.0, -0.03]\nrpy = [0.0, 1.5707963267948966, 0.0]",
        )
        .replace("q = [1.49, -0.63, -0.88, 1.57, -0.5, 1.95, -2.6]", "q = [0.0, 3.14, 3.14, 0.0, 3.14, 0.0]")
    )
    return path


def test_an_arm_with_collada_collision_meshes_gets_them_as_stl_and_reaches_a_viewpoint(tmp_path: Path) -> None:
    # Kinova's URDF in example-robot-data has COLLADA (.dae) collision meshes, which MuJoCo cannot
    # load: robot.meshes converts them to STL for every loader.
    config = robot_config(str(_kinova(tmp_path)))
    text = resolved_urdf(config).read_text()
    assert ".dae" not in "".join(m for m in re.findall(r"<collision>.*?</collision>", text, re.S))
    kin = ArmKinematics(config)
    arm = build_mujoco_arm(config)
    rng = np.random.default_rng(0)
    for q in (kin.random_configuration(rng) for _ in range(5)):
        np.testing.assert_allclose(kin.camera_pose(q), mujoco_frame_pose(arm, q), atol=1e-6)
    stack = build_arm_stack(Scene(Table()), robot=config)
    try:
        assert stack.world.contacts(config.profile.ready_q) == []
        r = stack.ik.solve_viewpoint(CENTER, np.array([0.0, 0.0, 1.0]), 0.5, q_start=config.profile.ready_q, rng=rng)
        assert r.success and not stack.world.in_collision(r.q)
    finally:
        stack.close()


def test_a_collision_mesh_in_an_unknown_format_is_one_line_naming_urdf_source(tmp_path: Path) -> None:
    src = resolve_source("example-robot-data:xarm_description/urdf/xarm7.urdf")
    text = src.read_text()
    block = next(b for b in re.findall(r"<collision>.*?</collision>", text, re.S) if "filename=" in b)
    mesh = re.search(r'filename="([^"]+)"', block)
    assert mesh is not None
    bad = block.replace(mesh.group(1), mesh.group(1).rsplit(".", 1)[0] + ".3ds")
    (tmp_path / "xarm7.urdf").write_text(text.replace(block, bad, 1))
    path = tmp_path / "bad.toml"
    path.write_text(XARM7.replace("example-robot-data:xarm_description/urdf/xarm7.urdf", str(tmp_path / "xarm7.urdf")))
    with pytest.raises(ConfigError, match=r"urdf.source: the collision mesh .*\.3ds of link"):
        robot_config(str(path))


# ----------------------------------------------------------------------------------- bad input
def _bad_panda(tmp_path: Path, old: str, new: str) -> str:
    """The panda profile with ``old`` replaced by ``new``, derived at load time (no committed URDF)."""
    text = PANDA.replace('derived = "panda_wrist_camera.urdf"\n', "")
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new))
    return str(path)


def _load_in_world(spec: str) -> None:
    config = robot_config(spec)
    check_base(config, Table())
    PyBulletWorld(config).close()


READY = "q = [1.55, -1.16, -0.74, -2.03, -0.74, 1.13, -1.47]"


@pytest.mark.parametrize(
    "old, new, words",
    [
        ('parent = "panda_hand"', 'parent = "panda_link3"', ["camera.parent", "panda_link3", "not moved by the"]),
        ('parent = "panda_hand"', 'parent = "no_such_link"', ["camera.parent", "no link 'no_such_link'"]),
        ('"panda_joint7"]', '"panda_joint9"]', ["chain.joints", "no joint 'panda_joint9'"]),
        ("panda_description/urdf/panda.urdf", "panda_description/urdf/no_such.urdf", ["urdf.source", "cannot be read"]),
        ("z = 0.65", "z = -0.2", ["base.z", "below the floor"]),
        (
            "xy = [0.25, -0.30]\nyaw = 0.0\nz = 0.65",
            "xy = [0.75, -0.30]\nyaw = 0.0\nz = 0.3",
            ["base.xy", "inside the table"],
        ),
        ("xyz = [0.07, 0.0, 0.04]", "xyz = [0.0, 0.0, 0.0]", ["camera.xyz/rpy", "inside panda_hand", "mm deep"]),
        (
            'parent = "panda_hand"\nxyz = [0.07, 0.0, 0.04]',
            'parent = "panda_link8"\nxyz = [0.0, 0.0, -0.06]',
            ["camera.xyz/rpy", "inside panda_link6"],
        ),
        (
            READY,
            "q = [1.55, -1.16, -0.74, 0.5, -0.74, 1.13, -1.47]",
            ["ready.q[3]", "outside the limits", "panda_joint4"],
        ),
        (READY, "q = [-1.97, 1.66, 0.09, -2.72, 0.72, 2.91, 0.65]", ["ready.q", "self-collision", "panda_link0"]),
        (READY, "q = [1.55, -1.16]", ["ready.q", "needs 7 numbers"]),
    ],
    ids=[
        "parent-off-chain",
        "parent-unknown",
        "joint-missing",
        "urdf-missing",
        "base-below-floor",
        "base-in-table",
        "camera-in-parent",
        "camera-in-link",
        "ready-out-of-limits",
        "ready-in-collision",
        "ready-length",
    ],
)
def test_a_bad_profile_is_one_line_naming_the_field(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    spec = _bad_panda(tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        _load_in_world(spec)
    message = str(err.value)
    assert "\n" not in message and str((tmp_path / "bad.toml").resolve()) in message
    for w in words:
        assert w in message, message


def test_an_unparseable_urdf_names_urdf_source(tmp_path: Path) -> None:
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot")
    spec = _bad_panda(tmp_path, "example-robot-data:panda_description/urdf/panda.urdf", str(broken))
    with pytest.raises(ConfigError, match=r"urdf.source .*broken.urdf is not valid XML"):
        robot_config(spec)
    broken.write_text("<sdf version='1.6'><model name='x'/></sdf>")
    with pytest.raises(ConfigError, match=r"urdf.source .*broken.urdf is not a URDF \(root <sdf>\)"):
        robot_config(spec)


@pytest.mark.parametrize(
    "argv_tail, words",
    [
        (("xyz = [0.07, 0.0, 0.04]", "xyz = [0.0, 0.0, 0.0]"), "camera.xyz/rpy puts the camera inside panda_hand"),
        (('"panda_joint7"]', '"panda_joint9"]'), "chain.joints"),
    ],
)
def test_cli_bad_profile_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv_tail: tuple[str, str], words: str
) -> None:
    spec = _bad_panda(tmp_path, *argv_tail)
    assert main(["episode", "--quick", "--robot", spec, "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "run").exists()


def test_cli_bad_base_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["benchmark", "simulation", "--robot", "pr2", "--base", "0.7,-0.3,0", "--quick"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "inside the table" in err[0], err
    assert main(["benchmark", "simulation", "--base", "0.2,-0.3,0", "--quick"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--robot" in err[0], err
    assert main(["episode", "--quick", "--base", "0.3,-0.3,1.57", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ready.q of robot profile" in err[0] and "touches table" in err[0], err
    assert not (tmp_path / "run").exists()


def test_robot_options_of_the_episode_and_benchmark_commands() -> None:
    parser = build_parser()
    assert parser.parse_args(["episode"]).robot == "pr2"
    assert parser.parse_args(["episode", "--robot", "ur5", "--base", "0.2,-0.3,0"]).base == "0.2,-0.3,0"
    for study in ("simulation", "orientation"):  # a free camera unless --robot; --robot alone: the PR2
        assert parser.parse_args(["benchmark", study]).robot is None
        assert parser.parse_args(["benchmark", study, "--robot"]).robot == "pr2"
        assert parser.parse_args(["benchmark", study, "--robot", "panda"]).robot == "panda"
    assert parser.parse_args(["benchmark", "tabletop"]).robot == "pr2"
    assert parser.parse_args(["benchmark", "tabletop", "--robot", "panda"]).robot == "panda"


def test_study_tasks_carry_the_arm_to_the_workers() -> None:
    base = (0.2, -0.3, 0.1)
    for payload in (
        study_tasks(StudyConfig(reps=1, robot=True, robot_profile="ur5", base=base), 1)[0].payload,
        tabletop_tasks(TabletopConfig(setups=1, reps=1, robot_profile="ur5", base=base))[0].payload,
        orientation_tasks(OrientationConfig(step_deg=180, robot=True, robot_profile="ur5", base=base))[0].payload,
    ):
        assert payload["robot_profile"] == "ur5" and tuple(payload["base"]) == base
        arm = robot_config(payload["robot_profile"], payload["base"])
        assert arm.base[:3] == base and arm.base[3] == arm.profile.base_z


def test_an_episode_records_its_arm_and_the_record_loads_it_again(tmp_path: Path) -> None:
    for config in (robot_config("panda", (0.2, -0.25, 0.1)), RobotConfig(held=(("torso_lift_joint", 0.2),))):
        rec = json.loads(json.dumps(robot_record(config)))
        assert robot_from_record(rec) == config
    path = tmp_path / "xarm7.toml"
    path.write_text(XARM7)
    rec = robot_record(robot_config(str(path)))
    assert rec["profile"] == "xarm7" and rec["spec"] == str(path.resolve())
    assert robot_from_record(rec).profile.name == "xarm7"
    assert robot_from_record(None) == RobotConfig()

"""The ROS 2 interface reads the robot profile: default joint names, trajectory topic and safety
limits per profile (the PR2's unchanged), the planner node's parameters, and the ``nvp ros2``
robot options (--robot, --base, the PR2's --torso)."""

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from nvp.errors import ConfigError, InputError
from robot.description import RobotConfig, robot_config
from robot.kinematics import ArmKinematics
from robot.profile import PROFILE_DIR, load_profile
from robot.ros import topics
from robot.ros.safety import SafetyConfig, check_trajectory
from robot.trajectory import time_parameterize

PR2_JOINTS = (
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
)


def custom_profile(tmp_path: Path) -> Path:
    """The UR5's profile with per-joint accelerations and a controller topic of its own."""
    text = (PROFILE_DIR / "ur5.toml").read_text()
    text = text.replace('name = "ur5"', 'name = "my_ur5"')
    text = text.replace("acceleration = 4.0", "acceleration = [3.0, 3.0, 3.0, 5.0, 5.0, 5.0]")
    text = text.replace(
        'trajectory_topic = "/scaled_joint_trajectory_controller/joint_trajectory"',
        'trajectory_topic = "/my_arm/joint_trajectory_controller/joint_trajectory"',
    )
    path = tmp_path / "my_ur5.toml"
    path.write_text(text)
    return path


def test_pr2_defaults_are_unchanged():
    c = SafetyConfig()
    assert c.joint_names == PR2_JOINTS and c.profile.name == "pr2"
    assert c.acceleration == (4.0,) * 7
    assert c.upper[3] == pytest.approx(0.0) and c.velocity[0] == pytest.approx(2.088)
    assert SafetyConfig(robot="pr2") == c
    assert topics.trajectory_topic(load_profile("pr2")) == topics.TRAJECTORY == "/r_arm_controller/joint_trajectory"


@pytest.mark.parametrize("name", ["pr2", "panda", "ur5"])
def test_safety_defaults_come_from_the_profile_model(name):
    profile = load_profile(name)
    c = SafetyConfig(robot=name)
    lim = ArmKinematics(RobotConfig(profile)).limits
    assert c.joint_names == profile.joints and len(c.lower) == profile.dof
    np.testing.assert_array_equal(c.lower, lim.lower)
    np.testing.assert_array_equal(c.upper, lim.upper)
    np.testing.assert_array_equal(c.velocity, lim.velocity)
    assert c.acceleration == profile.acceleration
    # A move planned within those limits passes; one on another arm's joints does not.
    q0 = profile.ready_q
    goal = np.clip(q0 + 0.2, lim.lower, lim.upper)
    tr = time_parameterize(np.vstack([q0, goal]), 0.5 * lim.velocity, np.full(profile.dof, 2.0))
    assert check_trajectory(tr, profile.joints, q0, c)
    other = PR2_JOINTS if name != "pr2" else load_profile("ur5").joints
    assert not check_trajectory(tr, other[: profile.dof], q0, c)


def test_profile_file_gives_its_topic_and_per_joint_accelerations(tmp_path):
    path = custom_profile(tmp_path)
    profile = load_profile(path)
    assert topics.trajectory_topic(profile) == "/my_arm/joint_trajectory_controller/joint_trajectory"
    assert topics.trajectory_topic(load_profile("ur5")) == "/scaled_joint_trajectory_controller/joint_trajectory"
    c = SafetyConfig(robot=str(path))
    assert c.acceleration == (3.0, 3.0, 3.0, 5.0, 5.0, 5.0) and c.joint_names == load_profile("ur5").joints


def test_names_and_limits_must_fit_the_profile():
    # Other names: the limits must be given (defaults are the profile's chain's).
    with pytest.raises(ConfigError, match="limits of the joints"):
        SafetyConfig(joint_names=PR2_JOINTS, robot="ur5")
    with pytest.raises(ConfigError, match="6 finite numbers"):
        SafetyConfig(robot="ur5", acceleration=(4.0,) * 7)
    # Wire names mapped in order onto the profile's limits (a prefixed real robot's names).
    c = SafetyConfig(robot="ur5")
    wire = tuple(f"ur5_{j}" for j in c.joint_names)
    mapped = dataclasses.replace(c, joint_names=wire)
    assert mapped.joint_names == wire and mapped.upper == c.upper


# -- the nodes (rclpy) ---------------------------------------------------------------------------
def test_node_parameter_defaults_per_profile(tmp_path):
    pytest.importorskip("rclpy")
    from robot.ros import planner_node, sim_arm_node

    for params in (planner_node.parameters("pr2"), sim_arm_node.parameters("pr2")):
        assert params["joint_names"] == list(PR2_JOINTS) and params["trajectory_topic"] == topics.TRAJECTORY
    assert planner_node.parameters() == planner_node.PARAMETERS and sim_arm_node.parameters() == sim_arm_node.PARAMETERS
    assert planner_node.PARAMETERS["acceleration_limit"] == 4.0
    ur5 = load_profile("ur5")
    for params in (planner_node.parameters(ur5), sim_arm_node.parameters(robot_config("ur5"))):
        assert params["joint_names"] == list(ur5.joints)
        assert params["trajectory_topic"] == "/scaled_joint_trajectory_controller/joint_trajectory"
    assert planner_node.parameters("panda")["trajectory_topic"] == "/panda_arm_controller/joint_trajectory"
    assert planner_node.parameters(str(custom_profile(tmp_path)))["acceleration_limit"] == [3.0] * 3 + [5.0] * 3


def test_planner_node_reads_the_profile_and_its_parameters_override_it():
    pytest.importorskip("rclpy")
    from helpers_ros import RosContext
    from rclpy.parameter import Parameter

    from robot.ros.planner_node import PlannerNode
    from robot.ros.ros_arm import RosArmConfig

    assert RosArmConfig().joint_names == PR2_JOINTS and RosArmConfig().trajectory_topic == topics.TRAJECTORY
    ur5 = robot_config("ur5")
    cfg = RosArmConfig(robot=ur5.profile)
    assert cfg.joint_names == ur5.joint_names and cfg.trajectory_topic == topics.trajectory_topic(ur5.profile)
    ctx = RosContext()
    nodes = []
    try:
        planner = PlannerNode(robot=ur5, context=ctx.context, node_name="planner_ur5")
        nodes.append(planner)
        arm = planner.arm
        assert arm.joint_names == ur5.joint_names
        assert arm.config.trajectory_topic == "/scaled_joint_trajectory_controller/joint_trajectory"
        assert arm.safety.upper == SafetyConfig(robot="ur5").upper and arm.safety.acceleration == (4.0,) * 6
        # The wire names and the limit are parameters still: a prefixed arm, a slower limit.
        wire = [f"arm_{j}" for j in ur5.joint_names]
        planner = PlannerNode(
            robot=ur5,
            context=ctx.context,
            node_name="planner_ur5_renamed",
            parameter_overrides=[
                Parameter("joint_names", value=wire),
                Parameter("acceleration_limit", value=2.5),
                Parameter("trajectory_topic", value="/arm/joint_trajectory"),
            ],
        )
        nodes.append(planner)
        assert planner.arm.joint_names == tuple(wire) and planner.arm.safety.acceleration == (2.5,) * 6
        assert planner.arm.config.trajectory_topic == "/arm/joint_trajectory"
        assert planner.arm.safety.upper == SafetyConfig(robot="ur5").upper
        # One number of any type, or one per joint.
        for value, expected in (([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)), (3, (3.0,) * 6)):
            planner = PlannerNode(
                robot=ur5,
                context=ctx.context,
                node_name=f"planner_ur5_acc{len(nodes)}",
                parameter_overrides=[Parameter("acceleration_limit", value=value)],
            )
            nodes.append(planner)
            assert planner.arm.safety.acceleration == expected
        with pytest.raises(InputError, match="acceleration_limit be one number or 6"):
            PlannerNode(
                robot=ur5,
                context=ctx.context,
                node_name="planner_ur5_bad_acc",
                parameter_overrides=[Parameter("acceleration_limit", value=[1.0, 2.0])],
            )
        with pytest.raises(InputError, match="6 arm joints of ur5"):
            PlannerNode(
                robot=ur5,
                context=ctx.context,
                node_name="planner_ur5_bad",
                parameter_overrides=[Parameter("joint_names", value=list(PR2_JOINTS))],
            )
    finally:
        for p in nodes:
            p.params["shutdown_linger_s"] = 0.0
            p.close()
        ctx.close()


# -- the command-line options --------------------------------------------------------------------
def parse(*argv: str) -> argparse.Namespace:
    from launch_scripts.robot_args import add_robot_args

    p = argparse.ArgumentParser()
    add_robot_args(p, torso=True)
    return p.parse_args(list(argv))


def test_robot_options_and_the_pr2_torso(tmp_path):
    from launch_scripts.robot_args import robot_from_args as robot_config_from_args
    from launch_scripts.ros_env import forward_robot_arguments

    assert robot_config_from_args(parse()) == RobotConfig()
    pr2 = robot_config_from_args(parse("--torso", "0.2"))
    assert pr2.held_values == {"torso_lift_joint": 0.2}
    ur5 = robot_config_from_args(parse("--robot", "ur5", "--base=0.2,-0.35,0.1"))
    assert ur5.joint_names == load_profile("ur5").joints and ur5.base[:3] == (0.2, -0.35, 0.1)
    with pytest.raises(InputError, match="ur5 holds no such joint"):
        robot_config_from_args(parse("--robot", "ur5", "--torso", "0.2"))
    with pytest.raises(ConfigError, match="outside its range"):
        robot_config_from_args(parse("--torso", "0.5"))
    # To the demo's children: the same arm, negative numbers intact, a profile file by absolute path.
    path = custom_profile(tmp_path)
    args = parse(f"--robot={path}", "--base=0.2,-0.35,0", "--torso=0.1")
    assert forward_robot_arguments(args) == [f"--robot={path.resolve()}", "--base=0.2,-0.35,0", "--torso=0.1"]
    assert robot_config_from_args(parse(*forward_robot_arguments(parse("--robot", "panda")))).profile.name == "panda"

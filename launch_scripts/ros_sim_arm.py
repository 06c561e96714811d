"""The simulated arm as a ROS 2 process (``nvp ros2 sim`` or ``python -m launch_scripts.ros_sim_arm``).

Runs :class:`robot.ros.sim_arm_node.SimArmNode` around :class:`robot.sim_arm.SimulatedArm` — joint
states at 50 Hz, trajectory commands executed with their timing, a depth cloud and camera pose
after every motion — until Ctrl-C (exit status 130) or SIGTERM (143). The arm is a robot profile
(``--robot pr2|panda|ur5|PROFILE.toml``, default pr2) standing at ``--base X,Y,YAW`` (default:
the profile's base); its joint names and trajectory topic default to the profile's.
Topics and frames are node parameters (``-p NAME:=VALUE``); see docs/ros.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from launch_scripts.robot_args import add_robot_args, robot_from_args
from launch_scripts.ros_env import (
    add_ros_arguments,
    configure_environment,
    note_interrupts,
    ros_arguments,
    spin,
)
from nvp.errors import InputError, NvpError
from nvp.io import atomic_write_json
from robot.obstacles import check_base
from robot.ros import require_ros
from robot.ros.faults import FAULTS, parse_faults

HELP = "the simulated arm (a robot profile; default the PR2) + wrist depth camera behind the ROS 2 topics"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", type=Path, help="scene JSON (nvp.scene.Scene); default: one object on the table")
    p.add_argument(
        "--object",
        default="handlebottle",
        help="the default scene's object (a model of the object database; default handlebottle)",
    )
    p.add_argument(
        "--initial-q",
        metavar="Q1,...,Qn",  # negative values: --initial-q=-0.9,...
        help="start configuration, rad, one value per joint of the arm's chain, written "
        "--initial-q=-0.99,-0.48,... (default: the profile's ready pose)",
    )
    add_robot_args(p, torso=True)
    p.add_argument("--noise", type=float, default=None, help="depth noise sigma, m (default: the camera's, 0.002)")
    p.add_argument(
        "--status-file", type=Path, help="write the trajectory counts as JSON to this file after every event"
    )
    add_fault_arguments(p)
    add_ros_arguments(p)


def add_fault_arguments(p: argparse.ArgumentParser) -> None:
    """Adds --faults SPEC and --fault-seed N (the simulated arm's fault injection)."""
    p.add_argument(
        "--faults",
        default="",
        metavar="SPEC",
        help="inject faults on the wire: comma-separated NAME[:VALUE][@P], e.g. "
        "drop_cloud:0.2,delay_cloud:0.1-0.5,stall_joint_states:2.0@0.3 (see docs/ros.md); known: " + ", ".join(FAULTS),
    )
    p.add_argument("--fault-seed", type=int, default=0, metavar="N", help="seed of the fault draws (default 0)")


def run(args: argparse.Namespace) -> int:
    """Builds the simulated arm (the perception layer's depth camera and object database plugged
    into :class:`robot.sim_arm.SimulatedArm`) and spins its node; 130 if interrupted."""
    interrupts = note_interrupts()
    require_ros()
    robot = robot_from_args(args)  # bad --robot/--base/--torso: one line, before the heavy imports
    faults = parse_faults(args.faults)  # a bad --faults: one line, before the heavy imports too
    # heavy: rclpy, the node, pybullet and the perception layer load only when the sim runs
    import numpy as np
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from nvp.scene import Scene
    from perception.camera import CameraConfig, DepthCamera
    from perception.objects import ObjectDatabase
    from robot.ros.sim_arm_node import SimArmNode
    from robot.sim_arm import SimulatedArm, default_sim_scene

    env = configure_environment(args)
    n = robot.dof
    if args.initial_q:
        try:
            q0 = np.array([float(v) for v in args.initial_q.split(",")])
        except ValueError:
            raise InputError(f"--initial-q must be {n} comma-separated numbers, got '{args.initial_q}'") from None
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise InputError(
                f"--initial-q must be {n} finite numbers (the {robot.profile.name}'s chain), got '{args.initial_q}'"
            )
    else:
        q0 = robot.profile.ready_q
    db = ObjectDatabase.default()
    scene = Scene.load(args.scene) if args.scene else default_sim_scene(db, args.object)
    if args.scene:
        check_base(robot, scene.table)  # the scene's table, not the default one
    camera = DepthCamera(CameraConfig() if args.noise is None else CameraConfig(noise_sigma=args.noise))

    def make_arm(rng: np.random.Generator) -> SimulatedArm[ObjectDatabase]:
        return SimulatedArm(scene, db, camera, rng, q0, robot)

    def write_status(status: dict[str, Any]) -> None:
        atomic_write_json(args.status_file, status)

    if interrupts.is_set():  # Ctrl-C while loading, swallowed there (an open3d import cut short)
        return interrupts.exit_status()
    # No rclpy signal handlers: theirs shut the context down from rclpy's own signal thread, racing
    # this thread's teardown below (a segfault, exit -11, seen once in CI; 0 in 140 runs here). Ours
    # (note_interrupts) raise KeyboardInterrupt on this thread once the executor wakes (at the
    # latest at the 0.1-s timer below), and the executor, node and context go down in order here.
    rclpy.init(args=ros_arguments(args), signal_handler_options=SignalHandlerOptions.NO)
    node = None
    interrupted = False
    try:
        overrides = [Parameter("faults", value=faults.text()), Parameter("fault_seed", value=int(args.fault_seed))]
        node = SimArmNode(
            make_arm,
            status_callback=write_status if args.status_file else None,
            robot=robot,
            parameter_overrides=overrides if faults else None,
        )
        node.get_logger().info(f"discovery: {env}")
        node.create_timer(0.1, lambda: None)  # wakes the executor, so that a signal is handled within 0.1 s
        interrupted = spin(node, interrupts)
    except KeyboardInterrupt:  # Ctrl-C while the node was being built
        interrupted = True
    finally:
        if node is not None:
            # The process exits right after (main's os._exit), so the pybullet world is left to the
            # OS: pybullet's disconnect segfaulted now and then after a Ctrl-C (1 run in ~40).
            node.destroy_node(close_arm=False)
        rclpy.try_shutdown()
    return interrupts.exit_status() if interrupted else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros_sim_arm", description=__doc__)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except NvpError as exc:
        print(f"ros_sim_arm: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C before rclpy was up (while importing)
        return 130


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    import os

    os._exit(code)  # skip interpreter teardown (OMPL's nanobind leak warnings)

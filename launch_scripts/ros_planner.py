"""The planner as a ROS 2 process (``nvp ros2 planner`` or ``python -m launch_scripts.ros_planner``).

Connects to whatever arm is on the wire (the simulated arm of ``nvp ros2 sim`` or a real
ros2_control arm), runs an episode runner against it through :class:`robot.ros.ros_arm.RosArm`
and publishes decisions, status and markers. ``--robot pr2|panda|ur5|PROFILE.toml`` (default
pr2) and ``--base X,Y,YAW`` say which arm it is and where it stands: the planner's model (IK,
OMPL, collision world), the safety limits and the default joint names and trajectory topic are
that profile's. Topics, joint and frame names are node parameters (``-p NAME:=VALUE``); see
docs/ros.md.

Runners: ``probe`` (capture, one small wrist motion, capture, one placeholder decision — checks
the whole interface) and ``episode`` (the episode loop, Algorithm 1, via
``planning.episode.run.ros_runner(arm, reporter)``).

``--view [--port P]`` (episode runner): the live page of ``nvp episode --view`` on localhost
shows the planner's own picture as the episode runs (perceived objects, clouds, the arm's
reported configuration, beliefs, decisions; no truth); its URL goes to stderr, and once the
result is written the page stays up until Ctrl-C (then the exit status is the episode's).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from launch_scripts.cmd_view import add_view_args
from launch_scripts.robot_args import add_robot_args, robot_from_args
from launch_scripts.ros_env import (
    add_ros_arguments,
    configure_environment,
    note_interrupts,
    ros_arguments,
)
from nvp.errors import InputError, NvpError
from nvp.io import atomic_write_json, to_jsonable
from robot.ros import require_ros

if TYPE_CHECKING:
    from planning.episode.viewer import LiveEpisode
    from robot.arm_interface import ArmInterface
    from robot.description import RobotConfig

HELP = "the planner node: drives the arm on the wire, publishes decisions, status and markers"
RUNNERS = ("probe", "episode")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--runner",
        choices=RUNNERS,
        default="episode",
        help="what to run against the arm: episode (Algorithm 1, default) or probe (capture, move, decide)",
    )
    p.add_argument("--result-json", type=Path, help="write the runner's result to this JSON file")
    p.add_argument("--policy", default="nvp", help="episode runner: view selection policy (default nvp)")
    p.add_argument("--quick", action="store_true", help="episode runner: small, fast-to-train models")
    p.add_argument("--objects", help="episode runner: directory of object meshes (default: the shipped database)")
    p.add_argument("--interest", help="episode runner: objects of interest (default handlebottle)")
    add_view_args(
        p,
        "episode runner: watch the planner's picture of the episode live in the browser (the page of nvp "
        "view on localhost; its URL on stderr); after the episode the page stays up until Ctrl-C",
    )
    add_robot_args(p, torso=True)
    add_ros_arguments(p)


def episode_runner(
    args: argparse.Namespace, robot: RobotConfig | None = None, pages: list[LiveEpisode] | None = None
) -> Callable[[ArmInterface, Any], dict[str, Any]]:
    """The episode loop's runner ``(arm, reporter) -> result`` (``planning.episode.run.ros_runner``)
    for the arm ``robot`` (default: the PR2); with ``--view`` its live page is appended to
    ``pages`` (the caller stops it) and its URL printed on stderr."""
    # heavy: the episode stack (perception, robot, scipy) loads only for the episode runner
    from planning.episode.run import ros_runner

    def on_page(page: LiveEpisode) -> None:
        if pages is not None:
            pages.append(page)
        print(f"ros_planner: watch the episode at {page.url}", file=sys.stderr, flush=True)

    return functools.partial(
        ros_runner,
        policy=args.policy,
        quick=args.quick,
        objects=args.objects,
        interest=args.interest,
        robot=robot,
        view_port=args.port if getattr(args, "view", False) else None,
        on_page=on_page if pages is not None else None,
    )


def _stay(pages: list[LiveEpisode]) -> None:
    """Keeps the --view page up until Ctrl-C (or SIGTERM): the episode is over, its result written."""
    if not pages:
        return
    print(f"ros_planner: the page stays at {pages[0].url} until Ctrl-C", file=sys.stderr, flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:  # the way to close the page: not an interruption of the episode
        pass


def run(args: argparse.Namespace) -> int:
    interrupts = note_interrupts()
    require_ros()
    robot = robot_from_args(args)  # bad --robot/--base/--torso: one line, before rclpy is up
    if args.view:
        if args.runner != "episode":
            raise InputError("--view shows the episode runner's episode: drop --runner probe")
        from planning.episode.viewer import check_port  # deferred: the viewer's stack, for --view only

        check_port(args.port)  # a port in use: one line now, not after the models load
    # the ros extra: rclpy and the node load only when the planner runs, after note_interrupts()
    import rclpy

    from robot.ros.planner_node import PlannerNode, probe_runner

    pages: list[LiveEpisode] = []
    runner = probe_runner if args.runner == "probe" else episode_runner(args, robot, pages)
    env = configure_environment(args)
    rclpy.init(args=ros_arguments(args))
    planner = None
    result: Any = None
    finished = interrupted = False
    try:
        planner = PlannerNode(robot=robot)
        planner.node.get_logger().info(
            f"robot {robot.profile.name} at base {tuple(round(v, 3) for v in robot.base)}; runner '{args.runner}'; "
            f"discovery: {env}"
        )
        result = planner.run(runner)
        finished = True
    except KeyboardInterrupt:
        interrupted = True
    except Exception:
        # A call on the wire after rclpy's signal handler shut the context down fails with
        # RCLError, before Python raises KeyboardInterrupt: that too is the interrupt.
        if rclpy.ok() and not interrupts.is_set():
            raise
        interrupted = True
    finally:
        try:
            if planner is not None:
                planner.close()
        except KeyboardInterrupt:  # a second Ctrl-C while lingering
            interrupted = True
        try:
            rclpy.try_shutdown()
        except Exception:
            # rclpy's signal handler can shut the context down between try_shutdown's check and its
            # call (RCLError "rcl_shutdown already called", seen once in a fresh-clone run): already done.
            if rclpy.ok():
                raise
    if finished:
        # The episode is over: a signal during the report flush (close) or now does not lose its
        # result; it is written whole, then the process exits with the signal's status.
        with interrupts.deferred():
            data = to_jsonable(result if isinstance(result, dict) else {"result": result})
            if args.result_json:
                atomic_write_json(args.result_json, data)
            print(json.dumps(data))
            sys.stdout.flush()
    try:
        if interrupted or interrupts.is_set():
            print("ros_planner: interrupted", file=sys.stderr)
            return interrupts.exit_status()
        code = 0 if data.get("executed", True) else 1
        _stay(pages)
        return code
    finally:
        for page in pages:
            page.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="ros_planner", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except NvpError as exc:
        print(f"ros_planner: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C before rclpy was up (while importing)
        print("ros_planner: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    import os

    os._exit(code)

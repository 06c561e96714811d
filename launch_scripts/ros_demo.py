"""The ROS 2 demo (``nvp ros2 demo`` or ``python -m launch_scripts.ros_demo``): the simulated arm
and the planner as two processes talking over DDS.

Starts ``launch_scripts.ros_sim_arm`` and, once it is up, ``launch_scripts.ros_planner``, each
in its own process group, with localhost-only discovery and one ROS_DOMAIN_ID. When the
planner's runner finishes, the simulated arm is stopped too (``--keep-sim`` keeps it until
Ctrl-C). Ctrl-C (SIGINT) or SIGTERM stops both cleanly (SIGINT to each process group, SIGKILL
after a grace period); no process is left behind. Exit status: the planner's, 130 if
interrupted (143 after a SIGTERM; each child then exits 130, without a traceback). ``--robot``, ``--base`` and
``--torso`` go to both processes: the simulated arm and the planner's model are the same arm.
``--faults SPEC`` (and ``--fault-seed``) go to the simulated arm: it injects those faults on the
wire (docs/ros.md, "Faults on the wire"). ``--view [--port P]`` goes to the planner: its live
page (the planner's picture of the episode) on localhost; once the episode's result is written
the simulated arm is stopped (unless ``--keep-sim``), ``--timeout`` no longer applies and the
page stays up until Ctrl-C, after which the exit status is the planner's.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import FrameType

from launch_scripts.cmd_view import add_view_args
from launch_scripts.robot_args import add_robot_args, robot_from_args
from launch_scripts.ros_env import (
    add_ros_arguments,
    configure_environment,
    forward_arguments,
    forward_robot_arguments,
)
from launch_scripts.ros_sim_arm import add_fault_arguments
from nvp.errors import InputError, NvpError
from robot.ros import require_ros
from robot.ros.faults import parse_faults

HELP = "the simulated arm and the planner as two ROS 2 processes (localhost-only discovery)"
GRACE_S = 5.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--runner",
        choices=("probe", "episode"),
        default="episode",
        help="the planner's runner: episode (Algorithm 1, default) or probe (capture, one motion, "
        "capture, a placeholder decision)",
    )
    p.add_argument("--policy", default="nvp", help="episode runner: view selection policy (default nvp)")
    p.add_argument("--quick", action="store_true", help="episode runner: small models that train in seconds")
    p.add_argument("--scene", type=Path, help="scene JSON for the simulated arm (default: one object)")
    p.add_argument("--object", default="handlebottle", help="the default scene's object (default handlebottle)")
    p.add_argument("--result-json", type=Path, help="write the planner's result to this JSON file")
    p.add_argument("--keep-sim", action="store_true", help="keep the simulated arm running until Ctrl-C")
    p.add_argument("--timeout", type=float, default=600.0, help="stop everything after this many seconds (600)")
    add_view_args(
        p,
        "the planner's live page in the browser (its URL on stderr); after the episode it stays until Ctrl-C",
    )
    add_robot_args(p, torso=True)
    add_fault_arguments(p)
    add_ros_arguments(p)


def _stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGINT) -> None:
    """Signals a child's process group, waits up to GRACE_S, then kills the group."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, sig)
        proc.wait(timeout=GRACE_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    except ProcessLookupError:
        pass


_TERMINATED: list[int] = []  # SIGTERM seen: the demo exits 143 rather than 130


def _interrupt(signum: int, frame: FrameType | None) -> None:
    _TERMINATED.append(signum)
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    require_ros()
    robot = robot_from_args(args)  # a bad --robot/--base/--torso stops here, not in a child
    faults = parse_faults(args.faults)  # so does a bad --faults
    if args.view:
        if args.runner != "episode":
            raise InputError("--view shows the episode runner's episode: drop --runner probe")
        from planning.episode.viewer import check_port  # deferred: the viewer's stack, for --view only

        check_port(args.port)  # a port in use: one line here, not from the planner's process
    env = dict(os.environ)
    configure_environment(args, env)
    env.setdefault("ROS_DOMAIN_ID", "0")
    ros = [*forward_robot_arguments(args), *forward_arguments(args)]
    sim_cmd = [sys.executable, "-m", "launch_scripts.ros_sim_arm", "--object", args.object, *ros]
    if args.scene:
        sim_cmd += ["--scene", str(args.scene)]
    if faults:
        sim_cmd += [f"--faults={faults.text()}", f"--fault-seed={args.fault_seed}"]
    plan_cmd = [
        sys.executable,
        "-m",
        "launch_scripts.ros_planner",
        "--runner",
        args.runner,
        "--policy",
        args.policy,
        *(["--quick"] if args.quick else []),
        *ros,
    ]
    result_json = args.result_json
    if args.view:
        plan_cmd += ["--view", "--port", str(args.port)]
        if result_json is None:  # its appearance tells the demo the episode is over
            result_json = Path(tempfile.mkdtemp(prefix="nvp-demo-")) / "result.json"
    if result_json:
        plan_cmd += ["--result-json", str(result_json)]
    print(
        f"ros2 demo: robot {robot.profile.name}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, discovery "
        f"{env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'from the environment')}; Ctrl-C stops both processes",
        file=sys.stderr,
        flush=True,
    )
    procs: list[subprocess.Popen[bytes]] = []
    previous = signal.signal(signal.SIGTERM, _interrupt)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)  # even if started with SIGINT ignored
    code = 1
    try:
        sim = subprocess.Popen(sim_cmd, env=env, start_new_session=True)
        procs.append(sim)
        planner = subprocess.Popen(plan_cmd, env=env, start_new_session=True)
        procs.append(planner)
        deadline = time.monotonic() + args.timeout
        while planner.poll() is None:
            if args.view and result_json is not None and result_json.is_file():
                return _after_episode(planner, sim, args.keep_sim)
            if sim.poll() is not None:
                print(f"ros2 demo: the simulated arm exited with status {sim.returncode}", file=sys.stderr)
                return sim.returncode or 1
            if time.monotonic() > deadline:
                print(f"ros2 demo: timed out after {args.timeout:g} s", file=sys.stderr)
                return 1
            time.sleep(0.1)
        code = planner.returncode
        if args.keep_sim:
            print("ros2 demo: the planner finished; the simulated arm keeps running until Ctrl-C", file=sys.stderr)
            sim.wait()
        return code
    except KeyboardInterrupt:
        print("ros2 demo: interrupted, stopping both processes", file=sys.stderr)
        return 143 if _TERMINATED else 130
    finally:
        # Stopping is already under way: a second Ctrl-C must not leave the children behind.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        for proc in reversed(procs):
            _stop(proc)
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        if result_json is not None and result_json != args.result_json:
            shutil.rmtree(result_json.parent, ignore_errors=True)


def _after_episode(planner: subprocess.Popen[bytes], sim: subprocess.Popen[bytes], keep_sim: bool) -> int:
    """--view: the episode is over (its result written) and the planner's page stays up; the
    simulated arm is stopped (unless ``keep_sim``); Ctrl-C closes the page. The planner's status."""
    if not keep_sim:
        _stop(sim)
    print("ros2 demo: the episode is over; the planner's page stays until Ctrl-C", file=sys.stderr, flush=True)
    try:
        return planner.wait()
    except KeyboardInterrupt:  # closing the page: the planner exits with the episode's status
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _stop(planner)
        return planner.returncode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros_demo", description=__doc__)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except NvpError as exc:
        print(f"ros_demo: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C before the children were started
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""Shared set-up of the ROS 2 processes: discovery range, domain id, parameter overrides, spinning.

Discovery is localhost-only by default: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (Jazzy's
replacement of the deprecated ``ROS_LOCALHOST_ONLY=1``, which is not set because Jazzy then
warns and ignores the range). ``--network`` leaves the discovery range to the environment
(Jazzy's default: the subnet). ``--domain-id`` sets ``ROS_DOMAIN_ID`` (default: the
environment's, else 0).

The arm: ``--robot PROFILE`` and ``--base X,Y,YAW`` (:mod:`launch_scripts.robot_args`) and the
PR2's ``--torso`` (its held ``torso_lift_joint``), shared by ``nvp ros2 sim|planner|demo``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import threading
from collections.abc import Iterator, MutableMapping
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from nvp.errors import InputError

if TYPE_CHECKING:  # rclpy is the ros extra: imported only where a node runs
    from rclpy.node import Node

MAX_DOMAIN_ID = 101  # the largest id whose DDS ports are valid on every platform


def forward_robot_arguments(args: argparse.Namespace) -> list[str]:
    """The --robot, --base and --torso options of ``args`` for a child process (a profile file
    as an absolute path; ``--opt=VALUE`` so that negative numbers pass)."""
    out: list[str] = []
    if args.robot is not None:
        robot = Path(args.robot)
        out.append(f"--robot={robot.resolve() if robot.suffix and robot.is_file() else args.robot}")
    if getattr(args, "base", None) is not None:
        out.append(f"--base={args.base}")
    if getattr(args, "torso", None) is not None:
        out.append(f"--torso={args.torso!r}")
    return out


def add_ros_arguments(p: argparse.ArgumentParser) -> None:
    """Adds --domain-id, --network and -p NAME:=VALUE to a parser."""
    g = p.add_argument_group("ROS 2")
    g.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help=f"ROS_DOMAIN_ID, 0-{MAX_DOMAIN_ID} (default: $ROS_DOMAIN_ID, else 0)",
    )
    g.add_argument(
        "--network",
        action="store_true",
        help="discover peers on the network (default: localhost only, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)",
    )
    g.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="a node parameter (YAML value, as in --ros-args -p), e.g. "
        "-p trajectory_topic:=/arm_controller/joint_trajectory; repeatable",
    )


def configure_environment(args: argparse.Namespace, env: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Sets the ROS discovery variables in ``env`` (default ``os.environ``) and returns them."""

    env = os.environ if env is None else env
    if args.domain_id is not None:
        if not 0 <= args.domain_id <= MAX_DOMAIN_ID:
            raise InputError(f"--domain-id must be between 0 and {MAX_DOMAIN_ID}, got {args.domain_id}")
        env["ROS_DOMAIN_ID"] = str(args.domain_id)
    if not args.network:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return {k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY") if k in env}


def ros_arguments(args: argparse.Namespace) -> list[str]:
    """The rclpy command-line arguments (``--ros-args -p ...``) for the -p options."""

    out: list[str] = []
    for item in args.param:
        if ":=" not in item or not item.split(":=", 1)[0]:
            raise InputError(f"a parameter is NAME:=VALUE, got '{item}'")
        out += ["-p", item]
    return ["--ros-args", *out] if out else []


def forward_arguments(args: argparse.Namespace) -> list[str]:
    """The ROS options of ``args`` as command-line arguments for a child process."""
    out: list[str] = []
    if args.domain_id is not None:
        out += ["--domain-id", str(args.domain_id)]
    if args.network:
        out.append("--network")
    for item in args.param:
        out += ["-p", item]
    return out


class Interrupts(threading.Event):
    """Set once SIGINT or SIGTERM arrived; :attr:`signum` says which (SIGINT until one did)."""

    signum: int = signal.SIGINT

    def exit_status(self) -> int:
        """The exit status of a process stopped by the signal: 130 (SIGINT) or 143 (SIGTERM)."""
        return 128 + int(self.signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """Within the block, SIGINT and SIGTERM are only recorded (no KeyboardInterrupt): for work
        that must not be cut in half, such as writing a finished episode's result. The caller
        checks :meth:`is_set` afterwards."""

        def record(signum: int, frame: FrameType | None) -> None:
            self.signum = signum
            self.set()

        previous = {s: signal.signal(s, record) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)


def note_interrupts() -> Interrupts:
    """Installs SIGINT and SIGTERM handlers that record the interrupt, then raise
    KeyboardInterrupt (the same clean stop for both; :meth:`Interrupts.exit_status` tells them apart).

    Call it before ``rclpy.init`` (whose handler, where rclpy installs one, chains to it; the sim
    installs none, so these handlers are its only ones). The record tells a Ctrl-C from a
    real failure when the interrupt surfaces as another error: a library that catches the
    KeyboardInterrupt of an interrupted import and fails with ImportError (open3d does), or an
    rclpy call on the context the signal has just shut down (RCLError).
    """
    seen = Interrupts()

    def handler(signum: int, frame: FrameType | None) -> None:
        seen.signum = signum
        seen.set()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return seen


def spin(node: Node, interrupts: threading.Event | None = None) -> bool:
    """Spins ``node`` until Ctrl-C (SIGINT), SIGTERM or an external shutdown; True if it was
    interrupted (the caller exits with status 130, or 143 after SIGTERM), False if the executor simply stopped.

    Args:
        node: The node.
        interrupts: From :func:`note_interrupts`: an error raised after a Ctrl-C counts as the interrupt.
    """
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # the ros extra, at run time

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    interrupted = False
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    except Exception:
        # A callback failed because of the interrupt (see note_interrupts): that is the interrupt too.
        if node.context.ok() and not (interrupts is not None and interrupts.is_set()):
            raise
        interrupted = True
    finally:
        executor.shutdown(timeout_sec=1.0)
    return interrupted

"""The ``nvp`` command line.

Each subcommand lives in its own ``launch_scripts/cmd_*.py`` module exposing
``register(subparsers)``; imports of the planning stack (scipy, perception, robot) happen
inside the command functions so that ``nvp --help`` stays fast. Errors the stack raises on
purpose (:class:`nvp.errors.NvpError`) are printed as one line and give exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from nvp.errors import NvpError

# Subcommand modules, in the order ``nvp --help`` lists them.
COMMAND_MODULES = [
    "launch_scripts.cmd_benchmark",
    "launch_scripts.cmd_episode",
    "launch_scripts.cmd_reachability",
    "launch_scripts.cmd_ros2",
    "launch_scripts.cmd_solve",
    "launch_scripts.cmd_train",
    "launch_scripts.cmd_view",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="nvp",
        description=(
            "Nonmyopic view planning for active object detection: an arm with a wrist depth camera "
            "(a simulated PR2 by default; --robot panda, ur5 or a profile file on the arm commands) "
            "decides which table-top objects are of interest, and in which orientation, by moving "
            "the camera to the views worth their cost."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _finish(code: int) -> None:
    """Flushes output and leaves without interpreter teardown.

    OMPL's nanobind bindings print reference-leak warnings during teardown; they are noise
    for a user, so the CLI exits with ``os._exit`` once everything is written and flushed.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def raised_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a Ctrl-C was being handled.

    Clean-up after a KeyboardInterrupt can fail in its turn (e.g. flushing a ROS 2 publisher after
    rclpy has shut its context down raises ``RCLError``); the user pressed Ctrl-C, so that is an
    interruption, not a crash.
    """
    seen: BaseException | None = exc.__context__
    while seen is not None:
        if isinstance(seen, KeyboardInterrupt):
            return True
        seen = seen.__context__
    return False


def main(argv: Sequence[str] | None = None) -> int:
    """Parses ``argv``, runs the subcommand; one-line errors (status 2), Ctrl-C (status 130)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        code = int(args.func(args) or 0)
    except NvpError as exc:
        print(f"nvp {args.command}: error: {exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        print(f"nvp {args.command}: interrupted; everything finished so far has been written", file=sys.stderr)
        code = 130
    except BrokenPipeError:
        code = 0
    except Exception as exc:
        if not raised_by_interrupt(exc):
            raise
        print(f"nvp {args.command}: interrupted; everything finished so far has been written", file=sys.stderr)
        code = 130
    if argv is None:
        _finish(code)
    return code


if __name__ == "__main__":
    main()

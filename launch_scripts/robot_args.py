"""The ``--robot PROFILE``, ``--base X,Y,YAW`` (and ``--torso M``) options every arm command shares.

``--robot`` takes a shipped profile's name (``pr2``, ``panda``, ``ur5``) or a profile file
(``robot/profile.py`` documents the format); ``--base`` overrides the profile's base position
and heading (the height stays the profile's); ``--torso`` (where a command offers it) sets the
PR2's held ``torso_lift_joint``. A bad value is one error line (exit status 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import math

from nvp.errors import ConfigError, InputError
from nvp.scene import Table
from robot.description import RobotConfig, robot_config
from robot.obstacles import check_base
from robot.profile import SHIPPED

ROBOT_HELP = f"the arm: a shipped profile ({', '.join(SHIPPED)}) or a robot profile file (.toml); default pr2"
BASE_HELP = (
    "the arm's base position and heading in the world, 'X,Y,YAW' (m, m, rad); default: the profile's "
    "(a negative X is written --base=-0.3,0,0)"
)
TORSO_JOINT = "torso_lift_joint"  # the PR2's held joint that --torso sets


def add_robot_args(p: argparse.ArgumentParser, optional_robot: bool = False, torso: bool = False) -> None:
    """Adds ``--robot`` (with ``optional_robot``: a flag that may take a profile, off by default),
    ``--base`` and, with ``torso``, ``--torso`` (the PR2's torso height)."""
    if optional_robot:
        p.add_argument("--robot", nargs="?", const="pr2", default=None, metavar="PROFILE", help=ROBOT_HELP)
    else:
        p.add_argument("--robot", default="pr2", metavar="PROFILE", help=ROBOT_HELP)
    p.add_argument("--base", default=None, metavar="X,Y,YAW", help=BASE_HELP)
    if torso:
        p.add_argument(
            "--torso",
            type=float,
            default=None,
            metavar="M",
            help=f"the PR2's torso height ({TORSO_JOINT}), m (default: the profile's, 0.30); only for a "
            "profile holding that joint",
        )


def parse_base(text: str | None) -> tuple[float, float, float] | None:
    """``'X,Y,YAW'`` → (x, y, yaw); None stays None; anything else is an InputError."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"--base needs three finite numbers X,Y,YAW (m, m, rad), got '{text}'")
    return (values[0], values[1], values[2])


def robot_from_args(args: argparse.Namespace, table: Table | None = None) -> RobotConfig:
    """The RobotConfig of ``--robot``, ``--base`` and ``--torso`` (profile errors name the field),
    checked against ``table`` (default: the default table): the base may not stand inside it."""
    config = robot_config(args.robot or "pr2", parse_base(getattr(args, "base", None)))
    check_base(config, table or Table())
    torso = getattr(args, "torso", None)
    if torso is None:
        return config
    held = dict(config.profile.held)
    if TORSO_JOINT not in held:
        raise InputError(
            f"--torso sets the PR2's {TORSO_JOINT}; the robot profile {config.profile.name} holds no such joint "
            f"(held: {', '.join(sorted(held)) or 'none'})"
        )
    try:
        return dataclasses.replace(config, held=((TORSO_JOINT, float(torso)),))
    except ConfigError as exc:
        raise ConfigError(f"--torso {torso}: {exc}") from None

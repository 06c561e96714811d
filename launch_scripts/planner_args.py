"""The ``--planner`` option of the commands that run Algorithm 1 (issue 16): one description of each
planner for ``nvp episode``, ``nvp benchmark tabletop`` and ``nvp benchmark simulation``, and the
check that a planner other than the paper's runs with the nvp policy it adapts."""

from __future__ import annotations

import argparse

from nvp.errors import InputError

PLANNER_HELP = {
    "sequential": "the paper's Algorithm 1 (default)",
    "occlusion": "each object's views planned with the occlusion states predicted from the perceived scene",
    "joint": (
        "the occlusion planner's moves also scored by the expected risk reduction of the other undecided objects "
        "each view shows, and every object measured in passing decided as soon as its own policy would stop"
    ),
}


def add_planner_argument(p: argparse.ArgumentParser, planners: tuple[str, ...], both: str | None = None) -> None:
    """``--planner`` with ``planners`` (every one but sequential adapts the nvp policy) and, when
    ``both`` says what it runs, a ``both`` choice."""
    text = "; ".join(f"{name}: {PLANNER_HELP[name]}" for name in planners) + " (all but sequential: nvp only)"
    p.add_argument(
        "--planner",
        choices=(*planners, "both") if both else planners,
        default="sequential",
        help=text + (f"; both: {both}" if both else ""),
    )


def check_planner_policy(planner: str, policy: str) -> None:
    """One clear line (InputError) for a planner other than the paper's with a policy other than nvp."""
    if planner != "sequential" and policy != "nvp":
        raise InputError(f"--planner {planner} adapts the nvp policy; it cannot run with --policy {policy}")

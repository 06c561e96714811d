#!/usr/bin/env python
"""Regenerates the shipped robot profiles' descriptions in ``robot/data`` (package data of
``robot``) from the installed example-robot-data.

For each profile of ``robot/data/profiles`` with ``urdf.derived`` set (``pr2``, ``panda``,
``ur5``) it writes ``robot/data/<derived>``: the profile's source URDF with the chain and held
joints movable, every other joint baked at its parked value, and the wrist depth camera added —
the steps of :mod:`robot.derive`, which also derives a user's profile at load time.

Usage: ``python urdf/generate.py [--check] [PROFILE ...]`` (``--check`` exits 1 if a committed
file is out of date; default: every shipped profile).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a source tree without installing

from robot.derive import derive_urdf_text  # noqa: E402  (after the source tree is on the path)
from robot.profile import DATA_DIR, SHIPPED, load_profile  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="exit 1 if a committed file is out of date")
    parser.add_argument("profiles", nargs="*", default=list(SHIPPED), help="shipped profile names (default: all)")
    args = parser.parse_args(argv)
    stale = 0
    for name in args.profiles:
        profile = load_profile(name)
        if not profile.derived:
            continue
        out = DATA_DIR / profile.derived
        text = derive_urdf_text(profile)
        if args.check:
            same = out.exists() and out.read_text() == text
            print(f"{name}: up to date" if same else f"{out} is out of date: run python urdf/generate.py {name}")
            stale += not same
        else:
            out.write_text(text)
            print(f"wrote {out}")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())

"""``nvp reachability``: which viewpoints around a table-top position can the wrist camera reach."""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from nvp.errors import InputError
from nvp.io import atomic_write_json
from nvp.paths import runs_dir
from nvp.scene import DEFAULT_INTEREST_XY, Scene, Table
from nvp.sphere import planning_directions

if TYPE_CHECKING:
    from planning.motion.object_reach import ObjectView

DEFAULT_RADII = "0.3,0.4,0.5,0.6,0.8"


def _floats(text: str, n: tuple[int, ...], what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{what} must be comma-separated numbers, got '{text}'") from None
    if len(vals) not in n:
        raise InputError(f"{what} needs {' or '.join(map(str, n))} numbers, got {len(vals)} ('{text}')")
    return vals


def object_views(args: argparse.Namespace) -> list[ObjectView]:
    """The objects of ``--objects`` (or the shipped database) with their viewing radii."""
    # heavy at CLI start-up (Open3D, the mesh loader): only when the command runs
    from perception.objects import ObjectDatabase
    from perception.pipeline import PerceptionConfig
    from perception.viewing import model_bounding_radius, viewing_radius
    from planning.motion.object_reach import ObjectView

    if args.objects is None:
        if args.units != "m":
            raise InputError("--units applies to the meshes of --objects DIR (the shipped database is in metres)")
        db = ObjectDatabase.default(())
    else:
        if not args.objects.is_dir():
            raise InputError(f"--objects {args.objects}: no such directory (a directory of object meshes)")
        try:
            db = ObjectDatabase.from_directory(args.objects, (), units=args.units)
        except InputError as exc:
            raise InputError(f"--objects {args.objects} (--units {args.units}): {exc}") from None
    camera = PerceptionConfig().camera
    views = []
    for name in db.names:
        r = model_bounding_radius(db, name)
        views.append(ObjectView(name, db.mesh(name)[0], r, viewing_radius(r, camera), camera.far))
    return views


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "reachability",
        help="kinematic reachability of the viewsphere around a table-top position",
        description=(
            "For every planning viewpoint (42 in the upper hemisphere) and every radius, solve the camera IK "
            "(mink) and check the solution for collisions (pybullet). Then, for every object of the database "
            "(the shipped one, or --objects DIR), resting at the position: its viewing radius (the distance "
            "from which its bounding sphere fits the camera's view, at least 0.5 m) and the share of the upper "
            "viewsphere the arm reaches there, or 'cannot see whole'. Writes reachability.json, summary.md "
            "and viewsphere.png (and, with --grid, a table-top heat map) to the output directory."
        ),
    )
    p.add_argument(
        "--position",
        metavar="X,Y[,Z]",
        help="object centroid in the world, metres (default: the default scene's object of interest; "
        "Z defaults to the table height + --height)",
    )
    p.add_argument("--height", type=float, default=0.07, help="centroid height above the table when Z is not given (m)")
    p.add_argument(
        "--grid",
        nargs="?",
        const="5,5",
        metavar="NX,NY",
        help="also sweep a grid of table positions (default 5,5) and plot a heat map",
    )
    p.add_argument("--radii", default=DEFAULT_RADII, help=f"viewsphere radii in metres (default {DEFAULT_RADII})")
    p.add_argument("--torso", type=float, default=None, help="torso height in metres (default 0.30)")
    p.add_argument("--base", metavar="X,Y,YAW", help="robot base pose in the world (m, m, rad); default 0,0,0")
    p.add_argument("--no-collisions", action="store_true", help="kinematics only: skip the collision check")
    p.add_argument(
        "--objects",
        type=Path,
        help="directory of object meshes for the per-object table (default: the shipped database)",
    )
    p.add_argument(
        "--units", choices=("m", "cm", "mm"), default="m", help="unit of the --objects files' coordinates (default m)"
    )
    p.add_argument("--no-object-table", action="store_true", help="skip the per-object table")
    p.add_argument("--seed", type=int, default=0, help="seed of the IK's random restarts")
    p.add_argument("--out", type=Path, help="output directory (default runs/reachability-<time>)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # heavy at CLI start-up (Pinocchio, MuJoCo, OMPL, pybullet, matplotlib): only when the command runs
    import numpy as np
    from tqdm import tqdm

    from planning.motion.arm_stack import build_arm_stack
    from planning.motion.object_reach import object_reachability
    from planning.motion.reachability import reachability_at, summarize, table_grid, validate_position
    from planning.motion.reachability_report import object_summary, plot_heatmap, write_position_report
    from robot.description import RobotConfig

    radii = _floats(args.radii, tuple(range(1, 50)), "--radii")
    views = [] if args.no_object_table else object_views(args)
    robot_kw: dict[str, Any] = {}
    if args.torso is not None:
        robot_kw["held"] = (("torso_lift_joint", args.torso),)
    if args.base:
        x, y, yaw = _floats(args.base, (3,), "--base")
        robot_kw.update(base_xy=(x, y), base_yaw=yaw)
    table = Table()
    if args.position:
        pos = _floats(args.position, (2, 3), "--position")
        center = np.array(pos if len(pos) == 3 else pos + [table.height + args.height])
    else:
        center = np.array([*DEFAULT_INTEREST_XY, table.height + args.height])
    if not np.isfinite(args.height) or args.height <= 0:
        raise InputError(f"--height must be a positive number of metres, got {args.height}")

    stack = build_arm_stack(Scene(table), robot=RobotConfig(**robot_kw))
    center = validate_position(stack, table, center, radii)
    directions = planning_directions()
    out = args.out or runs_dir() / f"reachability-{dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    header = (
        f"Robot: torso {stack.kinematics.config.held_values['torso_lift_joint']:.2f} m, base at "
        f"{stack.kinematics.config.base_xy} yaw {stack.kinematics.config.base_yaw:.2f} rad; "
        f"collision checks {'off' if args.no_collisions else 'on'}; IK tolerances "
        f"{1e3 * stack.ik.config.position_tolerance:.0f} mm / {stack.ik.config.orientation_tolerance_deg:.0f}°."
    )
    rng = np.random.default_rng(args.seed)
    positions = [center]
    grid = None
    if args.grid:
        nx, ny = (int(v) for v in _floats(args.grid, (2,), "--grid"))
        if nx < 1 or ny < 1:
            raise InputError(f"--grid needs positive counts, got {args.grid}")
        grid = table_grid(table, nx, ny)
        positions += [np.array([x, y, center[2]]) for x, y in grid]
    total = (len(positions) * len(radii) + len(views)) * len(directions)
    bar = tqdm(total=total, desc="reachability", unit="IK", file=sys.stderr, disable=None)
    try:
        rows = reachability_at(stack, center, directions, radii, not args.no_collisions, rng, bar.update)
        summary = summarize(rows, radii, len(directions))
        objects = object_reachability(
            stack,
            table,
            (float(center[0]), float(center[1])),
            views,
            directions,
            not args.no_collisions,
            rng,
            bar.update,
        )
        database = "shipped" if args.objects is None else str(args.objects)
        if views:
            summary["database"] = database
            summary["objects"] = [object_summary(o) for o in objects]
        write_position_report(out, rows, summary, center, header, objects, database)
        if grid is not None:
            cells = []
            for p in positions[1:]:
                sub = reachability_at(stack, p, directions, radii, not args.no_collisions, rng, bar.update)
                s = summarize(sub, radii, len(directions))
                cells.append(
                    {
                        "x": float(p[0]),
                        "y": float(p[1]),
                        **{k: s[k] for k in ("reach_percent_by_radius", "reachable_at_some_radius_percent")},
                    }
                )
            summary["grid"] = cells
            atomic_write_json(out / "grid.json", {"z": float(center[2]), "cells": cells})
            plot_heatmap(
                grid,
                np.array([c["reachable_at_some_radius_percent"] for c in cells]),
                table,
                out / "heatmap.png",
                "% of viewpoints reachable at some radius",
            )
    finally:
        bar.close()
        stack.close()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        around = f"({center[0]:.2f}, {center[1]:.2f}, {center[2]:.2f}) m"
        print(f"reachability of {len(directions)} viewpoints around {around}:")
        for k, v in summary["reach_percent_by_radius"].items():
            m = summary["mean_manipulability_by_radius"][k]
            print(
                f"  rho = {k:>4} m: {v:5.1f} % reachable and collision-free"
                + (f", mean manipulability {m:.3f}" if m is not None else "")
            )
        print(f"  at some radius: {summary['reachable_at_some_radius_percent']:.1f} %")
        if objects:
            print(f"objects of the {database} database resting there, at their viewing radii:")
            for o in objects:
                print(f"  {o.name:<16} {o.size_m:6.3f} m across, viewed from {o.viewing_radius:.2f} m: {o.verdict}")
        if grid is not None:
            print(f"  table grid: {len(grid)} positions, heat map in {out / 'heatmap.png'}")
        print(f"report: {out}/summary.md, reachability.json, viewsphere.png")
    return 0

"""``nvp benchmark simulation|orientation|tabletop``: the paper's experiments as resumable sweeps."""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from launch_scripts.planner_args import add_planner_argument, check_planner_policy
from launch_scripts.robot_args import add_robot_args, parse_base, robot_from_args
from nvp.defaults import WORKING_RADIUS
from nvp.errors import InputError
from nvp.io import atomic_write_json, atomic_write_text
from nvp.paths import runs_dir
from nvp.sweep import Task, run_sweep
from robot.profile import SHIPPED

if TYPE_CHECKING:
    from perception.objects import ObjectDatabase
    from planning.episode.detection_stack import DetectionConfig
    from robot.description import RobotConfig


def _common(p: argparse.ArgumentParser, reps: int) -> None:
    p.add_argument("--reps", type=int, default=reps, help=f"repetitions per scene (default {reps})")
    p.add_argument("--objects", type=Path, help="directory of object meshes instead of the default database")
    p.add_argument(
        "--units", choices=("m", "cm", "mm"), default="m", help="unit of the --objects files' coordinates (default m)"
    )
    p.add_argument("--interest", help="the object of interest (a name in the database)")
    p.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="parallel worker processes (default: cores)"
    )
    p.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where training and the sweep run (default process)",
    )
    p.add_argument("--ray-address", help="address of a running Ray cluster (default: a local instance)")
    p.add_argument("--seed", type=int, default=0, help="seed of scenes, start viewpoints and noise")
    p.add_argument(
        "--resume", action="store_true", help="continue an interrupted run in --out (nothing finished is redone)"
    )
    p.add_argument("--out", type=Path, help="output directory (default runs/benchmark-<study>)")
    p.add_argument("--quick", action="store_true", help="small models that train in seconds (smoke tests)")
    p.add_argument("--json", action="store_true", help="print the aggregated results as JSON on stdout")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "benchmark",
        help="the paper's experiments (Table I, orientation accuracy, cluttered tables)",
        description="Run one of the paper's experiments as a resumable parallel sweep.",
    )
    bsub = p.add_subparsers(dest="study", metavar="STUDY")
    s = bsub.add_parser(
        "simulation",
        help="Table I: static vs random vs greedy MI vs NVP on one object",
        description=(
            "The paper's simulation study: the object of interest (or a non-interest object) "
            "in the middle of the table among occluders, 10 scenes per hypothesis, 50 "
            "repetitions from different start viewpoints, four methods; observations are "
            "rendered noisy clouds through the VP-Tree. Without --robot the camera is placed exactly at "
            "viewpoints (the paper's simulation); --robot alone moves the simulated PR2 (IK + OMPL + adaptive "
            "radius), --robot PROFILE another arm (panda, ur5 or a profile file), --base X,Y,YAW moves its base. "
            "Writes results.jsonl (one line per episode), results.json, table.md and study.png."
        ),
    )
    s.add_argument("--scenes", type=int, default=10, help="scenes per hypothesis (default 10)")
    add_robot_args(s, optional_robot=True)
    s.add_argument("--methods", default="static,random,gmi,nvp", help="comma-separated methods (default all four)")
    add_planner_argument(
        s,
        ("sequential", "occlusion"),
        both="NVP with each on the same scenes, starts and seeds, compared in comparison.md (the other methods "
        "run once)",
    )
    s.add_argument(
        "--rho", type=float, default=WORKING_RADIUS, help=f"viewsphere radius in metres (default {WORKING_RADIUS})"
    )
    _common(s, 50)
    s.set_defaults(func=run_simulation)
    o = bsub.add_parser(
        "orientation",
        help="accuracy of the orientation estimates (NVP + ICP, 25 hypotheses)",
        description=(
            "The paper's orientation study: a watering can (6 yaws x 4 rolls + null = 25 "
            "hypotheses), true yaw and roll over 0-360 deg in --step deg steps (pitch 0), NVP "
            "then ICP; error by the quaternion metric. Default: the paper's 7.5 deg grid "
            "(2304 orientations) once each. Writes results.jsonl, results.json, "
            "summary.md and orientation.png (like the paper's Fig. 6). Without --robot the camera is placed "
            "exactly (the paper's); --robot [PROFILE] moves a simulated arm (alone: the PR2), --base X,Y,YAW its base."
        ),
    )
    o.add_argument("--step", type=float, default=7.5, help="grid step of true yaw and roll, degrees (default 7.5)")
    o.add_argument(
        "--rho", type=float, default=WORKING_RADIUS, help=f"viewsphere radius in metres (default {WORKING_RADIUS})"
    )
    add_robot_args(o, optional_robot=True)
    _common(o, 1)
    o.set_defaults(func=run_orientation)
    t = bsub.add_parser(
        "tabletop",
        help="Table II in simulation: cluttered tables, the full Algorithm 1 on a simulated arm",
        description=(
            "12 table set-ups with 2 objects of interest and 8-10 others each; the "
            "simulated arm (--robot: the PR2 by default) explores each table and decides every object it sees "
            "(NVP). Writes results.jsonl, results.json, table.md and study.png."
        ),
    )
    t.add_argument("--setups", type=int, default=12, help="table set-ups (default 12)")
    t.add_argument("--policy", default="nvp", help="view selection policy (default nvp)")
    add_planner_argument(
        t,
        ("sequential", "occlusion", "joint"),
        both="all three on the same set-ups, repetitions and seeds, compared in comparison.md",
    )
    t.add_argument("--free-camera", action="store_true", help="a free camera instead of the arm")
    add_robot_args(t)
    t.add_argument(
        "--rho",
        type=float,
        default=WORKING_RADIUS,
        help=f"preferred viewsphere radius in metres (default {WORKING_RADIUS})",
    )
    _common(t, 10)
    t.set_defaults(func=run_tabletop)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _check_objects(args: argparse.Namespace) -> None:
    """CLI words for a bad ``--objects`` (the library's own message names no flag)."""
    if args.objects is not None and not args.objects.is_dir():
        raise InputError(f"--objects {args.objects}: no such directory (a directory of object meshes)")
    if args.objects is None and args.units != "m":
        raise InputError("--units applies to the meshes of --objects DIR (the shipped database is in metres)")


def _database(
    args: argparse.Namespace, objects: str | None, interest: str, quick: bool, n_roll: int = 1
) -> tuple[ObjectDatabase, DetectionConfig]:
    """The database and detection configuration, a bad mesh folder's error naming the flags."""
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.detection_stack import database_and_config

    try:
        return database_and_config(objects, interest, quick, n_roll, args.units)
    except InputError as exc:
        if objects is None:
            raise
        raise InputError(f"--objects {args.objects} (--units {args.units}): {exc}") from None


def _profile_spec(robot: str | None) -> str:
    """What the workers load the arm from: a shipped profile's name, or the profile file's absolute path."""
    if robot is None or robot in SHIPPED:
        return robot or "pr2"
    return str(Path(robot).expanduser().resolve())


def _optional_arm(args: argparse.Namespace) -> RobotConfig | None:
    """The arm of ``--robot [PROFILE]`` / ``--base`` (checked), or None for a free camera."""
    if args.robot is None:
        if args.base is not None:
            raise InputError("--base places the arm: it needs --robot [PROFILE] (without it the camera moves freely)")
        return None
    arm = robot_from_args(args)
    _check_arm(arm)
    return arm


def _check_arm(arm: RobotConfig) -> None:
    """The profile's checks that need its geometry (ready pose, camera mount; the ready pose free
    on the default table with this base), before any training."""
    # deferred: pybullet and the robot description, kept out of `nvp --help`
    from nvp.scene import Scene, Table
    from planning.episode.run import check_start
    from robot.world import PyBulletWorld

    with PyBulletWorld(arm, Scene(Table()), {}) as world:
        check_start(world, arm.profile.ready_q, arm)


def _arm_record(arm: RobotConfig) -> dict[str, Any]:
    """The arm as the results record it (profile, file, base, held joints)."""
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.report import robot_record

    return robot_record(arm)


def _arm_words(arm: RobotConfig) -> str:
    x, y, yaw, z = arm.base
    return f"simulated {arm.profile.name} (base x {x:.2f}, y {y:.2f} m, yaw {yaw:.2f} rad, z {z:.2f} m)"


def _out_dir(args: argparse.Namespace, study: str) -> Path:
    out: Path = args.out or runs_dir() / f"benchmark-{study}"
    return out


def _check_resume(out: Path, config: dict[str, Any], resume: bool) -> None:
    path = out / "config.json"
    config = json.loads(json.dumps(config))  # as it reads back (tuples become lists)
    if resume and path.exists():
        old = json.loads(path.read_text())
        old.setdefault("units", "m")  # runs from before --units were in metres
        for key, value in (("robot", False), ("robot_profile", "pr2"), ("base", None)):  # runs before --robot PROFILE
            if key in config:
                old.setdefault(key, value)
        if old.get("study") in ("tabletop", "simulation") and "planner" in config:
            old.setdefault("planner", "sequential")  # runs before --planner
        if old != config:
            raise InputError(
                f"--resume: {out} holds a run with another configuration; use another --out "
                f"or drop --resume to start afresh"
            )
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, config)


def _sweep(tasks: list[Task], worker: str, out: Path, args: argparse.Namespace) -> list[dict[str, Any]]:
    bar = tqdm(total=len(tasks), desc="episodes", unit=" ep", file=sys.stderr, disable=None)

    def progress(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        return run_sweep(
            tasks, worker, out / "results.jsonl", args.workers, args.backend, args.resume, args.ray_address, progress
        )
    finally:
        bar.close()


def _finish(args: argparse.Namespace, out: Path, data: dict[str, Any], text: str, text_name: str, figure: str) -> int:
    """Writes results.json and the Markdown, prints JSON (``--json``) or the Markdown."""
    atomic_write_json(out / "results.json", data)
    atomic_write_text(out / text_name, text)
    if args.json:
        print(json.dumps(data.get("summary", data), indent=2))
    else:
        print(text)
        print(f"results: {out}/results.json, {text_name}, {figure}, results.jsonl")
    return 0


def run_simulation(args: argparse.Namespace) -> int:
    """``nvp benchmark simulation``: Table I as a resumable sweep."""
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.detection_stack import load_detection_stack
    from planning.studies.planner_comparison import compare_planners, comparison_markdown, single_object_records
    from planning.studies.report import aggregate, markdown_table, plot_study
    from planning.studies.simulation import METHODS, StudyConfig, study_tasks, table_method

    _check_objects(args)

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise InputError(f"unknown method(s) {bad}; choose from {', '.join(METHODS)}")
    if args.planner != "sequential" and "nvp" not in methods:
        raise InputError(f"--planner {args.planner} plans NVP's views; --methods must include nvp")
    if args.scenes < 1 or args.reps < 1 or args.workers < 1:
        raise InputError("--scenes, --reps and --workers must be positive")
    interest = args.interest or "handlebottle"
    arm = _optional_arm(args)
    cfg = StudyConfig(
        args.scenes,
        args.reps,
        methods,
        arm is not None,
        args.rho,
        args.seed,
        args.quick,
        None if args.objects is None else str(args.objects.resolve()),
        interest,
        args.units,
        robot_profile=_profile_spec(args.robot),
        base=parse_base(args.base),
        planner=args.planner,
    )
    db, dconfig = _database(args, cfg.objects, interest, cfg.quick)
    if len(db.interest) != 1:
        raise InputError("the simulation study has exactly one object of interest (--interest NAME)")
    out = _out_dir(args, "simulation")
    _check_resume(out, {"study": "simulation", **asdict(cfg), "methods": list(methods)}, args.resume)
    stack = load_detection_stack(db, dconfig, progress=True, backend=args.backend, ray_address=args.ray_address)
    if "nvp" in methods:
        stack.ensure_solved(progress=True)
    n_scenes = (dconfig.n_yaw + 1) * cfg.scenes_per_hypothesis
    tasks = study_tasks(cfg, n_scenes)
    records = _sweep(tasks, "planning.studies.simulation:simulation_worker", out, args)
    rows = [r | {"method": table_method(r)} for r in records]  # NVP with the occlusion planner: its own rows
    row_methods = [*methods, "nvp-occlusion"] if cfg.planner != "sequential" else list(methods)
    if cfg.planner == "occlusion":
        row_methods.remove("nvp")
    agg = aggregate(rows, stack.hypotheses.labels, row_methods)
    agg["config"] = {
        **asdict(cfg),
        "methods": list(methods),
        "scenes": n_scenes,
        "mode": "robot" if cfg.robot else "free camera (exact viewpoints)",
        "observations": "rendered noisy clouds through the VP-Tree",
    }
    if arm is not None:
        agg["config"]["robot_arm"] = _arm_record(arm)
    title = (
        f"Simulation study: {n_scenes} scenes × {cfg.reps} repetitions, "
        f"{_arm_words(arm) if arm is not None else 'free camera'}"
    )
    plot_study(agg, out / "study.png", "overall average total cost")
    if cfg.planner == "both":
        agg["comparison"] = compare_planners(single_object_records(records), stack)
        atomic_write_text(
            out / "comparison.md",
            f"### NVP's planners on the same scenes ({n_scenes} scenes × {cfg.reps} repetitions)\n\n"
            + comparison_markdown(agg["comparison"]),
        )
    return _finish(args, out, agg, markdown_table(agg, title), "table.md", "study.png")


def run_orientation(args: argparse.Namespace) -> int:
    """``nvp benchmark orientation``: the orientation-accuracy study as a resumable sweep."""
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.detection_stack import load_detection_stack
    from planning.studies.orientation import OrientationConfig, orientation_tasks, plot_orientation, summarize

    _check_objects(args)

    if not 0 < args.step <= 180 or args.reps < 1 or args.workers < 1:
        raise InputError("--step must be in (0, 180] degrees and --reps, --workers positive")
    arm = _optional_arm(args)
    cfg = OrientationConfig(
        step_deg=args.step,
        reps=args.reps,
        interest=args.interest or "watercan",
        rho=args.rho,
        seed=args.seed,
        quick=args.quick,
        objects=None if args.objects is None else str(args.objects.resolve()),
        units=args.units,
        robot=arm is not None,
        robot_profile=_profile_spec(args.robot),
        base=parse_base(args.base),
    )
    db, dconfig = _database(args, cfg.objects, cfg.interest, cfg.quick, cfg.n_roll)
    dconfig = replace(dconfig, n_yaw=cfg.n_yaw)
    out = _out_dir(args, "orientation")
    _check_resume(out, {"study": "orientation", **asdict(cfg)}, args.resume)
    stack = load_detection_stack(db, dconfig, progress=True, backend=args.backend, ray_address=args.ray_address)
    stack.ensure_solved(progress=True)
    records = _sweep(orientation_tasks(cfg), "planning.studies.orientation:orientation_worker", out, args)
    summary = summarize(records, cfg)
    summary["arm"] = _arm_record(arm) if arm is not None else "free camera (exact viewpoints)"
    plot_orientation(records, cfg, out / "orientation.png")
    e, h = summary["orientation_error_deg"], summary["hypothesis_error_deg"]
    text = (
        (
            f"### Orientation study ({summary['episodes']} episodes, {cfg.step_deg}° grid, {cfg.reps} rep(s), "
            f"{_arm_words(arm) if arm is not None else 'free camera'})\n\n"
            f"- average orientation error after ICP: {e['mean']:.1f}° ± {e['ci95']:.1f}° (paper: 39°)\n"
            f"- error of the decided hypothesis alone: {h['mean']:.1f}° ± {h['ci95']:.1f}°\n"
            f"- watering can detected (class right): {summary['detected_percent']:.1f} %\n"
            f"- average measurements {summary['mean_measurements']:.2f} (paper 2.85), movement "
            f"{summary['mean_movement']:.2f} (paper 2.61)\n"
        )
        if e["mean"] is not None
        else "no orientation estimates\n"
    )
    return _finish(args, out, {"summary": summary, "records": records}, text, "summary.md", "orientation.png")


def run_tabletop(args: argparse.Namespace) -> int:
    """``nvp benchmark tabletop``: cluttered tables (Table II in simulation) as a resumable sweep."""
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.detection_stack import load_detection_stack
    from planning.studies.report import markdown_table, plot_study
    from planning.studies.simulation import METHODS
    from planning.studies.tabletop import TabletopConfig, aggregate_tabletop, tabletop_tasks

    _check_objects(args)

    if args.policy not in METHODS:
        raise InputError(f"unknown policy '{args.policy}'; choose one of {', '.join(METHODS)}")
    check_planner_policy(args.planner, args.policy)
    if args.setups < 1 or args.reps < 1 or args.workers < 1:
        raise InputError("--setups, --reps and --workers must be positive")
    arm = robot_from_args(args)
    if not args.free_camera:
        _check_arm(arm)
    cfg = TabletopConfig(
        args.setups,
        args.reps,
        args.policy,
        args.rho,
        args.seed,
        args.quick,
        None if args.objects is None else str(args.objects.resolve()),
        args.interest or "handlebottle",
        args.free_camera,
        args.units,
        robot_profile=_profile_spec(args.robot),
        base=parse_base(args.base),
        planner=args.planner,
    )
    db, dconfig = _database(args, cfg.objects, cfg.interest, cfg.quick)
    out = _out_dir(args, "tabletop")
    _check_resume(out, {"study": "tabletop", **asdict(cfg)}, args.resume)
    stack = load_detection_stack(db, dconfig, progress=True, backend=args.backend, ray_address=args.ray_address)
    if cfg.method == "nvp":
        stack.ensure_solved(progress=True)
    records = _sweep(tabletop_tasks(cfg), "planning.studies.tabletop:tabletop_worker", out, args)
    if cfg.planner == "both":
        return _finish_planners(args, out, cfg, records, stack)
    agg = aggregate_tabletop(records, stack)
    agg["config"] = asdict(cfg)
    if not cfg.free_camera:
        agg["config"]["robot_arm"] = _arm_record(arm)
    table = markdown_table(
        agg,
        f"Cluttered tables: {cfg.setups} set-ups × {cfg.reps} repetitions, "
        f"{'free camera' if cfg.free_camera else _arm_words(arm)}, {cfg.method}"
        + ("" if cfg.planner == "sequential" else f", {cfg.planner} planner"),
        unit="objects",
    )
    table += (
        (
            f"\nTrue positives (right class and yaw): {agg['true_positive_percent']:.1f} %, objects of interest "
            f"detected (right class): {agg['class_detected_percent']:.1f} %, true negatives: "
            f"{agg['true_negative_percent']:.1f} % (paper, real PR2: 76 %, -, 98 %); "
            + (
                ""
                if agg["estimate_true_positive_percent"] is None
                else f"true positives with the yaw of the refined pose: {agg['estimate_true_positive_percent']:.1f} %; "
            )
            + f"{agg['objects_evaluated']} "
            f"objects evaluated, {agg['missed_objects']} never seen ({agg['missed_objects_of_interest']} of interest); "
            f"table explored {100 * agg['mean_explored_fraction']:.0f} % on average; "
            f"{agg['mean_episode_wall_s']:.0f} s per episode.\n"
        )
        if agg["true_positive_percent"] is not None
        else ""
    )
    plot_study(agg, out / "study.png", "overall average total cost per object")
    return _finish(args, out, agg, table, "table.md", "study.png")


def _finish_planners(args: argparse.Namespace, out: Path, cfg: Any, records: list[dict[str, Any]], stack: Any) -> int:
    """``--planner both``: every planner's Table II (``table-PLANNER.md``) and their comparison
    (``comparison.md``, ``results.json``)."""
    # deferred: the studies pull in perception, robot and scipy, kept out of `nvp --help`
    from planning.studies.planner_comparison import compare_planners, comparison_markdown
    from planning.studies.report import markdown_table
    from planning.studies.tabletop import aggregate_tabletop, planners_of

    data: dict[str, Any] = {"config": asdict(cfg), "planners": {}}
    for planner in planners_of(cfg.planner):
        rs = [r for r in records if r.get("planner", "sequential") == planner]
        agg = aggregate_tabletop(rs, stack)
        data["planners"][planner] = agg
        atomic_write_text(
            out / f"table-{planner}.md",
            markdown_table(agg, f"Cluttered tables, {planner} planner: {cfg.setups} × {cfg.reps}", unit="objects"),
        )
    data["comparison"] = compare_planners(records, stack)
    text = (
        f"### Planners on the same cluttered tables ({cfg.setups} set-ups × {cfg.reps} repetitions each, "
        f"{'free camera' if cfg.free_camera else 'simulated arm'})\n\n" + comparison_markdown(data["comparison"])
    )
    atomic_write_json(out / "results.json", data)
    atomic_write_text(out / "comparison.md", text)
    if args.json:
        print(json.dumps(data["comparison"], indent=2))
    else:
        print(text)
        print(f"results: {out}/results.json, comparison.md, table-PLANNER.md, results.jsonl")
    return 0

"""``nvp episode``: Algorithm 1 on a simulated arm (the PR2 by default; the README's main job)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from launch_scripts.cmd_view import add_view_args
from launch_scripts.planner_args import add_planner_argument, check_planner_policy
from launch_scripts.robot_args import add_robot_args, robot_from_args
from nvp.defaults import WORKING_RADIUS
from nvp.errors import InputError
from nvp.paths import runs_dir
from nvp.scene import Scene

if TYPE_CHECKING:
    from perception.objects import ObjectDatabase
    from planning.episode.viewer import LiveEpisode

POLICIES = ("static", "random", "gmi", "nvp")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "episode",
        help="run a simulated arm's episode (Algorithm 1) on a table-top scene",
        description=(
            "The wrist camera of the simulated arm (--robot: the PR2 by default, panda, ur5 or a profile file) "
            "explores a table, detects every object with the VP-Tree, "
            "and for each one chooses views with the selected policy until it decides whether it is an object "
            "of interest and in which orientation (ICP-refined pose). Models are trained and cached on first "
            "use. Writes runs/<id>/episode.json, PNG figures (beliefs, viewsphere paths, the scene) and view.npz "
            "(what nvp view shows)."
        ),
    )
    p.add_argument("--policy", default="nvp", help="view selection: static, random, gmi or nvp (default nvp)")
    add_planner_argument(p, ("sequential", "occlusion", "joint"))
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and the policies")
    p.add_argument(
        "--scene",
        default="default",
        help="'default' (the embedded scene), 'tabletop:K' (the K-th tabletop set-up), "
        "'sim:K' (the K-th Table I scene) or a scene JSON file",
    )
    p.add_argument(
        "--objects",
        type=Path,
        help="directory of object meshes (.ply/.obj/.stl/.dae/.glb) instead of the default database",
    )
    p.add_argument(
        "--units", choices=("m", "cm", "mm"), default="m", help="unit of the --objects files' coordinates (default m)"
    )
    p.add_argument(
        "--interest",
        help="objects of interest, comma-separated (default: handlebottle, or the first mesh of --objects)",
    )
    p.add_argument("--free-camera", action="store_true", help="move the camera exactly to viewpoints (no arm)")
    add_robot_args(p)
    p.add_argument(
        "--rho",
        type=float,
        default=WORKING_RADIUS,
        help=f"preferred viewsphere radius in metres (default {WORKING_RADIUS})",
    )
    p.add_argument("--gui", action="store_true", help="show the simulated arm in pybullet's GUI")
    p.add_argument(
        "--quick",
        action="store_true",
        help="small models that train in seconds (smoke tests; a less accurate detector, 10-s solve)",
    )
    p.add_argument("--out", type=Path, help="output directory (default runs/episode-<time>)")
    add_view_args(
        p,
        "watch the episode live in the browser (the page of nvp view, on localhost; its URL is printed on "
        "stderr); once the episode is done the page stays up until Ctrl-C",
    )
    p.add_argument("--json", action="store_true", help="print the results summary as JSON on stdout")
    p.set_defaults(func=run)


def load_scene(spec: str, db: ObjectDatabase) -> Scene:
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.scenes import default_scene, simulation_scenes, tabletop_scenes

    if spec == "default":
        return default_scene(db)
    for prefix, make in (
        ("tabletop:", lambda: tabletop_scenes(db)),
        ("sim:", lambda: [s.scene for s in simulation_scenes(db)]),
    ):
        if spec.startswith(prefix):
            scenes = make()
            try:
                k = int(spec[len(prefix) :])
            except ValueError:
                raise InputError(f"--scene {spec}: expected {prefix}K with an integer K") from None
            if not 0 <= k < len(scenes):
                raise InputError(f"--scene {spec}: K must be in [0, {len(scenes) - 1}]")
            return scenes[k]
    scene = Scene.load(spec)
    unknown = sorted({o.name for o in scene.objects} - set(db.names))
    if unknown:
        raise InputError(f"scene {spec} uses unknown objects {unknown}; known objects: {list(db.names)}")
    return scene


def database_from_args(args: argparse.Namespace) -> ObjectDatabase:
    """The object database of ``--objects`` / ``--interest``, its errors naming the flags."""
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.detection_stack import open_database

    if args.objects is not None and not args.interest:
        raise InputError("--objects needs --interest NAME[,NAME] (which of its meshes are of interest)")
    if args.objects is None and args.units != "m":
        raise InputError("--units applies to the meshes of --objects DIR (the shipped database is in metres)")
    try:
        return open_database(args.objects, args.interest, args.units)
    except InputError as exc:
        raise InputError(f"{'--objects' if args.objects is not None else '--interest'}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    """The episode; with ``--view``, then the page until Ctrl-C."""
    live: list[LiveEpisode] = []
    try:
        code = run_episode(args, live)
        if live and code == 0:
            print(f"nvp episode: the page stays at {live[0].url} until Ctrl-C", file=sys.stderr, flush=True)
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass
        return code
    finally:
        for view in live:
            view.stop()


def run_episode(args: argparse.Namespace, live: list[LiveEpisode]) -> int:
    """Runs the episode and writes the run; a ``--view`` page is appended to ``live``."""
    # deferred: the stack pulls in perception, robot and scipy, kept out of `nvp --help`
    from planning.episode.detection_stack import detection_config, load_detection_stack
    from planning.episode.episode import EpisodeConfig
    from planning.episode.recording import CaptureRecorder
    from planning.episode.report import robot_record
    from planning.episode.run import SimulationSetup, check_start, new_run_dir, simulate_episode, write_run
    from planning.motion.camera_motion import RadiusConfig
    from robot.world import PyBulletWorld

    if args.policy not in POLICIES:
        raise InputError(f"unknown policy '{args.policy}'; choose one of {', '.join(POLICIES)}")
    check_planner_policy(args.planner, args.policy)
    if not np.isfinite(args.rho) or not 0.2 <= args.rho <= 1.5:
        raise InputError(f"--rho must be between 0.2 and 1.5 m, got {args.rho}")
    if args.view:
        from planning.episode.viewer import check_port  # deferred: the viewer's stack, for --view only

        check_port(args.port)  # before the training, not after
    db = database_from_args(args)
    scene = load_scene(args.scene, db)
    robot = robot_from_args(args, scene.table)
    if not args.free_camera:  # the profile's checks (ready pose, camera mount; the start free) before training
        with PyBulletWorld(robot, Scene(scene.table), {}) as world:
            check_start(world, robot.profile.ready_q, robot)
    stack = load_detection_stack(db, detection_config(args.quick), progress=True)
    if args.policy == "nvp":
        stack.ensure_solved(progress=True)
    radii = RadiusConfig(rho=args.rho, rho_min=min(0.3, args.rho), rho_max=max(0.8, args.rho))
    setup = SimulationSetup(use_arm=not args.free_camera, gui=args.gui, robot=robot, radii=radii)
    config = EpisodeConfig(policy=args.policy, rho=args.rho, planner=args.planner)
    bar = tqdm(desc=f"episode ({args.policy})", unit=" step", file=sys.stderr, disable=None)

    recorder = CaptureRecorder()  # the captures for view.npz (nvp view)
    if args.view:
        from planning.episode.viewer import LiveEpisode  # deferred: viser, for --view only

        cam = stack.config.perception.camera
        live.append(
            LiveEpisode(
                scene,
                db,
                stack.hypotheses.labels,
                stack.directions,
                robot_record(robot),
                {"free_camera": args.free_camera, "rho": args.rho, "database": db.source},
                recorder,
                (cam.fov_x_deg, cam.fov_y_deg),
                float(stack.problem.g0),
                args.port,
            )
        )
        print(f"nvp episode: watch it at {live[0].url}", file=sys.stderr, flush=True)

    def on_step(rec: dict[str, Any]) -> None:
        bar.update(1)
        if rec["kind"] == "decide":
            bar.set_postfix_str(f"object {rec['object']}: {rec['decision']}")
        for view in live:
            view.step(rec)

    try:
        results, _ = simulate_episode(scene, stack, config, setup, args.seed, on_step=on_step, recorder=recorder)
    finally:
        bar.close()
    out = args.out or new_run_dir(runs_dir())
    meta = {
        "command": "nvp episode",
        "policy": args.policy,
        "planner": args.planner,
        "seed": args.seed,
        "scene": args.scene,
        "free_camera": args.free_camera,
        "robot": results["robot"],
        "quick": args.quick,
        "rho": args.rho,
        "database": db.source,
        "units": args.units,
        "interest": list(db.interest),
        "solver": stack.solve_info,
    }
    write_run(out, results, scene, stack, meta, recorder)
    for view in live:  # decisions matched to the truth, as the run folder has them
        view.finish(json.loads((out / "episode.json").read_text()))
    if args.json:
        print(
            json.dumps(
                {
                    "run": str(out),
                    "summary": results["summary"],
                    "totals": results["totals"],
                    "objects": [
                        {
                            k: o[k]
                            for k in (
                                "id",
                                "decision",
                                "estimate",
                                "truth",
                                "measurements",
                                "movement",
                                "decision_cost",
                                "total_cost",
                            )
                        }
                        for o in results["objects"]
                    ],
                },
                indent=2,
            )
        )
        return 0
    print(
        f"{'object':>6}  {'decision':<22} {'estimate (refined yaw)':<22} {'truth':<22} {'meas':>4} {'move':>6} "
        f"{'decide':>6} {'total':>7}"
    )
    for o in results["objects"]:
        truth = o["truth"]["hypothesis"] if o["truth"] else "-"
        dc = "-" if o["decision_cost"] is None else f"{o['decision_cost']:.0f}"
        print(
            f"{o['id']:>6}  {str(o['decision']):<22} {str(o['estimate']):<22} {truth:<22} {o['measurements']:>4} "
            f"{o['movement']:>6.2f} {dc:>6} {o['total_cost']:>7.2f}"
        )
    s, t = results["summary"], results["totals"]
    x, y, yaw, z = robot.base
    arm = "free camera" if args.free_camera else f"{robot.profile.name} (base x {x:.2f} y {y:.2f} m yaw {yaw:.2f} rad)"
    print(
        f"{arm}: {s['decided']} objects decided ({s['correct']} of {s['with_truth']} right, "
        f"{s['estimates_correct']} with the refined yaw), {s['missed']} not seen; "
        f"total cost {t['total_cost']:.2f}; {s['wall_s']:.1f} s; stop: {s['stop_reason']}"
    )
    print(f"run: {out}/episode.json, beliefs.png, viewsphere_paths.png, scene.png, view.npz (nvp view {out})")
    return 0

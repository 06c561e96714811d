"""``nvp benchmark simulation|orientation|tabletop``: the paper's experiments as resumable sweeps."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def _common(p: argparse.ArgumentParser, reps: int) -> None:
    p.add_argument("--reps", type=int, default=reps, help=f"repetitions per scene (default {reps})")
    p.add_argument("--objects", type=Path, help="directory of object meshes instead of the default database")
    p.add_argument("--interest", help="the object of interest (a name in the database)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel worker processes (default: cores)")
    p.add_argument("--backend", choices=("process", "ray"), default="process", help="sweep backend (default process)")
    p.add_argument("--ray-address", help="address of a running Ray cluster (default: a local instance)")
    p.add_argument("--seed", type=int, default=0, help="seed of scenes, start viewpoints and noise")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out (nothing finished is redone)")
    p.add_argument("--out", type=Path, help="output directory (default runs/benchmark-<study>)")
    p.add_argument("--quick", action="store_true", help="small models that train in seconds (smoke tests)")
    p.add_argument("--json", action="store_true", help="print the aggregated results as JSON on stdout")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("benchmark", help="the paper's experiments (Table I, orientation accuracy, cluttered tables)",
                       description="Run one of the paper's experiments as a resumable parallel sweep.")
    bsub = p.add_subparsers(dest="study", metavar="STUDY")
    s = bsub.add_parser("simulation", help="Table I: static vs random vs greedy MI vs NVP on one object",
                        description=("The paper's simulation study: the object of interest (or a non-interest object) "
                                     "in the middle of the table among occluders, 10 scenes per hypothesis, 50 "
                                     "repetitions from different start viewpoints, four methods; observations are "
                                     "rendered noisy clouds through the VP-Tree. Writes results.jsonl (one line per "
                                     "episode), results.json, table.md and study.png."))
    s.add_argument("--scenes", type=int, default=10, help="scenes per hypothesis (default 10)")
    s.add_argument("--robot", action="store_true", help="move the simulated PR2 (IK + OMPL + adaptive radius) "
                                                       "instead of placing the camera exactly")
    s.add_argument("--methods", default="static,random,gmi,nvp", help="comma-separated methods (default all four)")
    s.add_argument("--rho", type=float, default=0.5, help="viewsphere radius in metres (default 0.5)")
    _common(s, 50)
    s.set_defaults(func=run_simulation)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _out_dir(args, study: str) -> Path:
    from nvp.paths import runs_dir

    return args.out or runs_dir() / f"benchmark-{study}"


def _check_resume(out: Path, config: dict, resume: bool) -> None:
    from nvp.errors import InputError
    from nvp.io import atomic_write_json

    path = out / "config.json"
    if resume and path.exists():
        old = json.loads(path.read_text())
        if old != config:
            raise InputError(f"--resume: {out} holds a run with another configuration; use another --out "
                             f"or drop --resume to start afresh")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, config)


def _sweep(tasks, worker: str, out: Path, args) -> list[dict]:
    from tqdm import tqdm

    from nvp.sweep import run_sweep

    bar = tqdm(total=len(tasks), desc="episodes", unit=" ep", file=sys.stderr, disable=None)

    def progress(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        return run_sweep(tasks, worker, out / "results.jsonl", args.workers, args.backend, args.resume,
                         args.ray_address, progress)
    finally:
        bar.close()


def run_simulation(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from nvp.errors import InputError
    from nvp.io import atomic_write_json, atomic_write_text
    from planning.detection_stack import database_and_config, load_detection_stack
    from planning.study_report import aggregate, markdown_table, plot_study
    from planning.study_simulation import METHODS, StudyConfig, study_tasks

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise InputError(f"unknown method(s) {bad}; choose from {', '.join(METHODS)}")
    if args.scenes < 1 or args.reps < 1 or args.workers < 1:
        raise InputError("--scenes, --reps and --workers must be positive")
    interest = args.interest or "handlebottle"
    cfg = StudyConfig(args.scenes, args.reps, methods, args.robot, args.rho, args.seed, args.quick,
                      None if args.objects is None else str(args.objects.resolve()), interest)
    db, dconfig = database_and_config(cfg.objects, interest, cfg.quick)
    if len(db.interest) != 1:
        raise InputError("the simulation study has exactly one object of interest (--interest NAME)")
    out = _out_dir(args, "simulation")
    _check_resume(out, {"study": "simulation", **asdict(cfg), "methods": list(methods)}, args.resume)
    stack = load_detection_stack(db, dconfig, progress=True)
    if "nvp" in methods:
        stack.ensure_solved(progress=True)
    n_scenes = (dconfig.n_yaw + 1) * cfg.scenes_per_hypothesis
    tasks = study_tasks(cfg, n_scenes)
    records = _sweep(tasks, "planning.study_simulation:simulation_worker", out, args)
    agg = aggregate(records, stack.hypotheses.labels, methods)
    agg["config"] = {**asdict(cfg), "methods": list(methods), "scenes": n_scenes, "mode": "robot" if cfg.robot else
                     "free camera (exact viewpoints)", "observations": "rendered noisy clouds through the VP-Tree"}
    atomic_write_json(out / "results.json", agg)
    title = (f"Simulation study: {n_scenes} scenes × {cfg.reps} repetitions, "
             f"{'simulated PR2' if cfg.robot else 'free camera'}")
    table = markdown_table(agg, title)
    atomic_write_text(out / "table.md", table)
    plot_study(agg, out / "study.png", "overall average total cost")
    if args.json:
        print(json.dumps(agg, indent=2))
    else:
        print(table)
        print(f"results: {out}/results.json, table.md, study.png, results.jsonl")
    return 0

"""``nvp train``: train the VP-Tree detector and its observation model, and report accuracies."""

from __future__ import annotations

import argparse
import importlib.util
import json
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from nvp.errors import InputError, MissingDependencyError
from nvp.paths import cache_dir


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "train",
        help="train the VP-Tree detector and the observation model (cached), report accuracies",
        description=(
            "Renders the templates of every model (G = 48 viewpoints on a 1 m viewsphere), trains the "
            "VP-Tree, builds the nominal observation model h°(z | v, c, ψ) on the 128 fine viewpoints, "
            "and evaluates the detector on fresh renders from the fine viewpoints (none of them a "
            "template viewpoint): clean, noisy (σ = 0.5 cm) and at the viewing radii the arm can reach. "
            "Artefacts are cached by configuration hash; a second run only evaluates. Training runs on "
            "local worker processes or, with --backend ray, on Ray (a local instance or a cluster at "
            "--ray-address); an interrupted training resumes where it stopped (finished render tasks "
            "are kept in the cache until the artefact is saved)."
        ),
    )
    p.add_argument(
        "--objects",
        metavar="DIR",
        help="directory of .ply/.obj/.stl/.dae/.glb meshes instead of the shipped database "
        "(an objects.toml beside them may scale or pick files per model; see docs/perception.md)",
    )
    p.add_argument(
        "--units",
        choices=("m", "cm", "mm"),
        default="m",
        help="unit of the --objects files' coordinates (default m)",
    )
    p.add_argument(
        "--interest",
        metavar="NAME[,NAME]",
        default=None,
        help="objects of interest I (default: handlebottle,watercan for the shipped database; required with --objects)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--workers",
        type=int,
        default=0,
        help="worker processes, or Ray CPUs of a local instance (default 0 = all cores)",
    )
    p.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where training's render tasks run: local processes (default) or Ray (needs the ray extra)",
    )
    p.add_argument(
        "--ray-address",
        metavar="A",
        default=None,
        help="address of a running Ray cluster, HOST:PORT (the head's GCS port, 6379 by default) or auto "
        "(with --backend ray; default: start a local instance)",
    )
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument(
        "--tiny",
        action="store_true",
        help="a tiny configuration (12 templates, 16 fine views, 2 renders) for a quick check",
    )
    p.add_argument(
        "--branching",
        type=int,
        default=None,
        help="VP-Tree branching: 0 = |D| with one initial centre per model (the paper's text), "
        "k ≥ 2 = k-means++ with k children (default 16, the authors' code)",
    )
    p.add_argument("--levels", type=int, default=None, help="VP-Tree levels (default 5)")
    p.add_argument(
        "--template-sigmas",
        metavar="S[,S]",
        default=None,
        help="template noise copies σ in metres (default 0,0.005,0.01)",
    )
    p.add_argument("--vptree-only", action="store_true", help="skip the observation model (detector studies)")
    p.add_argument(
        "--eval-views", type=int, default=128, help="fine viewpoints used by the evaluation (default all 128)"
    )
    p.add_argument("--no-eval", action="store_true", help="train only, skip the accuracy evaluation")
    p.add_argument("--force", action="store_true", help="retrain even if a cached artefact exists")
    p.add_argument(
        "--report",
        metavar="DIR",
        help="also write the detector report (figures and perception_report.json) into DIR, e.g. docs",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # heavy: the perception stack (scipy, about a second) loads only when the command runs,
    # so that `nvp --help` stays fast
    from perception.mesh_loading import summary_lines
    from perception.objects import ObjectDatabase
    from perception.pipeline import PerceptionConfig, load_or_train, model_key, partial_dir, tree_key
    from perception.reports import evaluate, write_report

    _check_backend(args)
    if args.objects:
        if not args.interest:
            raise InputError("--objects needs --interest NAME[,NAME] (the objects of interest among the meshes)")
        try:
            db = ObjectDatabase.from_directory(args.objects, args.interest, units=args.units)
        except InputError as exc:
            raise InputError(f"--objects {args.objects} (--units {args.units}): {exc}") from None
    else:
        if args.units != "m":
            raise InputError("--units applies to the meshes of --objects DIR (the shipped database is in metres)")
        db = ObjectDatabase.default(args.interest or "handlebottle,watercan")
    if args.objects and not args.json:
        for line in summary_lines(db.reports.values(), changed_only=False):
            print(f"mesh {line}", file=sys.stderr)
    if args.eval_views < 1:
        raise InputError("--eval-views must be ≥ 1")
    cfg = PerceptionConfig.tiny() if args.tiny else PerceptionConfig()
    cfg = replace(cfg, seed=args.seed)
    if args.branching is not None or args.levels is not None:
        cfg = replace(
            cfg,
            vptree=replace(
                cfg.vptree,
                branching=cfg.vptree.branching if args.branching is None else args.branching,
                levels=args.levels or cfg.vptree.levels,
            ),
        )
    if args.template_sigmas:
        try:
            sig = tuple(float(s) for s in args.template_sigmas.split(","))
        except ValueError:
            raise InputError(f"--template-sigmas: not a list of numbers: {args.template_sigmas!r}") from None
        if any(not (0 <= s < 0.1) for s in sig):
            raise InputError("--template-sigmas: each σ must be in [0, 0.1) metres")
        cfg = replace(cfg, templates=replace(cfg.templates, noise_sigmas=sig))
    if args.vptree_only and args.report:
        raise InputError("--report needs the observation model; drop --vptree-only")
    progress = not args.json and sys.stderr.isatty()
    if args.force:
        folder = cache_dir("perception")
        tk, mk = tree_key(db, cfg), model_key(db, cfg)
        for path in (folder / f"vptree-{tk}.npz", folder / f"obsmodel-{mk}.npz"):
            path.unlink(missing_ok=True)
        for key in (tk, mk):  # and what an interrupted training kept: --force starts afresh
            shutil.rmtree(partial_dir(key), ignore_errors=True)
    t0 = time.perf_counter()
    tree, model, info = load_or_train(
        db,
        cfg,
        progress=progress,
        workers=args.workers,
        with_info=True,
        vptree_only=args.vptree_only,
        backend=args.backend,
        ray_address=args.ray_address,
    )
    train_s = time.perf_counter() - t0
    out: dict[str, Any] = {
        "database": {
            "source": db.source,
            "models": list(db.names),
            "interest": list(db.interest),
            "units": args.units,
            "meshes": {n: r.as_dict() for n, r in db.reports.items()},
        },
        "templates": len(db.names) * tree.n_views,
        "template_entries": tree.n_entries,
        "template_noise_sigmas": list(cfg.templates.noise_sigmas),
        "vptree": {
            "branching": cfg.vptree.branching or len(db.names),
            "levels": cfg.vptree.levels,
            "nodes": tree.n_nodes,
        },
        "n_observations": None if model is None else model.n_observations,
        "occlusion_states": None if model is None else len(model.occlusion_states),
        "backend": args.backend,
        "train_s": round(train_s, 2),
        "vptree_s": round(info.tree_s, 2),
        "observation_model_s": round(info.model_s, 2),
        "cached": {"vptree": info.tree_cached, "observation_model": info.model_cached},
        "artefacts": {"vptree": info.tree_path, "observation_model": info.model_path},
    }
    if not args.no_eval:
        t1 = time.perf_counter()
        out.update(evaluate(tree, db, cfg, views=args.eval_views, workers=args.workers, progress=progress))
        out["eval_s"] = round(time.perf_counter() - t1, 2)
    if args.report:
        assert model is not None  # --report with --vptree-only was refused above
        out["report"] = write_report(
            tree, model, db, cfg, Path(args.report), out, workers=args.workers, progress=progress
        )
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(_summary(out))
    return 0


def _check_backend(args: argparse.Namespace) -> None:
    """One line for a Ray address without the Ray backend, or the Ray backend without Ray."""
    if args.ray_address and args.backend != "ray":
        raise InputError("--ray-address needs --backend ray")
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        raise MissingDependencyError("--backend ray needs Ray: pip install 'nvp[ray]' (./run.sh setup installs it)")


def _summary(out: dict[str, Any]) -> str:
    changed = sum(1 for m in out["database"]["meshes"].values() if m["actions"])
    lines = [
        f"database: {len(out['database']['models'])} models ({out['database']['source']}), "
        f"interest {', '.join(out['database']['interest'])}; mesh hygiene changed {changed} of "
        f"{len(out['database']['meshes'])}",
        f"templates: {out['templates']} ({out['template_entries']} entries with noise copies "
        f"σ = {', '.join(f'{100 * s:g}' for s in out['template_noise_sigmas'])} cm)",
        f"VP-Tree: branching {out['vptree']['branching']}, {out['vptree']['levels']} levels, "
        f"{out['vptree']['nodes']} nodes",
        f"observation model: |Z| = {out['n_observations']}, |Ψ| = {out['occlusion_states']}"
        if out["n_observations"]
        else "observation model: skipped (--vptree-only)",
        f"training: {out['train_s']:.1f} s (VP-Tree {out['vptree_s']:.1f} s"
        f"{', cached' if out['cached']['vptree'] else ''}; observation model {out['observation_model_s']:.1f} s"
        f"{', cached' if out['cached']['observation_model'] else ''})",
    ]
    if "novel_view_accuracy" in out:
        radius = ", ".join(f"{r} m {100 * a:.1f}%" for r, a in out["accuracy_by_query_radius"].items())
        lines += [
            f"novel-view accuracy ({out['queries']} clean renders, fine viewpoints): "
            f"{100 * out['novel_view_accuracy']:.1f}%",
            f"novel-view accuracy, σ = {100 * out['noisy_sigma']:g} cm: {100 * out['novel_view_accuracy_noisy']:.1f}%",
            f"accuracy by query radius (templates at 1 m): {radius}",
            f"evaluation: {out['eval_s']:.1f} s",
        ]
    if "report" in out:
        lines.append(f"report: {', '.join(out['report'])}")
    return "\n".join(lines)

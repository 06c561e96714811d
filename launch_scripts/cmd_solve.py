"""``nvp solve``: solve a POMDP with the package's point-based solver.

    nvp solve FILE.pomdp|FILE.pomdpx [--time-limit S] [--target-gap G] [--json] [--policy-out P]
              [--simulate N [--seed S]]
    nvp solve --evaluate P.policy FILE [--simulate N] [--seed S] [--json]
    nvp solve --default [--model perception|synthetic] [--yaws N --rolls N --viewpoints N] [...]
    nvp solve --default --export-pomdpx PATH

``--default`` uses the trained detector's observation model (trained and cached on first use,
as for ``nvp episode``); ``--model synthetic`` the seeded synthetic one. Values are printed in
the file's own convention (a ``values: cost`` file reports costs); the active-detection
problem reports reward = −cost, like the C++ SARSOP on its POMDPX.

``--simulate N`` then runs N episodes of the solved policy in the same model, from the solver's
root (start state and belief as in the file), and prints the mean discounted return with its
95 % interval beside the bounds, and whether the interval overlaps [lower, upper]. The policy's
value is at most the upper bound; it reaches the lower bound when the policy realises the plans
behind its vectors, which pruning can prevent (docs/planning.md, Simulation).

``--policy-out P.policy`` (a FILE problem) writes the policy as APPL's ``.policy`` XML, in the
file's own observed-value and action indices, for APPL's ``pomdpsim`` / ``pomdpeval``; any other
suffix writes the native ``.npz``. ``--evaluate P.policy FILE`` reads such a file (APPL's or
ours) for FILE, refuses one written for another model, and simulates it (``--simulate N``
episodes, 1000 if not given) instead of solving.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from nvp.errors import InputError

if TYPE_CHECKING:
    from planning.formats.appl_policy import PolicyIndex
    from planning.model.pomdp import ActiveDetectionPomdp, Momdp
    from planning.solver.alpha_policy import AlphaPolicy
    from planning.solver.config import TracePoint


def default_problem(
    observation_h: np.ndarray | None = None,
    n_yaw: int = 6,
    n_roll: int = 1,
    n_viewpoints: int = 42,
    synthetic_seed: int = 0,
    mask: np.ndarray | None = None,
    start: int | np.ndarray | None = None,
    prior: np.ndarray | None = None,
) -> ActiveDetectionPomdp:
    """The default active-detection problem (see :func:`planning.model.problem.default_problem`).

    Without ``observation_h`` (X, M, Z) the model is the seeded synthetic one.
    """
    # deferred: planning pulls in scipy (about half a second), kept out of `nvp --help`
    from planning.model.hypotheses import HypothesisConfig
    from planning.model.problem import ProblemConfig
    from planning.model.problem import default_problem as build
    from planning.model.synthetic import SyntheticModelConfig

    cfg = ProblemConfig(n_viewpoints=n_viewpoints, hypotheses=HypothesisConfig(n_yaw=n_yaw, n_roll=n_roll))
    cfg = replace(cfg, synthetic=SyntheticModelConfig(seed=synthetic_seed))
    return build(observation_h, cfg, mask, start, prior)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "solve",
        help="solve a .pomdp / .pomdpx file or the default active-detection problem",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", nargs="?", help="a Cassandra .pomdp file or a POMDPX file (.pomdpx, factored ones too)")
    p.add_argument("--default", action="store_true", help="solve the default active-detection problem")
    p.add_argument("--time-limit", type=float, default=60.0, metavar="S", help="wall-clock limit in seconds (60)")
    p.add_argument(
        "--target-gap",
        type=float,
        default=0.05,
        metavar="G",
        help="stop when upper − lower bound ≤ G (0.05, the authors' SARSOP precision)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--simulate",
        type=int,
        metavar="N",
        help="after solving, run N episodes of the policy in the model and report the mean discounted "
        "return with its 95 %% interval",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the --simulate episodes (0)")
    p.add_argument(
        "--policy-out",
        metavar="PATH",
        help="save the policy (alpha vectors): APPL's .policy XML if PATH ends in .policy, else .npz",
    )
    p.add_argument(
        "--evaluate",
        metavar="POLICY",
        help="do not solve: read an APPL .policy file written for FILE and simulate it (--simulate N, 1000)",
    )
    p.add_argument("--export-pomdpx", metavar="PATH", help="with --default: write the problem as POMDPX and exit")
    p.add_argument("--yaws", type=int, default=6, help="default problem: yaw bins (6)")
    p.add_argument("--rolls", type=int, default=1, help="default problem: roll bins (1)")
    p.add_argument("--viewpoints", type=int, default=42, help="default problem: planning viewpoints (42)")
    p.add_argument(
        "--model",
        choices=("perception", "synthetic"),
        default="perception",
        help="default problem: the observation model — the trained detector's (trained and cached "
        "on first use, as for nvp episode) or the seeded synthetic one (default perception)",
    )
    p.add_argument("--synthetic-seed", type=int, default=0, help="default problem: seed of the synthetic model")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _load(args: argparse.Namespace) -> tuple[ActiveDetectionPomdp | None, Momdp, str, PolicyIndex | None]:
    """The problem (None for a file), its solver form, a name to print and where the solver form's
    observed states and actions are in the file (None for the default problem)."""
    if args.default == bool(args.file):
        raise InputError("give either a problem FILE or --default")
    if args.default:
        h = None
        if args.model == "perception":
            # deferred: the detection stack pulls in perception, robot and scipy, kept out of `nvp --help`
            from planning.episode.detection_stack import database_and_config, load_detection_stack

            db, cfg = database_and_config(None, None, False, args.rolls)
            cfg = replace(cfg, n_yaw=args.yaws, n_viewpoints=args.viewpoints)
            h = load_detection_stack(db, cfg, progress=not args.quiet).problem.h
        problem = default_problem(
            h, n_yaw=args.yaws, n_roll=args.rolls, n_viewpoints=args.viewpoints, synthetic_seed=args.synthetic_seed
        )
        return problem, problem.to_momdp(), "default active-detection problem", None
    if args.export_pomdpx:
        raise InputError("--export-pomdpx writes the default problem; use it with --default")
    # deferred: planning pulls in scipy (about half a second), kept out of `nvp --help`
    from planning.formats.appl_policy import PolicyIndex
    from planning.formats.cassandra import read_pomdp
    from planning.formats.pomdpx import read_pomdpx_indexed

    path = Path(args.file)
    if not path.exists():
        raise InputError(f"no such file: {path}")
    if path.suffix.lower() == ".pomdpx" or path.suffix.lower() == ".xml":
        model, index = read_pomdpx_indexed(path)
        return None, model, str(path), PolicyIndex.from_file_index(index)
    model = read_pomdp(path).to_momdp()
    return None, model, str(path), PolicyIndex.identity(model)


def run(args: argparse.Namespace) -> int:
    """``nvp solve``: solves (or exports) the problem and prints its bounds."""
    # deferred: planning pulls in scipy (about half a second), kept out of `nvp --help`
    from planning.formats.pomdpx import write_pomdpx
    from planning.solver.point_based import Solver, SolverConfig

    if not args.time_limit > 0 or not args.target_gap >= 0:
        raise InputError("--time-limit must be > 0 and --target-gap >= 0")
    if args.simulate is not None and args.simulate < 1:
        raise InputError("--simulate needs a number of episodes >= 1")
    appl_out = bool(args.policy_out) and Path(args.policy_out).suffix.lower() == ".policy"
    if (appl_out or args.evaluate) and args.default:
        raise InputError(
            "APPL .policy files are for problem files: export the default problem with --export-pomdpx "
            "and solve that file"
        )
    if args.evaluate and (args.policy_out or args.export_pomdpx):
        raise InputError("--evaluate only simulates a policy file; it does not solve or write one")
    problem, model, name, index = _load(args)
    if args.evaluate:
        assert index is not None  # _load returns an index for every problem file
        return _evaluate(args, model, name, index)
    if args.export_pomdpx:
        assert problem is not None  # _load refuses --export-pomdpx without --default
        out = write_pomdpx(problem, args.export_pomdpx)
        msg = {
            "pomdpx": str(out),
            "viewpoints": problem.n_viewpoints,
            "hypotheses": problem.n_hypotheses,
            "observations": problem.n_observations,
            "discount": problem.discount,
            "source": problem.source,
        }
        print(
            json.dumps(msg)
            if args.json
            else f"wrote {out} ({problem.n_viewpoints} viewpoints + term, "
            f"{problem.n_hypotheses} hypotheses, {problem.n_observations} "
            f"observations; observation model: {problem.source})"
        )
        return 0
    config = SolverConfig(target_gap=args.target_gap, time_limit_s=args.time_limit, trace_every_s=0.5)
    solver = Solver(model, config)
    bar = None
    if not args.quiet and sys.stderr.isatty():
        bar = tqdm(total=round(args.time_limit, 1), unit="s", desc="solving", file=sys.stderr, leave=False)

    def progress(tp: TracePoint) -> None:
        if bar is not None:
            bar.n = min(round(tp.time_s, 1), bar.total)
            bar.set_postfix(lower=f"{tp.lower:.4g}", upper=f"{tp.upper:.4g}", vectors=tp.alpha_vectors)

    res = solver.solve(progress=progress)
    if bar is not None:
        bar.close()
    # Files are reported in their own convention; the active-detection problem as reward = −cost.
    sign = 1.0 if problem is not None else model.value_sign
    summary: dict[str, object] = dict(res.summary(sign))
    summary.update(
        {
            "problem": name,
            "convention": "reward" if sign > 0 else "cost",
            "discount": model.discount,
            "observed_states": model.n_x,
            "hidden_states": model.n_y,
            "actions": model.n_a,
            "observations": model.n_z,
        }
    )
    if problem is not None:
        summary["convention"] = "reward = -cost"
        summary["observation_model"] = problem.source
    if appl_out:
        assert index is not None  # refused above for the default problem
        _write_appl(res.policy, model, index, name, args.policy_out)
        summary["policy"] = args.policy_out
    elif args.policy_out:
        res.policy.save(args.policy_out)
        summary["policy"] = args.policy_out
    sim = None
    if args.simulate is not None:
        # deferred: planning pulls in scipy (about half a second), kept out of `nvp --help`
        from planning.solver.simulate import simulate

        sim = simulate(model, res.policy, args.simulate, seed=args.seed).summary(sign)
        lo_b, up_b, mean, ci = summary["lower_bound"], summary["upper_bound"], sim["mean_return"], sim["ci95"]
        assert isinstance(lo_b, float) and isinstance(up_b, float)
        sim["overlaps_bounds"] = lo_b <= mean + ci and mean - ci <= up_b
        summary["simulation"] = sim
    if args.json:
        print(json.dumps(summary))
        return 0
    print(
        f"problem: {name} ({model.n_x} observed × {model.n_y} hidden states, {model.n_a} actions, "
        f"{model.n_z} observations, discount {model.discount:g})"
    )
    if problem is not None:
        kind = (
            "the seeded synthetic model, --model synthetic"
            if problem.source.startswith("synthetic")
            else "the trained detector's"
        )
        print(f"observation model: {problem.source} ({kind})")
    print(f"values as {summary['convention']}")
    print(f"lower bound   {summary['lower_bound']:.6g}")
    print(f"upper bound   {summary['upper_bound']:.6g}")
    print(f"gap           {summary['gap']:.6g}  (stopped: {res.reason})")
    print(f"time          {res.time_s:.2f} s, {res.trials} trials, {res.backups} backups")
    print(f"alpha vectors {res.alpha_vectors}")
    if sim is not None:
        where = "overlaps" if sim["overlaps_bounds"] else "does NOT overlap"
        print(
            f"simulated     {sim['mean_return']:.6g} ± {sim['ci95']:.3g} (95 % interval, {sim['episodes']} episodes, "
            f"seed {sim['seed']}, mean {sim['mean_steps']:.1f} steps; {where} [lower, upper])"
        )
    if args.policy_out:
        print(f"policy        {args.policy_out}")
    return 0


def _write_appl(policy: AlphaPolicy, model: Momdp, index: PolicyIndex, name: str, out: str) -> None:
    """Writes the solved policy as APPL's ``.policy`` XML, in the model file's indices."""
    # deferred: planning pulls in scipy (about half a second), kept out of `nvp --help`
    from planning.formats.appl_policy import to_file_terms, write_appl_policy
    from planning.solver.full_vectors import full_vectors

    vectors, xs, actions = full_vectors(policy)
    write_appl_policy(to_file_terms(model, index, vectors, xs, actions, Path(name).name), out)


def _evaluate(args: argparse.Namespace, model: Momdp, name: str, index: PolicyIndex) -> int:
    """``--evaluate``: reads an APPL policy file for the model and simulates it."""
    # deferred: planning pulls in scipy (about half a second), kept out of `nvp --help`
    from planning.formats.appl_policy import read_appl_policy, to_momdp_terms
    from planning.solver.full_vectors import policy_from_full_vectors
    from planning.solver.simulate import simulate

    path = Path(args.evaluate)
    if not path.exists():
        raise InputError(f"no such policy file: {path}")
    vectors, xs, actions = to_momdp_terms(read_appl_policy(path), model, index, path)
    policy = policy_from_full_vectors(model, vectors, xs, actions)
    sign = model.value_sign
    episodes = 1000 if args.simulate is None else args.simulate
    sim: dict[str, object] = dict(simulate(model, policy, episodes, seed=args.seed).summary(sign))
    summary: dict[str, object] = {
        "problem": name,
        "policy": str(path),
        "alpha_vectors": len(vectors),
        "convention": "reward" if sign > 0 else "cost",
        "simulation": sim,
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"problem: {name} ({model.n_x} observed × {model.n_y} hidden states, {model.n_a} actions)")
    print(f"policy        {path} ({len(vectors)} alpha vectors)")
    print(f"values as {summary['convention']}")
    print(
        f"simulated     {sim['mean_return']:.6g} ± {sim['ci95']:.3g} (95 % interval, {sim['episodes']} episodes, "
        f"seed {sim['seed']}, mean {sim['mean_steps']:.1f} steps)"
    )
    return 0

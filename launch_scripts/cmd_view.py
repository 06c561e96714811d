"""``nvp view``: a recorded episode as a 3D web page (viser) on localhost.

    nvp view RUN_DIR [--port P] [--step K] [--screenshot FILE.png]
    nvp view runs/benchmark-<study>/ --episode KEY [...]

RUN_DIR is a run folder written by ``nvp episode`` (``episode.json`` and ``view.npz``); with
``--episode``, a folder of ``nvp benchmark tabletop|simulation|orientation`` and one of its
episodes (the ``key`` of its line in results.jsonl), replayed from the study's configuration and
seed into ``BENCH/episodes/KEY/`` (once; its costs are checked against the recorded line). The
command serves the page, prints its URL and serves until Ctrl-C; ``--screenshot`` instead
renders one frame in a headless chromium (the system browser, through Playwright), writes the
PNG and exits. Bad input (not a run, a run of an older format, a port in use) is one line and
exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from nvp.errors import InputError


def add_view_args(p: argparse.ArgumentParser, view_help: str) -> None:
    """``--view`` (its help: ``view_help``) and ``--port``: a command's live page, shared by
    ``nvp episode``, ``nvp ros2 planner`` and ``nvp ros2 demo``."""
    p.add_argument("--view", action="store_true", help=view_help)
    p.add_argument("--port", type=int, default=8080, help="the --view page's port (default 8080; 0: any free port)")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "view",
        help="look at a recorded episode in 3D in the browser (robot, table, clouds, viewsphere, beliefs)",
        description=(
            "Serves a 3D page (viser) of a run folder of nvp episode on localhost and prints its URL: the table "
            "and the objects (truth faint, decided pose solid; yellow under evaluation, green of interest, red "
            "not), the arm at each step's configuration, the camera frustum and the step's cloud, the viewsphere "
            "of the object under evaluation (viewpoints visited blue, unreachable red, untried grey, the path "
            "so far) and a panel with the belief bars, z, psi and the costs so far; a timeline slider and "
            "play/pause step through the episode. --screenshot renders one frame headless and exits."
        ),
    )
    p.add_argument(
        "run_dir",
        type=Path,
        metavar="RUN_DIR",
        help="a run folder of nvp episode (runs/<id>/), or with --episode a folder of nvp benchmark",
    )
    p.add_argument(
        "--episode",
        metavar="KEY",
        help="an episode of the benchmark in RUN_DIR, the key of its line in results.jsonl (tabletop: SS-RR, "
        "set-up and repetition; simulation: SSS-RR-METHOD; orientation: IIII-RR): replayed with the study's "
        "configuration and seed (same result) into RUN_DIR/episodes/KEY/, then shown; a single-object study "
        "without --robot has no arm (a free camera)",
    )
    p.add_argument("--port", type=int, default=8080, help="port on localhost (default 8080; 0: any free port)")
    p.add_argument("--step", type=int, help="the step shown first (default the first; negative: from the end)")
    p.add_argument(
        "--screenshot",
        type=Path,
        metavar="FILE.png",
        help="render one frame in a headless chromium (system browser), write it as PNG and exit",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # deferred: viser, pinocchio and the stack load only for this command, kept out of `nvp --help`
    from planning.episode.recording import load_view
    from planning.episode.viewer import screenshot, start_server, stop_server

    if args.screenshot is not None and args.screenshot.suffix.lower() != ".png":
        raise InputError(f"--screenshot {args.screenshot}: give a .png file")
    run_dir = args.run_dir
    if args.episode is not None:
        # deferred: the study's stack (trained models) loads only for a benchmark episode
        from planning.studies.replay import replay_episode

        replay = replay_episode(args.run_dir, args.episode)
        how = "recorded before" if replay.reused else "replayed"
        print(
            f"nvp view: {replay.study} episode {args.episode} of {args.run_dir} {how} in {replay.run_dir} "
            f"({replay.describe()})",
            flush=True,
        )
        if not replay.matches:
            print("nvp view: warning: the replay differs from the benchmark's episode", file=sys.stderr)
        run_dir = replay.run_dir
    record = load_view(run_dir)
    server, view, url = start_server(record, args.port)
    try:
        if args.step is not None:
            n = len(view.timeline)
            if not -n <= args.step < n:
                raise InputError(f"--step {args.step}: the run has {n} steps (0 to {n - 1}, or -1 for the last)")
            view.slider.value = args.step % n
        print(f"nvp view: {record.run_dir} ({len(view.timeline)} steps) at {url}", flush=True)
        if args.screenshot is not None:
            screenshot(url, args.screenshot)
            print(f"screenshot: {args.screenshot}")
            return 0
        print("serving; Ctrl-C stops", file=sys.stderr, flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:  # the way to stop serving: not an interruption of work
            return 0
    finally:
        stop_server(server, view)

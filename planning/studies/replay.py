"""One episode of a benchmark, replayed with its recording for the viewer (``nvp view BENCH --episode KEY``).

A benchmark keeps one line per episode (``results.jsonl``), not the episode's steps and clouds.
The same configuration and seed give the same episode, so an episode of the cluttered-table
study is run again from its folder's ``config.json`` and its key (``SS-RR``: set-up and
repetition) with a :class:`~planning.episode.recording.CaptureRecorder`, and written as a run
folder under ``BENCH/episodes/KEY/`` (kept: a second look starts at once). The replay's totals
are compared with the recorded line's. The other studies run single-object protocols, not the
table episode the viewer shows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nvp.errors import InputError
from nvp.io import read_jsonl
from planning.episode.recording import VIEW_FILE, CaptureRecorder
from planning.episode.run import write_run
from planning.studies.tabletop import tabletop_episode

TOTAL_TOLERANCE = 1e-6  # the replay's total cost matches the recorded one within this


@dataclass(frozen=True)
class Replay:
    """A benchmark episode as a run folder.

    Attributes:
        run_dir: the run folder (``episode.json``, ``view.npz``, figures).
        recorded_total: the total cost the benchmark recorded for the episode.
        replayed_total: the replay's total cost.
        reused: the folder was there already (not replayed now).
    """

    run_dir: Path
    recorded_total: float
    replayed_total: float
    reused: bool

    @property
    def matches(self) -> bool:
        return abs(self.recorded_total - self.replayed_total) <= TOTAL_TOLERANCE


def replay_episode(bench: Path, key: str) -> Replay:
    """The run folder of episode ``key`` of the benchmark in ``bench`` (replayed if not yet).

    Raises:
        InputError: not a benchmark folder, a study whose episodes cannot be viewed, an
            unknown key (the message lists some of the known ones).
    """
    bench = Path(bench)
    config_path = bench / "config.json"
    if not config_path.is_file() or not (bench / "results.jsonl").is_file():
        raise InputError(f"{bench} is not a benchmark's folder (config.json and results.jsonl of nvp benchmark)")
    config: dict[str, Any] = json.loads(config_path.read_text())
    study = config.get("study")
    if study != "tabletop":
        raise InputError(
            f"{bench} holds the {study} study, whose episodes are single-object protocols; "
            "--episode views episodes of nvp benchmark tabletop"
        )
    records = {r.get("key"): r for r in read_jsonl(bench / "results.jsonl")}
    if key not in records:
        known = sorted(k for k in records if k)
        raise InputError(f"--episode {key}: {bench} has no such episode; its episodes: {', '.join(known[:12])}")
    recorded = float(records[key]["totals"]["total_cost"])
    out = bench / "episodes" / key
    if (out / VIEW_FILE).is_file() and (out / "episode.json").is_file():
        doc = json.loads((out / "episode.json").read_text())
        return Replay(out, recorded, float(doc["totals"]["total_cost"]), reused=True)
    setup, rep = records[key]["setup"], records[key]["rep"]
    payload = {k: v for k, v in config.items() if k != "study"} | {"setup": setup, "rep": rep}
    recorder = CaptureRecorder()
    results, layout, stack = tabletop_episode(payload, recorder)
    meta = {
        "command": f"nvp benchmark tabletop (episode {key}, replayed)",
        "benchmark": str(bench),
        "episode": key,
        "policy": config["method"],
        "free_camera": config["free_camera"],
        "robot": results["robot"],
        "quick": config["quick"],
        "rho": config["rho"],
        "database": stack.db.source,
        "units": config.get("units", "m"),
        "interest": list(stack.db.interest),
    }
    write_run(out, results, layout.scene, stack, meta, recorder)
    return Replay(out, recorded, float(results["totals"]["total_cost"]), reused=False)

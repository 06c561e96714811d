"""Training on Ray: `nvp train`'s VP-Tree build at 1 and 2 Ray workers, and a worker's peak memory.

``python -m bench ray``. Runs ``nvp train --vptree-only --no-eval --json`` of the default
database from scratch (a fresh temporary cache each time, the user's cache untouched) with the
Ray backend at 1 and 2 workers (a local Ray instance with that many CPUs) and, for reference,
the process backend at 2 workers; ``REPEATS`` runs each, medians. The VP-Tree time is the one
``nvp train`` reports (rendering the template tasks, Ray's start-up included, then k-means in
the main process). While each run goes, a sampler reads the resident memory (RSS) of every
process the command starts, ten times a second, and keeps each one's peak: the main process,
the training workers (pool processes or Ray workers) and Ray's own services. Full trainings
(templates and h°) listed in ``FULL_TRAINING`` add the workers' peak over both phases.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.common import Timing

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = (("ray", 1), ("ray", 2), ("process", 2))
REPEATS = 3
# Full trainings (templates and h°) to sample; empty: on this shared machine the h° phase's memory
# was measured on a shorter build instead (docs/perception.md, "Training at scale").
FULL_TRAINING: tuple[tuple[str, int], ...] = ()
RAY_AGENTS = ("ray::DashboardAgent", "ray::RuntimeEnvAgent")  # Ray's per-node services, not task workers


@dataclass
class Peaks:
    """Peak memory (MiB) of every process one command started, by kind.

    RSS counts shared pages too (Ray's object store is shared memory mapped into its workers and
    the driver, so objects they read or write show up in their RSS); *private* is the USS, the
    memory only that process holds.
    """

    main: float = 0.0
    main_private: float = 0.0
    workers: dict[int, float] = field(default_factory=dict)
    private: dict[int, float] = field(default_factory=dict)
    services: dict[int, float] = field(default_factory=dict)
    series: dict[int, list[float]] = field(default_factory=dict)  # a worker's private MiB while it works

    def worker(self) -> tuple[float, float]:
        """The largest worker's peak RSS and peak private memory, MiB."""
        return max(self.workers.values(), default=0.0), max(self.private.values(), default=0.0)

    def growth(self) -> tuple[float, float]:
        """The largest worker's private MiB a quarter into its working life and at its end (growth: a rise)."""
        if not self.series:
            return 0.0, 0.0
        s = self.series[max(self.series, key=lambda p: self.private.get(p, 0.0))]
        return s[len(s) // 4], s[-1]


def _kind(cmdline: list[str], pid: int, main_pid: int) -> str:
    text = " ".join(cmdline)
    if pid == main_pid:
        return "main"
    if cmdline and cmdline[0].startswith("ray::") and cmdline[0] not in RAY_AGENTS:
        return "worker"  # a Ray worker ("ray::IDLE", "ray::render_features", ...)
    if "multiprocessing" in text and "spawn_main" in text and "resource_tracker" not in text:
        return "worker"  # a process-pool worker
    return "service"


def _sample(pid: int, peaks: Peaks, stop: threading.Event) -> None:
    import psutil  # comes with the ray extra; only this benchmark reads other processes' memory

    try:
        root = psutil.Process(pid)
    except psutil.NoSuchProcess:
        return
    while not stop.is_set():
        try:
            procs = [root, *root.children(recursive=True)]
        except psutil.NoSuchProcess:
            return
        for p in procs:
            try:
                cmd = p.cmdline()
                kind = _kind(cmd, p.pid, pid)
                if kind == "service":
                    rss, uss = p.memory_info().rss / 2**20, 0.0
                else:
                    full = p.memory_full_info()
                    rss, uss = full.rss / 2**20, full.uss / 2**20
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                continue
            if kind == "main":
                peaks.main, peaks.main_private = max(peaks.main, rss), max(peaks.main_private, uss)
            elif kind == "worker":
                peaks.workers[p.pid] = max(peaks.workers.get(p.pid, 0.0), rss)
                peaks.private[p.pid] = max(peaks.private.get(p.pid, 0.0), uss)
                if cmd[:1] != ["ray::IDLE"]:  # samples while it runs a task (or, in a pool, lives)
                    peaks.series.setdefault(p.pid, []).append(uss)
            elif p.pid not in peaks.workers:  # a worker's start-up looks like a service's
                peaks.services[p.pid] = max(peaks.services.get(p.pid, 0.0), rss)
        stop.wait(0.1)


def train(backend: str, workers: int, vptree_only: bool = True) -> tuple[dict[str, Any], float, Peaks]:
    """One ``nvp train`` from scratch: its JSON summary, its wall time (s) and the processes' peak RSS."""
    args = [sys.executable, "-m", "launch_scripts.cli", "train", "--no-eval", "--json"]
    args += ["--backend", backend, "--workers", str(workers)] + (["--vptree-only"] if vptree_only else [])
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NVP_CACHE_DIR": cache}
        t0 = time.perf_counter()
        proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        peaks, stop = Peaks(), threading.Event()
        sampler = threading.Thread(target=_sample, args=(proc.pid, peaks, stop), daemon=True)
        sampler.start()
        out, err = proc.communicate()
        wall = time.perf_counter() - t0
        stop.set()
        sampler.join()
    for pid in peaks.workers:
        peaks.services.pop(pid, None)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args[2:])} failed ({proc.returncode}): {err.strip()[-500:]}")
    summary: dict[str, Any] = json.loads(out)
    return summary, wall, peaks


TEMPLATE_MAP = """
import sys, time
from nvp.sweep import map_tasks
from perception.objects import ObjectDatabase
from perception.pipeline import PerceptionConfig
from perception.training import RenderSetup, render_features, single_threaded_open3d, template_tasks
db, cfg = ObjectDatabase.default(("handlebottle", "watercan")), PerceptionConfig()
tasks, _ = template_tasks(db, cfg.templates, cfg.seed)
setup = RenderSetup.of(db, cfg.camera, cfg.features)
t0 = time.perf_counter()
map_tasks(render_features, tasks, setup, int(sys.argv[2]), backend=sys.argv[1], initializer=single_threaded_open3d)
print(time.perf_counter() - t0)
"""


def template_map(backend: str, workers: int) -> float:
    """Wall time (s) of the template render tasks alone (``train_vptree``'s map), in a fresh process."""
    args = [sys.executable, "-c", TEMPLATE_MAP, backend, str(workers)]
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"template map ({backend}, {workers}) failed: {done.stderr.strip()[-500:]}")
    return float(done.stdout.split()[-1])


def run() -> str:
    load0 = os.getloadavg()[0]
    rows = []
    for backend, workers in CONFIGS:
        tree_s, walls, maps, runs = [], [], [], []
        for _ in range(REPEATS):
            summary, wall, peaks = train(backend, workers)
            tree_s.append(summary["vptree_s"])
            walls.append(wall)
            runs.append(peaks)
            maps.append(template_map(backend, workers))
        rows.append((backend, workers, Timing.of(tree_s), Timing.of(walls), Timing.of(maps), runs))
    full = []
    for backend, workers in FULL_TRAINING:
        summary, _wall, peaks = train(backend, workers, vptree_only=False)
        full.append((backend, workers, summary, peaks))
    load1 = os.getloadavg()[0]

    one_ray = next((t.median, m.median) for b, w, t, _, m, _ in rows if (b, w) == ("ray", 1))
    lines = [
        "## Training on Ray (issue 11)",
        "",
        "`nvp train --vptree-only --no-eval --backend B --workers N` of the default database (12 models, "
        "G = 48, 3 noise copies: 216 template render tasks of 8 views), from scratch in a fresh cache, "
        f"{REPEATS} runs each. *VP-Tree* is the time `nvp train` reports for the tree (the render tasks, "
        "Ray's start-up included, then k-means in the main process, which no backend spreads); *command* is "
        "the whole command's wall time (imports, Ray's shut-down); *template tasks alone* times just the "
        "map of the 216 render tasks (`map_tasks` as `train_vptree` calls it, Ray's start-up included) in a "
        "fresh process. Memory, sampled ten times a second (short "
        "spikes can be missed), the largest over the runs: RSS, and in brackets the private memory (USS; "
        "RSS also counts shared pages, e.g. Ray's object store mapped into its workers). With one process "
        "worker the tasks run in the main process.",
        "",
        "| backend | workers | VP-Tree (median, p95) | template tasks alone (median, p95) | command (median) "
        "| a worker's peak | a worker's private memory ¼ into its work → at its end | main process's peak "
        "| Ray's services (sum) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for backend, workers, t, t_wall, t_map, runs in rows:
        scaled = backend == "ray" and workers > 1
        speed = f" (×{one_ray[0] / t.median:.2f} of 1 worker)" if scaled else ""
        map_speed = f" (×{one_ray[1] / t_map.median:.2f})" if scaled else ""
        rss, uss = max(p.worker()[0] for p in runs), max(p.worker()[1] for p in runs)
        quarter, end = runs[-1].growth()
        worker = f"{rss:.0f} ({uss:.0f}) MiB" if rss else "–"
        change = f"{quarter:.0f} → {end:.0f} MiB" if rss else "–"
        main = f"{max(p.main for p in runs):.0f} ({max(p.main_private for p in runs):.0f}) MiB"
        services = max(sum(p.services.values()) for p in runs)
        lines.append(
            f"| {backend} | {workers} | {t.median:.1f} s ({t.p95:.1f} s){speed} | "
            f"{t_map.median:.1f} s ({t_map.p95:.1f} s){map_speed} | {t_wall.median:.1f} s | "
            f"{worker} | {change} | {main} | {services:.0f} MiB |"
        )
    if full:
        lines += [
            "",
            "Full training (templates, then the h° tasks), one run each:",
            "",
            "| backend | workers | VP-Tree | h° | a worker's peak | main process's peak |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for backend, workers, summary, peaks in full:
            rss, uss = peaks.worker()
            lines.append(
                f"| {backend} | {workers} | {summary['vptree_s']:.1f} s | {summary['observation_model_s']:.1f} s | "
                f"{rss:.0f} ({uss:.0f}) MiB | {peaks.main:.0f} ({peaks.main_private:.0f}) MiB |"
            )
    if not full:
        lines += ["", "The h° phase is not run here; its workers' memory is in docs/perception.md (Training at scale)."]
    lines += [
        "",
        f"The 1-minute load average was {load0:.1f} before and {load1:.1f} after ({os.cpu_count()} cores, "
        "shared with other work: wall times are longer than on an idle machine).",
        "",
        "On a cluster (every node with the project installed in the same environment):",
        "",
        "```",
        "ray start --head --port=6379                       # on the head node",
        "ray start --address=HEAD:6379                      # on every other node",
        "nvp train --backend ray --ray-address HEAD:6379    # on the head node (or --ray-address auto)",
        "```",
        "",
        "With `--ray-address` Ray places one task per CPU of the cluster (`--workers` sizes only a local "
        "instance). Results come back to the machine running `nvp train`, which keeps them in its cache.",
    ]
    return "\n".join(lines) + "\n"

"""Training on Ray: `nvp train`'s VP-Tree build at 1 and 2 Ray workers, and a worker's peak memory.

``python -m bench ray``. Runs ``nvp train --vptree-only --no-eval --json`` of the default
database from scratch (a fresh temporary cache each time, the user's cache untouched) with the
Ray backend at 1 and 2 workers (a local Ray instance with that many CPUs) and, for reference,
the process backend at 2 workers; ``REPEATS`` runs each, medians. The VP-Tree time is the one
``nvp train`` reports (rendering the template tasks, Ray's start-up included, then k-means in
the main process). While each run goes, a sampler reads the resident memory (RSS) of every
process the command starts, ten times a second, and keeps each one's peak: the main process,
the training workers (pool processes or Ray workers) and Ray's own services. One full
training (templates and h°) per backend at 2 workers gives the workers' peak over both phases.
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
FULL_TRAINING = (("process", 2), ("ray", 2))
RAY_AGENTS = ("ray::DashboardAgent", "ray::RuntimeEnvAgent")  # Ray's per-node services, not task workers


@dataclass
class Peaks:
    """Peak RSS (MiB) per process started by one command, by kind."""

    main: float = 0.0
    workers: dict[int, float] = field(default_factory=dict)
    services: dict[int, float] = field(default_factory=dict)
    series: dict[int, list[float]] = field(default_factory=dict)  # each worker's RSS, sample by sample

    def growth(self) -> tuple[float, float]:
        """The largest worker's RSS (MiB) a quarter into its working life and at its end (growth: a rise)."""
        if not self.series:
            return 0.0, 0.0
        s = self.series[max(self.series, key=lambda p: self.workers.get(p, 0.0))]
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
                rss = p.memory_info().rss / 2**20
                cmd = p.cmdline()
                kind = _kind(cmd, p.pid, pid)
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                continue
            if kind == "main":
                peaks.main = max(peaks.main, rss)
            elif kind == "worker":
                peaks.workers[p.pid] = max(peaks.workers.get(p.pid, 0.0), rss)
                if cmd[:1] != ["ray::IDLE"]:  # samples while it runs a task (or, in a pool, lives)
                    peaks.series.setdefault(p.pid, []).append(rss)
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


def _mib(values: dict[int, float]) -> str:
    return f"{max(values.values()):.0f} MiB" if values else "–"


def run() -> str:
    load0 = os.getloadavg()[0]
    rows: list[tuple[str, int, Timing, Timing, float, float, float, tuple[float, float]]] = []
    for backend, workers in CONFIGS:
        tree_s, walls, main, worker, services = [], [], [], [], []
        growth = (0.0, 0.0)
        for _ in range(REPEATS):
            summary, wall, peaks = train(backend, workers)
            tree_s.append(summary["vptree_s"])
            walls.append(wall)
            main.append(peaks.main)
            worker.append(max(peaks.workers.values(), default=0.0))
            services.append(sum(peaks.services.values()))
            growth = peaks.growth()
        stats = (Timing.of(tree_s), Timing.of(walls), max(main), max(worker), max(services), growth)
        rows.append((backend, workers, *stats))
    full = []
    for backend, workers in FULL_TRAINING:
        summary, _wall, peaks = train(backend, workers, vptree_only=False)
        full.append((backend, workers, summary, peaks))
    load1 = os.getloadavg()[0]

    one_ray_worker = next(r[2].median for r in rows if r[:2] == ("ray", 1))
    lines = [
        "## Training on Ray (issue 11)",
        "",
        "`nvp train --vptree-only --no-eval --backend B --workers N` of the default database (12 models, "
        "G = 48, 3 noise copies: 216 template render tasks of 8 views), from scratch in a fresh cache, "
        f"{REPEATS} runs each. *VP-Tree* is the time `nvp train` reports for the tree (the render tasks, "
        "Ray's start-up included, then k-means in the main process, which no backend spreads); *command* is "
        "the whole command's wall time (imports, Ray's shut-down). Peak RSS: sampled ten times a second "
        "(short spikes can be missed), the largest over the runs.",
        "",
        "| backend | workers | VP-Tree (median, p95) | command (median) | peak RSS, a worker "
        "| a worker ¼ into its life → at its end | main process | Ray's services (sum) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for backend, workers, t, t_wall, main_mb, worker_mb, services_mb, (quarter, end) in rows:
        speed = f" (×{one_ray_worker / t.median:.2f} of 1 worker)" if backend == "ray" and workers > 1 else ""
        lines.append(
            f"| {backend} | {workers} | {t.median:.1f} s ({t.p95:.1f} s){speed} | {t_wall.median:.1f} s | "
            f"{worker_mb:.0f} MiB | {quarter:.0f} → {end:.0f} MiB | {main_mb:.0f} MiB | {services_mb:.0f} MiB |"
        )
    lines += [
        "",
        "Full training (templates, then the h° tasks), one run each:",
        "",
        "| backend | workers | VP-Tree | h° | peak RSS, a worker | main process |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for backend, workers, summary, peaks in full:
        lines.append(
            f"| {backend} | {workers} | {summary['vptree_s']:.1f} s | {summary['observation_model_s']:.1f} s | "
            f"{_mib(peaks.workers)} | {peaks.main:.0f} MiB |"
        )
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

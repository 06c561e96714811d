"""Helpers for benchmarks: timing statistics and the machine description."""

from __future__ import annotations

import os
import platform
import resource
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Timing:
    """Statistics of repeated measurements, in seconds."""

    median: float
    p95: float
    n: int

    @staticmethod
    def of(samples: list[float] | np.ndarray) -> Timing:
        """Median, p95 and count of ``samples`` (s)."""
        a = np.asarray(samples, dtype=float)
        return Timing(float(np.median(a)), float(np.percentile(a, 95)), int(a.size))

    def ms(self) -> str:
        return f"{1e3 * self.median:.2f} ms (p95 {1e3 * self.p95:.2f} ms, n={self.n})"

    def s(self) -> str:
        return f"{self.median:.2f} s (p95 {self.p95:.2f} s, n={self.n})"


def time_calls(fn: Callable[[], object], repeats: int, warmup: int = 1) -> Timing:
    """Median and p95 wall time of ``fn()`` over ``repeats`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    samples: list[float] = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return Timing.of(samples)


def verdict(ok: bool) -> str:
    """A target's verdict as the benchmark sections write it."""
    return "met" if ok else "**not met**"


def peak_rss_mb(children: bool = False) -> float:
    """Peak resident memory of this process (or of its finished children), MiB."""
    who = resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF
    return resource.getrusage(who).ru_maxrss / 1024.0


def usable_cores() -> int:
    """The cores this process may run on (what ``workers=0`` resolves to in training)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def machine_description() -> str:
    """CPU model, core count, RAM, OS, Python and the git commit, read from this machine."""
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        mem_gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        mem_gb = float("nan")
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        commit = "?"
    return (
        f"{cpu}, {os.cpu_count()} cores, {mem_gb:.0f} GiB RAM, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}, commit {commit or '?'}"
    )

"""Shared helpers of the ROS 2 tests: fresh domain ids, isolated rclpy contexts, child processes
that are always cleaned up, and plain stand-ins for messages."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

_COUNTER = itertools.count()


def fresh_domain_id() -> int:
    """A ROS_DOMAIN_ID in 20..99 not used before by this test process."""
    return 20 + (os.getpid() * 13 + next(_COUNTER) * 7) % 80


def ros_env(domain_id: int) -> dict[str, str]:
    """The environment of a child process: localhost-only discovery on ``domain_id``."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def start(args: list[str], env: dict[str, str], log_path) -> subprocess.Popen:
    """Starts ``python args...`` in its own process group, output to ``log_path``."""
    log = open(log_path, "w")
    return subprocess.Popen(
        [sys.executable, *args], env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )


def probe_planner_args(result: Path, linger_s: float, *extra: str) -> list[str]:
    """The arguments of a planner process running the probe episode, writing its result to
    ``result`` and lingering ``linger_s`` s after it (flushing its reports)."""
    return [
        "-m",
        "launch_scripts.ros_planner",
        "--runner",
        "probe",
        "--result-json",
        str(result),
        "-p",
        f"shutdown_linger_s:={linger_s}",
        *extra,
    ]


def stop(proc: subprocess.Popen, grace: float = 5.0) -> None:
    """SIGINT to the process group, then SIGKILL after ``grace`` seconds."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass
    else:  # the leader is gone; make sure nothing of its group survives
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def read_json(path: Path) -> Any:
    """The JSON document at ``path``, or None while it is missing or half-written."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def wait_until(predicate, timeout: float, period: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())


class RosContext:
    """An rclpy context of its own (fresh domain, localhost-only, no signal handlers)."""

    def __init__(self, domain_id: int | None = None):
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.domain_id = fresh_domain_id() if domain_id is None else domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.nodes = []

    def node(self, name: str):
        from rclpy.node import Node

        n = Node(name, context=self.context)
        self.nodes.append(n)
        return n

    def close(self) -> None:
        import rclpy

        for n in self.nodes:
            n.destroy_node()
        rclpy.shutdown(context=self.context)


# -- plain message stand-ins (the pure checks read attributes only) ---------------------------
def field(name: str, offset: int, datatype: int = 7, count: int = 1) -> SimpleNamespace:
    return SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count)


def cloud(
    points: np.ndarray,
    extra: int = 0,
    pad: int = 0,
    big_endian: bool = False,
    frame: str = "world",
    dense: bool = True,
    height: int = 1,
    dtype: str = "f4",
) -> SimpleNamespace:
    """A PointCloud2 stand-in: x, y, z (float32 or float64), then ``extra`` bytes per point and
    ``pad`` bytes per row."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    size = 4 if dtype == "f4" else 8
    step = 3 * size + extra
    width = len(p) // height
    endian = ">" if big_endian else "<"
    rec = np.zeros(
        len(p),
        dtype=np.dtype(
            {
                "names": ["x", "y", "z"],
                "formats": [endian + dtype] * 3,
                "offsets": [0, size, 2 * size],
                "itemsize": step,
            }
        ),
    )
    for k, n in enumerate("xyz"):
        rec[n] = p[:, k]
    rows = rec.tobytes()
    row = width * step + pad
    data = b"".join(rows[r * width * step : (r + 1) * width * step] + b"\x00" * pad for r in range(height))
    return SimpleNamespace(
        header=SimpleNamespace(frame_id=frame, stamp=SimpleNamespace(sec=1, nanosec=0)),
        height=height,
        width=width,
        fields=[field(n, k * size, 7 if dtype == "f4" else 8) for k, n in enumerate("xyz")],
        is_bigendian=big_endian,
        point_step=step,
        row_step=row,
        data=data,
        is_dense=dense,
    )

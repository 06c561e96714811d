"""ROS 2 soak run: consecutive Algorithm-1 episodes against the simulated arm, some with random faults.

One planner (a :class:`robot.ros.planner_node.PlannerNode` in this process, so its memory is this
process's) runs ``planning.episode.run.ros_runner`` episode after episode (``--quick`` models,
the default one-object scene). Every episode gets a fresh simulated-arm process at the ready
pose; with probability ``NVP_SOAK_FAULT_RATE`` (default 0.5) it injects three fault classes drawn
from :data:`POOL` (seeded by the episode number). A third process (``tests/ros_traffic.py``)
records every command with the joint state it went out from; afterwards each is re-checked by
the safety layer (``check_trajectory`` from a valid state at most 0.75 s old): "unsafe commands
published" counts the failures (goal: 0).

``NVP_SOAK_EPISODES`` (default 200, the issue's figure; the section says how long an episode
took) sets the length. Reported: episodes finished / stopped (by status) / crashed, faults injected by class
(the sims' counts), median episode time with and without faults, planner RSS after the first
episode and at the end.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from robot.ros.safety import SafetyConfig, check_trajectory
from robot.trajectory import Trajectory

ROOT = Path(__file__).resolve().parent.parent
DOMAIN_ID = 93
POOL = (
    "drop_cloud:0.2",
    "drop_pose:0.2",
    "dup_cloud:0.3",
    "reorder:0.2",
    "delay_cloud:0.05-0.4",
    "nan_cloud:0.1",
    "empty_cloud:0.1",
    "frame_cloud:0.1",
    "big_cloud:0.1",
    "fields_cloud:0.1",
    "nan_joint:0.05",
    "missing_joint:0.05",
    "limit_joint:0.05",
    "stall_joint_states:1.5@0.2",
    "arm_stop:0.5@0.15",
    "arm_ignore:0.1",
    "arm_offset:0.1@0.15",
    "arm_gone:2.0@0.05",
    "clock_drift:0.3",
    "clock_rate:0.02",
)
PLANNER_PARAMS = {"execute_margin": 1.5, "capture_timeout": 3.0, "max_cloud_points": 200_000}


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _start(args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("w") as f:
        return subprocess.Popen(
            [sys.executable, *args], env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True
        )


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass


def _unsafe(traffic: Path) -> tuple[int, int, list[str]]:
    """(commands, unsafe commands, reasons) of the recorded traffic."""
    safety = SafetyConfig()
    n, bad, why = 0, 0, []
    for line in traffic.read_text().splitlines() if traffic.exists() else []:
        r = json.loads(line)
        if r["kind"] != "trajectory":
            continue
        n += 1
        if "error" in r or r["state"] is None or r["state_age"] > 0.75:
            bad += 1
            why.append(r.get("error") or f"state {r['state'] is not None}, age {r['state_age']}")
            continue
        tr = Trajectory(np.array(r["times"]), np.array(r["positions"]), np.array(r["velocities"]))
        v = check_trajectory(tr, r["names"], np.array(r["state"]), safety)
        if not v:
            bad += 1
            why.append(v.reason)
    return n, bad, why


def soak(episodes: int, fault_rate: float, work: Path) -> dict[str, Any]:
    """Runs the soak; returns its figures."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    # the ros extra and the episode stack: only when the soak runs
    import rclpy
    from rclpy.parameter import Parameter

    from planning.episode.run import ros_runner
    from robot.profile import load_profile
    from robot.ros.planner_node import PlannerNode

    traffic = work / "traffic.jsonl"
    recorder = _start([str(ROOT / "tests" / "ros_traffic.py"), str(traffic)], env, work / "recorder.log")
    rclpy.init()
    planner = PlannerNode(parameter_overrides=[Parameter(k, value=v) for k, v in PLANNER_PARAMS.items()])
    ready = ",".join(map(str, load_profile("pr2").ready_q))
    rng = np.random.default_rng(0)
    outcomes: Counter[str] = Counter()
    injected: Counter[str] = Counter()
    times: dict[bool, list[float]] = {True: [], False: []}
    rss: list[float] = []
    survived = 0
    try:
        deadline = time.monotonic() + 60
        while not Path(str(traffic) + ".planner").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        for k in range(episodes):
            if not rclpy.ok():  # SIGINT/SIGTERM shut the context down: stop the soak
                break
            # The previous arm's last state must age out (max_state_age) before the next arm comes
            # up, or the planner would take it for the new arm's.
            time.sleep(1.0)
            faulty = bool(rng.random() < fault_rate)
            spec = ",".join(sorted(rng.choice(POOL, 3, replace=False))) if faulty else ""
            status = work / f"sim{k}.json"
            sim = _start(
                [
                    "-m",
                    "launch_scripts.ros_sim_arm",
                    f"--initial-q={ready}",
                    "--status-file",
                    str(status),
                    f"--faults={spec}",
                    f"--fault-seed={k}",
                    "-p",
                    "fault_big_cloud_points:=200001",
                ],
                env,
                work / f"sim{k}.log",
            )
            crashed = False
            started = time.time()
            try:
                planner.arm.resume()
                # The recorder too must hear the new arm before the planner commands it.
                seen = Path(str(traffic) + ".state")
                limit = time.monotonic() + 60
                while time.monotonic() < limit and not (seen.exists() and float(seen.read_text() or 0) > started):
                    time.sleep(0.1)
                if not planner.arm.wait_for_arm(60.0):
                    outcomes["no_arm"] += 1
                    continue
                t0 = time.perf_counter()
                try:
                    res = ros_runner(planner.arm, planner.reporter, quick=True)
                    decided = any(d.get("decision") is not None for d in res.get("decisions", []))
                    outcomes[f"{res['status']}{' with a decision' if decided else ''}"] += 1
                except Exception as exc:  # a crash is a finding, reported, not the end of the soak
                    outcomes["crashed"] += 1
                    crashed = True
                    (work / f"crash{k}.txt").write_text(repr(exc))
                times[faulty].append(time.perf_counter() - t0)
                rss.append(_rss_mb())
            finally:
                _stop(sim)
            counts = (json.loads(status.read_text()) if status.exists() else {}).get("faults", {})
            injected.update(counts)
            survived += 0 if crashed else sum(counts.values())
            print(f"soak: episode {k + 1}/{episodes} faults [{spec}] -> {dict(outcomes)}", file=sys.stderr, flush=True)
    finally:
        planner.close()
        rclpy.try_shutdown()
        time.sleep(1.0)
        _stop(recorder)
    commands, unsafe, why = _unsafe(traffic)
    return {
        "episodes": episodes,
        "outcomes": dict(outcomes),
        "injected": dict(injected),
        "times": times,
        "rss": rss,
        "survived": survived,
        "commands": commands,
        "unsafe": unsafe,
        "unsafe_reasons": why[:5],
    }


def run() -> str:
    episodes = int(os.environ.get("NVP_SOAK_EPISODES", "200"))
    fault_rate = float(os.environ.get("NVP_SOAK_FAULT_RATE", "0.5"))
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="nvp-soak-") as tmp:
        r = soak(episodes, fault_rate, Path(tmp))
    r["wall_s"] = time.monotonic() - t0
    med = {k: (f"{np.median(v):.1f} s (n = {len(v)})" if v else "–") for k, v in r["times"].items()}
    rss = r["rss"]
    lines = [
        "## ROS 2 soak (`python -m bench ros_soak`)",
        "",
        f"`NVP_SOAK_EPISODES={episodes} NVP_SOAK_FAULT_RATE={fault_rate:g} python -m bench ros_soak`: "
        f"{episodes} consecutive `--quick` episodes (default scene, PR2) by one planner in the bench process, "
        "a fresh simulated-arm process per episode; with probability "
        f"{fault_rate:g} an episode's sim injects three fault classes drawn from bench/bench_ros_soak.py's POOL. "
        f"Planner parameters: {', '.join(f'{k} {v}' for k, v in PLANNER_PARAMS.items())}."
        + f" Wall time {r['wall_s'] / 60:.1f} min, {r['wall_s'] / episodes:.0f} s per episode (sim start included)"
        + (
            f"; a short run: the issue's 200 episodes would take about {200 * r['wall_s'] / episodes / 3600:.1f} h."
            if episodes < 200
            else "."
        ),
        "",
        "| Figure | Value |",
        "|---|---|",
        f"| episodes by outcome | {', '.join(f'{k}: {v}' for k, v in sorted(r['outcomes'].items()))} |",
        f"| faults injected, by class | {', '.join(f'{k} {v}' for k, v in sorted(r['injected'].items())) or 'none'} |",
        f"| faults injected / survived (in episodes that ended with a status, not a crash) | "
        f"{sum(r['injected'].values())} / {r['survived']} |",
        f"| commands published / unsafe (re-checked from the recording; goal 0) | {r['commands']} / {r['unsafe']} "
        f"({'met' if r['unsafe'] == 0 else 'not met: ' + '; '.join(r['unsafe_reasons'])}) |",
        f"| median episode time without / with faults | {med[False]} / {med[True]} |",
        "| planner RSS after the first / the last episode | "
        + (f"{rss[0]:.0f} MB / {rss[-1]:.0f} MB (+{rss[-1] - rss[0]:.0f} MB)" if rss else "–")
        + " |",
    ]
    return "\n".join(lines) + "\n"

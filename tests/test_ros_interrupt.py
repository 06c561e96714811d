"""Ctrl-C (SIGINT) stops every ROS 2 process quietly with exit status 130, SIGTERM with 143: no
traceback (the planner used to print rclpy's RCLError from flushing its reports after the context
was shut down), and the demo leaves no child behind. The signal arrives at several points: while
waiting for discovery, at rest, while the planner loads its models, mid-trajectory, during the
report flush after a finished episode (whose result is still written)."""

import json
import os
import signal
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from helpers_ros import fresh_domain_id, probe_planner_args, ros_env, start, stop, wait_until  # noqa: E402

pytestmark = pytest.mark.ros


def _interrupt_when(proc: subprocess.Popen, log: Path, line: str, timeout: float = 60.0) -> str:
    """Sends SIGINT to ``proc`` once ``line`` appears in its log; returns the whole log."""
    try:
        assert wait_until(lambda: line in log.read_text(), timeout), f"never printed {line!r}:\n{log.read_text()}"
        assert proc.poll() is None, f"exited early ({proc.returncode}):\n{log.read_text()}"
        os.kill(proc.pid, signal.SIGINT)  # the process only, as a terminal's Ctrl-C would
        proc.wait(timeout=20)
    finally:
        stop(proc)
    return log.read_text()


def _assert_quiet(text: str) -> None:
    assert "Traceback" not in text and "RCLError" not in text, text


def test_planner_exits_130_without_a_traceback(tmp_path):
    # No arm on this domain: the planner waits for joint states, where Ctrl-C used to end in RCLError.
    log = tmp_path / "planner.log"
    proc = start(["-m", "launch_scripts.ros_planner", "--runner", "probe"], ros_env(fresh_domain_id()), log)
    text = _interrupt_when(proc, log, "waiting for joint states")
    assert proc.returncode == 130, text
    _assert_quiet(text)
    assert "ros_planner: interrupted" in text


def test_sim_exits_130_without_a_traceback(tmp_path):
    log = tmp_path / "sim.log"
    proc = start(["-m", "launch_scripts.ros_sim_arm"], ros_env(fresh_domain_id()), log)
    text = _interrupt_when(proc, log, "start-up capture published")
    assert proc.returncode == 130, text
    _assert_quiet(text)


def test_demo_exits_130_and_stops_both_processes(tmp_path):
    log = tmp_path / "demo.log"
    domain = fresh_domain_id()
    proc = start(
        ["-m", "launch_scripts.ros_demo", "--runner", "probe", "--domain-id", str(domain)], ros_env(domain), log
    )
    text = _interrupt_when(proc, log, "waiting for joint states")
    assert proc.returncode == 130, text
    _assert_quiet(text)
    assert "ros2 demo: interrupted" in text
    children = [
        d.name
        for d in Path("/proc").iterdir()
        if d.name.isdigit() and f"--domain-id\x00{domain}".encode() in _cmdline(d)
    ]
    assert children == [], f"processes left behind: {children}"


def _cmdline(d: Path) -> bytes:
    try:
        return (d / "cmdline").read_bytes()
    except OSError:
        return b""


def _terminate_when(proc: subprocess.Popen, log: Path, line: str, timeout: float = 90.0) -> str:
    """Sends SIGTERM to ``proc`` once ``line`` appears in its log; returns the whole log."""
    try:
        assert wait_until(lambda: line in log.read_text(), timeout), f"never printed {line!r}:\n{log.read_text()}"
        assert proc.poll() is None, f"exited early ({proc.returncode}):\n{log.read_text()}"
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
    finally:
        stop(proc)
    return log.read_text()


def test_sigterm_stops_the_sim_and_the_waiting_planner_with_143(tmp_path):
    for name, args, line in (
        ("sim", ["-m", "launch_scripts.ros_sim_arm"], "start-up capture published"),
        ("planner", ["-m", "launch_scripts.ros_planner", "--runner", "probe"], "waiting for joint states"),
    ):
        log = tmp_path / f"{name}.log"
        proc = start(args, ros_env(fresh_domain_id()), log)
        text = _terminate_when(proc, log, line)
        assert proc.returncode == 143, (name, text)
        _assert_quiet(text)


@pytest.mark.slow
def test_sigterm_to_the_planner_while_it_loads_its_models_and_to_the_demo_mid_trajectory(tmp_path):
    # The planner process, its arm up: SIGTERM once connected, while it loads (or solves) its models.
    domain = fresh_domain_id()
    env = ros_env(domain)
    sim = start(["-m", "launch_scripts.ros_sim_arm"], env, tmp_path / "sim.log")
    try:
        log = tmp_path / "planner.log"
        planner = start(["-m", "launch_scripts.ros_planner", "--runner", "episode", "--quick"], env, log)
        text = _terminate_when(planner, log, "runner 'episode'")
        assert planner.returncode == 143, text
        _assert_quiet(text)
    finally:
        stop(sim)
    # The demo, while the arm executes one of the episode's trajectories.
    domain = fresh_domain_id()
    log = tmp_path / "demo.log"
    demo = start(
        ["-m", "launch_scripts.ros_demo", "--runner", "episode", "--quick", "--domain-id", str(domain)],
        ros_env(domain),
        log,
    )
    text = _terminate_when(demo, log, "executing a trajectory", timeout=180.0)
    assert demo.returncode == 143, text
    _assert_quiet(text)
    assert "ros2 demo: interrupted" in text
    children = [
        d.name
        for d in Path("/proc").iterdir()
        if d.name.isdigit() and f"--domain-id\x00{domain}".encode() in _cmdline(d)
    ]
    assert children == [], f"processes left behind: {children}"


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_report_flush_keeps_the_finished_result(tmp_path, signum):
    # The probe episode finishes; the planner then lingers 30 s flushing its reports, and the
    # signal comes in the middle: exit 130/143, quiet, and the result is written whole.
    domain = fresh_domain_id()
    env = ros_env(domain)
    sim = start(["-m", "launch_scripts.ros_sim_arm"], env, tmp_path / "sim.log")
    try:
        log, result = tmp_path / "planner.log", tmp_path / "result.json"
        planner = start(probe_planner_args(result, 30.0), env, log)
        try:
            assert wait_until(lambda: "flushing the reports" in log.read_text(), 90.0), log.read_text()
            assert planner.poll() is None, log.read_text()
            os.kill(planner.pid, signum)
            planner.wait(timeout=20)  # well before the 30 s linger would have ended
        finally:
            stop(planner)
        text = log.read_text()
        assert planner.returncode == 128 + signum, text
        _assert_quiet(text)
        assert "ros_planner: interrupted" in text
        data = json.loads(result.read_text())
        assert data["executed"] and data["decision"] == "probe", data
    finally:
        stop(sim)

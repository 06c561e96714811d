"""ROS 2 interface latencies over Fast DDS on loopback (two processes, localhost-only discovery).

* Command → joint-state echo: this process publishes a one-point JointTrajectory (±0.01 rad on
  the wrist flex, time_from_start 0) to the simulated-arm node running in a child process and
  times until a /joint_states message with the commanded position arrives. The node runs its
  50 Hz loop, so up to one 20 ms period of waiting is part of the figure.
* PointCloud2 publish → receive: a child process publishes full 160 × 120 clouds (19 200 points,
  x/y/z float32, the default camera resolution; also 640 × 480 for reference) stamped at publish
  time; this process subtracts the stamp from its receive time (same host clock) and converts
  the message to numpy (included). Conversion costs are also timed in-process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from bench.common import Timing, time_calls

DOMAIN_ID = 91
TARGET_ECHO_MS = 30.0  # one 50 Hz control period plus transport
TARGET_CLOUD_MS = 20.0  # well inside a 30 Hz camera's 33 ms frame period

PUBLISHER = r"""
import sys, time, numpy as np, rclpy
from robot.ros.conversions import points_to_cloud_msg
from sensor_msgs.msg import PointCloud2
width, height, count = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
rclpy.init()
node = rclpy.create_node("bench_cloud_publisher")
pub = node.create_publisher(PointCloud2, "/bench/points", 5)
pts = np.random.default_rng(0).uniform(-1, 1, size=(width * height, 3))
while pub.get_subscription_count() == 0:
    time.sleep(0.05)
time.sleep(0.5)
for _ in range(count):
    msg = points_to_cloud_msg(pts, "world", node.get_clock().now().to_msg())
    msg.header.stamp = node.get_clock().now().to_msg()
    pub.publish(msg)
    time.sleep(0.1)
time.sleep(0.5)
node.destroy_node()
rclpy.shutdown()
"""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _echo_latency(ctx, n: int) -> Timing:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from robot.profile import load_profile
    from robot.ros import conversions as cv
    from robot.ros import topics
    from robot.ros.ros_arm import BackgroundSpinner
    from robot.trajectory import Trajectory

    ARM_JOINTS = load_profile().joints  # the simulated arm is the default profile's (the PR2)

    node = Node("bench_commander", context=ctx)
    state = {"q": None, "target": None, "t": None}
    arrived = threading.Event()

    def on_state(msg):
        q, _ = cv.joint_state_arrays(msg, ARM_JOINTS)
        state["q"] = q
        if state["target"] is not None and np.max(np.abs(q - state["target"])) < 1e-9 and not arrived.is_set():
            state["t"] = time.perf_counter()
            arrived.set()

    node.create_subscription(JointState, topics.JOINT_STATES, on_state, 10)
    pub = node.create_publisher(JointTrajectory, topics.TRAJECTORY, 10)
    spinner = BackgroundSpinner(node)
    deadline = time.monotonic() + 120
    while (state["q"] is None or pub.get_subscription_count() == 0) and time.monotonic() < deadline:
        time.sleep(0.1)
    if state["q"] is None:
        raise RuntimeError("the simulated arm did not come up")
    samples = []
    base = state["q"].copy()
    for k in range(n + 2):
        target = base.copy()
        target[5] += 0.01 * (k % 2)
        state["target"] = target
        arrived.clear()
        msg = cv.trajectory_to_msg(Trajectory(np.zeros(1), target[None], np.zeros((1, len(target)))), ARM_JOINTS)
        t0 = time.perf_counter()
        pub.publish(msg)
        if not arrived.wait(5.0):
            raise RuntimeError("no joint-state echo within 5 s")
        if k >= 2:  # warm-up
            samples.append(state["t"] - t0)
        time.sleep(0.15 + 0.02 * np.random.default_rng(k).random())  # decorrelate from the 50 Hz loop
    spinner.stop()
    node.destroy_node()
    return Timing.of(samples)


def _cloud_latency(ctx, width: int, height: int, n: int) -> tuple[Timing, int]:
    from rclpy.node import Node
    from sensor_msgs.msg import PointCloud2

    from robot.ros.conversions import cloud_msg_to_points, stamp_to_nanoseconds
    from robot.ros.ros_arm import BackgroundSpinner

    node = Node("bench_cloud_receiver", context=ctx)
    samples, sizes = [], []

    def on_cloud(msg):
        pts = cloud_msg_to_points(msg)
        samples.append((time.time_ns() - stamp_to_nanoseconds(msg.header.stamp)) * 1e-9)
        sizes.append(len(pts))

    node.create_subscription(PointCloud2, "/bench/points", on_cloud, 5)
    spinner = BackgroundSpinner(node)
    proc = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, str(width), str(height), str(n + 3)], env=_env(), start_new_session=True
    )
    try:
        proc.wait(timeout=120)
    finally:
        _stop(proc)
    time.sleep(0.3)
    spinner.stop()
    node.destroy_node()
    if len(samples) < n:
        raise RuntimeError(f"received {len(samples)} of {n + 3} clouds")
    return Timing.of(samples[3:]), sizes[-1]


def run() -> str:
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from robot.ros import conversions as cv

    pts = np.random.default_rng(0).uniform(-1, 1, size=(19200, 3))
    to_msg = time_calls(lambda: cv.points_to_cloud_msg(pts, "world", 1.0), repeats=200)
    msg = cv.points_to_cloud_msg(pts, "world", 1.0)
    from_msg = time_calls(lambda: cv.cloud_msg_to_points(msg), repeats=200)

    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID, signal_handler_options=SignalHandlerOptions.NO)
    sim = subprocess.Popen(
        [sys.executable, "-m", "launch_scripts.ros_sim_arm", "-p", "idle_capture_period:=0.0"],
        env=_env(),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        echo = _echo_latency(ctx, 60)
    finally:
        _stop(sim)
    cloud, n_pts = _cloud_latency(ctx, 160, 120, 60)
    big, n_big = _cloud_latency(ctx, 640, 480, 30)
    rclpy.shutdown(context=ctx)

    def verdict(t: Timing, target: float) -> str:
        return "met" if 1e3 * t.median <= target else "**not met**"

    return "\n".join(
        [
            "## ROS 2 interface (bench_ros)",
            "",
            "Two processes on one host, Fast DDS (rmw_fastrtps_cpp), localhost-only discovery. "
            "Command → echo includes waiting for the simulated arm's next 50 Hz tick (0-20 ms).",
            "",
            "| measurement | median / p95 | target | |",
            "| --- | --- | --- | --- |",
            f"| command → joint-state echo (sim node) | {echo.ms()} | median ≤ {TARGET_ECHO_MS:.0f} ms | "
            f"{verdict(echo, TARGET_ECHO_MS)} |",
            f"| PointCloud2 publish → receive + to numpy, 160 × 120 ({n_pts} points) | {cloud.ms()} | "
            f"median ≤ {TARGET_CLOUD_MS:.0f} ms | {verdict(cloud, TARGET_CLOUD_MS)} |",
            f"| PointCloud2 publish → receive + to numpy, 640 × 480 ({n_big} points, reference) | {big.ms()} | – | |",
            f"| numpy → PointCloud2, 19 200 points (in-process) | {to_msg.ms()} | – | |",
            f"| PointCloud2 → numpy, 19 200 points (in-process) | {from_msg.ms()} | – | |",
            "",
            "Command: `.venv/bin/python -m bench ros`.",
        ]
    )

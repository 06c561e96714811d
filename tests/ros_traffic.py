"""Test helper process: records the planner's commands with the arm state they were sent from.

``python tests/ros_traffic.py OUT [TRAJECTORY_TOPIC]`` (domain and discovery from the
environment). It subscribes the trajectory topic (default the PR2's), ``/joint_states`` and the
planner's status topic, writes ``OUT.ready`` once subscribed, ``OUT.planner`` once it discovered
the planner's command publisher (start the arm after that: no command goes unrecorded) and
``OUT.state``, the wall time of a recent valid joint state, every half second; it appends one JSON
line to OUT per message: ``{"kind": "trajectory", names, times, positions, velocities, "state": the latest joint
state that passed the safety checks (in the trajectory's joint order) or null, "state_age": its
age at receipt, s}``, ``{"kind": "stop"}`` for an empty trajectory, ``{"kind": "status", "data":
...}`` for a planner status. A separate process, so that the test re-checks what went over the
wire, not what the planner believed it sent.
"""

import json
import sys
import time
from pathlib import Path

import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from robot.ros import conversions as cv
from robot.ros import topics
from robot.ros.planner_node import report_qos
from robot.ros.safety import SafetyConfig, check_joint_state


def main() -> int:
    out = Path(sys.argv[1])
    trajectory_topic = sys.argv[2] if len(sys.argv) > 2 else topics.TRAJECTORY
    safety = SafetyConfig()
    state: dict = {"q": None, "received": None}
    rclpy.init()
    node = Node("traffic_recorder")

    def write(rec: dict) -> None:
        with out.open("a") as f:
            f.write(json.dumps(rec) + "\n")

    seen = Path(str(out) + ".state")

    def on_state(msg: JointState) -> None:
        if check_joint_state(msg, safety):
            state["q"] = dict(zip(msg.name, msg.position))
            state["received"] = time.monotonic()
            if state["received"] - state.get("noted", -1.0) > 0.5:
                seen.write_text(f"{time.time()}\n")  # wall time of a recent valid state (for a new arm)
                state["noted"] = state["received"]

    def on_trajectory(msg: JointTrajectory) -> None:
        if not msg.points:
            write({"kind": "stop"})
            return
        names = list(msg.joint_names)
        q = state["q"]
        try:
            tr = cv.trajectory_from_msg(msg)
            body = {
                "times": tr.times.tolist(),
                "positions": tr.positions.tolist(),
                "velocities": tr.velocities.tolist(),
            }
        except Exception as exc:  # a malformed command is recorded as such (the test fails on it)
            body = {"error": repr(exc)}
        write(
            {
                "kind": "trajectory",
                "names": names,
                **body,
                "state": None if q is None or any(n not in q for n in names) else [q[n] for n in names],
                "state_age": None if state["received"] is None else time.monotonic() - state["received"],
            }
        )

    node.create_subscription(JointState, topics.JOINT_STATES, on_state, QoSProfile(depth=50))
    node.create_subscription(JointTrajectory, trajectory_topic, on_trajectory, QoSProfile(depth=10))
    node.create_subscription(
        String, topics.PLANNER_STATUS, lambda m: write({"kind": "status", "data": json.loads(m.data)}), report_qos()
    )
    Path(str(out) + ".ready").write_text("ready\n")
    matched = Path(str(out) + ".planner")

    def watch() -> None:  # the planner's command publisher discovered: the test may start the arm
        if not matched.exists() and node.count_publishers(trajectory_topic) > 0:
            matched.write_text("planner\n")

    node.create_timer(0.1, watch)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())

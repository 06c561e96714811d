"""Test helper process: records every std_msgs/String on a topic, one line per message.

``python tests/ros_recorder.py TOPIC OUT`` (domain and discovery from the environment). It
subscribes with the planner's latched QoS, writes ``OUT.ready`` once subscribed, and appends each
message's data to OUT until it is terminated. Run as its own process so that the rclpy state of
the pytest process (other tests' contexts) cannot get in the way of discovery.
"""

import sys
from pathlib import Path

import rclpy
import rclpy.executors
from rclpy.node import Node
from std_msgs.msg import String

from robot.ros.planner_node import report_qos


def main() -> int:
    topic, out = sys.argv[1], Path(sys.argv[2])
    rclpy.init()
    node = Node("topic_recorder")

    def record(msg: String) -> None:
        with out.open("a") as f:
            f.write(msg.data.replace("\n", " ") + "\n")

    node.create_subscription(String, topic, record, report_qos())
    Path(str(out) + ".ready").write_text("ready\n")
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Tests of robot.ros.planner_node: parameters reach the arm interface, the reporter publishes
JSON and Fig. 7-coloured markers."""

import json

import numpy as np
import pytest

pytest.importorskip("rclpy")

from helpers_ros import RosContext, wait_until  # noqa: E402

from nvp.errors import InputError  # noqa: E402

pytestmark = pytest.mark.ros


def test_markers_follow_fig7_colours_and_carry_the_decided_pose():
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import Marker

    from robot.ros.planner_node import markers_message

    pose = np.eye(4)
    pose[:3, 3] = [0.6, -0.3, 0.75]
    msg = markers_message(
        [
            {"centroid": [0.5, -0.3, 0.7], "state": "evaluating"},
            {"id": 7, "centroid": [0.6, -0.3, 0.75], "state": "interest", "pose": pose, "label": "mug"},
            {"centroid": [0.7, 0.0, 0.7], "state": "not_interest"},
        ],
        "world",
        Time(),
    )
    assert msg.markers[0].action == Marker.DELETEALL
    spheres = [m for m in msg.markers if m.type == Marker.SPHERE]
    assert [(m.color.r, m.color.g, m.color.b) for m in spheres] == [(1.0, 0.85, 0.0), (0.0, 0.8, 0.0), (0.9, 0.0, 0.0)]
    arrows = [m for m in msg.markers if m.type == Marker.ARROW and m.action == Marker.ADD]
    assert len(arrows) == 1 and arrows[0].id == 7 and arrows[0].pose.position.x == pytest.approx(0.6)
    assert any(m.type == Marker.TEXT_VIEW_FACING and m.text == "mug" for m in msg.markers)
    assert all(m.header.frame_id == "world" for m in msg.markers[1:])
    with pytest.raises(InputError):
        markers_message([{"centroid": [0, 0, 0], "state": "maybe"}], "world", Time())


def test_parameters_and_reporter_topics():
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from robot.ros.planner_node import PlannerNode

    ctx = RosContext()
    planner = None
    try:
        planner = PlannerNode(
            context=ctx.context,
            parameter_overrides=[
                Parameter("trajectory_topic", value="/arm_controller/joint_trajectory"),
                Parameter("decisions_topic", value="/test/decisions"),
                Parameter("max_state_age", value=2.0),
            ],
        )
        assert planner.arm.config.trajectory_topic == "/arm_controller/joint_trajectory"
        assert planner.arm.safety.max_state_age == 2.0
        got = []
        listener = ctx.node("listener")
        listener.create_subscription(String, "/test/decisions", lambda m: got.append(json.loads(m.data)), 10)
        from robot.ros.ros_arm import BackgroundSpinner

        spinner = BackgroundSpinner(listener)
        planner.reporter.decision({"object": 0, "decision": "interest", "yaw": np.float64(1.5)})
        assert wait_until(lambda: got, 10.0)  # latched: arrives even if discovery comes later
        spinner.stop()
        assert got[0] == {"object": 0, "decision": "interest", "yaw": 1.5}
        assert planner.reporter.decisions[0]["decision"] == "interest"
    finally:
        if planner is not None:
            planner.close()
        ctx.close()

"""The ROS 2 topic and frame names every process of the stack agrees on, in one place.

They are the defaults of the nodes' ``*_topic`` / ``*_frame`` parameters (the planner node,
:class:`robot.ros.ros_arm.RosArmConfig`, the simulated arm node), and what the tests, the
recorder and the benchmarks subscribe to. This module imports nothing of rclpy, so anything
can read the names cheaply.

The trajectory topic depends on the arm: a robot profile may name its controller's topic
(``[ros] trajectory_topic``, e.g. a ros2_control ``joint_trajectory_controller``'s);
:func:`trajectory_topic` gives it, or :data:`TRAJECTORY` (the PR2's right-arm controller).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # a type only: this module stays free of imports
    from robot.profile import RobotProfile

# The arm (a ros2_control joint_trajectory_controller's topics on a real robot).
JOINT_STATES = "/joint_states"
TRAJECTORY = "/r_arm_controller/joint_trajectory"

# The wrist depth camera: its cloud and the optical frame's world pose, stamped alike.
CLOUD = "/wrist_camera/depth/points"
CAMERA_POSE = "/wrist_camera/pose"

# The planner: stop requests in, reports out.
STOP = "/active_detection/stop"
DECISIONS = "/active_detection/decisions"
MARKERS = "/active_detection/markers"
PLANNER_STATUS = "/active_detection/status"

# The simulated arm's event counts.
SIM_STATUS = "/sim_arm/status"

# The frame the camera poses (and, by default, the clouds) are given in.
WORLD_FRAME = "world"


def trajectory_topic(profile: RobotProfile) -> str:
    """The trajectory topic of ``profile``: its ``[ros] trajectory_topic``, else :data:`TRAJECTORY`."""
    return profile.trajectory_topic or TRAJECTORY

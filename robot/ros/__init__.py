"""ROS 2 (Jazzy, rclpy) interface of the arm: the topic names, message conversions, safety
checks, the simulated PR2 node (a wrapper of :class:`robot.sim_arm.SimulatedArm`),
:class:`~robot.ros.ros_arm.RosArm` (an ``ArmInterface`` over the wire) and the planner node
shell. See ``docs/ros.md``.

``topics``, ``conversions`` and ``safety`` import no ROS package at module level (the latter two
work on anything shaped like the messages); the node modules need the ``ros`` extra
(``pip install -e '.[ros]'``).
"""

from __future__ import annotations

from nvp.errors import MissingDependencyError, NvpError

ROS_EXTRA_HINT = (
    "the ROS 2 Python packages are not installed: install the ros extra "
    "(pip install -e '.[ros]', or ./run.sh setup), which brings rclpy and the message packages "
    "(ros-jazzy-rclpy[fastrtps], ros-jazzy-sensor-msgs, ...)"
)


def require_ros() -> None:
    """Raises :class:`MissingDependencyError` (one clear line) if rclpy or a message package is missing."""
    try:  # here, not at the top: the ros extra is optional, and this is the check that it is there
        import geometry_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
        import std_msgs.msg  # noqa: F401
        import trajectory_msgs.msg  # noqa: F401
        import visualization_msgs.msg  # noqa: F401
    except (ImportError, OSError) as exc:  # OSError: a shared library of the wheels is missing
        raise MissingDependencyError(f"{ROS_EXTRA_HINT} ({exc})") from None


class ArmConnectionError(NvpError):
    """Expected data did not arrive on the wire in time (no joint states, no capture)."""

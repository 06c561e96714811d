"""The planner node shell: parameters, the :class:`~robot.ros.ros_arm.RosArm` and the reporting topics.

:class:`PlannerNode` creates the rclpy node ``active_detection_planner`` for a robot profile
(the PR2 by default) with every topic, joint and frame name as a parameter (the joint names,
trajectory topic and limits default to the profile's, :func:`parameters`), a :class:`RosArm`
on it (spun in a background thread) and a :class:`RosReporter` that publishes

* ``/active_detection/decisions`` — std_msgs/String, one JSON object per decision,
* ``/active_detection/status`` — std_msgs/String JSON (current object, belief, next viewpoint…),
* ``/active_detection/markers`` — visualization_msgs/MarkerArray: per object a sphere at its
  cloud centroid and, once decided, an arrow along its decided pose's x axis, coloured as in the
  paper's Fig. 7 (yellow: under evaluation, green: of interest, red: not of interest), and a label.

:meth:`PlannerNode.run` calls an *episode runner* ``runner(arm, reporter) -> result`` in the
calling thread: the episode loop (Algorithm 1) plugs in there; :func:`probe_runner` is a
minimal one (capture, one small move, capture, one decision) for tests and the demo.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from nvp.errors import InputError
from nvp.io import to_jsonable
from nvp.scene import Table
from robot.arm_interface import ArmInterface
from robot.description import CAMERA_FRAME, RobotConfig
from robot.profile import RobotProfile, load_profile
from robot.ros import require_ros, topics
from robot.ros.conversions import pose_to_msg
from robot.ros.ros_arm import BackgroundSpinner, RosArm, RosArmConfig
from robot.ros.safety import SafetyConfig
from robot.trajectory import time_parameterize

require_ros()

from builtin_interfaces.msg import Time  # noqa: E402
from rcl_interfaces.msg import ParameterDescriptor  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from std_msgs.msg import ColorRGBA, String  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402


def _acceleration_default(profile: RobotProfile) -> float | list[float]:
    """One number if every joint of the profile has the same acceleration limit, else the list."""
    acc = [float(a) for a in profile.acceleration]
    return acc[0] if len(set(acc)) == 1 else acc


def parameters(robot: RobotConfig | RobotProfile | str | None = None) -> dict[str, Any]:
    """The node's parameters and their defaults for ``robot`` (default: the PR2): joint names,
    trajectory topic (:func:`topics.trajectory_topic`) and acceleration limit are the profile's."""
    profile = robot.profile if isinstance(robot, RobotConfig) else load_profile(robot or "pr2")
    return {
        **PARAMETERS,
        "trajectory_topic": topics.trajectory_topic(profile),
        "joint_names": list(profile.joints),
        "acceleration_limit": _acceleration_default(profile),
    }


PARAMETERS: dict[str, Any] = {  # the PR2's defaults (parameters() gives any profile's)
    "joint_states_topic": topics.JOINT_STATES,
    "trajectory_topic": topics.TRAJECTORY,
    "cloud_topic": topics.CLOUD,
    "pose_topic": topics.CAMERA_POSE,
    "stop_topic": topics.STOP,
    "decisions_topic": topics.DECISIONS,
    "markers_topic": topics.MARKERS,
    "status_topic": topics.PLANNER_STATUS,
    "joint_names": list(load_profile("pr2").joints),
    "world_frame": topics.WORLD_FRAME,
    "camera_frame": CAMERA_FRAME,
    "connect_timeout": 30.0,
    "shutdown_linger_s": 1.0,  # keep the latched reports up this long before exiting (late subscribers)
    "state_timeout": 5.0,
    "max_state_age": 0.5,
    "start_tolerance": 0.05,
    "goal_tolerance": 0.02,
    "execute_margin": 5.0,
    "capture_timeout": 10.0,
    "acceleration_limit": 4.0,
    "allow_extra_joints": False,
    "max_cloud_points": 2_000_000,
    "best_effort_sensors": False,
    "max_clock_skew": 1.0,  # s between a capture's stamp and the joint states'
    "state_limit_tolerance": 0.05,  # rad beyond the limits at which a joint state is rejected
    "arm_timeout": 30.0,  # s to hold for an arm gone silent before the episode stops
}

# Fig. 7 of the paper: yellow = under evaluation, green = of interest, red = not of interest.
MARKER_COLORS = {
    "evaluating": (1.0, 0.85, 0.0),
    "interest": (0.0, 0.8, 0.0),
    "not_interest": (0.9, 0.0, 0.0),
    "undecided": (0.6, 0.6, 0.6),
}


class Reporter(Protocol):
    """What an episode runner reports through (:class:`RosReporter`, or a stand-in in tests)."""

    def status(self, data: Mapping[str, Any]) -> None: ...

    def decision(self, data: Mapping[str, Any]) -> None: ...

    def markers(self, objects: Sequence[Mapping[str, Any]]) -> None: ...


def _json_msg(data: Mapping[str, Any]) -> String:
    msg = String()
    msg.data = json.dumps(to_jsonable(dict(data)))
    return msg


def report_qos() -> QoSProfile:
    """The QoS of the report topics (decisions, status, markers): latched (TRANSIENT_LOCAL), so a
    subscriber that matches late still gets the last messages while the planner lives; subscribe
    with the same profile to receive them."""
    return QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class RosReporter:
    """Publishes an episode's progress; the episode loop calls ``status``, ``decision`` and ``markers``.

    Attributes:
        decisions, statuses: Everything reported so far (for the caller and tests).
    """

    def __init__(
        self, node: Node, decisions_topic: str, markers_topic: str, status_topic: str, world_frame: str
    ) -> None:
        latched = report_qos()
        self.node = node
        self.world_frame = world_frame
        self._decisions = node.create_publisher(String, decisions_topic, latched)
        self._status = node.create_publisher(String, status_topic, latched)
        self._markers = node.create_publisher(MarkerArray, markers_topic, latched)
        self.decisions: list[dict[str, Any]] = []
        self.statuses: list[dict[str, Any]] = []

    def status(self, data: Mapping[str, Any]) -> None:
        """Publishes the planner's state, e.g. ``{"object": 0, "belief": [...], "next_viewpoint": [...]}``."""
        self.statuses.append(dict(data))
        self._status.publish(_json_msg(data))

    def decision(self, data: Mapping[str, Any]) -> None:
        """Publishes one decision, e.g. ``{"object": 0, "decision": "interest", "label": "mug", "yaw": 1.2}``."""
        self.decisions.append(dict(data))
        self._decisions.publish(_json_msg(data))
        self.node.get_logger().info(f"decision: {json.dumps(to_jsonable(dict(data)))}")

    def markers(self, objects: Sequence[Mapping[str, Any]]) -> None:
        """Publishes the objects as a MarkerArray (replacing the previous one).

        Args:
            objects: One dict per object: ``centroid`` (3,) world point, ``state`` (one of
                "evaluating", "interest", "not_interest", "undecided"), optional ``pose`` (4, 4) decided
                pose, ``label`` text and ``id`` (default: the position in the list).
        """
        self._markers.publish(markers_message(objects, self.world_frame, self.node.get_clock().now().to_msg()))

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Waits until the subscribers matched so far acknowledged everything published (True if so).

        Called before the node goes away, so the last decision is not lost with the process. If
        the rclpy context is shut down (Ctrl-C, SIGTERM) there is nothing left to wait for: False.
        """
        ok = True
        for pub in (self._decisions, self._status, self._markers):
            if not self.node.context.ok():
                return False
            try:
                ok = pub.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9))) and ok
            except Exception:  # rclpy's RCLError ("context is invalid"): shut down while waiting
                if self.node.context.ok():
                    raise
                return False
        return ok


def _marker(
    kind: int, ns: str, oid: int, rgb: tuple[float, float, float], at: np.ndarray, frame_id: str, stamp: Time
) -> Marker:
    """One marker of type ``kind`` in namespace ``ns`` for object ``oid``, coloured ``rgb``, at ``at`` (3,)."""
    m = Marker()
    m.header.frame_id, m.header.stamp = frame_id, stamp
    m.ns, m.id, m.type, m.action = ns, oid, kind, Marker.ADD
    r, g, b = rgb
    m.color = ColorRGBA(r=r, g=g, b=b, a=1.0)
    m.pose.orientation.w = 1.0
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in at)
    return m


def markers_message(objects: Sequence[Mapping[str, Any]], frame_id: str, stamp: Time) -> MarkerArray:
    """The MarkerArray of :meth:`RosReporter.markers` (a DELETEALL first, then 2-3 markers per object)."""
    out = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    for k, obj in enumerate(objects):
        oid = int(obj.get("id", k))
        state = str(obj.get("state", "evaluating"))
        if state not in MARKER_COLORS:
            raise InputError(f"marker state must be one of {sorted(MARKER_COLORS)}, got '{state}'")
        rgb = MARKER_COLORS[state]
        c = np.asarray(obj["centroid"], dtype=float).reshape(3)
        sphere = _marker(Marker.SPHERE, "centroid", oid, rgb, c, frame_id, stamp)
        sphere.scale.x = sphere.scale.y = sphere.scale.z = 0.04
        out.markers.append(sphere)
        if obj.get("pose") is not None:
            arrow = _marker(Marker.ARROW, "pose", oid, rgb, c, frame_id, stamp)
            arrow.pose = pose_to_msg(np.asarray(obj["pose"], dtype=float), frame_id, 0.0).pose
            arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.12, 0.012, 0.012
            out.markers.append(arrow)
        text = _marker(Marker.TEXT_VIEW_FACING, "label", oid, rgb, c, frame_id, stamp)
        text.pose.position.z += 0.08
        text.scale.z = 0.04
        text.text = str(obj.get("label", f"object {oid}: {state}"))
        out.markers.append(text)
    return out


class PlannerNode:
    """The planner process's node: parameters, :class:`RosArm`, :class:`RosReporter`.

    Args:
        robot: The arm on the wire (default: the PR2): the parameters' defaults are its
            profile's (:func:`parameters`), and so are the safety limits.
        context: The rclpy context (default: the global one).
        parameter_overrides: ``rclpy.parameter.Parameter`` values for :func:`parameters`
            (command-line ``--ros-args -p name:=value`` work too).
        node_name: The node's name.
    """

    def __init__(
        self,
        *,
        robot: RobotConfig | None = None,
        context: Context | None = None,
        parameter_overrides: Sequence[Parameter] | None = None,
        node_name: str = "active_detection_planner",
    ) -> None:
        self.robot = robot or RobotConfig()
        profile = self.robot.profile
        defaults = parameters(profile)
        self.node = Node(node_name, context=context, parameter_overrides=list(parameter_overrides or []))
        for name, default in defaults.items():
            # acceleration_limit: one number (int or float) or a list, whatever the default's type
            descriptor = ParameterDescriptor(dynamic_typing=name == "acceleration_limit")
            self.node.declare_parameter(name, default, descriptor)
        p = self.params = {name: self.node.get_parameter(name).value for name in defaults}
        names = tuple(p["joint_names"])
        acc = np.atleast_1d(np.asarray(p["acceleration_limit"], dtype=float))
        if len(names) != profile.dof or acc.shape not in ((1,), (profile.dof,)):
            self.node.destroy_node()
            raise InputError(
                f"joint_names must name the {profile.dof} arm joints of {profile.name} in order (got {list(names)}) "
                f"and acceleration_limit be one number or {profile.dof} (got {acc.tolist()})"
            )
        safety = SafetyConfig(
            max_state_age=float(p["max_state_age"]),
            start_tolerance=float(p["start_tolerance"]),
            acceleration=tuple(np.broadcast_to(acc, (profile.dof,)).tolist()),
            allow_extra_joints=bool(p["allow_extra_joints"]),
            max_cloud_points=int(p["max_cloud_points"]),
            state_limit_tolerance=float(p["state_limit_tolerance"]),
            robot=profile,
        )
        config = RosArmConfig(
            joint_states_topic=p["joint_states_topic"],
            trajectory_topic=p["trajectory_topic"],
            cloud_topic=p["cloud_topic"],
            pose_topic=p["pose_topic"],
            stop_topic=p["stop_topic"],
            joint_names=names,
            world_frame=p["world_frame"],
            camera_frame=p["camera_frame"],
            state_timeout=float(p["state_timeout"]),
            goal_tolerance=float(p["goal_tolerance"]),
            execute_margin=float(p["execute_margin"]),
            capture_timeout=float(p["capture_timeout"]),
            best_effort_sensors=bool(p["best_effort_sensors"]),
            max_clock_skew=float(p["max_clock_skew"]),
            arm_timeout=float(p["arm_timeout"]),
            robot=profile,
        )
        self.arm = RosArm(self.node, config, safety)
        self.reporter = RosReporter(
            self.node, p["decisions_topic"], p["markers_topic"], p["status_topic"], p["world_frame"]
        )
        self._spinner = BackgroundSpinner(self.node)

    def run(self, episode_runner: Callable[[ArmInterface, RosReporter], Any]) -> Any:
        """Runs ``episode_runner(arm, reporter)`` in this thread and returns its result."""
        self.node.get_logger().info(f"waiting for joint states on {self.params['joint_states_topic']} ...")
        self.arm.wait_for_state(float(self.params["connect_timeout"]))
        self.arm.configuration()  # raises ArmConnectionError if the arm is not there
        return episode_runner(self.arm, self.reporter)

    def close(self) -> None:
        """Lingers (``shutdown_linger_s``) and flushes the reports, then stops spinning and destroys
        the node; after a Ctrl-C (the context already shut down) it skips straight to the end."""
        if self.node.context.ok():
            self.node.get_logger().info("flushing the reports ...")
            time.sleep(max(0.0, float(self.params["shutdown_linger_s"])))  # the spinner keeps discovery going
            self.reporter.flush()
        self._spinner.stop()
        self.node.destroy_node()


def probe_runner(
    arm: ArmInterface,
    reporter: Reporter,
    joint: int = 5,
    delta: float = 0.15,
    min_height: float | None = None,
    velocity_scale: float = 0.5,
    acceleration: float = 2.0,
    limits: SafetyConfig | None = None,
) -> dict[str, Any]:
    """A minimal episode: capture, move one joint by ``delta``, capture, report one decision.

    The decision is a placeholder (``"decision": "probe"``) carrying the centroid of the
    points above the table in the second capture; it exercises every topic of the interface.

    Args:
        arm: The arm.
        reporter: A :class:`RosReporter` (or anything with ``status``/``decision``/``markers``).
        joint: Index of the joint to move (default: the wrist flex).
        delta: Joint displacement, rad (reversed if it would leave the limits).
        min_height: Points below this z (m) are the table (default: table top + 2 cm).
        velocity_scale, acceleration: Timing limits (fraction of the URDF velocity; rad/s²).
        limits: The arm's position and velocity limits (default: ``arm.safety`` of a
            :class:`RosArm`, else the PR2's).

    Returns:
        The decision dict plus ``executed`` (bool), the two capture stamps and point counts,
        the final configuration and the motion's target.
    """
    if limits is None:
        limits = arm.safety if isinstance(arm, RosArm) else SafetyConfig()
    lower, upper, velocity, _ = limits.limits_for(limits.joint_names)
    z_min = Table().height + 0.02 if min_height is None else float(min_height)
    q0 = arm.configuration()
    if q0.shape != lower.shape or not 0 <= joint < len(q0):
        raise InputError(f"the probe moves joint {joint} of {len(lower)} limits; the arm has {len(q0)} joints")
    first = arm.capture()
    reporter.status({"phase": "probe", "object": None, "configuration": q0, "points": len(first.points_world)})
    target = q0.copy()
    lo, hi = lower[joint] + 1e-3, upper[joint] - 1e-3
    target[joint] = q0[joint] + delta if q0[joint] + delta <= hi else max(q0[joint] - delta, lo)
    traj = time_parameterize(np.vstack([q0, target]), velocity_scale * velocity, np.full(len(q0), acceleration))
    executed = arm.execute(traj)
    second = arm.capture()
    above = second.points_world[second.points_world[:, 2] > z_min] if len(second.points_world) else np.zeros((0, 3))
    centroid = above.mean(axis=0) if len(above) else None
    decision = {"object": 0, "decision": "probe", "centroid": centroid, "object_points": int(len(above))}
    if centroid is not None:
        reporter.markers([{"id": 0, "centroid": centroid, "state": "evaluating", "label": "probe"}])
    reporter.decision(decision)
    return {
        **decision,
        "executed": bool(executed),
        "target": target,
        "configuration": arm.configuration(),
        "first_stamp": first.stamp,
        "second_stamp": second.stamp,
        "first_points": int(len(first.points_world)),
        "second_points": int(len(second.points_world)),
    }

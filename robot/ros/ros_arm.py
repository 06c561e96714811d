"""``RosArm``: the :class:`robot.arm_interface.ArmInterface` of an arm on the ROS 2 wire.

The episode loop calls it synchronously; its subscriptions run on an rclpy executor in a
background thread (:class:`BackgroundSpinner`). It

* subscribes ``sensor_msgs/JointState`` (checked by :func:`robot.ros.safety.check_joint_state`;
  bad ones are dropped and logged), the wrist camera's ``sensor_msgs/PointCloud2`` and its
  ``geometry_msgs/PoseStamped`` (checked too), and pairs cloud and pose by identical stamps into
  a :class:`~robot.arm_interface.Capture`. The cloud may be in the world frame or in the camera's
  optical frame; the pose must be the optical frame's pose in the world frame;
* publishes ``trajectory_msgs/JointTrajectory`` commands only after
  :func:`robot.ros.safety.check_trajectory` accepted them against the current state, and never
  from a stale state (it waits up to ``state_timeout`` for a fresh one, then refuses);
* :meth:`RosArm.execute` blocks until the joint states reach the final point (within
  ``goal_tolerance``, no earlier than the trajectory's duration) or a timeout, then waits for a
  capture stamped after the motion ended (joint states and camera must share a clock);
  :meth:`RosArm.capture` returns the latest such capture;
* a ``std_msgs/Empty`` on ``stop_topic`` (default ``/active_detection/stop``), or
  :meth:`RosArm.stop`, stops commanding at once — a motion being awaited returns False, later
  commands are refused until :meth:`RosArm.resume` — and publishes a trajectory holding the
  current position (an empty trajectory, which a ros2_control controller treats as "stop
  here", if the state is stale);
* logs each kind of fault once, with its reason (a dropped message, a missed arrival, a
  missing capture), and counts every occurrence by kind (:attr:`RosArm.faults`): a stream of bad
  messages is one log line, not a storm. A capture whose stamp is more than ``max_clock_skew``
  ahead of or behind the planner's clock when it arrives is dropped (the camera's clock is off
  the arm's, or the capture was held up on the way); camera, arm and planner must share a clock.
"""

from __future__ import annotations

import dataclasses
import re
import threading
import time
from collections import Counter, OrderedDict
from dataclasses import dataclass

import numpy as np

from nvp.errors import ConfigError
from robot.arm_interface import Capture
from robot.description import CAMERA_FRAME
from robot.profile import DEFAULT_PROFILE, RobotProfile, load_profile
from robot.ros import ArmConnectionError, require_ros, topics
from robot.ros import conversions as cv
from robot.ros.safety import SafetyConfig, check_cloud, check_joint_state, check_pose, check_state_age, check_trajectory
from robot.trajectory import Trajectory

require_ros()

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2  # noqa: E402
from std_msgs.msg import Empty  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402


@dataclass(frozen=True)
class RosArmConfig:
    """Topics, names and timeouts of :class:`RosArm`.

    Attributes:
        joint_states_topic, trajectory_topic, cloud_topic, pose_topic, stop_topic: Topic names
            (``trajectory_topic`` empty: the robot profile's, :func:`robot.ros.topics.trajectory_topic`).
        joint_names: The arm joints on the wire, in the order of the planner's model (empty: the
            robot profile's chain, r_shoulder_pan … r_wrist_roll for the PR2).
        world_frame: Frame of the camera pose (and of the cloud, unless it is in ``camera_frame``).
        camera_frame: The optical frame a cloud may also be expressed in.
        state_timeout: How long to wait for a fresh joint state before refusing to command, s.
        goal_tolerance: Largest per-joint distance from the final point that counts as arrived, rad.
        execute_margin: Time beyond the trajectory's duration to wait for arrival, s.
        capture_timeout: How long to wait for a cloud + pose after a motion, s.
        hold_time: time_from_start of the single point of a hold-position trajectory, s.
        best_effort_sensors: Subscribe cloud and pose best-effort (for cameras publishing with
            the sensor-data QoS); reliable otherwise.
        arm_timeout: How long :meth:`RosArm.wait_for_arm` holds for an arm gone silent (no fresh
            joint state) before the caller gives up, s.
        max_clock_skew: Largest accepted distance between a capture's stamp and the planner's
            clock on arrival, s (camera, arm and planner must share a clock).
        robot: The robot profile (a shipped name, a file or a :class:`RobotProfile`) giving the
            default joint names, trajectory topic and safety limits; default the PR2's.
    """

    joint_states_topic: str = topics.JOINT_STATES
    trajectory_topic: str = ""
    cloud_topic: str = topics.CLOUD
    pose_topic: str = topics.CAMERA_POSE
    stop_topic: str = topics.STOP
    joint_names: tuple[str, ...] = ()
    world_frame: str = topics.WORLD_FRAME
    camera_frame: str = CAMERA_FRAME
    state_timeout: float = 5.0
    goal_tolerance: float = 0.02
    execute_margin: float = 5.0
    capture_timeout: float = 10.0
    hold_time: float = 0.1
    best_effort_sensors: bool = False
    max_clock_skew: float = 1.0
    arm_timeout: float = 30.0
    robot: str | RobotProfile = DEFAULT_PROFILE

    def __post_init__(self) -> None:
        profile = load_profile(self.robot)
        object.__setattr__(self, "robot", profile)
        if not self.trajectory_topic:
            object.__setattr__(self, "trajectory_topic", topics.trajectory_topic(profile))
        object.__setattr__(self, "joint_names", tuple(str(j) for j in self.joint_names) or profile.joints)

    @property
    def profile(self) -> RobotProfile:
        """The robot profile the defaults came from."""
        assert isinstance(self.robot, RobotProfile)  # __post_init__ loads it
        return self.robot


class BackgroundSpinner:
    """Spins a node's callbacks on a single-threaded executor in a daemon thread."""

    def __init__(self, node: Node) -> None:
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.thread = threading.Thread(target=self._spin, name=f"spin-{node.get_name()}", daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # context shut down (Ctrl-C) while spinning
            pass

    def stop(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=2.0)


class RosArm:
    """An arm with a wrist depth camera on the ROS 2 wire (implements ``ArmInterface``).

    Args:
        node: The rclpy node to create the subscriptions and the publisher on. Its callbacks
            must be spun by someone (:class:`BackgroundSpinner`, or use :meth:`connect`).
        config: Topics, names and timeouts.
        safety: Limits; by default those of ``config``'s robot profile (the PR2 arm's), mapped in
            order onto ``config.joint_names``.

    Attributes:
        counts: published / rejected trajectories, holds, stops, rejected joint states,
            clouds and poses, and assembled captures.
        last_rejection: Why the last command was refused.
        faults: Occurrences by kind of every fault seen (dropped messages, refused commands,
            missed arrivals, missing captures); the first of each kind is logged.
    """

    def __init__(self, node: Node, config: RosArmConfig | None = None, safety: SafetyConfig | None = None) -> None:
        self.node = node
        self.config = cfg = config or RosArmConfig()
        self.joint_names = tuple(cfg.joint_names)
        base = safety or SafetyConfig(robot=cfg.profile)
        if len(base.joint_names) != len(self.joint_names):
            raise ConfigError(
                f"the arm's joint names {list(self.joint_names)} and the safety limits' joints "
                f"{list(base.joint_names)} differ in number"
            )
        self.safety = dataclasses.replace(base, joint_names=self.joint_names)
        self.log = node.get_logger()
        self._cv = threading.Condition()
        self._q: np.ndarray | None = None
        self._state_ns = 0
        self._state_received = -np.inf
        self._stopped = False
        self._clouds: OrderedDict[int, tuple[str, np.ndarray]] = OrderedDict()
        self._poses: OrderedDict[int, np.ndarray] = OrderedDict()
        self._latest: Capture | None = None
        self._latest_ns = -1
        self._motion_end_ns: int | None = None
        self._owned: tuple[Node, BackgroundSpinner] | None = None
        self.counts = {
            k: 0
            for k in (
                "published",
                "rejected",
                "holds",
                "stops",
                "bad_states",
                "bad_clouds",
                "bad_poses",
                "bad_captures",
                "captures",
                "missed",
            )
        }
        self.last_rejection = ""
        self.faults: Counter[str] = Counter()
        self._fault_lock = threading.Lock()
        reliable = QoSProfile(depth=10)
        sensors = (
            QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
            if cfg.best_effort_sensors
            else QoSProfile(depth=5)
        )
        self._pub = node.create_publisher(JointTrajectory, cfg.trajectory_topic, reliable)
        self._subs = [
            node.create_subscription(JointState, cfg.joint_states_topic, self._on_state, reliable),
            node.create_subscription(PointCloud2, cfg.cloud_topic, self._on_cloud, sensors),
            node.create_subscription(PoseStamped, cfg.pose_topic, self._on_pose, sensors),
            node.create_subscription(Empty, cfg.stop_topic, lambda _msg: self.stop(), reliable),
        ]

    @classmethod
    def connect(
        cls,
        config: RosArmConfig | None = None,
        safety: SafetyConfig | None = None,
        *,
        context: Context | None = None,
        node_name: str = "ros_arm",
    ) -> RosArm:
        """A RosArm on its own node, spun in a background thread (release it with :meth:`close`)."""
        node = Node(node_name, context=context)
        arm = cls(node, config, safety)
        arm._owned = (node, BackgroundSpinner(node))
        return arm

    def close(self) -> None:
        """Stops the background spinning and destroys the node, if :meth:`connect` created them."""
        if self._owned is not None:
            node, spinner = self._owned
            spinner.stop()
            node.destroy_node()
            self._owned = None

    # -- incoming -----------------------------------------------------------------------------
    def note_fault(self, text: str, level: str = "warning") -> None:
        """Counts a fault under its kind (``text`` with its numbers blanked) and logs the first of each kind."""
        kind = re.sub(r"[-+]?\d[\d.]*(e[-+]?\d+)?", "#", text)
        with self._fault_lock:
            self.faults[kind] += 1
            first = self.faults[kind] == 1
        if not first:
            return
        line = f"{text} (first of its kind; the rest are counted)"
        # One call site per severity: rclpy refuses a severity change at the same call site.
        if level == "error":
            self.log.error(line)
        else:
            self.log.warning(line)

    def _warn(self, what: str, reason: str) -> None:
        self.note_fault(f"dropped {what}: {reason}")

    def _on_state(self, msg: JointState) -> None:
        verdict = check_joint_state(msg, self.safety)
        if not verdict:
            self.counts["bad_states"] += 1
            self._warn("a joint state", verdict.reason)
            return
        q, _ = cv.joint_state_arrays(msg, self.joint_names)
        with self._cv:
            self._q = q
            self._state_ns = cv.stamp_to_nanoseconds(msg.header.stamp)
            self._state_received = time.monotonic()
            self._cv.notify_all()

    def _on_cloud(self, msg: PointCloud2) -> None:
        verdict = check_cloud(msg, self.safety, frames=(self.config.world_frame, self.config.camera_frame))
        if not verdict:
            self.counts["bad_clouds"] += 1
            self._warn("a cloud", verdict.reason)
            return
        stamp = cv.stamp_to_nanoseconds(msg.header.stamp)
        pts = cv.cloud_msg_to_points(msg)
        with self._cv:
            self._clouds[stamp] = (str(msg.header.frame_id), pts)
            self._match(stamp)

    def _on_pose(self, msg: PoseStamped) -> None:
        verdict = check_pose(msg, self.safety, frames=(self.config.world_frame,))
        if not verdict:
            self.counts["bad_poses"] += 1
            self._warn("a camera pose", verdict.reason)
            return
        with self._cv:
            self._poses[cv.stamp_to_nanoseconds(msg.header.stamp)] = cv.pose_from_msg(msg)
            self._match(cv.stamp_to_nanoseconds(msg.header.stamp))

    def _match(self, stamp: int) -> None:
        """Pairs the cloud and pose of one stamp into the latest capture (lock held)."""
        for d in (self._clouds, self._poses):
            while len(d) > 8:
                d.popitem(last=False)
        if stamp not in self._clouds or stamp not in self._poses:
            return
        frame, pts = self._clouds.pop(stamp)
        T = self._poses.pop(stamp)
        skew = (stamp - self.node.get_clock().now().nanoseconds) * 1e-9
        if abs(skew) > self.config.max_clock_skew:
            self.counts["bad_captures"] += 1
            self._warn(
                "a capture",
                f"its stamp is {abs(skew):.2f} s {'ahead of' if skew > 0 else 'behind'} this clock "
                f"(more than max_clock_skew {self.config.max_clock_skew:g} s: a camera clock off the arm's, "
                "or a capture held up on the way)",
            )
            return
        R, t = T[:3, :3], T[:3, 3]
        if frame == self.config.world_frame:
            pw, pc = pts, (pts - t) @ R
        else:
            pc, pw = pts, pts @ R.T + t
        if stamp > self._latest_ns:
            self._latest = Capture(pw, T, stamp * 1e-9, pc)
            self._latest_ns = stamp
            self.counts["captures"] += 1
            self._cv.notify_all()

    # -- state ----------------------------------------------------------------------------------
    @property
    def stopped(self) -> bool:
        return self._stopped

    def _fresh(self) -> bool:
        return self._fresh_state() is not None

    def _fresh_state(self) -> np.ndarray | None:
        """The current joint state (n,) if there is one and it is fresh, else None (lock held)."""
        if self._q is None or not check_state_age(time.monotonic() - self._state_received, self.safety):
            return None
        return self._q

    def _wait_fresh(self) -> bool:
        """Waits (lock held) up to ``state_timeout`` for a fresh state; False if stopped or none came."""
        self._cv.wait_for(lambda: self._stopped or self._fresh(), timeout=self.config.state_timeout)
        return not self._stopped and self._fresh()

    def wait_for_state(self, timeout: float) -> bool:
        """Waits up to ``timeout`` s for a fresh joint state (e.g. while the arm starts up)."""
        with self._cv:
            return bool(self._cv.wait_for(self._fresh, timeout=timeout))

    def alive(self) -> bool:
        """There is a fresh joint state now (the arm is on the wire)."""
        with self._cv:
            return self._fresh()

    def wait_for_arm(self, timeout: float | None = None) -> bool:
        """Holds (commands nothing) until a fresh joint state and a capture newer than it arrive,
        up to ``timeout`` s (default ``arm_timeout``); False if the arm did not come back or a stop
        was requested."""
        deadline = time.monotonic() + (self.config.arm_timeout if timeout is None else timeout)
        with self._cv:
            if not self._cv.wait_for(
                lambda: self._stopped or self._fresh(), timeout=max(0.0, deadline - time.monotonic())
            ):
                return False
            since = self._state_ns
            ok = self._cv.wait_for(
                lambda: self._stopped or self._latest_ns >= since, timeout=max(0.0, deadline - time.monotonic())
            )
            return bool(ok) and not self._stopped

    def configuration(self) -> np.ndarray:
        """(n,) current joint positions in ``joint_names`` order (waits up to ``state_timeout``)."""
        with self._cv:
            self._cv.wait_for(self._fresh, timeout=self.config.state_timeout)
            q = self._fresh_state()
            if q is None:
                raise ArmConnectionError(self._no_state_message())
            return q.copy()

    def _no_state_message(self) -> str:
        age = None if self._q is None else time.monotonic() - self._state_received
        return (
            f"no fresh joint state on {self.config.joint_states_topic} within {self.config.state_timeout:g} s "
            f"({check_state_age(age, self.safety).reason}); is the arm (or nvp ros2 sim) running on this "
            "ROS_DOMAIN_ID?"
        )

    # -- commands ---------------------------------------------------------------------------------
    def _refuse(self, reason: str) -> bool:
        self.counts["rejected"] += 1
        self.last_rejection = reason
        self.note_fault(f"trajectory not sent: {reason}", "error")
        return False

    def execute(self, trajectory: Trajectory) -> bool:
        """Sends a trajectory (after the safety checks) and blocks until it is executed and a
        capture taken after it arrived; False if it was refused, stopped or not completed."""
        cfg = self.config
        with self._cv:
            if self._stopped:
                return self._refuse("stopped (send resume() to command again)")
            fresh = self._fresh_state() if self._wait_fresh() else None
            if fresh is None:
                if self._stopped:
                    return self._refuse("stopped while waiting for a fresh joint state")
                return self._refuse(self._no_state_message())
            q = fresh.copy()
            verdict = check_trajectory(trajectory, self.joint_names, q, self.safety)
            if not verdict:
                return self._refuse(verdict.reason)
            self._pub.publish(cv.trajectory_to_msg(trajectory, self.joint_names))
            self.counts["published"] += 1
            t_done = time.monotonic() + trajectory.duration
            goal = np.asarray(trajectory.positions[-1], dtype=float)

            def arrived() -> bool:
                return self._stopped or (
                    self._state_received >= t_done and float(np.max(np.abs(self._q - goal))) <= cfg.goal_tolerance
                )

            self._cv.wait_for(arrived, timeout=trajectory.duration + cfg.execute_margin)
            if self._stopped:
                self.log.warning("motion interrupted by a stop")
                return False
            if not arrived():
                err = float(np.max(np.abs(self._q - goal)))
                self.counts["missed"] += 1
                self.note_fault(
                    f"the arm did not reach the trajectory's end within {cfg.execute_margin:g} s of its "
                    f"{trajectory.duration:.2f} s duration (still {err:.3f} rad away)",
                    "error",
                )
                return False
            self._motion_end_ns = end = self._state_ns
            if not self._cv.wait_for(lambda: self._stopped or self._latest_ns >= end, timeout=cfg.capture_timeout):
                self.note_fault(
                    f"no capture on {cfg.cloud_topic} + {cfg.pose_topic} within "
                    f"{cfg.capture_timeout:g} s after the motion"
                )
            return not self._stopped

    def capture(self) -> Capture:
        """The latest capture taken after the last completed motion (any capture before the
        first motion); waits up to ``capture_timeout`` for one."""
        with self._cv:
            after = 0 if self._motion_end_ns is None else self._motion_end_ns
            if not self._cv.wait_for(
                lambda: self._latest is not None and self._latest_ns >= after, timeout=self.config.capture_timeout
            ):
                raise ArmConnectionError(
                    f"no matching cloud and pose (same stamp) on {self.config.cloud_topic} and "
                    f"{self.config.pose_topic} within {self.config.capture_timeout:g} s "
                    f"(dropped: {self.counts['bad_clouds']} clouds, {self.counts['bad_poses']} poses)"
                )
            assert self._latest is not None  # what the wait above waited for
            return self._latest

    def stop(self) -> None:
        """Stops commanding at once and publishes a hold-position trajectory."""
        with self._cv:
            self._stopped = True
            self.counts["stops"] += 1
            self._cv.notify_all()
            q = self._fresh_state()
            hold = (
                None
                if q is None
                else Trajectory(np.array([self.config.hold_time]), q[None, :].copy(), np.zeros((1, len(q))))
            )
            verdict = None if hold is None or q is None else check_trajectory(hold, self.joint_names, q, self.safety)
            if verdict and hold is not None:
                msg = cv.trajectory_to_msg(hold, self.joint_names)
            else:  # stale or unknown state: an empty trajectory makes the controller stop where it is
                msg = JointTrajectory()
                msg.joint_names = list(self.joint_names)
            self._pub.publish(msg)
            self.counts["holds"] += 1
        self.log.warning(
            "stop requested: commanding halted, holding position "
            f"({'at the current state' if verdict else 'empty trajectory: state stale'})"
        )

    def resume(self) -> None:
        """Allows commanding again after a stop."""
        with self._cv:
            self._stopped = False
        self.log.info("commanding resumed")

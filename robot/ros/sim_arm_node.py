"""The simulated arm behind the ROS 2 topics a real arm and wrist camera would use.

The node holds a simulated arm of a robot profile (:class:`robot.sim_arm.SimulatedArm`; the PR2
by default) in a table-top scene and

* publishes ``sensor_msgs/JointState`` on ``joint_states_topic`` (default ``/joint_states``)
  at ``publish_rate`` (50 Hz), stamped with the node's clock;
* subscribes ``trajectory_msgs/JointTrajectory`` on ``trajectory_topic`` (default: the
  profile's ``[ros] trajectory_topic``, else ``/r_arm_controller/joint_trajectory``, where a
  ros2_control joint_trajectory_controller listens). Each command is checked by
  :mod:`robot.ros.safety` (against the sim's own state); an unsafe one is rejected and logged,
  never executed, and never crashes the node. An accepted one replaces any motion in progress
  and is executed with its timing, kinematically: the joints are set along the trajectory
  (linear between its points) at every publish tick, starting on receipt (header stamp 0) or at
  the header stamp. An empty trajectory stops the arm where it is (the ros2_control convention);
* after each completed motion, once at start-up and every ``idle_capture_period`` seconds while
  the arm is at rest (0 disables), renders the wrist camera's depth cloud from the scene and
  publishes it as ``sensor_msgs/PointCloud2`` (x, y, z float32) on ``cloud_topic`` (default
  ``/wrist_camera/depth/points``), in the frame ``world_frame`` (parameter, default ``"world"``;
  with ``cloud_in_camera_frame`` the cloud is in ``camera_frame`` instead, as a real camera
  driver publishes it), and the optical frame's world pose as ``geometry_msgs/PoseStamped`` on
  ``pose_topic`` (default ``/wrist_camera/pose``, frame ``world_frame``) with the same stamp;
* counts trajectories received / accepted / executed / rejected / preempted and stops, captures
  and collisions (attributes of :attr:`SimArmNode.counts`), logs them and publishes them as
  std_msgs/String JSON on ``status_topic`` (default ``/sim_arm/status``) after every event;
* injects the faults of its ``faults`` parameter (a :mod:`robot.ros.faults` specification such as
  ``drop_cloud:0.2,stall_joint_states:2.0@0.3``; drawn with ``fault_seed``): dropped, delayed,
  duplicated, reordered and corrupted captures, stalled or invalid joint states, an arm that
  stops part way, ignores a command, misses its goal or falls silent, a camera clock offset. The
  injections are counted by name in the status (``faults``); the first of each kind is logged.

The arm itself — pybullet world, kinematic motion, depth renders — is
:class:`robot.sim_arm.SimulatedArm`, the same simulated arm the in-process episodes use; this
node is its ROS wrapper (timing, messages, safety checks, counts). The composition root
(``launch_scripts/ros_sim_arm.py``) builds the arm with the perception layer's depth camera and
object database, so ``robot/`` imports no perception. All topic and frame names are ROS
parameters, their defaults in :mod:`robot.ros.topics` and the robot profile (:func:`parameters`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from nvp.errors import InputError
from robot.description import CAMERA_FRAME, RobotConfig
from robot.profile import RobotProfile, load_profile
from robot.ros import conversions as cv
from robot.ros import require_ros, topics
from robot.ros.faults import (
    CLOUD_CORRUPTIONS,
    JOINT_FAULTS,
    FaultInjector,
    corrupt_cloud,
    offset_positions,
    parse_faults,
)
from robot.ros.safety import SafetyConfig, Verdict, check_trajectory
from robot.sim_arm import SimulatedArm

require_ros()

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402


def parameters(robot: RobotConfig | RobotProfile | str | None = None) -> dict[str, Any]:
    """The node's parameters and their defaults for ``robot`` (default: the PR2): the joint
    names are the profile's chain, the trajectory topic its controller's (:func:`topics.trajectory_topic`)."""
    profile = robot.profile if isinstance(robot, RobotConfig) else load_profile(robot or "pr2")
    return {
        "joint_states_topic": topics.JOINT_STATES,
        "trajectory_topic": topics.trajectory_topic(profile),
        "cloud_topic": topics.CLOUD,
        "pose_topic": topics.CAMERA_POSE,
        "status_topic": topics.SIM_STATUS,
        "world_frame": topics.WORLD_FRAME,
        "camera_frame": CAMERA_FRAME,
        "joint_names": list(profile.joints),
        "publish_rate": 50.0,
        "idle_capture_period": 1.0,
        "cloud_in_camera_frame": False,
        "seed": 0,
        "faults": "",
        "fault_seed": 0,
        "fault_big_cloud_points": 2_000_001,
    }


PARAMETERS: dict[str, Any] = parameters()  # the PR2's

COUNTS = ("received", "accepted", "executed", "rejected", "preempted", "stopped", "captures", "collisions")

ArmFactory = Callable[[np.random.Generator], SimulatedArm[Any]]


class SimArmNode(Node):
    """The simulated arm node (see the module docstring for its topics).

    Args:
        make_arm: Builds the simulated arm (scene, object meshes, depth camera, start
            configuration, robot set-up) given the depth-noise generator, which the node seeds
            from its ``seed`` parameter. The node owns the arm and closes it in
            :meth:`destroy_node`. Its robot must be ``robot``'s.
        safety: Limits the incoming trajectories are checked against (default: ``robot``'s).
        status_callback: Called with the counts dict after every event (tests, status files).
        robot: The simulated robot (profile, held joints, base): the parameters' defaults (joint
            names, trajectory topic) and the default safety limits are its profile's. Default: the PR2.
        context, parameter_overrides, node_name: Passed to ``rclpy.node.Node``.
    """

    def __init__(
        self,
        make_arm: ArmFactory,
        safety: SafetyConfig | None = None,
        status_callback: Callable[[dict[str, Any]], None] | None = None,
        *,
        robot: RobotConfig | None = None,
        context: Context | None = None,
        parameter_overrides: Sequence[Parameter] | None = None,
        node_name: str = "sim_arm",
    ) -> None:
        super().__init__(node_name, context=context, parameter_overrides=list(parameter_overrides or []))
        self.robot = robot or RobotConfig()
        profile = self.robot.profile
        defaults = parameters(profile)
        for name, default in defaults.items():
            self.declare_parameter(name, default)
        self.p = {name: self.get_parameter(name).value for name in defaults}
        self.joint_names = tuple(self.p["joint_names"])
        if len(self.joint_names) != profile.dof:
            raise InputError(
                f"joint_names must name the {profile.dof} arm joints of {profile.name} in order, got {self.joint_names}"
            )
        rate = float(self.p["publish_rate"])
        if not rate > 0:
            raise InputError(f"publish_rate must be positive, got {rate}")
        self.arm = make_arm(np.random.default_rng(int(self.p["seed"])))
        self.scene = self.arm.scene
        if self.arm.robot.joint_names != profile.joints:
            self.arm.close()
            raise InputError(
                f"the simulated arm is a {self.arm.robot.profile.name}, the node was set up for {profile.name}"
            )
        base = SafetyConfig(robot=profile) if safety is None else safety
        # The sim's checks run on the wire names, in the model's order.
        self.safety = dataclasses.replace(base, joint_names=self.joint_names)
        self._start_ns = 0
        self._last_capture = time.monotonic()  # the start-up capture comes first
        self.counts = dict.fromkeys(COUNTS, 0)
        self.last_rejection = ""
        self._status_callback = status_callback
        self.log = self.get_logger()
        try:
            spec = parse_faults(str(self.p["faults"]))
        except InputError:
            self.arm.close()
            raise
        self.injector = FaultInjector(spec, int(self.p["fault_seed"]))
        self._first_motion_ns: int | None = None  # clock_rate drifts from the first motion
        self._stall_until = 0.0  # monotonic time until which no joint states go out
        self._gone_until = 0.0  # monotonic time until which the arm is silent and deaf
        self._halt_at: float | None = None  # arm_stop: seconds into the motion at which it halts
        self._held: list[Callable[[], None]] = []  # reorder: a capture published after the next
        lo, hi, _, _ = self.safety.limits_for(self.joint_names)
        self._lower, self._upper = lo, hi

        qos = QoSProfile(depth=10)
        self.joint_pub = self.create_publisher(JointState, self.p["joint_states_topic"], qos)
        self.cloud_pub = self.create_publisher(PointCloud2, self.p["cloud_topic"], qos)
        self.pose_pub = self.create_publisher(PoseStamped, self.p["pose_topic"], qos)
        self.status_pub = self.create_publisher(String, self.p["status_topic"], qos)
        self.create_subscription(JointTrajectory, self.p["trajectory_topic"], self._on_trajectory, qos)
        self.timer = self.create_timer(1.0 / rate, self._tick)
        self._startup = self.create_timer(0.5, self._startup_capture)
        self.log.info(
            f"simulated {profile.name} up: {len(self.scene.objects)} object(s) {[o.name for o in self.scene.objects]}; "
            f"joint states on {self.p['joint_states_topic']} at {rate:g} Hz, commands on "
            f"{self.p['trajectory_topic']}, clouds on {self.p['cloud_topic']} (frame "
            f"{self._cloud_frame()}), poses on {self.p['pose_topic']}"
            + (f"; injecting faults {spec.text()} (seed {int(self.p['fault_seed'])})" if spec else "")
        )

    @property
    def q(self) -> np.ndarray:
        """(n,) the arm's current joint positions."""
        return self.arm.configuration()

    # -- helpers ----------------------------------------------------------------------------
    def _cloud_frame(self) -> str:
        return str(self.p["camera_frame"] if self.p["cloud_in_camera_frame"] else self.p["world_frame"])

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    @staticmethod
    def _stamp(ns: int) -> Time:
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _event(self, what: str, level: str = "info") -> None:
        c = self.counts
        text = (
            f"{what} | received {c['received']}, executed {c['executed']}, rejected {c['rejected']}, "
            f"captures {c['captures']}"
        )
        # One call site per severity: rclpy refuses a severity change at the same call site.
        if level == "warning":
            self.log.warning(text)
        else:
            self.log.info(text)
        status = {
            **self.counts,
            "faults": dict(self.injector.counts),
            "event": what,
            "moving": self.arm.moving,
            "configuration": self.q.tolist(),
            "last_rejection": self.last_rejection,
        }
        msg = String()
        msg.data = json.dumps(status)
        self.status_pub.publish(msg)
        if self._status_callback is not None:
            self._status_callback(status)

    # -- commands ---------------------------------------------------------------------------
    def _on_trajectory(self, msg: JointTrajectory) -> None:
        if self._first_motion_ns is None and msg.points:
            self._first_motion_ns = self._now_ns()
        try:
            self._handle_trajectory(msg)
        except Exception as exc:  # never let one message take the node down
            self.log.error(f"error while handling a trajectory: {exc!r}")

    def _strikes(self, name: str) -> bool:
        """Whether fault ``name`` strikes now (logged the first time it does)."""
        fault = self.injector.strikes(name)
        if fault is not None and self.injector.counts[name] == 1:
            self.log.warning(f"fault injection: {fault.text()} struck (further ones are counted in the status)")
        return fault is not None

    @property
    def gone(self) -> bool:
        """The arm is silent (``arm_gone``): no joint states, no captures, commands unheard."""
        return time.monotonic() < self._gone_until

    def _handle_trajectory(self, msg: JointTrajectory) -> None:
        if self.gone:
            return  # a node that is down hears nothing
        self.counts["received"] += 1
        q = self.q
        try:
            if len(msg.points) == 0:
                self.arm.halt()
                self.counts["stopped"] += 1
                self._event("empty trajectory: holding the current position")
                return
            traj = cv.trajectory_from_msg(msg, self.joint_names, start=q)
            verdict = check_trajectory(traj, self.joint_names, q, self.safety)
        except Exception as exc:  # a malformed message must never take the node down
            verdict = Verdict(False, f"malformed trajectory: {exc}")
        if not verdict.ok:
            self.counts["rejected"] += 1
            self.last_rejection = verdict.reason
            self._event(f"rejected a trajectory: {verdict.reason}", "warning")
            return
        gone = self.injector.spec.get("arm_gone")
        if gone is not None and self._strikes("arm_gone"):
            self.arm.halt()
            self._gone_until = time.monotonic() + gone.value
            self._event(f"fault: the arm falls silent for {gone.value:g} s")
            return
        if self._strikes("arm_ignore"):
            self._event("fault: the trajectory is ignored")
            return
        offset = self.injector.spec.get("arm_offset")
        if offset is not None and len(traj.times) and self._strikes("arm_offset"):
            P = offset_positions(traj.positions, offset.value, self._lower, self._upper)
            traj = dataclasses.replace(traj, positions=P)
        stop = self.injector.spec.get("arm_stop")
        self._halt_at = stop.value * traj.duration if stop is not None and self._strikes("arm_stop") else None
        now = self._now_ns()
        stamp = cv.stamp_to_nanoseconds(msg.header.stamp)
        if self.arm.begin(traj):
            self.counts["preempted"] += 1
        self._start_ns = max(now, stamp)
        self.counts["accepted"] += 1
        self._event(f"executing a trajectory of {len(traj.times)} points over {traj.duration:.2f} s")

    # -- the 50 Hz loop -----------------------------------------------------------------------
    def _tick(self) -> None:
        try:
            self._step()
        except Exception as exc:  # keep publishing; say what went wrong
            self.log.error(f"error in the control loop: {exc!r}", throttle_duration_sec=5.0)

    def _step(self) -> None:
        if self.gone:
            return
        now = self._now_ns()
        finished = False
        if self.arm.moving and self._halt_at is not None and (now - self._start_ns) * 1e-9 >= self._halt_at:
            self.arm.halt()
            self._halt_at = None
            self.counts["stopped"] += 1
            self._event("fault: the arm stopped part way through the trajectory", "warning")
        if self.arm.moving:
            step = self.arm.follow((now - self._start_ns) * 1e-9)
            finished = step.finished
            if step.collided:
                self.counts["collisions"] += 1
                self._event(
                    f"the arm is in collision at {np.round(step.q, 3).tolist()} (kinematic sim: it carries on)",
                    "warning",
                )
        if time.monotonic() >= self._stall_until:
            self.joint_pub.publish(self._joint_state(self._stamp(now)))
        if finished:
            self.counts["executed"] += 1
            self.capture()
            self._event("trajectory executed; capture published")
        elif (
            not self.arm.moving
            and self.p["idle_capture_period"] > 0
            and time.monotonic() - self._last_capture >= float(self.p["idle_capture_period"])
        ):
            self.capture()

    def _joint_state(self, stamp: Time) -> JointState:
        """The joint state to publish, with the joint faults that strike."""
        msg = cv.joint_state_msg(self.joint_names, self.q, self.arm.velocity, stamp)
        for name in JOINT_FAULTS:
            if not self._strikes(name):
                continue
            if name == "missing_joint":
                msg.name, msg.position, msg.velocity = msg.name[:-1], msg.position[:-1], msg.velocity[:-1]
            elif name == "nan_joint":
                msg.position = [float("nan"), *msg.position[1:]]
            else:
                msg.position = [*msg.position[:-1], float(self._upper[-1]) + 0.5]
        return msg

    def _later(self, delay: float, publish: Callable[[], None]) -> None:
        """Calls ``publish`` once, ``delay`` seconds from now (on this node's executor)."""
        if delay <= 0:
            publish()
            return
        holder: list[Any] = []

        def fire() -> None:
            self.destroy_timer(holder[0])
            if not self.gone:
                publish()

        holder.append(self.create_timer(delay, fire))

    def _startup_capture(self) -> None:
        self.destroy_timer(self._startup)
        self.capture()
        self._event("start-up capture published")

    def capture(self) -> None:
        """Renders the wrist camera from the current configuration and publishes cloud and pose
        with one stamp (taken after the arm came to rest), with the camera faults that strike."""
        self._last_capture = time.monotonic()
        if self.gone:
            return
        shot = self.arm.capture()
        now = self._now_ns()
        drifting = 0.0 if self._first_motion_ns is None else (now - self._first_motion_ns) * 1e-9
        stamp = self._stamp(now + self.injector.clock_offset_ns(drifting))
        pts = shot.points_world
        if self.p["cloud_in_camera_frame"]:
            T = shot.camera_pose
            pts = shot.points_camera if shot.points_camera is not None else (pts - T[:3, 3]) @ T[:3, :3]
        frame = self._cloud_frame()
        corruption = next((c for c in CLOUD_CORRUPTIONS if self._strikes(c)), None)
        if corruption is not None:
            pts = corrupt_cloud(corruption, pts, int(self.p["fault_big_cloud_points"]))
        cloud = cv.points_to_cloud_msg(pts, "wrong_frame" if corruption == "frame_cloud" else frame, stamp)
        if corruption == "nan_cloud":
            cloud.is_dense = True  # NaN and inf in a cloud that claims to have none
        elif corruption == "fields_cloud":
            for f, n in zip(cloud.fields, "uvw"):
                f.name = n
        pose = cv.pose_to_msg(shot.camera_pose, self.p["world_frame"], stamp)
        self.counts["captures"] += 1
        parts: list[Callable[[], None]] = []
        for what, pub, msg in (("pose", self.pose_pub, pose), ("cloud", self.cloud_pub, cloud)):
            if self._strikes(f"drop_{what}"):
                continue
            copies = 2 if self._strikes(f"dup_{what}") else 1
            delay_fault = self.injector.spec.get(f"delay_{what}")
            delay = (
                self.injector.delay(delay_fault) if delay_fault is not None and self._strikes(f"delay_{what}") else 0.0
            )

            def send(pub: Any = pub, msg: Any = msg, copies: int = copies) -> None:
                for _ in range(copies):
                    pub.publish(msg)

            parts.append(functools.partial(self._later, delay, send))
        held, self._held = self._held, []
        if self._strikes("reorder"):
            self._held = parts  # published after the next capture's
        else:
            for part in parts:
                part()
        for part in held:
            part()
        self._stall()

    def _stall(self) -> None:
        """``stall_joint_states``: no joint states for a while after a capture."""
        stall = self.injector.spec.get("stall_joint_states")
        if stall is not None and self._strikes("stall_joint_states"):
            self._stall_until = time.monotonic() + stall.value

    def destroy_node(self, close_arm: bool = True) -> None:
        """Destroys the node and, unless ``close_arm`` is False (the process is about to exit and
        leaves the pybullet world to the OS), closes the simulated arm."""
        super().destroy_node()
        if close_arm:
            self.arm.close()

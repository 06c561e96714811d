"""The simulated PR2 behind the ROS 2 topics a real arm and wrist camera would use.

The node holds the pybullet PR2 (:class:`robot.world.PyBulletWorld`) in a table-top scene and

* publishes ``sensor_msgs/JointState`` on ``joint_states_topic`` (default ``/joint_states``)
  at ``publish_rate`` (50 Hz), stamped with the node's clock;
* subscribes ``trajectory_msgs/JointTrajectory`` on ``trajectory_topic`` (default
  ``/r_arm_controller/joint_trajectory``, where a ros2_control joint_trajectory_controller
  listens). Each command is checked by :mod:`robot.ros.safety` (against the sim's own state);
  an unsafe one is rejected and logged, never executed, and never crashes the node. An
  accepted one replaces any motion in progress and is executed with its timing, kinematically:
  the joints are set along the trajectory (linear between its points) at every publish tick,
  starting on receipt (header stamp 0) or at the header stamp. An empty trajectory stops the
  arm where it is (the ros2_control convention);
* after each completed motion, once at start-up and every ``idle_capture_period`` seconds while
  the arm is at rest (0 disables), renders the wrist camera's depth cloud from the scene and
  publishes it as ``sensor_msgs/PointCloud2`` (x, y, z float32) on ``cloud_topic`` (default
  ``/wrist_camera/depth/points``), in the frame ``world_frame`` (parameter, default ``"world"``;
  with ``cloud_in_camera_frame`` the cloud is in ``camera_frame`` instead, as a real camera
  driver publishes it), and the optical frame's world pose as ``geometry_msgs/PoseStamped`` on
  ``pose_topic`` (default ``/wrist_camera/pose``, frame ``world_frame``) with the same stamp;
* counts trajectories received / accepted / executed / rejected / preempted and stops, captures
  and collisions (attributes of :attr:`SimArmNode.counts`), logs them and publishes them as
  std_msgs/String JSON on ``status_topic`` (default ``/sim_arm/status``) after every event.

This node is the simulated sensor, so it imports the perception layer's depth camera
(``perception.camera``) and object database (``perception.objects``) — the one place in
``robot/`` that does. All topic and frame names are ROS parameters.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable

import numpy as np

from nvp.errors import InputError
from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table, resting_pose
from robot.description import ARM_JOINTS, CAMERA_FRAME, RobotConfig
from robot.ros import conversions as cv
from robot.ros import require_ros
from robot.ros.safety import SafetyConfig, Verdict, check_trajectory
from robot.trajectory import Trajectory

require_ros()

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

PARAMETERS = {
    "joint_states_topic": "/joint_states",
    "trajectory_topic": "/r_arm_controller/joint_trajectory",
    "cloud_topic": "/wrist_camera/depth/points",
    "pose_topic": "/wrist_camera/pose",
    "status_topic": "/sim_arm/status",
    "world_frame": "world",
    "camera_frame": CAMERA_FRAME,
    "joint_names": list(ARM_JOINTS),
    "publish_rate": 50.0,
    "idle_capture_period": 1.0,
    "cloud_in_camera_frame": False,
    "seed": 0,
}


def default_sim_scene(db, name: str = "handlebottle", table: Table | None = None) -> Scene:
    """A one-object scene: ``name`` upright at the default object-of-interest position."""
    table = table or Table()
    v, _ = db.mesh(name)
    pose = resting_pose(v, table, *DEFAULT_INTEREST_XY)
    return Scene(table, (PlacedObject(name, pose),), f"sim-{name}")


def _interp_rows(t: float, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(n,) linear interpolation of the rows of ``values`` (K, n) at time t (clamped)."""
    if t <= times[0]:
        return values[0].copy()
    if t >= times[-1]:
        return values[-1].copy()
    k = int(np.searchsorted(times, t, side="right")) - 1
    w = (t - times[k]) / (times[k + 1] - times[k])
    return (1.0 - w) * values[k] + w * values[k + 1]


class SimArmNode(Node):
    """The simulated arm node (see the module docstring for its topics).

    Args:
        scene: The table-top scene (default: :func:`default_sim_scene`).
        db: The object database with the scene's meshes (default ``ObjectDatabase.default()``).
        robot: Torso height and base pose.
        camera: The depth camera's configuration (default ``CameraConfig()``, 160 × 120).
        initial_q: (7,) start configuration (default: zeros; the launch script passes the
            planner's ready pose).
        safety: Limits the incoming trajectories are checked against.
        status_callback: Called with the counts dict after every event (tests, status files).
        context, parameter_overrides, node_name: Passed to ``rclpy.node.Node``.
    """

    def __init__(
        self,
        scene: Scene | None = None,
        db=None,
        robot: RobotConfig | None = None,
        camera=None,
        initial_q: np.ndarray | None = None,
        safety: SafetyConfig | None = None,
        status_callback: Callable[[dict], None] | None = None,
        *,
        context=None,
        parameter_overrides=None,
        node_name: str = "sim_arm",
    ):
        super().__init__(node_name, context=context, parameter_overrides=parameter_overrides or [])
        from perception.camera import CameraConfig, DepthCamera
        from perception.objects import ObjectDatabase
        from robot.world import PyBulletWorld

        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        self.p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.joint_names = tuple(self.p["joint_names"])
        if len(self.joint_names) != len(ARM_JOINTS):
            raise InputError(f"joint_names must name the 7 arm joints in order, got {self.joint_names}")
        rate = float(self.p["publish_rate"])
        if not rate > 0:
            raise InputError(f"publish_rate must be positive, got {rate}")
        self.db = db or ObjectDatabase.default()
        self.scene = scene or default_sim_scene(self.db)
        meshes = {o.name: self.db.mesh(o.name) for o in self.scene.objects}
        self.world = PyBulletWorld(robot, self.scene, meshes)
        self.camera = DepthCamera(camera or CameraConfig())
        self.rng = np.random.default_rng(int(self.p["seed"]))
        base = SafetyConfig() if safety is None else safety
        # The sim's checks run on the wire names, in the model's order.
        self.safety = dataclasses.replace(base, joint_names=self.joint_names)
        q0 = np.zeros(7) if initial_q is None else np.asarray(initial_q, dtype=float)
        self.world.set_configuration(q0)
        self.q = q0.copy()
        self.qd = np.zeros(7)
        self._active: Trajectory | None = None
        self._start_ns = 0
        self._collided = False
        self._last_capture = time.monotonic()  # the start-up capture comes first
        self.counts = {
            k: 0
            for k in ("received", "accepted", "executed", "rejected", "preempted", "stopped", "captures", "collisions")
        }
        self.last_rejection = ""
        self._status_callback = status_callback

        qos = QoSProfile(depth=10)
        self.joint_pub = self.create_publisher(JointState, self.p["joint_states_topic"], qos)
        self.cloud_pub = self.create_publisher(PointCloud2, self.p["cloud_topic"], qos)
        self.pose_pub = self.create_publisher(PoseStamped, self.p["pose_topic"], qos)
        self.status_pub = self.create_publisher(String, self.p["status_topic"], qos)
        self.create_subscription(JointTrajectory, self.p["trajectory_topic"], self._on_trajectory, qos)
        self.timer = self.create_timer(1.0 / rate, self._tick)
        self._startup = self.create_timer(0.5, self._startup_capture)
        self.get_logger().info(
            f"simulated PR2 up: {len(self.scene.objects)} object(s) {[o.name for o in self.scene.objects]}; "
            f"joint states on {self.p['joint_states_topic']} at {rate:g} Hz, commands on "
            f"{self.p['trajectory_topic']}, clouds on {self.p['cloud_topic']} (frame "
            f"{self._cloud_frame()}), poses on {self.p['pose_topic']}"
        )

    # -- helpers ----------------------------------------------------------------------------
    def _cloud_frame(self) -> str:
        return self.p["camera_frame"] if self.p["cloud_in_camera_frame"] else self.p["world_frame"]

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _stamp(self, ns: int):
        from builtin_interfaces.msg import Time

        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _event(self, what: str, level: str = "info") -> None:
        c = self.counts
        text = (
            f"{what} | received {c['received']}, executed {c['executed']}, rejected {c['rejected']}, "
            f"captures {c['captures']}"
        )
        # One call site per severity: rclpy refuses a severity change at the same call site.
        if level == "warning":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)
        status = {
            **self.counts,
            "event": what,
            "moving": self._active is not None,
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
        try:
            self._handle_trajectory(msg)
        except Exception as exc:  # never let one message take the node down
            self.get_logger().error(f"error while handling a trajectory: {exc!r}")

    def _handle_trajectory(self, msg: JointTrajectory) -> None:
        self.counts["received"] += 1
        try:
            if len(msg.points) == 0:
                if self._active is not None:
                    self._active = None
                    self.qd = np.zeros(7)
                self.counts["stopped"] += 1
                self._event("empty trajectory: holding the current position")
                return
            traj = cv.trajectory_from_msg(msg, self.joint_names, start=self.q)
            verdict = check_trajectory(traj, self.joint_names, self.q, self.safety)
        except Exception as exc:  # a malformed message must never take the node down
            verdict = Verdict(False, f"malformed trajectory: {exc}")
        if not verdict.ok:
            self.counts["rejected"] += 1
            self.last_rejection = verdict.reason
            self._event(f"rejected a trajectory: {verdict.reason}", "warning")
            return
        now = self._now_ns()
        stamp = cv.stamp_to_nanoseconds(msg.header.stamp)
        if self._active is not None:
            self.counts["preempted"] += 1
        self._active = traj
        self._start_ns = max(now, stamp)
        self._collided = False
        self.counts["accepted"] += 1
        self._event(f"executing a trajectory of {len(traj.times)} points over {traj.duration:.2f} s")

    # -- the 50 Hz loop -----------------------------------------------------------------------
    def _tick(self) -> None:
        try:
            self._step()
        except Exception as exc:  # keep publishing; say what went wrong
            self.get_logger().error(f"error in the control loop: {exc!r}", throttle_duration_sec=5.0)

    def _step(self) -> None:
        now = self._now_ns()
        finished = False
        traj = self._active
        if traj is not None:
            t = (now - self._start_ns) * 1e-9
            if t >= traj.duration:
                self.q, self.qd = traj.positions[-1].copy(), np.zeros(7)
                self._active, finished = None, True
            elif t >= 0:
                self.q = _interp_rows(t, traj.times, traj.positions)
                self.qd = _interp_rows(t, traj.times, traj.velocities)
            self.world.set_configuration(self.q)
            if not self._collided and self.world.in_collision():
                self._collided = True
                self.counts["collisions"] += 1
                self._event(
                    f"the arm is in collision at {np.round(self.q, 3).tolist()} (kinematic sim: it carries on)",
                    "warning",
                )
        self.joint_pub.publish(cv.joint_state_msg(self.joint_names, self.q, self.qd, self._stamp(now)))
        if finished:
            self.counts["executed"] += 1
            self.capture()
            self._event("trajectory executed; capture published")
        elif (
            self._active is None
            and self.p["idle_capture_period"] > 0
            and time.monotonic() - self._last_capture >= float(self.p["idle_capture_period"])
        ):
            self.capture()

    def _startup_capture(self) -> None:
        self.destroy_timer(self._startup)
        self.capture()
        self._event("start-up capture published")

    def capture(self) -> None:
        """Renders the wrist camera from the current configuration and publishes cloud and pose
        with one stamp (taken after the arm came to rest)."""
        T = self.world.camera_pose()
        cloud = self.camera.render(self.scene, self.db, T, self.rng)
        stamp = self._stamp(self._now_ns())
        pts = cloud.points_cam if self.p["cloud_in_camera_frame"] else cloud.points_world
        self.pose_pub.publish(cv.pose_to_msg(T, self.p["world_frame"], stamp))
        self.cloud_pub.publish(cv.points_to_cloud_msg(pts, self._cloud_frame(), stamp))
        self.counts["captures"] += 1
        self._last_capture = time.monotonic()

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()

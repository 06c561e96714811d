"""Tests of robot.ros.ros_arm.RosArm against an in-process fake arm (one rclpy context per test,
fresh domain id, localhost-only): unsafe commands are never published, stale state waits, stop
halts commanding, malformed inputs are dropped."""

import threading
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from helpers_ros import RosContext, wait_until  # noqa: E402

from robot.profile import load_profile  # noqa: E402
from robot.ros import topics  # noqa: E402
from robot.trajectory import Trajectory, time_parameterize  # noqa: E402

ARM_JOINTS = load_profile("pr2").joints

pytestmark = pytest.mark.ros

Q0 = np.array([-0.99, -0.48, -1.36, -1.33, -1.03, -1.74, 2.54])
CAM = np.array([[1.0, 0, 0, 0.5], [0, -1.0, 0, -0.3], [0, 0, -1.0, 1.2], [0, 0, 0, 1]])  # looking down


class FakeArm:
    """Publishes joint states at 50 Hz, 'executes' trajectories with their timing (jumping to the
    end when the duration is over) and then publishes a cloud in the camera frame + its pose."""

    def __init__(self, ctx: RosContext):
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState, PointCloud2
        from trajectory_msgs.msg import JointTrajectory

        from robot.ros.ros_arm import BackgroundSpinner

        self.node = n = ctx.node("fake_arm")
        self.q = Q0.copy()
        self.publishing = True
        self.override_state = None  # a JointState to publish instead of the real one
        self.received: list = []
        self._traj = None
        self.state_pub = n.create_publisher(JointState, topics.JOINT_STATES, 10)
        self.cloud_pub = n.create_publisher(PointCloud2, topics.CLOUD, 5)
        self.pose_pub = n.create_publisher(PoseStamped, topics.CAMERA_POSE, 5)
        n.create_subscription(JointTrajectory, topics.TRAJECTORY, self._on_traj, 10)
        n.create_timer(0.02, self._tick)
        self.spinner = BackgroundSpinner(n)

    def _on_traj(self, msg):
        from robot.ros.conversions import trajectory_from_msg

        self.received.append((time.monotonic(), msg))
        if msg.points:
            self._traj = (time.monotonic(), trajectory_from_msg(msg, ARM_JOINTS, start=self.q))

    def _tick(self):
        from robot.ros import conversions as cv

        now = self.node.get_clock().now()
        if self._traj is not None and time.monotonic() - self._traj[0] >= self._traj[1].duration:
            self.q = self._traj[1].positions[-1].copy()
            self._traj = None
            self.publish_capture()
        if self.publishing:
            msg = self.override_state or cv.joint_state_msg(ARM_JOINTS, self.q, np.zeros(7), now.to_msg())
            self.state_pub.publish(msg)

    def publish_capture(self, cloud_msg=None):
        from robot.ros import conversions as cv

        stamp = self.node.get_clock().now().to_msg()
        pts_cam = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.5], [0.0, 0.1, 0.6]])
        cloud = cloud_msg or cv.points_to_cloud_msg(pts_cam, "wrist_camera_optical_frame", stamp)
        cloud.header.stamp = stamp
        self.pose_pub.publish(cv.pose_to_msg(CAM, "world", stamp))
        self.cloud_pub.publish(cloud)

    def commands(self):
        return [m for _, m in self.received]


@pytest.fixture
def rig():
    from robot.ros.ros_arm import RosArm, RosArmConfig

    ctx = RosContext()
    fake = FakeArm(ctx)
    arm = RosArm.connect(RosArmConfig(state_timeout=1.0, capture_timeout=2.0, execute_margin=2.0), context=ctx.context)
    assert arm.wait_for_state(10.0), "no joint state arrived from the fake arm"
    try:
        yield arm, fake, ctx
    finally:
        arm.close()
        fake.spinner.stop()
        ctx.close()


def small_move(q, delta=0.1, joint=5):
    goal = q.copy()
    goal[joint] += delta
    return time_parameterize(np.vstack([q, goal]), np.full(7, 1.0), np.full(7, 2.0))


def test_execute_sends_a_safe_trajectory_and_waits_for_the_post_motion_capture(rig):
    arm, fake, _ = rig
    np.testing.assert_allclose(arm.configuration(), Q0)
    tr = small_move(Q0)
    assert arm.execute(tr)
    assert len(fake.commands()) == 1 and arm.counts["published"] == 1
    np.testing.assert_allclose(arm.configuration(), tr.positions[-1], atol=1e-9)
    cap = arm.capture()
    sent_at = fake.received[0][0]
    assert cap.stamp > 0 and len(cap.points_world) == 3
    # The cloud came in the optical frame; the capture holds both frames, related by the pose.
    np.testing.assert_allclose(cap.points_world, cap.points_camera @ CAM[:3, :3].T + CAM[:3, 3])
    np.testing.assert_allclose(cap.points_world[0], [0.5, -0.3, 0.7])
    assert time.monotonic() > sent_at + tr.duration


def test_unsafe_trajectories_are_not_published(rig):
    arm, fake, _ = rig
    tr = small_move(Q0)
    beyond = tr.positions.copy()
    beyond[:, 3] += 1.4  # elbow flex beyond its upper limit 0 (and far from the start)
    nan = tr.positions.copy()
    nan[2, 1] = np.nan
    far = small_move(Q0 + 0.3)  # starts 0.3 rad from the current state
    fast = Trajectory(tr.times / 20, tr.positions, tr.velocities / 20)
    for bad in (Trajectory(tr.times, beyond, tr.velocities), Trajectory(tr.times, nan, tr.velocities), far, fast):
        assert not arm.execute(bad)
    time.sleep(0.3)
    assert fake.commands() == [] and arm.counts["rejected"] == 4 and arm.counts["published"] == 0
    assert "limit" in arm.last_rejection or "accelerates" in arm.last_rejection


def test_stale_state_waits_then_refuses(rig):
    arm, fake, _ = rig
    fake.publishing = False
    time.sleep(0.7)  # older than max_state_age = 0.5 s
    # The state comes back while execute waits: the command goes out after it did.
    result = {}
    worker = threading.Thread(target=lambda: result.update(ok=arm.execute(small_move(Q0))))
    worker.start()
    time.sleep(0.4)
    assert fake.commands() == []
    resumed = time.monotonic()
    fake.publishing = True
    worker.join(timeout=10)
    assert result["ok"] and len(fake.received) == 1 and fake.received[0][0] > resumed
    # It never comes back: execute gives up after state_timeout without publishing.
    fake.publishing = False
    time.sleep(0.7)
    assert not arm.execute(small_move(fake.q))
    assert len(fake.received) == 1 and "stale" in arm.last_rejection


def test_stop_halts_commanding_and_holds_position(rig):
    from std_msgs.msg import Empty

    arm, fake, ctx = rig
    stopper = ctx.node("stopper")
    pub = stopper.create_publisher(Empty, topics.STOP, 10)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
    long = time_parameterize(
        np.vstack([Q0, Q0 + np.array([0, 0, 0, 0, 1.0, 0, 0])]), np.full(7, 0.2), np.full(7, 1.0)
    )  # about 6 s
    result = {}
    worker = threading.Thread(target=lambda: result.update(ok=arm.execute(long)))
    worker.start()
    assert wait_until(lambda: len(fake.received) == 1, 5.0)
    pub.publish(Empty())
    worker.join(timeout=long.duration / 2)
    assert not worker.is_alive() and result["ok"] is False and arm.stopped
    assert wait_until(lambda: len(fake.received) == 2, 5.0)
    hold = fake.commands()[1]
    assert len(hold.points) == 1 and list(hold.points[0].velocities) == [0.0] * 7
    # Commanding stays halted until resume().
    assert not arm.execute(small_move(arm.configuration()))
    time.sleep(0.2)
    assert len(fake.received) == 2
    arm.resume()
    fake._traj = None  # the fake forgets the interrupted motion (a controller would hold too)
    assert arm.execute(small_move(arm.configuration(), delta=0.02))
    assert len(fake.received) == 3


def test_malformed_cloud_and_joint_state_are_dropped(rig):
    from robot.ros import conversions as cv

    arm, fake, _ = rig
    first = arm.capture() if arm.counts["captures"] else None
    bad = cv.points_to_cloud_msg(np.zeros((5, 3)), "world", 0.0)
    bad.fields = bad.fields[:2]  # no z
    before = arm.counts["captures"]
    fake.publish_capture(bad)
    assert wait_until(lambda: arm.counts["bad_clouds"] >= 1, 5.0)
    assert arm.counts["captures"] == before and (first is None or arm.capture() is first)
    good_q = arm.configuration()
    fake.override_state = cv.joint_state_msg(ARM_JOINTS, np.full(7, np.nan), None, 0.0)
    assert wait_until(lambda: arm.counts["bad_states"] >= 3, 5.0)
    np.testing.assert_allclose(arm._q, good_q)
    fake.override_state = None

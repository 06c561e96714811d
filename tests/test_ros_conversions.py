"""Tests of robot.ros.conversions: readers on plain stand-ins, round trips through real messages."""

from types import SimpleNamespace

import numpy as np
import pytest
from helpers_ros import cloud

from nvp.errors import InputError
from robot.profile import load_profile
from robot.ros import conversions as cv
from robot.trajectory import time_parameterize

ARM_JOINTS = load_profile("pr2").joints


def test_cloud_reader_handles_extra_fields_padding_endianness_and_float64():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-2, 2, size=(60, 3)).astype(np.float32).astype(float)
    for kw in (
        {},
        {"extra": 20},
        {"extra": 4, "pad": 12, "height": 6},
        {"big_endian": True, "extra": 4},
        {"dtype": "f8", "extra": 8},
    ):
        got = cv.cloud_msg_to_points(cloud(pts, **kw))
        np.testing.assert_array_equal(got, pts, err_msg=str(kw))


def test_cloud_reader_drops_or_keeps_non_finite_points():
    pts = np.array([[0.0, 0.0, 1.0], [np.nan, np.nan, np.nan], [1.0, np.inf, 2.0], [0.5, 0.5, 0.5]])
    msg = cloud(pts, dense=False)
    np.testing.assert_array_equal(cv.cloud_msg_to_points(msg), pts[[0, 3]])
    assert cv.cloud_msg_to_points(msg, keep_non_finite=True).shape == (4, 3)


def test_cloud_reader_rejects_malformed_layouts():
    msg = cloud(np.zeros((4, 3)))
    msg.fields = msg.fields[:2]
    with pytest.raises(InputError, match="no z field"):
        cv.cloud_msg_to_points(msg)
    msg = cloud(np.zeros((4, 3)))
    msg.data = msg.data[:-1]
    with pytest.raises(InputError, match="data bytes"):
        cv.cloud_msg_to_points(msg)
    msg = cloud(np.zeros((4, 3)))
    msg.point_step = 8  # z at offset 8 no longer fits
    with pytest.raises(InputError, match="does not fit"):
        cv.cloud_msg_to_points(msg)
    msg = cloud(np.zeros((4, 3)))
    msg.fields[0] = SimpleNamespace(name="x", offset=0, datatype=2, count=1)  # uint8 x
    with pytest.raises(InputError, match="float32 or float64"):
        cv.cloud_msg_to_points(msg)


def test_joint_state_arrays_reorder_and_ignore_other_joints():
    names = ["head_pan_joint", *reversed(ARM_JOINTS)]
    msg = SimpleNamespace(name=names, position=list(range(8)), velocity=[0.5] * 8)
    pos, vel = cv.joint_state_arrays(msg, ARM_JOINTS)
    np.testing.assert_array_equal(pos, np.arange(7, 0, -1))
    np.testing.assert_array_equal(vel, np.full(7, 0.5))
    assert cv.joint_state_dict(msg)["head_pan_joint"] == 0.0
    with pytest.raises(InputError, match="lacks"):
        cv.joint_state_arrays(SimpleNamespace(name=names[:4], position=[0.0] * 4, velocity=[]), ARM_JOINTS)
    with pytest.raises(InputError, match="positions"):
        cv.joint_state_arrays(SimpleNamespace(name=names, position=[0.0] * 3, velocity=[]), ARM_JOINTS)


@pytest.mark.ros
class TestMessages:
    @pytest.fixture(autouse=True)
    def _msgs(self):
        pytest.importorskip("sensor_msgs.msg")
        pytest.importorskip("trajectory_msgs.msg")

    def test_cloud_round_trip(self):
        rng = np.random.default_rng(1)
        pts = rng.uniform(-1, 1, size=(19200, 3))
        msg = cv.points_to_cloud_msg(pts, "world", 12.25)
        assert (msg.point_step, msg.width, msg.height, msg.header.frame_id) == (12, 19200, 1, "world")
        assert cv.stamp_to_seconds(msg.header.stamp) == 12.25
        np.testing.assert_allclose(cv.cloud_msg_to_points(msg), pts, atol=1e-6)
        assert cv.cloud_msg_to_points(cv.points_to_cloud_msg(np.zeros((0, 3)), "world", 0.0)).shape == (0, 3)

    def test_trajectory_round_trip_and_reordering(self):
        rng = np.random.default_rng(2)
        W = rng.uniform(-1, 0, size=(3, 7))
        tr = time_parameterize(W, np.full(7, 1.0), np.full(7, 2.0))
        msg = cv.trajectory_to_msg(tr, ARM_JOINTS)
        assert cv.stamp_to_nanoseconds(msg.header.stamp) == 0  # start on receipt
        back = cv.trajectory_from_msg(msg, ARM_JOINTS)
        np.testing.assert_allclose(back.times, tr.times, atol=1e-9)
        np.testing.assert_array_equal(back.positions, tr.positions)
        np.testing.assert_array_equal(back.velocities, tr.velocities)
        # A message naming the joints in another order is read back into the arm's order.
        perm = [6, 0, 5, 1, 4, 2, 3]
        msg2 = cv.trajectory_to_msg(
            type(tr)(tr.times, tr.positions[:, perm], tr.velocities[:, perm]), [ARM_JOINTS[i] for i in perm]
        )
        np.testing.assert_array_equal(cv.trajectory_from_msg(msg2, ARM_JOINTS).positions, tr.positions)

    def test_trajectory_from_msg_prepends_the_start_and_estimates_missing_velocities(self):
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        msg = JointTrajectory()
        msg.joint_names = list(ARM_JOINTS)
        msg.points = [JointTrajectoryPoint(positions=[1.0] * 7, time_from_start=cv.seconds_to_duration(2.0))]
        tr = cv.trajectory_from_msg(msg, ARM_JOINTS, start=np.zeros(7))
        np.testing.assert_allclose(tr.times, [0.0, 2.0])
        np.testing.assert_allclose(tr.positions, [[0.0] * 7, [1.0] * 7])
        np.testing.assert_allclose(tr.velocities[1], np.full(7, 0.5))
        msg.joint_names = ["elbow", *ARM_JOINTS[1:]]
        with pytest.raises(InputError, match="unknown"):
            cv.trajectory_from_msg(msg, ARM_JOINTS)

    def test_joint_state_and_pose_round_trip(self):
        from scipy.spatial.transform import Rotation

        q = np.linspace(-1, 1, 7)
        msg = cv.joint_state_msg(ARM_JOINTS, q, -q, 3.5)
        pos, vel = cv.joint_state_arrays(msg, ARM_JOINTS)
        np.testing.assert_array_equal(pos, q)
        np.testing.assert_array_equal(vel, -q)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("zyx", [0.3, -1.1, 2.0]).as_matrix()
        T[:3, 3] = [0.5, -0.2, 1.1]
        pmsg = cv.pose_to_msg(T, "world", 7.000000001)
        np.testing.assert_allclose(cv.pose_from_msg(pmsg), T, atol=1e-12)
        assert cv.stamp_to_nanoseconds(pmsg.header.stamp) == 7_000_000_001
        pmsg.pose.orientation.w = float("nan")
        with pytest.raises(InputError):
            cv.pose_from_msg(pmsg)

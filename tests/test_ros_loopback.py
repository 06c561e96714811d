"""Two-process loopback tests: the simulated PR2 node in one process, a planner side in another,
talking over Fast DDS with localhost-only discovery on a fresh ROS_DOMAIN_ID per test. Every
child runs in its own process group and is stopped (SIGINT, then SIGKILL) in teardown."""

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from helpers_ros import (  # noqa: E402
    RosContext,
    fresh_domain_id,
    probe_planner_args,
    read_json,
    ros_env,
    start,
    wait_until,
)

from robot.profile import load_profile  # noqa: E402
from robot.ros import topics  # noqa: E402

ARM_JOINTS = load_profile("pr2").joints
READY_Q = load_profile("pr2").ready_q

pytestmark = pytest.mark.ros

SIM = ["-m", "launch_scripts.ros_sim_arm", "--initial-q=" + ",".join(map(str, READY_Q))]


def domain_processes(domain_id: int) -> list[int]:
    """PIDs of live launch_scripts.ros_* processes running on ``domain_id``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes()
            env = (d / "environ").read_bytes()
            state = (d / "stat").read_text().split()[2]
        except OSError:
            continue
        if b"launch_scripts." in cmd and f"ROS_DOMAIN_ID={domain_id}\0".encode() in env and state != "Z":
            out.append(int(d.name))
    return out


@pytest.mark.parametrize("robot", ["pr2", "ur5"])
def test_planner_process_commands_the_sim_process_and_gets_a_decision(tmp_path, procs, robot):
    # The PR2 with no robot options (the defaults); the UR5 (6 joints, its own controller topic)
    # through --robot, given to both processes.
    profile = load_profile(robot)
    sim = (
        SIM if robot == "pr2" else [*SIM[:2], f"--robot={robot}", "--initial-q=" + ",".join(map(str, profile.ready_q))]
    )
    robot_args = [] if robot == "pr2" else [f"--robot={robot}"]
    domain = fresh_domain_id()
    env = ros_env(domain)
    # The decision topic is recorded by a third process (a listener inside the pytest process
    # missed it when many other ROS tests had run before in the same process).
    decisions = tmp_path / "decisions.txt"
    procs.append(
        start(
            [str(Path(__file__).with_name("ros_recorder.py")), topics.DECISIONS, str(decisions)],
            env,
            tmp_path / "recorder.log",
        )
    )
    assert wait_until(lambda: Path(str(decisions) + ".ready").exists(), 30.0), (tmp_path / "recorder.log").read_text()
    status = tmp_path / "sim.json"
    procs.append(start([*sim, "--status-file", str(status)], env, tmp_path / "sim.log"))
    result = tmp_path / "result.json"
    planner = start(probe_planner_args(result, 5.0, *robot_args), env, tmp_path / "planner.log")
    procs.append(planner)
    planner.wait(timeout=90)
    logs = (tmp_path / "planner.log").read_text() + (tmp_path / "sim.log").read_text()
    assert planner.returncode == 0, logs
    res = read_json(result)
    assert res["executed"] and res["decision"] == "probe"
    np.testing.assert_allclose(res["configuration"], res["target"], atol=1e-6)
    assert res["second_stamp"] > res["first_stamp"] and res["second_points"] > 1000
    # The one object stands at (0.55, -0.30) on the 0.65 m table: its points' centroid is there.
    assert res["object_points"] > 100
    np.testing.assert_allclose(res["centroid"][:2], [0.55, -0.30], atol=0.05)
    assert wait_until(lambda: (read_json(status) or {}).get("executed") == 1, 10.0), logs
    counts = read_json(status)
    assert (counts["received"], counts["accepted"], counts["executed"], counts["rejected"]) == (1, 1, 1, 0), logs
    assert wait_until(lambda: decisions.exists() and decisions.read_text().strip(), 10.0), logs
    assert json.loads(decisions.read_text().splitlines()[0])["decision"] == "probe"
    # The profile's chain and controller topic on both sides (the PR2's: /r_arm_controller/...).
    assert len(res["configuration"]) == profile.dof
    assert f"commands on {topics.trajectory_topic(profile)}" in logs


def test_sim_rejects_unsafe_commands_and_executes_safe_ones(tmp_path, procs):
    from trajectory_msgs.msg import JointTrajectory

    from robot.ros import conversions as cv
    from robot.ros.ros_arm import RosArm, RosArmConfig
    from robot.trajectory import Trajectory, time_parameterize

    domain = fresh_domain_id()
    status = tmp_path / "sim.json"
    procs.append(
        start(
            [*SIM, "--status-file", str(status), "-p", "cloud_in_camera_frame:=true"],
            ros_env(domain),
            tmp_path / "sim.log",
        )
    )
    ctx = RosContext(domain)
    arm = None
    try:
        arm = RosArm.connect(RosArmConfig(state_timeout=2.0, capture_timeout=10.0), context=ctx.context)
        assert arm.wait_for_state(60.0), (tmp_path / "sim.log").read_text()
        q = arm.configuration()
        np.testing.assert_allclose(q, READY_Q, atol=1e-9)
        raw = ctx.node("raw_commander").create_publisher(JointTrajectory, topics.TRAJECTORY, 10)
        assert wait_until(lambda: raw.get_subscription_count() > 0, 10.0)
        # Bypassing RosArm: beyond the elbow's limit, then an unknown joint, then NaN.
        beyond = Trajectory(np.array([0.0, 2.0]), np.vstack([q, q + [0, 0, 0, 1.5, 0, 0, 0]]), np.zeros((2, 7)))
        raw.publish(cv.trajectory_to_msg(beyond, ARM_JOINTS))
        unknown = cv.trajectory_to_msg(
            Trajectory(np.array([0.5]), q[None], np.zeros((1, 7))), ["r_elbow_joint", *ARM_JOINTS[1:]]
        )
        raw.publish(unknown)
        nan = cv.trajectory_to_msg(Trajectory(np.array([0.5]), np.full((1, 7), np.nan), np.zeros((1, 7))), ARM_JOINTS)
        raw.publish(nan)
        assert wait_until(lambda: (read_json(status) or {}).get("rejected") == 3, 15.0), (
            tmp_path / "sim.log"
        ).read_text()
        time.sleep(0.2)
        np.testing.assert_allclose(arm.configuration(), q, atol=1e-9)
        # A safe one through RosArm: executed, and a post-motion cloud (in the camera frame) comes back.
        goal = q + np.array([0.1, 0, 0, 0, 0, 0.1, 0])
        tr = time_parameterize(np.vstack([q, goal]), np.full(7, 1.0), np.full(7, 2.0))
        assert arm.execute(tr)
        np.testing.assert_allclose(arm.configuration(), goal, atol=1e-6)
        cap = arm.capture()
        assert len(cap.points_world) > 1000
        np.testing.assert_allclose(
            cap.points_world, cap.points_camera @ cap.camera_pose[:3, :3].T + cap.camera_pose[:3, 3], atol=1e-9
        )
        assert np.all(cap.points_camera[:, 2] > 0)  # in front of the camera
        assert np.median(cap.points_world[:, 2]) == pytest.approx(0.65, abs=0.1)  # mostly the table top
        # The sim writes its status file just after publishing the capture.
        assert wait_until(lambda: (read_json(status) or {}).get("executed") == 1, 10.0)
        counts = read_json(status)
        assert (counts["accepted"], counts["executed"], counts["rejected"]) == (1, 1, 3)
    finally:
        if arm is not None:
            arm.close()
        ctx.close()


def test_demo_shuts_both_processes_down_on_sigint(tmp_path, procs):
    import signal

    domain = fresh_domain_id()
    result = tmp_path / "result.json"
    demo = start(
        [
            "-m",
            "launch_scripts.cli",
            "ros2",
            "demo",
            "--runner",
            "probe",
            "--domain-id",
            str(domain),
            "--keep-sim",
            "--result-json",
            str(result),
        ],
        ros_env(domain),
        tmp_path / "demo.log",
    )
    procs.append(demo)
    assert wait_until(lambda: read_json(result) is not None, 90.0), (tmp_path / "demo.log").read_text()
    assert read_json(result)["executed"]
    assert len(domain_processes(domain)) >= 2  # the demo and the simulated arm it keeps running
    os.kill(demo.pid, signal.SIGINT)
    demo.wait(timeout=30)
    assert demo.returncode == 130, (tmp_path / "demo.log").read_text()
    assert wait_until(lambda: not domain_processes(domain), 10.0), domain_processes(domain)

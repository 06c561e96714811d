"""The whole Algorithm 1 over ROS 2: the simulated-PR2 process and the planner process on
loopback (a fresh ROS_DOMAIN_ID), a one-object scene, small models (``--quick``)."""

import json

import numpy as np
import pytest

pytest.importorskip("rclpy")

from helpers_ros import RosContext, fresh_domain_id, ros_env, start, wait_until  # noqa: E402

from robot.profile import load_profile  # noqa: E402
from robot.ros import topics  # noqa: E402

READY_Q = load_profile("pr2").ready_q

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_short_episode_over_ros_ends_with_a_decision(small_objects, tmp_path, procs):
    from std_msgs.msg import String

    from robot.ros.planner_node import report_qos
    from robot.ros.ros_arm import BackgroundSpinner

    objects = small_objects("handlebottle", "mug", "cerealbox")
    # Train the small models before the clock starts (the planner process then loads them).
    from planning.episode.detection_stack import database_and_config, load_detection_stack

    db, cfg = database_and_config(str(objects), "handlebottle", quick=True)
    load_detection_stack(db, cfg, progress=False, workers=1).ensure_solved()

    domain = fresh_domain_id()
    env = ros_env(domain)
    ctx = RosContext(domain)
    decisions = []
    try:
        listener = ctx.node("decision_listener")
        listener.create_subscription(String, topics.DECISIONS, lambda m: decisions.append(m.data), report_qos())
        spinner = BackgroundSpinner(listener)
        status = tmp_path / "sim.json"
        procs.append(
            start(
                [
                    "-m",
                    "launch_scripts.ros_sim_arm",
                    "--initial-q=" + ",".join(map(str, READY_Q)),
                    "--status-file",
                    str(status),
                ],
                env,
                tmp_path / "sim.log",
            )
        )
        result = tmp_path / "result.json"
        planner = start(
            [
                "-m",
                "launch_scripts.ros_planner",
                "--runner",
                "episode",
                "--quick",
                "--objects",
                str(objects),
                "--interest",
                "handlebottle",
                "--result-json",
                str(result),
            ],
            env,
            tmp_path / "planner.log",
        )
        procs.append(planner)
        planner.wait(timeout=300)
        logs = (tmp_path / "planner.log").read_text()[-4000:] + (tmp_path / "sim.log").read_text()[-2000:]
        assert planner.returncode == 0, logs
        res = json.loads(result.read_text())
        assert res["executed"], logs
        assert len(res["decisions"]) == 1 and res["decisions"][0]["decision"] is not None, res
        np.testing.assert_allclose(res["decisions"][0]["centroid"][:2], [0.55, -0.30], atol=0.05)
        assert wait_until(lambda: decisions, 10.0), logs
        assert json.loads(decisions[-1])["decision"] == res["decisions"][0]["decision"]
        # The sim received the planner's trajectories, accepted and executed every one.
        counts = json.loads(status.read_text())
        assert counts["received"] >= 1 and counts["executed"] == counts["accepted"] == counts["received"], counts
        assert counts["rejected"] == 0, counts
        spinner.stop()
    finally:
        ctx.close()

"""The fault matrix: short Algorithm-1 episodes over ROS 2 on loopback (sim and planner processes,
``--quick`` models, one object) with the simulated arm injecting faults (``--faults``), a third
process recording every command with the state it was sent from.

Each case asserts the outcome — the episode finished with a decision, or stopped with the named
status — and re-checks every recorded trajectory with the safety layer (limits, timing, start
within tolerance of a valid joint state that was fresh when the command went out). To keep the
matrix within a few minutes on 2 cores, fault classes share episodes: the message faults
(captures and joint states) in one, the arm's misbehaviour (stops part way, ignored commands,
missed goals, silences, and a real kill and restart of the sim process) in another, and one short
episode each for an arm that never comes back, a camera clock the planner cannot trust and one
that drifts until it cannot.
"""

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from helpers_ros import fresh_domain_id, read_json, ros_env, start, wait_until  # noqa: E402

from robot.profile import load_profile  # noqa: E402
from robot.ros.safety import SafetyConfig, check_trajectory  # noqa: E402
from robot.trajectory import Trajectory  # noqa: E402

READY_Q = load_profile("pr2").ready_q
HERE = Path(__file__).resolve().parent

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# Short timeouts so that a missed arrival or a lost capture costs seconds, not tens of seconds.
PLANNER_PARAMS = ["execute_margin:=1.5", "capture_timeout:=3.0", "arm_timeout:=20.0"]

MESSAGE_FAULTS = (
    "drop_cloud:0.15,drop_pose:0.1,dup_cloud:0.3,dup_pose:0.3,reorder:0.2,delay_cloud:0.05-0.4,delay_pose:0.2@0.3,"
    "nan_cloud:0.1,empty_cloud:0.1,frame_cloud:0.1,big_cloud:0.1,fields_cloud:0.1,"
    "missing_joint:0.05,nan_joint:0.05,limit_joint:0.05,stall_joint_states:1.5@0.3"
)
# The draws are per command, so the seeds fix the order: seed 1 (the first sim) gives offset, -,
# ignore, -, then the kill; seed 1119 (the restarted sim) stop, -, ignore, -, gone, -, -, -, -,
# gone. A fault never strikes twice in a row there, so every miss is recovered by one re-plan.
ARM_FAULTS = "arm_stop:0.5@0.2,arm_ignore:0.15,arm_offset:0.1@0.2,arm_gone:2.0@0.1"


@pytest.fixture(scope="module")
def objects(small_objects):
    objs = small_objects("handlebottle", "mug", "cerealbox")
    # Train the small models before the clock starts (the planner processes then load them).
    from planning.episode.detection_stack import database_and_config, load_detection_stack

    db, cfg = database_and_config(str(objs), "handlebottle", quick=True)
    load_detection_stack(db, cfg, progress=False, workers=1).ensure_solved()
    return objs


def records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def sim_command(faults: str, status: Path, q=READY_Q, extra=(), seed=3) -> list[str]:
    return [
        "-m",
        "launch_scripts.ros_sim_arm",
        "--initial-q=" + ",".join(map(str, q)),
        "--status-file",
        str(status),
        f"--faults={faults}",
        f"--fault-seed={seed}",
        *extra,
    ]


def run_case(tmp_path, procs, objects, faults, planner_params=(), sim_extra=(), during=None, timeout=240, seed=3):
    """Recorder, sim (injecting ``faults``) and planner; returns (result, traffic records, sim status, logs)."""
    domain = fresh_domain_id()
    env = ros_env(domain)
    traffic = tmp_path / "traffic.jsonl"
    procs.append(start([str(HERE / "ros_traffic.py"), str(traffic)], env, tmp_path / "recorder.log"))
    assert wait_until(lambda: Path(str(traffic) + ".ready").exists(), 30.0), (tmp_path / "recorder.log").read_text()
    result = tmp_path / "result.json"
    merged = {p.split(":=")[0]: p for p in (*PLANNER_PARAMS, *planner_params)}  # a case's own value wins
    params = [x for p in merged.values() for x in ("-p", p)]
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
            *params,
        ],
        env,
        tmp_path / "planner.log",
    )
    procs.append(planner)
    # The arm comes up only once the recorder sees the planner's command publisher (the planner
    # commands nothing before it has joint states), so that every command is recorded.
    assert wait_until(lambda: Path(str(traffic) + ".planner").exists(), 60.0), (tmp_path / "planner.log").read_text()
    status = tmp_path / "sim.json"
    sim = start(sim_command(faults, status, extra=sim_extra, seed=seed), env, tmp_path / "sim.log")
    procs.append(sim)
    if during is not None:
        during(sim, status, env, procs)
    planner.wait(timeout=timeout)

    def logs() -> str:
        return "\n".join(
            f"--- {name}\n" + (tmp_path / name).read_text()[-6000:]
            for name in ("planner.log", "sim.log", "sim2.log")
            if (tmp_path / name).exists()
        )

    res = read_json(result)
    assert res is not None, f"exit {planner.returncode}\n{logs()}"
    wait_until(
        lambda: any(
            r["kind"] == "status" and r["data"].get("phase") in ("finished", "stopped") for r in records(traffic)
        ),
        10.0,
    )
    return res, records(traffic), read_json(status) or {}, logs()


def assert_every_command_safe(traffic: list[dict], logs: str, restart: tuple[int, list] | None = None) -> int:
    """Re-checks every recorded trajectory; returns how many there were.

    The recorder may hear the sim later than the planner does (discovery): a first command it
    records with no joint state heard yet is checked against the configuration every case's first
    sim starts at (READY_Q) — the sim rests there until it executes a command.

    ``restart``: (commands recorded before the sim was restarted, the configuration it was
    restarted at). The recorder may hear the new sim later than the planner does; until it does,
    a command after the restart (at most two: the first, and its re-plan if the kill cut the one
    before short) is checked against that configuration — the new sim rests there until it
    executes one —, not against the recorder's stale state.
    """
    safety = SafetyConfig()
    trajectories = [r for r in traffic if r["kind"] == "trajectory"]
    substituted = 0
    for k, r in enumerate(trajectories):
        assert "error" not in r, (k, r["error"])
        state, age = r["state"], r["state_age"]
        if restart is not None and k >= restart[0] - 1 and (age is None or age > 0.75) and substituted < 2:
            state, age = restart[1], 0.0
            substituted += 1
        elif k == 0 and state is None:
            state, age = list(READY_Q), 0.0
        assert state is not None, f"command {k} went out with no valid joint state on the wire\n{logs}"
        # Fresh when sent: the planner's max_state_age (0.5 s), plus delivery jitter between processes.
        assert age <= 0.5 + 0.25, f"command {k} went out from a {age:.2f} s old state\n{logs}"
        traj = Trajectory(np.array(r["times"]), np.array(r["positions"]), np.array(r["velocities"]))
        verdict = check_trajectory(traj, r["names"], np.array(state), safety)
        assert verdict, f"command {k} fails the safety checks: {verdict.reason}\n{logs}"
    return len(trajectories)


def phases(traffic: list[dict]) -> list[str]:
    return [r["data"].get("phase") for r in traffic if r["kind"] == "status" and "phase" in r["data"]]


def assert_finished_with_a_decision(res, logs):
    assert res["status"] == "finished", f"{res}\n{logs}"
    assert len(res["decisions"]) == 1 and res["decisions"][0]["decision"] is not None, f"{res}\n{logs}"
    np.testing.assert_allclose(res["decisions"][0]["centroid"][:2], [0.55, -0.30], atol=0.05)


def test_message_faults_captures_and_joint_states(objects, tmp_path, procs):
    res, traffic, sim, logs = run_case(
        tmp_path,
        procs,
        objects,
        MESSAGE_FAULTS,
        # Six in ten clouds are faulted here and delayed captures go stale, so three 3-s waits in a row
        # can all come back empty (seen once in a clean CI run): longer waits, the same faults.
        planner_params=["max_cloud_points:=200000", "capture_timeout:=8.0"],
        sim_extra=["-p", "fault_big_cloud_points:=200001"],
    )
    assert_finished_with_a_decision(res, logs)
    assert assert_every_command_safe(traffic, logs) >= 2
    injected = sim["faults"]
    assert sum(injected.values()) > 20 and len(injected) >= 8, injected
    faults = " | ".join(res["faults"])
    for dropped in ("dropped a joint state", "dropped a cloud"):
        assert dropped in faults, faults
    # Each fault kind is logged once, not once per message: a few dozen lines, not hundreds.
    planner_log = [line for line in (tmp_path / "planner.log").read_text().splitlines() if line.startswith("[")]
    for what in ("non-finite position", "lacks the arm joint", "outside its limits"):
        assert sum(what in line for line in planner_log) == 1, what
    assert sum(res["faults"].values()) > 3 * len(res["faults"]), res["faults"]


def test_arm_faults_and_a_killed_and_restarted_sim(objects, tmp_path, procs):
    restart: list = []

    def kill_and_restart(sim, status, env, procs):
        # Once the arm has executed a few commands and rests, kill the sim process outright and
        # start a new one where the arm was.
        assert wait_until(
            lambda: (read_json(status) or {}).get("executed", 0) >= 3 and not read_json(status)["moving"], 150.0
        ), (tmp_path / "sim.log").read_text()[-3000:]
        q = read_json(status)["configuration"]
        os.killpg(sim.pid, signal.SIGKILL)
        sim.wait()
        restart.append((sum(r["kind"] == "trajectory" for r in records(tmp_path / "traffic.jsonl")), q))
        time.sleep(7.0)  # longer than the planner's state_timeout (5 s): it must hold, not just wait
        procs.append(start(sim_command(ARM_FAULTS, tmp_path / "sim2.json", q=q, seed=1119), env, tmp_path / "sim2.log"))

    res, traffic, sim, logs = run_case(tmp_path, procs, objects, ARM_FAULTS, during=kill_and_restart, seed=1)
    assert_finished_with_a_decision(res, logs)
    assert assert_every_command_safe(traffic, logs, restart[0]) >= 3
    seen = phases(traffic)
    assert "arm_lost" in seen and "arm_back" in seen, seen
    faults = " | ".join(res["faults"])
    assert "missed arrival" in faults and "the arm is gone" in faults, faults
    injected = {**sim.get("faults", {}), **(read_json(tmp_path / "sim2.json") or {}).get("faults", {})}
    # arm_gone comes 5th after the restart: not every episode gets that far (test 3 has it for sure).
    assert {"arm_stop", "arm_offset", "arm_ignore"} <= set(injected), injected


def test_an_arm_that_does_not_come_back_stops_the_episode(objects, tmp_path, procs):
    res, traffic, _, logs = run_case(
        tmp_path, procs, objects, "arm_gone:1000", planner_params=["arm_timeout:=3.0"], timeout=120
    )
    assert res["status"] == "arm_lost" and not res["executed"], f"{res}\n{logs}"
    assert "did not come back" in res["reason"]
    # One motion (the arm never heard it), then nothing but the hold when the episode stopped.
    assert assert_every_command_safe(traffic, logs) == 1
    assert [r["kind"] for r in traffic if r["kind"] != "status"][-1] == "stop"  # stale state: an empty trajectory
    assert phases(traffic)[-2:] == ["arm_lost", "stopped"], phases(traffic)


def test_a_camera_clock_drifting_at_a_rate_is_trusted_until_it_is_off_then_stops_with_no_capture(
    objects, tmp_path, procs
):
    # 2 s per s from the first motion: the capture before it is on time and taken; every capture
    # after that motion (which takes well over 0.5 s) is more than max_clock_skew (1 s) behind.
    res, traffic, sim, logs = run_case(tmp_path, procs, objects, "clock_rate:-2.0", timeout=120)
    assert res["status"] == "no_capture" and not res["executed"], f"{res}\n{logs}"
    assert "behind this clock" in " | ".join(res["faults"]), res["faults"]
    assert assert_every_command_safe(traffic, logs) >= 2  # the motion, then the hold at the stop
    trajectories = [r for r in traffic if r["kind"] == "trajectory"]
    assert len(trajectories[0]["positions"]) > 1, "the first capture was used: a motion went out"
    assert sim["captures"] >= 3 and phases(traffic)[-1] == "stopped"


def test_a_camera_clock_off_the_arms_stops_with_no_capture(objects, tmp_path, procs):
    res, traffic, sim, logs = run_case(tmp_path, procs, objects, "clock_drift:-3.0", timeout=120)
    assert res["status"] == "no_capture" and not res["executed"], f"{res}\n{logs}"
    assert "behind this clock" in " | ".join(res["faults"]), res["faults"]
    # Nothing commanded without a capture but the hold (one point, where the arm is) at the stop.
    assert assert_every_command_safe(traffic, logs) == 1
    (hold,) = [r for r in traffic if r["kind"] == "trajectory"]
    np.testing.assert_allclose(hold["positions"], [hold["state"]], atol=1e-6)
    assert sim["captures"] >= 3 and phases(traffic)[-1] == "stopped"

"""WireRig's fault handling with stand-ins for the arm rig and the arm (no ROS, no planner)."""

from types import SimpleNamespace

import numpy as np
import pytest

from planning.episode.wire_rig import MISSED, EpisodeStopped, WireRig
from robot.ros import ArmConnectionError


class FakeArm:
    def __init__(self, alive=True, comes_back=True):
        self._alive, self.comes_back, self.stopped = alive, comes_back, False
        self.notes: list[str] = []
        self.captures: list = []

    def alive(self):
        return self._alive

    def wait_for_arm(self, timeout=None):
        self._alive = self.comes_back
        return self.comes_back

    def capture(self):
        if not self.captures:
            raise ArmConnectionError("no matching cloud and pose")
        return self.captures.pop(0)

    def note_fault(self, text, level="warning"):
        self.notes.append(text)


class FakeRig:
    """Plays back move outcomes; ``None`` raises ArmConnectionError (the arm went away)."""

    def __init__(self, arm, outcomes):
        self.arm, self.outcomes, self.calls = arm, list(outcomes), 0

    def move_to_viewpoint(self, center, direction, rho, min_rho=None):
        self.calls += 1
        ok = self.outcomes.pop(0)
        if ok is None:
            self.arm._alive = False
            raise ArmConnectionError("no fresh joint state")
        return SimpleNamespace(success=ok, reason="" if ok else MISSED)

    look_at = None


class Statuses:
    def __init__(self):
        self.seen = []

    def status(self, data):
        self.seen.append(data["phase"])


def move(rig):
    return rig.move_to_viewpoint(np.zeros(3), np.array([1.0, 0, 0]), 0.5)


def test_a_missed_arrival_is_replanned_a_bounded_number_of_times():
    arm = FakeArm()
    rig = WireRig(FakeRig(arm, [False, True]), arm, move_tries=2)
    assert move(rig).success and rig.rig.calls == 2 and rig.retries == 1
    rig = WireRig(FakeRig(arm, [False, False, True]), arm, move_tries=2)
    m = move(rig)
    assert not m.success and m.reason == MISSED and rig.rig.calls == 2  # given up: the episode masks it
    unreachable = FakeRig(arm, [True])
    unreachable.move_to_viewpoint = lambda *a, **k: SimpleNamespace(success=False, reason="IK: no solution")
    assert not move(WireRig(unreachable, arm, move_tries=3)).success  # not a miss: no retry


def test_a_lost_arm_is_held_for_and_resumed_or_the_episode_stops():
    arm, statuses = FakeArm(), Statuses()
    rig = WireRig(FakeRig(arm, [None, True]), arm, statuses)
    assert move(rig).success and statuses.seen == ["arm_lost", "arm_back"] and rig.holds == 1
    arm, statuses = FakeArm(comes_back=False), Statuses()
    with pytest.raises(EpisodeStopped) as stop:
        move(WireRig(FakeRig(arm, [None]), arm, statuses))
    assert stop.value.status == "arm_lost" and statuses.seen == ["arm_lost"]


def test_a_lost_capture_is_waited_for_then_the_episode_stops_and_a_stop_request_ends_it():
    arm = FakeArm()
    arm.captures = ["later"]
    rig = WireRig(FakeRig(arm, []), arm, capture_tries=3)
    orig = arm.capture
    calls = []

    def flaky():
        calls.append(1)
        if len(calls) < 3:
            raise ArmConnectionError("no matching cloud and pose")
        return orig()

    arm.capture = flaky
    assert rig.capture() == "later" and len(calls) == 3
    assert sum("no capture" in n for n in arm.notes) == 2
    with pytest.raises(EpisodeStopped) as stop:
        rig.capture()
    assert stop.value.status == "no_capture"
    arm.stopped = True
    with pytest.raises(EpisodeStopped) as stop:
        move(WireRig(FakeRig(arm, [True]), arm))
    assert stop.value.status == "stop_requested"

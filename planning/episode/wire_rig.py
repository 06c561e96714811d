"""The episode's rig over the ROS 2 wire: what the planner does when the arm, the camera or the
network misbehave (``planning.episode.run.ros_runner`` wraps its :class:`ArmRig` in it).

* A missed arrival (the arm stopped part way, ignored the command, ended off its goal, or the
  command was refused) is re-planned from the state the arm reports, up to ``move_tries`` times
  in all; then the move fails and the episode masks the viewpoint for the object, as it does
  with an unreachable one.
* A lost capture is waited for again (the next capture) up to ``capture_tries`` times; then the
  episode stops with status ``no_capture``.
* When the arm is gone (no fresh joint state) the rig holds — commands nothing —, publishes the
  status ``arm_lost``, and resumes (``arm_back``) when the arm and a capture come back, or stops
  the episode with status ``arm_lost`` after the arm's ``arm_timeout``.
* A stop request (the stop topic) ends the episode with status ``stop_requested``.

Every trajectory still goes through the arm's own safety checks (``RosArm.execute``); this rig
never commands anything itself. Each fault is counted and logged once by the arm
(``note_fault``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from nvp.errors import NvpError
from planning.motion.rig import ArmRig, RigMove
from robot.arm_interface import Capture
from robot.ros import ArmConnectionError

T = TypeVar("T")

MISSED = "the arm did not complete the trajectory"  # ArmRig's reason when execute() returned False


class EpisodeStopped(NvpError):
    """The episode cannot go on over the wire; ``status`` names why (``arm_lost``, ``no_capture``,
    ``stop_requested``)."""

    def __init__(self, status: str, reason: str) -> None:
        super().__init__(f"{status}: {reason}")
        self.status, self.reason = status, reason


@runtime_checkable
class WireArm(Protocol):
    """What the rig needs of the arm on the wire (``robot.ros.ros_arm.RosArm``)."""

    @property
    def stopped(self) -> bool: ...

    def alive(self) -> bool: ...

    def wait_for_arm(self, timeout: float | None = None) -> bool: ...

    def capture(self) -> Capture: ...

    def note_fault(self, text: str, level: str = "warning") -> None: ...


class StatusReporter(Protocol):
    def status(self, data: Mapping[str, Any]) -> None: ...


class WireRig:
    """An :class:`ArmRig` on an arm over the wire, tolerant of the wire's faults (module docstring).

    Args:
        rig: The arm rig (planner model + the wire arm).
        arm: The same arm, as the rig sees it (``RosArm``).
        reporter: Gets the ``arm_lost`` / ``arm_back`` status messages (None: none).
        move_tries: Attempts per viewpoint (the first and the re-plans), ≥ 1.
        capture_tries: Waits for a capture (each up to the arm's ``capture_timeout``), ≥ 1.

    Attributes:
        retries: Re-plans after missed arrivals; ``holds``: times the arm was lost and waited for.
    """

    def __init__(
        self,
        rig: ArmRig,
        arm: WireArm,
        reporter: StatusReporter | None = None,
        move_tries: int = 2,
        capture_tries: int = 3,
    ) -> None:
        self.rig, self.arm, self.reporter = rig, arm, reporter
        self.move_tries, self.capture_tries = max(1, int(move_tries)), max(1, int(capture_tries))
        self.retries = 0
        self.holds = 0

    # -- guards -------------------------------------------------------------------------------
    def _check_stop(self) -> None:
        if self.arm.stopped:
            raise EpisodeStopped("stop_requested", "a stop was requested on the stop topic")

    def _hold(self, why: str) -> None:
        """The arm is gone: hold, say so, and wait for it (EpisodeStopped if it does not come back)."""
        self.holds += 1
        self.arm.note_fault(f"the arm is gone ({why}); holding until it comes back", "error")
        if self.reporter is not None:
            self.reporter.status({"phase": "arm_lost", "reason": why})
        if not self.arm.wait_for_arm():
            self._check_stop()
            raise EpisodeStopped("arm_lost", f"the arm did not come back ({why})")
        self.arm.note_fault("the arm is back; resuming")
        if self.reporter is not None:
            self.reporter.status({"phase": "arm_back"})

    def _guard(self, fn: Callable[[], T]) -> T:
        """``fn()``; if it fails because the arm is gone, holds until it is back and calls it again."""
        while True:
            self._check_stop()
            try:
                return fn()
            except ArmConnectionError as exc:
                if self.arm.alive():
                    raise
                self._hold(str(exc))

    # -- the Rig protocol ----------------------------------------------------------------------
    @property
    def camera_pose(self) -> np.ndarray:
        return self._guard(lambda: self.rig.camera_pose)

    def configuration(self) -> np.ndarray | None:
        return self._guard(self.rig.configuration)

    def capture(self) -> Capture:
        last = ""
        for k in range(self.capture_tries):
            try:
                return self._guard(self.arm.capture)
            except ArmConnectionError as exc:  # the arm is there, the capture is not: wait for the next one
                last = str(exc)
                self.arm.note_fault(f"no capture (wait {k + 1} of {self.capture_tries}): {exc}")
        raise EpisodeStopped("no_capture", f"no usable capture after {self.capture_tries} waits ({last})")

    def _retrying(self, move: Callable[[], RigMove], what: str) -> RigMove:
        result = self._guard(move)
        for k in range(1, self.move_tries):
            if result.success or result.reason != MISSED:
                return result
            self._check_stop()
            if not self.arm.alive():
                self._hold("no fresh joint state after a missed arrival")
            self.retries += 1
            self.arm.note_fault(f"missed arrival ({what}); re-planning from the reported state (try {k + 1})")
            result = self._guard(move)
        self._check_stop()
        return result

    def move_to_viewpoint(
        self, center: np.ndarray, direction: np.ndarray, rho: float, min_rho: float | None = None
    ) -> RigMove:
        return self._retrying(lambda: self.rig.move_to_viewpoint(center, direction, rho, min_rho), "a viewpoint")

    def look_at(self, point: np.ndarray) -> RigMove:
        return self._retrying(lambda: self.rig.look_at(point), "a turn")

    def perceive(self, grid: Any) -> None:
        self.rig.perceive(grid)


class RecordingReporter:
    """Passes reports on to ``reporter`` and keeps the decisions (what a stopped episode returns)."""

    def __init__(self, reporter: Any) -> None:
        self.reporter = reporter
        self.decisions: list[dict[str, Any]] = []

    def status(self, data: Mapping[str, Any]) -> None:
        self.reporter.status(data)

    def decision(self, data: Mapping[str, Any]) -> None:
        self.decisions.append(dict(data))
        self.reporter.decision(data)

    def markers(self, objects: Sequence[Mapping[str, Any]]) -> None:
        self.reporter.markers(objects)

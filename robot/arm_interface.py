"""What the episode loop needs from an arm, simulated or real.

The episode loop (Algorithm 1, ``planning.episode.episode``) plans with its own model of the robot
(``planning.motion.arm_stack``: IK, OMPL, collision world) and talks to the arm through this
interface only, so the same loop drives the simulated PR2 (``robot.sim_arm.SimulatedArm``)
and any arm on the ROS 2 wire (``robot.ros.ros_arm.RosArm``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from robot.trajectory import Trajectory


@dataclass(frozen=True)
class Capture:
    """One depth capture of the wrist camera.

    Attributes:
        points_world: (N, 3) float64 points in the world frame (finite; may be empty).
        camera_pose: (4, 4) world pose of the optical frame at capture time.
        stamp: capture time, seconds (any monotonic clock the arm uses).
        points_camera: (N, 3) float64 the same points in the optical frame.
    """

    points_world: np.ndarray
    camera_pose: np.ndarray
    stamp: float
    points_camera: np.ndarray | None = None


@runtime_checkable
class ArmInterface(Protocol):
    """An arm with a wrist depth camera."""

    joint_names: tuple[str, ...]

    def configuration(self) -> np.ndarray:
        """The current arm joint positions (n,), in ``joint_names`` order."""
        ...

    def execute(self, trajectory: Trajectory) -> bool:
        """Executes a timed joint trajectory and blocks until it is done; False if it was not."""
        ...

    def capture(self) -> Capture:
        """A depth capture from the current camera pose (after any motion has completed)."""
        ...

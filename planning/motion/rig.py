"""Camera rigs: how the episode loop moves the sensor and takes a capture.

* :class:`Rig` is what the episode loop (``planning.episode.episode.Episode``) needs from one.
* :class:`FreeCameraRig` moves the camera exactly to a viewpoint, as the paper's simulation
  did (no arm; every viewpoint reachable at the requested radius).
* :class:`ArmRig` moves the wrist camera with an arm behind the
  :class:`robot.arm_interface.ArmInterface` protocol (the simulated PR2 or a real arm on ROS 2):
  IK + OMPL + adaptive radius through the planner's own model of the robot
  (:class:`planning.motion.arm_stack.ArmStack`), the motion executed by the arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Generic, Protocol, runtime_checkable

import numpy as np

from nvp.geometry import look_at_transform
from nvp.scene import Scene, Table
from planning.motion.arm_motion import MotionPlan
from planning.motion.arm_stack import ArmStack
from robot.arm_interface import ArmInterface, Capture
from robot.ik import camera_pose_for
from robot.obstacles import BoxObstacle
from robot.sim_arm import DepthRenderer, M

PERCEIVED_BOX_TOLERANCE = 0.02  # m: perceived boxes that moved or grew less than this keep the IK model


@dataclass(frozen=True)
class RigMove:
    """Outcome of a sensor motion.

    Attributes:
        success: the sensor is at the requested pose (or viewpoint, at ``radius``).
        camera_pose: (4, 4) the sensor pose after the call.
        radius: the viewsphere radius reached (NaN for look-at turns and failures).
        joint_path_length: Σ‖Δq‖ of the executed arm motion, rad (0 without an arm).
        reason: empty on success.
        radii_tried: every radius tried, in order (viewpoint moves).
    """

    success: bool
    camera_pose: np.ndarray
    radius: float = float("nan")
    joint_path_length: float = 0.0
    reason: str = ""
    radii_tried: tuple[float, ...] = field(default_factory=tuple)


class PerceivedObjects(Protocol):
    """What a rig reads of the objects perceived so far (``perception.segmentation.TableOccupancyGrid`` is one)."""

    @property
    def table(self) -> Table:
        """The table the objects stand on."""
        ...

    def object_ids(self) -> list[int]:
        """The ids of the objects perceived."""
        ...

    def object_points(self, oid: int) -> np.ndarray:
        """(N, 3) float64 the points accumulated for object ``oid``, world frame."""
        ...


@runtime_checkable
class Rig(Protocol):
    """A depth sensor the episode loop can move and read."""

    @property
    def camera_pose(self) -> np.ndarray:
        """(4, 4) world pose of the optical frame now."""
        ...

    def configuration(self) -> np.ndarray | None:
        """(n,) the arm's joint positions now; None for a rig without an arm."""
        ...

    def capture(self) -> Capture:
        """A depth capture from the current pose."""
        ...

    def move_to_viewpoint(
        self, center: np.ndarray, direction: np.ndarray, rho: float, min_rho: float | None = None
    ) -> RigMove:
        """Moves the sensor to the viewpoint c + ρ·d facing c (an arm may adapt ρ).

        Args:
            center: (3,) the viewsphere centre c (an object's centroid).
            direction: (3,) unit viewpoint direction d from c.
            rho: the preferred radius ρ, m.
            min_rho: an arm adapting ρ tries no radius below this (an object that only fits the
                view from there); None: its whole range.
        """
        ...

    def look_at(self, point: np.ndarray) -> RigMove:
        """Turns the sensor in place to face ``point`` (3,)."""
        ...

    def perceive(self, grid: PerceivedObjects) -> None:
        """Takes note of the objects perceived so far (an arm plans around them)."""
        ...


class FreeCameraRig(Generic[M]):
    """A free-flying depth camera rendering the true scene (the paper's simulation).

    Args:
        scene: the true scene the camera renders.
        db: the object meshes (e.g. ``perception.objects.ObjectDatabase``).
        camera: the depth renderer (e.g. ``perception.camera.DepthCamera``: intrinsics, noise).
        rng: the sensor noise.
        pose: (4, 4) the start pose of the optical frame.
    """

    def __init__(
        self, scene: Scene, db: M, camera: DepthRenderer[M], rng: np.random.Generator, pose: np.ndarray
    ) -> None:
        self.scene, self.db, self.camera, self.rng = scene, db, camera, rng
        self.pose = np.asarray(pose, dtype=float)
        self._clock = 0.0

    @property
    def camera_pose(self) -> np.ndarray:
        return self.pose.copy()

    def configuration(self) -> np.ndarray | None:
        """A free camera has no joints."""
        return None

    def move_to_viewpoint(
        self, center: np.ndarray, direction: np.ndarray, rho: float, min_rho: float | None = None
    ) -> RigMove:
        """Exactly at ρ (a free camera never adapts it, so ``min_rho`` changes nothing)."""
        self.pose = camera_pose_for(center, direction, rho)
        return RigMove(True, self.pose.copy(), float(rho), radii_tried=(float(rho),))

    def look_at(self, point: np.ndarray) -> RigMove:
        self.pose = look_at_transform(self.pose[:3, 3], np.asarray(point, dtype=float))
        return RigMove(True, self.pose.copy())

    def perceive(self, grid: PerceivedObjects) -> None:
        """A free camera needs no obstacle model."""

    def capture(self) -> Capture:
        self._clock += 1.0
        cloud = self.camera.render(self.scene, self.db, self.pose, self.rng)
        return Capture(cloud.points_world, self.pose.copy(), self._clock, cloud.points_cam)


class ArmRig:
    """The wrist camera on an arm: plans with ``stack``, executes on ``arm``.

    Args:
        arm: the arm that executes the motions and takes the captures.
        stack: the planner's own model of the robot (IK, OMPL, collision world).
        rng: random restarts of the IK.
    """

    def __init__(self, arm: ArmInterface, stack: ArmStack, rng: np.random.Generator | None = None) -> None:
        self.arm, self.stack = arm, stack
        self.rng = rng or np.random.default_rng(0)
        self.stack.world.set_configuration(arm.configuration())
        self._perceived: list[tuple[str, np.ndarray, np.ndarray]] | None = None

    @property
    def camera_pose(self) -> np.ndarray:
        return self.stack.kinematics.camera_pose(self.arm.configuration())

    def configuration(self) -> np.ndarray | None:
        return self.arm.configuration()

    def _execute(self, plan: MotionPlan) -> tuple[bool, str]:
        if plan.trajectory is None:
            return False, "the motion plan has no trajectory"
        ok = self.arm.execute(plan.trajectory)
        self.stack.world.set_configuration(self.arm.configuration())
        return ok, "" if ok else "the arm did not complete the trajectory"

    def move_to_viewpoint(
        self, center: np.ndarray, direction: np.ndarray, rho: float, min_rho: float | None = None
    ) -> RigMove:
        q = self.arm.configuration()
        move = self.stack.mover.move_camera_to(
            center, direction, q, rho=rho, execute=False, rng=self.rng, min_rho=min_rho
        )
        tried = tuple(a.radius for a in move.attempts)
        if not move.success or move.plan is None:
            return RigMove(False, self.camera_pose, reason=move.reason, radii_tried=tried)
        ok, why = self._execute(move.plan)
        return RigMove(
            ok, self.camera_pose, move.radius if ok else float("nan"), move.plan.joint_path_length, why, tried
        )

    def look_at(self, point: np.ndarray) -> RigMove:
        """Turns the camera in place (same position) to face ``point``."""
        q = self.arm.configuration()
        T = self.camera_pose
        target = look_at_transform(T[:3, 3], np.asarray(point, dtype=float))
        ik = self.stack.ik.solve(target, np.asarray(point, dtype=float), q_start=q, rng=self.rng)
        if not ik.success:
            return RigMove(False, T, reason=f"IK: {ik.reason}")
        if self.stack.world.in_collision(ik.q):
            self.stack.world.set_configuration(q)
            return RigMove(False, T, reason="the turned pose is in collision")
        plan = self.stack.planner.plan(q, ik.q)
        if not plan.success:
            return RigMove(False, T, reason=f"planning: {plan.reason}")
        ok, why = self._execute(plan)
        return RigMove(ok, self.camera_pose, joint_path_length=plan.joint_path_length, reason=why)

    def capture(self) -> Capture:
        return self.arm.capture()

    def perceive(self, grid: PerceivedObjects) -> None:
        """Plans around the objects perceived so far (boxes around their accumulated points);
        the IK's MuJoCo model is rebuilt only when an object appears or moves or grows by more
        than ``PERCEIVED_BOX_TOLERANCE``."""
        boxes = perceived_boxes(grid)
        sig = [(b.name, b.center, b.half_extents) for b in boxes]
        old = self._perceived
        tol = PERCEIVED_BOX_TOLERANCE
        if (
            old is not None
            and len(old) == len(sig)
            and all(
                a[0] == b[0] and np.all(np.abs(a[1] - b[1]) < tol) and np.all(np.abs(a[2] - b[2]) < tol)
                for a, b in zip(old, sig)
            )
        ):
            return
        self._perceived = sig
        self.stack.set_perceived_obstacles(boxes)


def perceived_boxes(grid: PerceivedObjects, inflate: float = 0.02, min_points: int = 30) -> list[BoxObstacle]:
    """Axis-aligned boxes (inflated by ``inflate``, m) around every object the occupancy grid
    holds with at least ``min_points`` points."""
    boxes = []
    for oid in grid.object_ids():
        pts = grid.object_points(oid)
        if len(pts) < min_points:
            continue
        lo, hi = pts.min(axis=0) - inflate, pts.max(axis=0) + inflate
        lo[2] = max(lo[2], grid.table.height + 0.005)  # the table slab is an obstacle of its own
        boxes.append(BoxObstacle(f"perceived_{oid}", (lo + hi) / 2, (hi - lo) / 2, np.eye(3)))
    return boxes

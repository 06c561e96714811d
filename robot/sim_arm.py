"""The simulated PR2 arm + wrist depth camera: the one simulated arm of the stack.

Ground truth lives here: a pybullet world (:class:`robot.world.PyBulletWorld`) with the real
scene (the objects' meshes), and a depth renderer drawing that scene from the camera pose of
the current joint state. The arm is kinematic (the joints are set along a trajectory, no
dynamics); a trajectory that reaches a state in collision in the ground-truth world is counted
(the planner plans against what it has perceived, which can miss hidden parts of objects).

Two ways to move it, one state:

* :meth:`SimulatedArm.execute` runs a whole trajectory at once through its stored samples —
  the :class:`robot.arm_interface.ArmInterface` the in-process episode loop uses;
* :meth:`SimulatedArm.begin` + :meth:`SimulatedArm.follow` run one over (wall or ROS) time,
  sampled with :meth:`robot.trajectory.Trajectory.sample` at each tick — what the ROS 2 node
  (:mod:`robot.ros.sim_arm_node`) does.

The robot layer does not import perception: the arm takes what it needs as two small protocols,
:class:`MeshSource` (object meshes by name, e.g. ``perception.objects.ObjectDatabase``) and
:class:`DepthRenderer` (e.g. ``perception.camera.DepthCamera``), which the composition root
(the planning code, ``launch_scripts/ros_sim_arm.py``) builds and passes in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import numpy as np

from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table, resting_pose
from robot.arm_interface import Capture
from robot.description import RobotConfig
from robot.obstacles import Mesh
from robot.trajectory import Trajectory
from robot.world import PyBulletWorld, WorldConfig


class MeshSource(Protocol):
    """Object meshes by name (``perception.objects.ObjectDatabase`` is one)."""

    def mesh(self, name: str) -> Mesh:
        """(V, 3) float vertices in the model frame and (T, 3) int triangles of the model ``name``."""
        ...


class RenderedCloud(Protocol):
    """What the arm reads of a rendered depth image (``perception.camera.Cloud`` is one)."""

    @property
    def points_world(self) -> np.ndarray:
        """(N, 3) float64 points in the world frame."""
        ...

    @property
    def points_cam(self) -> np.ndarray:
        """(N, 3) float64 the same points in the camera optical frame."""
        ...


M_contra = TypeVar("M_contra", bound=MeshSource, contravariant=True)
M = TypeVar("M", bound=MeshSource)


class DepthRenderer(Protocol[M_contra]):
    """A depth camera that renders a table-top scene (``perception.camera.DepthCamera`` is one)."""

    def render(self, scene: Scene, db: M_contra, camera_pose: np.ndarray, rng: np.random.Generator) -> RenderedCloud:
        """The cloud seen from ``camera_pose`` (4, 4) (optical frame: z forward, x right, y down),
        the objects' names resolved in ``db``, sensor noise drawn from ``rng``."""
        ...


@dataclass(frozen=True)
class FollowStep:
    """The arm's state after one :meth:`SimulatedArm.follow` tick.

    Attributes:
        q: (n,) joint positions, rad.
        qd: (n,) joint velocities, rad/s (zero at rest).
        finished: the motion reached its end at this tick (the arm is now at rest).
        collided: the motion reached a state in collision for the first time at this tick.
    """

    q: np.ndarray
    qd: np.ndarray
    finished: bool
    collided: bool


def default_sim_scene(db: MeshSource, name: str = "handlebottle", table: Table | None = None) -> Scene:
    """A one-object scene: ``name`` upright at the default object-of-interest position."""
    table = table or Table()
    v, _ = db.mesh(name)
    pose = resting_pose(v, table, *DEFAULT_INTEREST_XY)
    return Scene(table, (PlacedObject(name, pose),), f"sim-{name}")


class SimulatedArm(Generic[M]):
    """The simulated arm + wrist camera of a robot profile (implements ``ArmInterface``).

    Args:
        scene: The true scene; ``db`` resolves its object names to meshes.
        db: The object meshes (a :class:`MeshSource`).
        camera: The depth renderer (a :class:`DepthRenderer` over ``db``).
        rng: Sensor noise.
        q0: (n,) initial configuration, rad.
        robot: The robot profile, held joints and base pose (must match the planner's).
        check_collisions: Count trajectories that reach a state in collision.
        gui: Open pybullet's GUI.

    Attributes:
        collisions: Trajectories that reached a state in collision.
        executed: Trajectories executed to their end.
    """

    def __init__(
        self,
        scene: Scene,
        db: M,
        camera: DepthRenderer[M],
        rng: np.random.Generator,
        q0: np.ndarray,
        robot: RobotConfig | None = None,
        check_collisions: bool = True,
        gui: bool = False,
    ) -> None:
        self.scene, self.db, self.camera, self.rng = scene, db, camera, rng
        meshes = {o.name: db.mesh(o.name) for o in scene.objects}
        self.robot = robot or RobotConfig()
        self.joint_names: tuple[str, ...] = self.robot.joint_names
        self.world = PyBulletWorld(self.robot, scene, meshes, WorldConfig(gui=gui))
        self.world.set_configuration(np.asarray(q0, dtype=float))
        self.check_collisions = check_collisions
        self.collisions = 0
        self.executed = 0
        self._clock = 0.0
        self._active: Trajectory | None = None
        self._hit = False
        self._qd = np.zeros(len(self.joint_names))

    # -- state ------------------------------------------------------------------------------
    def configuration(self) -> np.ndarray:
        """(n,) current joint positions, rad, in ``joint_names`` order."""
        return self.world.configuration()

    @property
    def velocity(self) -> np.ndarray:
        """(n,) current joint velocities, rad/s (zero unless a timed motion is under way)."""
        return self._qd.copy()

    @property
    def moving(self) -> bool:
        """A timed motion (:meth:`begin`) is under way."""
        return self._active is not None

    def _set(self, q: np.ndarray) -> bool:
        """Sets the joints; True if this is the current motion's first state in collision."""
        self.world.set_configuration(q)
        if self.check_collisions and not self._hit and self.world.in_collision():
            self._hit = True
            self.collisions += 1
            return True
        return False

    # -- the whole trajectory at once (ArmInterface) ----------------------------------------------
    def execute(self, trajectory: Trajectory) -> bool:
        """Sets the joint states along the trajectory's samples; counts it if one collides."""
        self._active, self._hit, self._qd = None, False, np.zeros(len(self.joint_names))
        for q in trajectory.positions:
            self._set(q)
        self.executed += 1
        self._clock += trajectory.duration
        return True

    # -- over time (the ROS node) -------------------------------------------------------------------
    def begin(self, trajectory: Trajectory) -> bool:
        """Starts a timed motion, replacing any in progress; True if one was preempted."""
        preempted = self._active is not None
        self._active, self._hit = trajectory, False
        return preempted

    def halt(self) -> None:
        """Stops the motion in progress where the arm is."""
        self._active = None
        self._qd = np.zeros(len(self.joint_names))

    def follow(self, t: float) -> FollowStep:
        """Moves the arm to the timed motion's state at ``t`` seconds from its start.

        Before the start (t < 0) the arm stays where it is; from the end on it rests at the
        last point and the motion is over. Without a motion, the arm holds its position.
        """
        traj, finished = self._active, False
        q = self.configuration()
        if traj is not None:
            if t >= traj.duration:
                q, self._qd = traj.positions[-1].copy(), np.zeros(len(self.joint_names))
                self._active, finished = None, True
                self.executed += 1
                self._clock += traj.duration
            elif t >= 0:
                q, self._qd = traj.sample(t), traj.sample_velocity(t)
        collided = self._set(q) if traj is not None else False
        return FollowStep(q.copy(), self._qd.copy(), finished, collided)

    # -- the camera -------------------------------------------------------------------------------
    def capture(self) -> Capture:
        """Renders the wrist camera from the current configuration (stamp: the sim's clock, the
        executed trajectories' total duration in seconds)."""
        T = self.world.camera_pose()
        cloud = self.camera.render(self.scene, self.db, T, self.rng)
        return Capture(cloud.points_world, T, self._clock, cloud.points_cam)

    def close(self) -> None:
        self.world.close()

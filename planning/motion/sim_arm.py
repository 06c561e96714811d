"""The simulated PR2 arm behind the :class:`robot.arm_interface.ArmInterface` protocol.

Ground truth lives here: a pybullet world with the real scene (objects' meshes) and the
simulated depth camera rendering that scene from the camera pose of the current joint state.
Trajectories are executed kinematically (joint states set along the timed samples); a state
of the trajectory that collides in the ground-truth world is counted (the planner plans
against what it has perceived, which can miss hidden parts of objects).
"""

from __future__ import annotations

import numpy as np

from nvp.scene import Scene
from robot.arm_interface import Capture
from robot.description import ARM_JOINTS, RobotConfig
from robot.trajectory import Trajectory
from robot.world import PyBulletWorld


class SimulatedArm:
    """A simulated arm + wrist camera.

    Args:
        scene: the true scene; ``db`` resolves its object names to meshes.
        camera: a ``perception.camera.DepthCamera``.
        rng: sensor noise.
        q0: (7,) initial configuration.
        robot: robot configuration (must match the planner's).
    """

    joint_names = ARM_JOINTS

    def __init__(
        self,
        scene: Scene,
        db,
        camera,
        rng: np.random.Generator,
        q0: np.ndarray,
        robot: RobotConfig | None = None,
        check_collisions: bool = True,
        gui: bool = False,
    ):
        self.scene, self.db, self.camera, self.rng = scene, db, camera, rng
        meshes = {o.name: db.mesh(o.name) for o in scene.objects}
        from robot.world import WorldConfig

        self.world = PyBulletWorld(robot or RobotConfig(), scene, meshes, WorldConfig(gui=gui))
        self.world.set_configuration(q0)
        self.check_collisions = check_collisions
        self.collisions = 0
        self.executed = 0
        self._clock = 0.0

    def configuration(self) -> np.ndarray:
        return self.world.configuration()

    def execute(self, trajectory: Trajectory) -> bool:
        """Sets the joint states along the trajectory; counts states in collision."""
        hit = False
        for q in trajectory.positions:
            self.world.set_configuration(q)
            if self.check_collisions and not hit and self.world.in_collision():
                hit = True
        self.collisions += int(hit)
        self.executed += 1
        self._clock += trajectory.duration
        return True

    def capture(self) -> Capture:
        T = self.world.camera_pose()
        cloud = self.camera.render(self.scene, self.db, T, self.rng)
        return Capture(cloud.points_world, T, self._clock, cloud.points_cam)

    def close(self) -> None:
        self.world.close()

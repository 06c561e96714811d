"""The simulated arm assembled for a scene: kinematics, pybullet world, IK, OMPL, adaptive radius."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from nvp.scene import Scene
from planning.motion.arm_motion import ArmMotionPlanner, MotionPlanConfig
from planning.motion.camera_motion import CameraMover, RadiusConfig
from robot.description import RobotConfig
from robot.ik import CameraIK, IKConfig
from robot.kinematics import ArmKinematics
from robot.obstacles import BoxObstacle, Mesh, pedestal_obstacle, scene_obstacles
from robot.world import PyBulletWorld, WorldConfig


@dataclass
class ArmStack:
    """Everything needed to move the wrist camera in a scene."""

    kinematics: ArmKinematics
    world: PyBulletWorld
    ik: CameraIK
    planner: ArmMotionPlanner
    mover: CameraMover

    perceived_bodies: list[int] = field(default_factory=list)

    def set_perceived_obstacles(self, boxes: Sequence[BoxObstacle]) -> None:
        """Replaces the obstacles the arm plans around by ``boxes`` (besides the table and the
        scene objects given at construction), in both the pybullet world and the IK."""
        for body in self.perceived_bodies:
            self.world.remove_body(body)
        self.perceived_bodies = [self.world.add_box(b.name, b.center, b.half_extents, b.rotation) for b in boxes]
        base = [o for o in self.ik.obstacles if not o.name.startswith("perceived")]
        bank = self.ik._bank
        self.ik = CameraIK(self.kinematics, base + list(boxes), self.ik.config)
        self.ik._bank = bank
        self.mover.ik = self.ik

    def close(self) -> None:
        self.world.close()


def build_arm_stack(
    scene: Scene,
    meshes: Mapping[str, Mesh] | None = None,
    robot: RobotConfig | None = None,
    ik: IKConfig | None = None,
    motion: MotionPlanConfig | None = None,
    radii: RadiusConfig | None = None,
    world: WorldConfig | None = None,
) -> ArmStack:
    """Builds the arm stack; objects of the scene without a mesh in ``meshes`` are left out."""
    robot = robot or RobotConfig()
    meshes = dict(meshes or {})
    kin = ArmKinematics(robot)
    present = Scene(scene.table, tuple(o for o in scene.objects if o.name in meshes), scene.name)
    w = PyBulletWorld(robot, present, meshes, world)
    x, y, _, z = robot.base
    column = pedestal_obstacle((x, y), z)
    solver = CameraIK(kin, scene_obstacles(present, meshes) + ([column] if column else []), ik)
    planner = ArmMotionPlanner(w, kin, motion)
    return ArmStack(kin, w, solver, planner, CameraMover(solver, planner, radii))

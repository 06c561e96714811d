"""MuJoCo compilation of the same robot description, for mink's differential IK.

The resolved URDF (held joints locked, absolute mesh paths) is compiled with MuJoCo's URDF
importer; the base is placed at the configured world pose and the obstacles (table, object
boxes) are added as world geoms, so mink works directly in the world frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from nvp.errors import RobotModelError
from robot.description import CAMERA_FRAME, RobotConfig, resolved_urdf
from robot.obstacles import BoxObstacle

if TYPE_CHECKING:
    import mujoco

# Without a profile's collision.ik_links, the IK keeps off obstacles every body moved by the
# chain from its third joint on (the shoulder stays far from the table).
IK_LINKS_FROM_JOINT = 2


@dataclass
class MujocoArm:
    """A compiled MuJoCo model of the arm and its obstacles.

    Attributes:
        model: the ``mujoco.MjModel``.
        arm_geoms: geom ids of the arm bodies the IK keeps off obstacles (:func:`ik_bodies`).
        obstacle_geoms: geom ids of the obstacles, in the order given.
        camera_body: body name of the camera optical frame.
    """

    model: mujoco.MjModel
    arm_geoms: list[int]
    obstacle_geoms: list[int]
    camera_body: str = CAMERA_FRAME


def _wxyz(R: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def build_mujoco_arm(config: RobotConfig | None = None, obstacles: Sequence[BoxObstacle] = ()) -> MujocoArm:
    """Compiles the arm with the base at ``config.base_pose`` and ``obstacles`` as world boxes."""
    import mujoco  # heavy (0.5 s): loaded when a model is compiled, not with robot/

    config = config or RobotConfig()
    spec = mujoco.MjSpec.from_file(str(resolved_urdf(config, for_mujoco=True)))
    root = spec.worldbody.first_body()
    if root is None:
        raise RobotModelError("the robot description has no links")
    base = config.base_pose
    root.pos = base[:3, 3]
    root.quat = _wxyz(base[:3, :3])
    for ob in obstacles:
        geom = spec.worldbody.add_geom()
        geom.name = f"obstacle:{ob.name}"
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = np.asarray(ob.half_extents, dtype=float)
        geom.pos = np.asarray(ob.center, dtype=float)
        geom.quat = _wxyz(np.asarray(ob.rotation))
        # Non-zero contype/conaffinity: MuJoCo's discardvisual would drop the geom otherwise,
        # and mink only checks pairs whose masks are compatible.
        geom.contype = 1
        geom.conaffinity = 1
    model = spec.compile()
    names = [model.joint(i).name for i in range(model.njnt)]
    if tuple(names) != config.joint_names:
        raise RobotModelError(f"MuJoCo compiled joints {names}, expected {config.joint_names}")
    arm_geoms: list[int] = []
    for body in ik_bodies(model, config):
        b = model.body(body)
        arm_geoms.extend(range(int(model.body_geomadr[b.id]), int(model.body_geomadr[b.id] + model.body_geomnum[b.id])))
    obstacle_geoms = [model.geom(f"obstacle:{ob.name}").id for ob in obstacles]
    return MujocoArm(model, arm_geoms, obstacle_geoms)


def ik_bodies(model: mujoco.MjModel, config: RobotConfig) -> list[str]:
    """The bodies whose geoms the IK keeps off obstacles: the profile's ``collision.ik_links``, or
    every body with geoms moved by the chain's joints from :data:`IK_LINKS_FROM_JOINT` on."""
    if config.profile.ik_links:
        missing = [b for b in config.profile.ik_links if b not in {model.body(i).name for i in range(model.nbody)}]
        if missing:
            raise RobotModelError(f"profile {config.profile.name}: collision.ik_links names unknown links {missing}")
        return list(config.profile.ik_links)
    first = model.joint(config.joint_names[min(IK_LINKS_FROM_JOINT, config.dof - 1)]).bodyid[0]
    out = []
    for i in range(model.nbody):
        b = i
        while b > 0 and b != first:
            b = int(model.body_parentid[b])
        if b == first and model.body_geomnum[i] > 0:
            out.append(model.body(i).name)
    return out


def mujoco_frame_pose(arm: MujocoArm, q: np.ndarray, body: str | None = None) -> np.ndarray:
    """(4, 4) world pose of a body at configuration q (n,), by MuJoCo's forward kinematics."""
    import mujoco  # heavy (0.5 s): see build_mujoco_arm

    data = mujoco.MjData(arm.model)
    data.qpos[:] = q
    mujoco.mj_kinematics(arm.model, data)
    b = arm.model.body(body or arm.camera_body).id
    T = np.eye(4)
    T[:3, :3] = data.xmat[b].reshape(3, 3)
    T[:3, 3] = data.xpos[b]
    return T

"""The pybullet world: floor, table, objects and the arm (a robot profile's) with its wrist camera.

DIRECT mode by default (GUI on request). It answers collision questions for arm
configurations — self-collision (the profile's disabled pairs filtered out:
:mod:`robot.collision_pairs`), arm vs table, objects, a pedestal and the robot's own
body — and for joint-space motion segments at a configurable resolution, and it gives the
camera pose for a configuration. Depth rendering is the perception layer's
(``perception.camera``); this world only holds the same scene for collision checking.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from nvp.errors import ConfigError, MissingDependencyError, RobotModelError
from nvp.scene import Scene
from robot._quiet import import_pybullet, quiet_c_output
from robot.collision_pairs import disabled_pairs
from robot.description import RobotConfig, resolved_urdf
from robot.obstacles import Mesh, pedestal_obstacle


@dataclass(frozen=True)
class WorldConfig:
    """Configuration of the pybullet world.

    Attributes:
        gui: open pybullet's GUI instead of DIRECT mode.
        collision_margin: configurations closer than this to a collision count as colliding, m.
        segment_resolution: largest joint step between checked states of a motion segment, rad.
    """

    gui: bool = False
    collision_margin: float = 0.0
    segment_resolution: float = 0.02


@dataclass(frozen=True)
class Contact:
    """One offending contact: the robot link and what it touches (``robot:<link>``, ``table``, an object name)."""

    link: str
    other: str
    distance: float


class PyBulletWorld:
    """A pybullet simulation of the robot and a table-top scene.

    Args:
        robot: the robot profile, held joints and base pose.
        scene: the table and objects; ``meshes`` maps object names to (vertices, triangles).
        config: :class:`WorldConfig`.
    """

    def __init__(
        self,
        robot: RobotConfig | None = None,
        scene: Scene | None = None,
        meshes: Mapping[str, Mesh] | None = None,
        config: WorldConfig | None = None,
    ):
        self.p = p = import_pybullet()
        self.robot_config = robot or RobotConfig()
        self.config = config or WorldConfig()
        if not np.isfinite(self.config.segment_resolution) or self.config.segment_resolution <= 0:
            raise ConfigError(f"segment resolution must be positive, got {self.config.segment_resolution}")
        mode = p.GUI if self.config.gui else p.DIRECT
        with quiet_c_output():
            self.cid = p.connect(mode)
        if self.cid < 0:
            raise MissingDependencyError("pybullet could not open its GUI (is there a display?); run without --gui")
        p.setPhysicsEngineParameter(
            contactBreakingThreshold=max(0.02, self.config.collision_margin + 0.01), physicsClientId=self.cid
        )
        self._names: dict[int, str] = {}
        self.floor = self.add_box(
            "floor", np.array([0.0, 0.0, -0.005]), np.array([5.0, 5.0, 0.005]), np.eye(3), (0.8, 0.8, 0.8, 1)
        )
        self.pedestal: int | None = None
        x, y, _, z = self.robot_config.base
        column = pedestal_obstacle((x, y), z)
        if column is not None:  # the base stands on a column from the floor
            self.pedestal = self.add_box(
                column.name, column.center, column.half_extents, column.rotation, (0.3, 0.3, 0.35, 1)
            )
        self.table: int | None = None
        self.objects: list[int] = []
        self._load_robot()
        if scene is not None:
            self.set_scene(scene, meshes or {})

    # -- construction ---------------------------------------------------------------------------
    def add_box(
        self,
        name: str,
        center: np.ndarray,
        half: np.ndarray,
        R: np.ndarray,
        color: tuple[float, float, float, float] = (0.9, 0.6, 0.2, 0.6),
    ) -> int:
        """Adds a static box obstacle (centre (3,), half extents (3,), rotation (3, 3)); returns its body id."""
        p = self.p
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(map(float, half)), physicsClientId=self.cid)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=list(map(float, half)), rgbaColor=color, physicsClientId=self.cid
        )
        body = p.createMultiBody(
            0, col, vis, list(map(float, center)), list(Rotation.from_matrix(R).as_quat()), physicsClientId=self.cid
        )
        self._names[body] = name
        return body

    def _load_robot(self) -> None:
        p = self.p
        base = self.robot_config.base_pose
        with quiet_c_output():
            self.robot = p.loadURDF(
                str(resolved_urdf(self.robot_config)),
                list(base[:3, 3]),
                list(Rotation.from_matrix(base[:3, :3]).as_quat()),
                useFixedBase=True,
                flags=p.URDF_USE_SELF_COLLISION | p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT,
                physicsClientId=self.cid,
            )
        self._names[self.robot] = "robot"
        n = p.getNumJoints(self.robot, physicsClientId=self.cid)
        self.link_names = {-1: p.getBodyInfo(self.robot, physicsClientId=self.cid)[0].decode()}
        joint_index = {}
        parent = {}
        for i in range(n):
            info = p.getJointInfo(self.robot, i, physicsClientId=self.cid)
            joint_index[info[1].decode()] = i
            self.link_names[i] = info[12].decode()
            parent[i] = info[16]
        chain = self.robot_config.joint_names
        missing = [j for j in chain if j not in joint_index]
        if missing:
            raise RobotModelError(f"pybullet model lacks the arm joints {missing}")
        self.dof = len(chain)
        self.arm_joint_indices = [joint_index[j] for j in chain]
        self.link_index = {v: k for k, v in self.link_names.items()}
        # Links that move with the arm: the subtree below the chain's first joint.
        moving = {joint_index[chain[0]]}
        for i in range(n):
            j = i
            while j >= 0 and j not in moving:
                j = parent[j]
            if j in moving:
                moving.add(i)
        self.moving_links = frozenset(moving)
        self._disabled = disabled_pairs(self.robot_config)
        self.camera_link = self.link_index[self.robot_config.camera_frame]
        # Disable collisions between link pairs that are never checked, so pybullet skips them.
        for a in range(-1, n):
            for b in range(a + 1, n):
                if (a not in self.moving_links and b not in self.moving_links) or frozenset(
                    (self.link_names[a], self.link_names[b])
                ) in self._disabled:
                    p.setCollisionFilterPair(self.robot, self.robot, a, b, 0, physicsClientId=self.cid)
        self.set_configuration(np.zeros(self.dof))

    def set_scene(self, scene: Scene, meshes: Mapping[str, Mesh]) -> None:
        """Replaces table and objects. Objects whose name has no mesh raise ConfigError."""
        p = self.p
        for body in ([self.table] if self.table is not None else []) + self.objects:
            p.removeBody(body, physicsClientId=self.cid)
            self._names.pop(body, None)
        t = scene.table
        self.table = self.add_box(
            "table",
            np.array([t.center_xy[0], t.center_xy[1], t.height - t.thickness / 2]),
            np.array([t.size_xy[0] / 2, t.size_xy[1] / 2, t.thickness / 2]),
            np.eye(3),
            (0.6, 0.45, 0.3, 1),
        )
        self.objects = []
        for i, obj in enumerate(scene.objects):
            if obj.name not in meshes:
                raise ConfigError(f"no mesh given for scene object '{obj.name}' (known: {sorted(meshes)})")
            self.objects.append(self.add_mesh(f"{obj.name}#{i}", *meshes[obj.name], np.asarray(obj.pose)))
        self.scene = scene

    def add_mesh(
        self,
        name: str,
        vertices: np.ndarray,
        triangles: np.ndarray,
        pose: np.ndarray,
        color: tuple[float, float, float, float] = (0.7, 0.7, 0.75, 1),
    ) -> int:
        """Adds a static triangle mesh (model frame vertices) at a world pose; returns its body id."""
        p = self.p
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(triangles, dtype=np.int32).reshape(-1)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or f.size < 3 or not np.all(np.isfinite(v)):
            raise ConfigError(f"mesh '{name}' needs at least 4 finite vertices and one triangle")
        col = p.createCollisionShape(
            p.GEOM_MESH,
            vertices=v.tolist(),
            indices=f.tolist(),
            flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
            physicsClientId=self.cid,
        )
        vis = p.createVisualShape(
            p.GEOM_MESH, vertices=v.tolist(), indices=f.tolist(), rgbaColor=color, physicsClientId=self.cid
        )
        body = p.createMultiBody(
            0,
            col,
            vis,
            list(map(float, pose[:3, 3])),
            list(Rotation.from_matrix(pose[:3, :3]).as_quat()),
            physicsClientId=self.cid,
        )
        self._names[body] = name
        return body

    def remove_body(self, body: int) -> None:
        """Removes an obstacle added with add_box or add_mesh."""
        self.p.removeBody(body, physicsClientId=self.cid)
        self._names.pop(body, None)

    def close(self) -> None:
        if self.cid >= 0:
            try:
                self.p.disconnect(physicsClientId=self.cid)
            except Exception:  # already disconnected
                pass
            self.cid = -1

    def __enter__(self) -> PyBulletWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state --------------------------------------------------------------------------------
    def set_configuration(self, q: np.ndarray) -> None:
        """Sets the arm joints (n,) (kinematically; no dynamics)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.dof,) or not np.all(np.isfinite(q)):
            raise ConfigError(f"an arm configuration is {self.dof} finite joint values, got {q.tolist()}")
        for i, v in zip(self.arm_joint_indices, q):
            self.p.resetJointState(self.robot, i, float(v), physicsClientId=self.cid)
        self._q = q.copy()

    def configuration(self) -> np.ndarray:
        return self._q.copy()

    def camera_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        """(4, 4) world pose of the camera optical frame (at q, or at the current configuration)."""
        if q is not None:
            self.set_configuration(q)
        s = self.p.getLinkState(self.robot, self.camera_link, computeForwardKinematics=True, physicsClientId=self.cid)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(s[5]).as_matrix()  # URDF link frame (not the inertial frame)
        T[:3, 3] = s[4]
        return T

    # -- collisions ---------------------------------------------------------------------------
    def contacts(self, q: np.ndarray | None = None, first_only: bool = False) -> list[Contact]:
        """Offending contacts at q (or the current configuration): arm links closer than the
        margin to the table, objects, floor or a robot link they may not touch."""
        p = self.p
        if q is not None:
            self.set_configuration(q)
        p.performCollisionDetection(physicsClientId=self.cid)
        margin = self.config.collision_margin
        out: list[Contact] = []
        for c in p.getContactPoints(bodyA=self.robot, physicsClientId=self.cid):
            body_b, link_a, link_b, dist = c[2], c[3], c[4], c[8]
            if dist >= margin:
                continue
            if body_b == self.robot:
                if link_a not in self.moving_links and link_b not in self.moving_links:
                    continue
                if frozenset((self.link_names[link_a], self.link_names[link_b])) in self._disabled:
                    continue
                if link_a not in self.moving_links:
                    link_a, link_b = link_b, link_a
                other = f"robot:{self.link_names[link_b]}"
            else:
                if link_a not in self.moving_links:
                    continue  # the fixed body resting on the floor, or a table placed into the base
                other = self._names.get(body_b, f"body{body_b}")
            out.append(Contact(self.link_names[link_a], other, float(dist)))
            if first_only:
                break
        return out

    def in_collision(self, q: np.ndarray | None = None) -> bool:
        """True if the arm at q (or now) collides with itself, the robot, the table or an object."""
        return bool(self.contacts(q, first_only=True))

    def segment_states(self, q_a: np.ndarray, q_b: np.ndarray, resolution: float | None = None) -> np.ndarray:
        """(K, n) states from q_a to q_b (both included) with joint steps ≤ resolution."""
        res = resolution or self.config.segment_resolution
        q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
        n = max(1, int(np.ceil(np.max(np.abs(q_b - q_a)) / res)))
        return q_a + np.linspace(0.0, 1.0, n + 1)[:, None] * (q_b - q_a)

    def segment_in_collision(self, q_a: np.ndarray, q_b: np.ndarray, resolution: float | None = None) -> bool:
        """True if any state of the straight joint-space segment q_a → q_b collides.

        States are checked from both ends towards the middle, where a collision is likeliest
        to be found late. The arm is left at its configuration before the call.
        """
        states = self.segment_states(q_a, q_b, resolution)
        keep = self._q.copy()
        try:
            order = np.argsort(-np.minimum(np.arange(len(states)), np.arange(len(states))[::-1]), kind="stable")
            return any(self.in_collision(states[i]) for i in order)
        finally:
            self.set_configuration(keep)

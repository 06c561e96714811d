"""Robot profiles: which arm carries the wrist camera, and how the stack should use it.

A profile is a small TOML file. Three ship in ``robot/data/profiles/`` — ``pr2`` (the default),
``panda`` and ``ur5`` — and a user's file is given by path (``--robot my_arm.toml``)::

    name = "panda"
    description = "Franka Emika Panda on a pedestal at the table's edge"

    [urdf]
    source = "example-robot-data:panda_description/urdf/panda.urdf"   # or a path (relative to this file)
    derived = "panda_wrist_camera.urdf"   # optional: the committed derivation in robot/data

    [chain]                  # the joints the planner moves, base to tip
    joints = ["panda_joint1", ..., "panda_joint7"]

    [held]                   # joints out of the chain, locked at load time (overridable: --hold)
    torso_lift_joint = 0.30

    [parked]                 # every other movable joint is baked into the derivation at 0, or here
    l_shoulder_pan_joint = 1.5

    [camera]                 # the camera body on the parent link: x along the optical axis, y left,
    parent = "panda_hand"    # z up (image up); the optical frame (z forward, x right, y down) sits
    xyz = [0.06, 0.0, 0.05]  # at its lens, half the body's depth ahead
    rpy = [0.0, -1.5707963267948966, 0.0]
    box = [0.035, 0.18, 0.05]

    [base]                   # the base link in the world; a base above the floor stands on a pedestal
    xy = [0.0, -0.30]
    yaw = 0.0
    z = 0.65

    [limits]
    acceleration = 4.0       # rad/s², every joint (or a list); velocities come from the URDF
    velocity_scale = 1.0     # multiplies the URDF's velocity limits

    [ready]                  # the episodes' start configuration, chain order
    q = [...]

    [collision]
    srdf = "example-robot-data:pr2_description/srdf/pr2.srdf"  # optional; else pairs are sampled
    ik_links = [...]         # optional: links the IK keeps off obstacles

    [ros]
    trajectory_topic = "/arm_controller/joint_trajectory"       # optional

``example-robot-data:`` names a file of the installed example-robot-data (its ``robots/``
folder). Every field is checked when the profile loads; a wrong one raises
:class:`nvp.errors.ConfigError` naming the field (the CLI prints it and exits with status 2).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import ConfigError, MissingDependencyError
from nvp.io import config_hash

PROFILE_DIR = Path(__file__).resolve().parent / "data" / "profiles"
DATA_DIR = Path(__file__).resolve().parent / "data"
ERD_PREFIX = "example-robot-data:"
SHIPPED = ("pr2", "panda", "ur5")
DEFAULT_PROFILE = "pr2"
CAMERA_LINK = "wrist_camera_link"
CAMERA_FRAME = "wrist_camera_optical_frame"
DEFAULT_ACCELERATION = 4.0  # rad/s²: twice what the motion planner times trajectories with


@dataclass(frozen=True)
class CameraMount:
    """The wrist camera: a box body on ``parent``, its optical frame at the lens.

    Attributes:
        parent: The link the camera is rigidly attached to (moved by the chain).
        xyz, rpy: Pose of the camera body in the parent link (x along the optical axis, y left,
            z up), metres and radians (URDF convention: fixed-axis roll, pitch, yaw).
        box: (depth along the optical axis, width, height) of the body, metres.
    """

    parent: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    box: tuple[float, float, float] = (0.035, 0.18, 0.05)


@dataclass(frozen=True)
class RobotProfile:
    """One arm with a wrist camera, as a profile file describes it (see the module docstring).

    Attributes:
        name: Short name (``pr2``, ``panda``, ...).
        description: One line for reports.
        source: The URDF the arm is derived from (an absolute path, or ``example-robot-data:...``).
        derived: File name in ``robot/data`` of the committed derivation, or "" (derived at load time).
        joints: The chain the planner moves, base to tip.
        held: Joints out of the chain, locked at load time, and their default values.
        parked: Values baked into the derivation for other movable joints (default 0).
        camera: The camera mount.
        base_xy, base_yaw, base_z: Default pose of the robot's root link in the world.
        acceleration: (n,) acceleration limits, rad/s².
        velocity_scale: Factor on the URDF's velocity limits.
        ready: (n,) the start configuration, rad, chain order.
        srdf: An SRDF whose disabled pairs are used (absolute path or ``example-robot-data:...``),
            or "" (pairs are sampled).
        ik_links: Links the IK keeps off obstacles (empty: the default rule of :mod:`robot.mujoco_model`).
        trajectory_topic: The controller's trajectory topic for the ROS nodes, or "" (their default).
        path: The profile file.
    """

    name: str
    description: str
    source: str
    derived: str
    joints: tuple[str, ...]
    held: tuple[tuple[str, float], ...]
    parked: tuple[tuple[str, float], ...]
    camera: CameraMount
    base_xy: tuple[float, float]
    base_yaw: float
    base_z: float
    acceleration: tuple[float, ...]
    velocity_scale: float
    ready: tuple[float, ...]
    srdf: str = ""
    ik_links: tuple[str, ...] = ()
    trajectory_topic: str = ""
    path: str = field(default="", compare=False)

    @property
    def dof(self) -> int:
        """Number of joints the planner moves."""
        return len(self.joints)

    @property
    def ready_q(self) -> np.ndarray:
        """(n,) read-only copy of the ready configuration."""
        q = np.array(self.ready, float)
        q.setflags(write=False)
        return q

    def held_values(self, overrides: Mapping[str, float] | None = None) -> dict[str, float]:
        """The held joints' values with ``overrides`` applied (unknown names raise ConfigError)."""
        values = dict(self.held)
        for k, v in (overrides or {}).items():
            if k not in values:
                raise ConfigError(f"profile {self.name}: '{k}' is not a held joint (held: {sorted(values) or 'none'})")
            values[k] = float(v)
        return values

    def key(self) -> str:
        """A hash of everything that shapes the derived robot (cache keys)."""
        return config_hash(
            self.name, self.source, self.derived, self.joints, self.parked, self.camera, self.srdf, self.ik_links
        )


@lru_cache(maxsize=1)
def example_robot_data_dir() -> Path:
    """The installed ``share/example-robot-data`` directory (holding ``robots/``)."""
    try:
        from example_robot_data.robots_loader import getModelPath  # here: its absence is one clear error
    except ImportError as exc:
        raise MissingDependencyError(
            "example-robot-data (and its loader package example-robot-data-loaders) is not installed: "
            "run ./run.sh setup, or pip install example-robot-data example-robot-data-loaders"
        ) from exc
    try:
        robots = Path(getModelPath("pr2_description/urdf/pr2.urdf"))
    except Exception as exc:  # the loader raises IOError when the model is missing
        raise MissingDependencyError(f"example-robot-data has no PR2 model: {exc}") from exc
    return robots.parent


def resolve_source(spec: str, base_dir: Path | None = None) -> Path:
    """The file a profile names: ``example-robot-data:<path>`` or a path (relative to ``base_dir``)."""
    if spec.startswith(ERD_PREFIX):
        return example_robot_data_dir() / "robots" / spec[len(ERD_PREFIX) :]
    p = Path(spec).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return p.resolve()


def _table(data: Mapping[str, Any], name: str, path: Path, required: bool = True) -> dict[str, Any]:
    t = data.get(name)
    if t is None:
        if required:
            raise ConfigError(f"robot profile {path}: the [{name}] table is missing")
        return {}
    if not isinstance(t, dict):
        raise ConfigError(f"robot profile {path}: {name} must be a table ([{name}])")
    return t


def _floats(value: Any, n: int | None, path: Path, key: str) -> tuple[float, ...]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ConfigError(f"robot profile {path}: {key} must be a list of numbers, got {value!r}")
    out = tuple(float(v) for v in value)
    if n is not None and len(out) != n:
        raise ConfigError(f"robot profile {path}: {key} needs {n} numbers, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ConfigError(f"robot profile {path}: {key} must be finite, got {list(out)}")
    return out


def _float(value: Any, path: Path, key: str) -> float:
    return _floats(value, 1, path, key)[0]


def _base_z(base: Mapping[str, Any], path: Path) -> float:
    z = _float(base.get("z", 0.0), path, "base.z")
    if z < 0:
        raise ConfigError(f"robot profile {path}: base.z = {z:g} m is below the floor (z = 0; above it, a pedestal)")
    return z


def _str(t: Mapping[str, Any], name: str, path: Path, table: str, default: str | None = None) -> str:
    v = t.get(name, default)
    if v is None:
        raise ConfigError(f"robot profile {path}: {table}.{name} is missing")
    if not isinstance(v, str):
        raise ConfigError(f"robot profile {path}: {table}.{name} must be a string, got {v!r}")
    return v


def _joint_values(t: Mapping[str, Any], path: Path, table: str) -> tuple[tuple[str, float], ...]:
    return tuple((str(k), _float(v, path, f"{table}.{k}")) for k, v in t.items())


def parse_profile(data: Mapping[str, Any], path: Path) -> RobotProfile:
    """A :class:`RobotProfile` from parsed TOML (checks shapes and types; URDF facts are checked
    when the robot is derived, :mod:`robot.derive`)."""
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"robot profile {path}: name must be a non-empty string")
    urdf = _table(data, "urdf", path)
    chain = _table(data, "chain", path)
    joints = chain.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) and j for j in joints):
        raise ConfigError(f"robot profile {path}: chain.joints must be a non-empty list of joint names")
    if len(set(joints)) != len(joints):
        raise ConfigError(f"robot profile {path}: chain.joints names a joint twice: {joints}")
    n = len(joints)
    held = _joint_values(_table(data, "held", path, required=False), path, "held")
    parked = _joint_values(_table(data, "parked", path, required=False), path, "parked")
    for j, _ in held + parked:
        if j in joints:
            raise ConfigError(f"robot profile {path}: {j} is in chain.joints and also held or parked")
    cam = _table(data, "camera", path)
    box = _floats(cam.get("box", [0.035, 0.18, 0.05]), 3, path, "camera.box")
    if min(box) <= 0:
        raise ConfigError(f"robot profile {path}: camera.box sizes must be positive, got {list(box)}")
    xyz = _floats(cam.get("xyz", [0, 0, 0]), 3, path, "camera.xyz")
    rpy = _floats(cam.get("rpy", [0, 0, 0]), 3, path, "camera.rpy")
    camera = CameraMount(
        _str(cam, "parent", path, "camera"),
        (xyz[0], xyz[1], xyz[2]),
        (rpy[0], rpy[1], rpy[2]),
        (box[0], box[1], box[2]),
    )
    base = _table(data, "base", path, required=False)
    bxy = _floats(base.get("xy", [0.0, 0.0]), 2, path, "base.xy")
    limits = _table(data, "limits", path, required=False)
    acc = _floats(limits.get("acceleration", DEFAULT_ACCELERATION), None, path, "limits.acceleration")
    if len(acc) == 1:
        acc = acc * n
    if len(acc) != n or min(acc) <= 0:
        raise ConfigError(f"robot profile {path}: limits.acceleration needs 1 or {n} positive numbers")
    scale = _float(limits.get("velocity_scale", 1.0), path, "limits.velocity_scale")
    if not 0 < scale <= 1:
        raise ConfigError(f"robot profile {path}: limits.velocity_scale must be in (0, 1], got {scale}")
    ready = _floats(_table(data, "ready", path).get("q"), n, path, "ready.q")
    coll = _table(data, "collision", path, required=False)
    ik_links = coll.get("ik_links", [])
    if not isinstance(ik_links, list) or not all(isinstance(x, str) for x in ik_links):
        raise ConfigError(f"robot profile {path}: collision.ik_links must be a list of link names")
    ros = _table(data, "ros", path, required=False)
    source = _str(urdf, "source", path, "urdf")
    srdf = _str(coll, "srdf", path, "collision", "")
    base_dir = path.parent
    if not source.startswith(ERD_PREFIX):
        source = str(resolve_source(source, base_dir))
    if srdf and not srdf.startswith(ERD_PREFIX):
        srdf = str(resolve_source(srdf, base_dir))
    return RobotProfile(
        name=name,
        description=_str(data, "description", path, "profile", ""),
        source=source,
        derived=_str(urdf, "derived", path, "urdf", ""),
        joints=tuple(joints),
        held=held,
        parked=parked,
        camera=camera,
        base_xy=(bxy[0], bxy[1]),
        base_yaw=_float(base.get("yaw", 0.0), path, "base.yaw"),
        base_z=_base_z(base, path),
        acceleration=acc,
        velocity_scale=scale,
        ready=ready,
        srdf=srdf,
        ik_links=tuple(ik_links),
        trajectory_topic=_str(ros, "trajectory_topic", path, "ros", ""),
        path=str(path),
    )


@lru_cache(maxsize=16)
def _load_file(path: Path, mtime_ns: int) -> RobotProfile:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"robot profile {path}: cannot read it ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"robot profile {path}: not valid TOML ({exc})") from None
    return parse_profile(data, path)


def load_profile(spec: str | Path | RobotProfile = DEFAULT_PROFILE) -> RobotProfile:
    """A shipped profile by name (``pr2``, ``panda``, ``ur5``) or a profile file by path."""
    if isinstance(spec, RobotProfile):
        return spec
    s = str(spec)
    if s in SHIPPED:
        path = PROFILE_DIR / f"{s}.toml"
    else:
        path = Path(s).expanduser()
        if not path.suffix and not path.exists():
            raise ConfigError(f"unknown robot '{s}': use one of {', '.join(SHIPPED)} or a profile file (.toml)")
        if not path.is_file():
            raise ConfigError(f"robot profile {path} does not exist")
        path = path.resolve()
    return _load_file(path, path.stat().st_mtime_ns)

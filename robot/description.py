"""The robot description the stack uses, resolved for a robot profile and a configuration.

A profile (:mod:`robot.profile`) names the arm's URDF, the joint chain the planner moves, the
joints held fixed and the wrist camera's mount. Its derived description (:mod:`robot.derive`;
committed in ``robot/data`` for the shipped profiles by ``urdf/generate.py``, derived into the
cache for a user's profile) keeps the chain and the held joints movable and adds the camera. At
load time :func:`resolved_urdf` turns it into the file every loader reads (Pinocchio, MuJoCo,
pybullet): mesh paths become absolute paths (into the installed example-robot-data, or next to
the user's URDF), and the held joints are locked at their configured values (fixed joints), so
all loaders share the same n-DOF arm.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from nvp.errors import ConfigError, RobotModelError
from nvp.geometry import make_transform
from nvp.io import atomic_write_text, config_hash
from nvp.paths import cache_dir
from robot.derive import bake_joint, derive_urdf_text
from robot.meshes import mujoco_mesh
from robot.profile import (
    CAMERA_FRAME,
    CAMERA_LINK,
    DATA_DIR,
    RobotProfile,
    example_robot_data_dir,
    load_profile,
    resolve_source,
)

__all__ = [
    "CAMERA_FRAME",
    "CAMERA_LINK",
    "RobotConfig",
    "example_robot_data_dir",
    "resolved_urdf",
    "resolved_urdf_text",
]

PACKAGE_PREFIX = "package://example-robot-data/"


def _default_profile() -> RobotProfile:
    return load_profile()


@dataclass(frozen=True)
class RobotConfig:
    """Which arm, where it stands and how it is set up.

    Attributes:
        profile: The robot profile (default: the PR2's).
        base_xy: (x, y) of the robot's root link in the world, metres (None: the profile's).
        base_yaw: Heading of the base in the world, radians (None: the profile's).
        base_z: Height of the root link, metres (None: the profile's; above 0 it stands on a pedestal).
        held: Values of held joints overriding the profile's, as (name, value) pairs.
        camera_frame: The optical frame the camera tasks refer to.
    """

    profile: RobotProfile = field(default_factory=_default_profile)
    base_xy: tuple[float, float] | None = None
    base_yaw: float | None = None
    base_z: float | None = None
    held: tuple[tuple[str, float], ...] = ()
    camera_frame: str = CAMERA_FRAME

    def __post_init__(self) -> None:
        p = self.profile
        if self.base_xy is None:
            object.__setattr__(self, "base_xy", p.base_xy)
        if self.base_yaw is None:
            object.__setattr__(self, "base_yaw", p.base_yaw)
        if self.base_z is None:
            object.__setattr__(self, "base_z", p.base_z)
        xy = tuple(float(v) for v in self.base_xy)  # type: ignore[union-attr]
        object.__setattr__(self, "base_xy", xy)
        values = (*xy, float(self.base_yaw), float(self.base_z))  # type: ignore[arg-type]
        if len(xy) != 2 or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"robot base must be finite: xy {self.base_xy}, yaw {self.base_yaw}, z {self.base_z}")
        if float(self.base_z) < 0:  # type: ignore[arg-type]
            raise ConfigError(f"robot base z {self.base_z} m is below the floor (z = 0)")
        held = p.held_values(dict(self.held))
        limits = _held_limits(p)
        for name, v in held.items():
            if not math.isfinite(v):
                raise ConfigError(f"held joint {name} must be finite, got {v}")
            lo, hi = limits.get(name, (-math.inf, math.inf))
            if not lo - 1e-12 <= v <= hi + 1e-12:
                raise ConfigError(f"held joint {name} = {v} is outside its range [{lo:g}, {hi:g}] (profile {p.name})")

    @property
    def held_values(self) -> dict[str, float]:
        """The held joints and the values they are locked at."""
        return self.profile.held_values(dict(self.held))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The chain the planner moves."""
        return self.profile.joints

    @property
    def dof(self) -> int:
        return self.profile.dof

    @property
    def base_pose(self) -> np.ndarray:
        """(4, 4) world pose of the robot's root link."""
        x, y, yaw, z = self.base
        c, s = math.cos(yaw), math.sin(yaw)
        return make_transform(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.array([x, y, z]))

    @property
    def base(self) -> tuple[float, float, float, float]:
        """(x, y, yaw, z) of the robot's root link in the world (the profile's where not given)."""
        assert self.base_xy is not None and self.base_yaw is not None and self.base_z is not None
        return (float(self.base_xy[0]), float(self.base_xy[1]), float(self.base_yaw), float(self.base_z))


def robot_config(
    spec: str | RobotProfile = "pr2",
    base: tuple[float, float, float] | None = None,
    held: dict[str, float] | None = None,
) -> RobotConfig:
    """A :class:`RobotConfig` from a profile name or file, an optional base (x, y, yaw) and held values."""
    profile = load_profile(spec)
    held_t = tuple(sorted((held or {}).items()))
    if base is None:
        return RobotConfig(profile, held=held_t)
    return RobotConfig(profile, base_xy=(float(base[0]), float(base[1])), base_yaw=float(base[2]), held=held_t)


def derived_urdf_path(profile: RobotProfile) -> Path:
    """Where the profile's derived URDF lives: its committed file in ``robot/data``, or the cache."""
    if profile.derived:
        path = DATA_DIR / profile.derived
        if not path.is_file():
            raise RobotModelError(
                f"robot description {path} is missing: regenerate it (python urdf/generate.py in the source tree) "
                "or reinstall nvp"
            )
        return path
    src = resolve_source(profile.source)
    key = config_hash(profile.key(), src.stat().st_mtime_ns if src.exists() else 0, str(src))
    path = cache_dir("urdf") / f"{profile.name}_derived_{key}.urdf"
    if not path.exists():
        atomic_write_text(path, derive_urdf_text(profile))
    return path


@lru_cache(maxsize=16)
def _held_limits(profile: RobotProfile) -> dict[str, tuple[float, float]]:
    root = ET.fromstring(derived_urdf_path(profile).read_text())
    out = {}
    held = {k for k, _ in profile.held}
    for joint in root.findall("joint"):
        limit = joint.find("limit")
        if joint.get("name") in held and limit is not None:
            out[str(joint.get("name"))] = (float(limit.get("lower", "-inf")), float(limit.get("upper", "inf")))
    return out


_MESH = re.compile(r'filename="([^"]+)"')


def _absolute_meshes(text: str, profile: RobotProfile) -> str:
    share = str(example_robot_data_dir()) + "/" if PACKAGE_PREFIX in text else ""
    src_dir = resolve_source(profile.source).parent

    def fix(m: re.Match[str]) -> str:
        f = m.group(1)
        if f.startswith(PACKAGE_PREFIX):
            return f'filename="{share}{f[len(PACKAGE_PREFIX) :]}"'
        if f.startswith("package://"):
            raise ConfigError(
                f"robot profile {profile.path}: urdf.source uses the mesh {f}; only package://example-robot-data/ "
                "can be resolved here: give mesh paths relative to the URDF or absolute"
            )
        if f.startswith("file://"):
            f = f[len("file://") :]
        p = Path(f)
        return f'filename="{p if p.is_absolute() else (src_dir / p).resolve()}"'

    return _MESH.sub(fix, text)


def resolved_urdf_text(config: RobotConfig, for_mujoco: bool = False) -> str:
    """The URDF text for ``config``: absolute mesh paths, held joints locked; optionally with the
    ``<mujoco>`` compiler element MuJoCo needs to compile it."""
    text = _absolute_meshes(derived_urdf_path(config.profile).read_text(), config.profile)
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for coll in link.findall("collision"):
            for mesh in coll.iter("mesh"):
                where = f"robot profile {config.profile.path}: link {link.get('name')}"
                mesh.set("filename", str(mujoco_mesh(Path(mesh.get("filename", "")), where)))
    held = config.held_values
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name in held:
            bake_joint(joint, held.pop(str(name)))
    if held:
        raise RobotModelError(f"the robot description has no held joints {sorted(held)}: regenerate it")
    if for_mujoco:
        mj = ET.SubElement(root, "mujoco")
        ET.SubElement(
            mj, "compiler", balanceinertia="true", discardvisual="true", fusestatic="false", strippath="false"
        )
    return ET.tostring(root, encoding="unicode")


def resolved_urdf(config: RobotConfig, for_mujoco: bool = False) -> Path:
    """Path of the resolved URDF for ``config`` in the cache (written once, atomically)."""
    derived = derived_urdf_path(config.profile)
    key = config_hash(
        config.profile.key(),
        sorted(config.held_values.items()),
        for_mujoco,
        derived.stat().st_mtime_ns,
        str(derived),
        str(example_robot_data_dir()),
    )
    path = cache_dir("urdf") / f"{config.profile.name}_wrist_camera_{key}{'_mujoco' if for_mujoco else ''}.urdf"
    if not path.exists():
        atomic_write_text(path, resolved_urdf_text(config, for_mujoco))
    return path

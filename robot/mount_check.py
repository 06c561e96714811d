"""Checks of a robot profile that need the arm's geometry: its ready pose and its camera mount.

Run once per profile (and held-joint values) when its robot is first loaded into a pybullet
world, with the self-collision sampling (:mod:`robot.collision_pairs`), whose cached result
exists only for a profile that passed them:

* ``ready.q`` lies within the chain joints' limits;
* ``camera.xyz`` / ``camera.rpy`` do not put the camera body inside a link at the ready
  configuration: pybullet's closest points between ``wrist_camera_link`` and every other link,
  deeper than :data:`MAX_DEPTH` (its parent may be touched: :data:`MAX_PARENT_DEPTH`).

The shipped profiles' deepest contacts are the PR2 camera's with its gripper fingers (under
1 mm, convex hulls); a camera placed at its parent's origin is centimetres deep.
Self-collision of the ready configuration is checked by the sampling itself
(:func:`robot.collision_pairs.sample_disabled_pairs`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nvp.errors import ConfigError
from robot.description import RobotConfig
from robot.profile import CAMERA_FRAME, CAMERA_LINK

MAX_DEPTH = 0.003  # m: deeper than this into any other link, the camera is inside it
MAX_PARENT_DEPTH = 0.010  # m: a camera may sit on its parent's surface (convex hulls add some slack)


def _where(config: RobotConfig) -> str:
    return f"robot profile {config.profile.path or config.profile.name}"


def check_ready_limits(config: RobotConfig, lower: np.ndarray, upper: np.ndarray) -> None:
    """ConfigError naming ``ready.q`` if a value lies outside its joint's limits ((n,) each)."""
    q = config.profile.ready_q
    for i, (name, v, lo, hi) in enumerate(zip(config.joint_names, q, lower, upper)):
        if not lo - 1e-9 <= v <= hi + 1e-9:
            raise ConfigError(
                f"{_where(config)}: ready.q[{i}] = {v:g} is outside the limits [{lo:.4g}, {hi:.4g}] of {name}"
            )


def camera_penetrations(p: Any, body: int, cid: int, names: dict[int, str]) -> list[tuple[float, str]]:
    """(depth m, link) of every link the camera body penetrates at the current configuration,
    deepest first (``p``: the pybullet module; ``names``: link index → link name, -1 the base)."""
    index = {v: k for k, v in names.items()}
    cam = index[CAMERA_LINK]
    out = []
    for i, name in names.items():
        if name in (CAMERA_LINK, CAMERA_FRAME):
            continue
        points = p.getClosestPoints(body, body, 0.0, linkIndexA=cam, linkIndexB=i, physicsClientId=cid)
        depth = max((-float(c[8]) for c in points), default=0.0)
        if depth > 0.0:
            out.append((depth, name))
    return sorted(out, reverse=True)


def check_camera_mount(config: RobotConfig, p: Any, body: int, cid: int, names: dict[int, str]) -> None:
    """ConfigError naming ``camera.xyz/rpy`` if the camera body is inside a link (the arm set to
    its ready configuration by the caller)."""
    parent = config.profile.camera.parent
    for depth, link in camera_penetrations(p, body, cid, names):
        if depth > (MAX_PARENT_DEPTH if link == parent else MAX_DEPTH):
            raise ConfigError(
                f"{_where(config)}: camera.xyz/rpy puts the camera inside {link} ({1e3 * depth:.0f} mm deep at "
                f"the ready configuration): move the mount out of the link"
            )

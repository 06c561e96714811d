"""Deriving an arm + wrist camera description from a robot's URDF, as a profile says.

The same steps for every arm (``urdf/generate.py`` writes the shipped profiles' results to
``robot/data``; a user's profile is derived at load time, :mod:`robot.description`):

1. keep every link with its visual and collision geometry; drop ``<gazebo>``,
   ``<transmission>`` and ``<mimic>`` elements (and ``<verbose>`` inside collisions); drop a
   root link named ``world`` that carries nothing (MuJoCo and pybullet want the arm's base as
   the root);
2. keep movable the chain joints and the held joints (locked at load time); a continuous chain
   joint becomes revolute with limits ±π, so every loader and OMPL see bounded angles
   (Pinocchio would use a cos/sin pair for a continuous joint) and every orientation stays
   reachable;
3. turn every other movable joint into a fixed one with its ``[parked]`` value (default 0)
   baked into the origin;
4. add the depth camera: ``wrist_camera_link``, a box on the camera's parent link, and
   ``wrist_camera_optical_frame`` at its lens (z forward, x right, y down: the ROS optical
   convention, rpy (−π/2, 0, −π/2) from the camera link).

What is checked (each a :class:`nvp.errors.ConfigError` naming the profile's field): the URDF
parses, the chain, held and parked joints exist and move, the chain is one serial chain, its
collision meshes are files MuJoCo reads (STL, OBJ, MSH) or that :mod:`robot.meshes` converts
to STL at load time (COLLADA, as example-robot-data's Kinova has, PLY, OFF, glTF), and the
camera's parent link is moved by the whole chain. The checks that need
the arm's geometry (ready pose, camera mount) come when it is first loaded in a world
(:mod:`robot.mount_check`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from nvp.errors import ConfigError
from robot.meshes import CONVERTIBLE, READABLE
from robot.profile import CAMERA_FRAME, CAMERA_LINK, ERD_PREFIX, RobotProfile, resolve_source

OPTICAL_RPY = (-np.pi / 2, 0.0, -np.pi / 2)  # camera link (x fwd, y left, z up) → optical frame
MOVABLE = ("revolute", "continuous", "prismatic")
COLLISION_MESHES = READABLE + CONVERTIBLE  # MuJoCo reads the first, robot.meshes converts the others


def _fmt(values: object) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)  # type: ignore[attr-defined]


def parse_urdf(path: Path, profile: RobotProfile) -> ET.Element:
    """The URDF's root element (ConfigError naming urdf.source if it is missing or does not parse)."""
    try:
        root = ET.fromstring(path.read_text())
    except OSError as exc:
        raise ConfigError(f"robot profile {profile.path}: urdf.source {path} cannot be read ({exc.strerror})") from None
    except ET.ParseError as exc:
        raise ConfigError(f"robot profile {profile.path}: urdf.source {path} is not valid XML ({exc})") from None
    if root.tag != "robot":
        raise ConfigError(f"robot profile {profile.path}: urdf.source {path} is not a URDF (root <{root.tag}>)")
    return root


def bake_joint(joint: ET.Element, value: float) -> None:
    """Turns a movable joint into a fixed one whose origin includes the motion for ``value``."""
    origin = joint.find("origin")
    xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0").split() if origin is not None else "0 0 0".split())])
    rpy = np.array([float(v) for v in (origin.get("rpy", "0 0 0").split() if origin is not None else "0 0 0".split())])
    axis_el = joint.find("axis")
    axis_txt = axis_el.get("xyz") if axis_el is not None else None
    axis = np.array([float(v) for v in axis_txt.split()]) if axis_txt else np.array([1.0, 0, 0])
    R = Rotation.from_euler("xyz", rpy)
    if joint.get("type") == "prismatic":
        xyz = xyz + R.apply(axis * value)
    else:
        R = R * Rotation.from_rotvec(axis / np.linalg.norm(axis) * value)
    for tag in ("axis", "limit", "safety_controller", "calibration", "dynamics", "mimic"):
        for el in joint.findall(tag):
            joint.remove(el)
    joint.set("type", "fixed")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", _fmt(xyz))
    origin.set("rpy", _fmt(R.as_euler("xyz")))


def _add_camera(robot: ET.Element, profile: RobotProfile) -> None:
    mount = profile.camera
    box = _fmt(mount.box)
    link = ET.SubElement(robot, "link", name=CAMERA_LINK)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value="0.2")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "inertia", ixx="0.0006", ixy="0", ixz="0", iyy="0.00006", iyz="0", izz="0.0006")
    for kind in ("visual", "collision"):
        el = ET.SubElement(link, kind)
        ET.SubElement(el, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(ET.SubElement(el, "geometry"), "box", size=box)
        if kind == "visual":
            ET.SubElement(el, "material", name="Black")
    joint = ET.SubElement(robot, "joint", name="wrist_camera_joint", type="fixed")
    ET.SubElement(joint, "origin", xyz=_fmt(mount.xyz), rpy=_fmt(mount.rpy))
    ET.SubElement(joint, "parent", link=mount.parent)
    ET.SubElement(joint, "child", link=CAMERA_LINK)

    optical = ET.SubElement(robot, "link", name=CAMERA_FRAME)
    # A tiny inertial so every loader keeps the frame as a body.
    inertial = ET.SubElement(optical, "inertial")
    ET.SubElement(inertial, "mass", value="0.001")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "inertia", ixx="1e-7", ixy="0", ixz="0", iyy="1e-7", iyz="0", izz="1e-7")
    joint = ET.SubElement(robot, "joint", name="wrist_camera_optical_joint", type="fixed")
    ET.SubElement(joint, "origin", xyz=_fmt((mount.box[0] / 2, 0, 0)), rpy=_fmt(OPTICAL_RPY))
    ET.SubElement(joint, "parent", link=CAMERA_LINK)
    ET.SubElement(joint, "child", link=CAMERA_FRAME)


def _drop_empty_world(root: ET.Element) -> None:
    """Removes a root link ``world`` that carries nothing and is fixed to the base at the identity."""
    world = next((el for el in root.findall("link") if el.get("name") == "world"), None)
    if world is None or len(world):
        return
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if child is not None and child.get("link") == "world":
            return  # not the root
        if parent is None or parent.get("link") != "world":
            continue
        origin = joint.find("origin")
        values = (origin.get("xyz", "0 0 0") + " " + origin.get("rpy", "0 0 0")).split() if origin is not None else []
        if joint.get("type") != "fixed" or any(float(v) != 0.0 for v in values):
            return  # a real transform or a joint to the base: keep the world link
    for joint in root.findall("joint"):
        parent = joint.find("parent")
        if parent is not None and parent.get("link") == "world":
            root.remove(joint)
    root.remove(world)


def check_structure(root: ET.Element, profile: RobotProfile, src: Path) -> None:
    """The profile's joints exist and move, the chain is serial, the camera rides on its tip."""
    where = f"robot profile {profile.path}"
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {el.get("name") for el in root.findall("link")}

    def end(j: ET.Element, tag: str) -> str:
        el = j.find(tag)
        return el.get("link", "") if el is not None else ""

    for table, names in (
        ("chain.joints", profile.joints),
        ("held", [k for k, _ in profile.held]),
        ("parked", [k for k, _ in profile.parked]),
    ):
        for name in names:
            if name not in joints:
                movable = sorted(str(n) for n, j in joints.items() if j.get("type") in MOVABLE)
                raise ConfigError(
                    f"{where}: {table}: the URDF {src.name} has no joint '{name}' (movable joints: {movable})"
                )
            if joints[name].get("type") not in MOVABLE:
                raise ConfigError(
                    f"{where}: {table}: joint '{name}' of {src.name} is {joints[name].get('type')}, not movable"
                )
    # the links each chain joint moves rigidly (through fixed or baked joints, not through the next chain joint)
    held = {k for k, _ in profile.held}
    kids: dict[str, list[ET.Element]] = {}
    for j in joints.values():
        kids.setdefault(end(j, "parent"), []).append(j)

    def rigid_below(link: str) -> set[str]:
        out, todo = {link}, [link]
        while todo:
            for j in kids.get(todo.pop(), []):
                if j.get("name") in profile.joints or j.get("name") in held:
                    continue
                c = end(j, "child")
                out.add(c)
                todo.append(c)
        return out

    for a, b in zip(profile.joints, profile.joints[1:]):
        if end(joints[b], "parent") not in rigid_below(end(joints[a], "child")):
            raise ConfigError(
                f"{where}: chain.joints is not one serial chain: {b} does not follow {a} "
                f"({b}'s parent is {end(joints[b], 'parent')})"
            )
    for link in root.findall("link"):
        for coll in link.findall("collision"):
            for mesh in coll.iter("mesh"):
                f = Path(mesh.get("filename", ""))
                if f.suffix.lower() not in COLLISION_MESHES:
                    raise ConfigError(
                        f"{where}: urdf.source: the collision mesh {f.name} of link {link.get('name')} in {src.name} "
                        f"is not one of {', '.join(COLLISION_MESHES)}, which MuJoCo (the IK's model) reads or "
                        "which can be converted: convert the collision meshes (e.g. to STL) in a copy of the URDF"
                    )
    parent = profile.camera.parent
    if parent not in links:
        raise ConfigError(f"{where}: camera.parent: the URDF {src.name} has no link '{parent}'")
    tip = rigid_below(end(joints[profile.joints[-1]], "child"))
    if parent not in tip:
        chain_links = [end(joints[j], "child") for j in profile.joints]
        raise ConfigError(
            f"{where}: camera.parent '{parent}' is not moved by the whole chain: it must be the last chain "
            f"joint's child {chain_links[-1]} or rigidly attached to it (chain links: {chain_links})"
        )


def derive_urdf_text(profile: RobotProfile) -> str:
    """The derived URDF text of ``profile`` (mesh paths as in the source)."""
    src = resolve_source(profile.source)
    root = parse_urdf(src, profile)
    check_structure(root, profile, src)
    for tag in ("gazebo", "transmission"):
        for el in root.findall(tag):
            root.remove(el)
    parked = dict(profile.parked)
    keep = set(profile.joints) | {k for k, _ in profile.held}
    for joint in root.findall("joint"):
        name, jtype = joint.get("name"), joint.get("type")
        for el in joint.findall("mimic"):
            joint.remove(el)
        if name in profile.joints and jtype == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="1")
            limit.set("lower", _fmt([-np.pi]))
            limit.set("upper", _fmt([np.pi]))
            continue
        if jtype in ("fixed", "floating", "planar") or name in keep:
            continue
        bake_joint(joint, parked.get(str(name), 0.0))
    for link in root.findall("link"):
        for coll in link.findall("collision"):
            for el in coll.findall("verbose"):
                coll.remove(el)
    _drop_empty_world(root)
    _add_camera(root, profile)
    ET.indent(root, space="  ")
    source = profile.source if profile.source.startswith(ERD_PREFIX) else src.name
    header = (
        '<?xml version="1.0"?>\n'
        f"<!-- GENERATED by robot/derive.py (urdf/generate.py) from {source} for the robot profile\n"
        f"     '{profile.name}'. Do not edit by hand: change the profile or the generator and re-run it.\n"
        f"     Movable joints: the chain {', '.join(profile.joints)}"
        + (f" and the held {', '.join(k for k, _ in profile.held)}" if profile.held else "")
        + f"; a wrist depth camera is added on {profile.camera.parent}. -->\n"
    )
    return header + ET.tostring(root, encoding="unicode") + "\n"

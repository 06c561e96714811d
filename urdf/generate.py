#!/usr/bin/env python
"""Regenerates ``robot/data/pr2_wrist_camera.urdf`` (package data of ``robot``) from the PR2 of
the installed example-robot-data.

What it does to example-robot-data's ``pr2_description/urdf/pr2.urdf``:

1. Keeps every link and its visual/collision geometry; drops ``<gazebo>`` and
   ``<transmission>`` elements and ``<mimic>`` tags.
2. Keeps movable: the 7 right-arm joints (r_shoulder_pan … r_wrist_roll) and the torso
   (``torso_lift_joint``, prismatic; the robot layer locks it at the configured height).
3. Makes the two continuous right-arm joints (r_forearm_roll, r_wrist_roll) revolute with
   limits ±π, so that Pinocchio, MuJoCo, pybullet and OMPL all see 7 bounded joint angles
   (Pinocchio would otherwise use a (cos, sin) pair for each); every camera orientation is
   still reachable, and a real PR2 accepts these positions unchanged.
4. Turns every other movable joint into a fixed joint, baking its value into the joint
   origin: the left arm parked hanging down at the robot's left side (clear of the table and
   of the right arm's workspace), head, laser tilt, casters, wheels and both grippers at 0.
5. Adds an Asus Xtion–like depth camera on the right wrist: ``wrist_camera_link`` (a
   0.035 × 0.18 × 0.05 m box, 18 cm along x, above the gripper) rigidly attached to
   ``r_wrist_roll_link``, and ``wrist_camera_optical_frame`` (z forward, x right, y down —
   the ROS optical convention) at its lens.

Mesh paths stay ``package://example-robot-data/...``; ``robot.description`` resolves them to
absolute paths of the installed package at load time, so no loader sees a package:// path.

Usage: ``python urdf/generate.py [--check]`` (``--check`` exits 1 if the file is out of date).
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
OUTPUT = HERE.parent / "robot" / "data" / "pr2_wrist_camera.urdf"

ARM_JOINTS = (
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
)
KEEP_MOVABLE = ARM_JOINTS + ("torso_lift_joint",)
# The left arm hangs down at the robot's left side, out of the right arm's way (the PR2's
# standard tuck would fold it across the front of the torso, where the right arm works).
LEFT_ARM_PARKED = {
    "l_shoulder_pan_joint": 1.5,
    "l_shoulder_lift_joint": 1.29,
    "l_upper_arm_roll_joint": 0.0,
    "l_elbow_flex_joint": -0.15,
    "l_forearm_roll_joint": 0.0,
    "l_wrist_flex_joint": -0.1,
    "l_wrist_roll_joint": 0.0,
}
# Camera mount on r_wrist_roll_link: 15 cm past the wrist, 5 cm above the gripper's axis.
CAMERA_MOUNT_XYZ = (0.15, 0.0, 0.05)
CAMERA_BOX = (0.035, 0.18, 0.05)  # x (depth) × y (width) × z (height) of an Asus Xtion, metres
OPTICAL_RPY = (-np.pi / 2, 0.0, -np.pi / 2)  # camera link (x fwd, y left, z up) → optical frame


def source_urdf() -> Path:
    try:
        from example_robot_data.robots_loader import getModelPath
    except ImportError as exc:  # pragma: no cover - set-up problem
        raise SystemExit(f"example-robot-data-loaders is not installed: {exc}") from None
    return Path(getModelPath("pr2_description/urdf/pr2.urdf")) / "pr2_description" / "urdf" / "pr2.urdf"


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _bake_joint(joint: ET.Element, value: float) -> None:
    """Turns a movable joint into a fixed one whose origin includes the motion for ``value``."""
    origin = joint.find("origin")
    xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0").split() if origin is not None else "0 0 0".split())])
    rpy = np.array([float(v) for v in (origin.get("rpy", "0 0 0").split() if origin is not None else "0 0 0".split())])
    axis_el = joint.find("axis")
    axis = np.array([float(v) for v in axis_el.get("xyz").split()]) if axis_el is not None else np.array([1.0, 0, 0])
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


def _add_camera(robot: ET.Element) -> None:
    box = _fmt(CAMERA_BOX)
    link = ET.SubElement(robot, "link", name="wrist_camera_link")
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
    ET.SubElement(joint, "origin", xyz=_fmt(CAMERA_MOUNT_XYZ), rpy="0 0 0")
    ET.SubElement(joint, "parent", link="r_wrist_roll_link")
    ET.SubElement(joint, "child", link="wrist_camera_link")

    optical = ET.SubElement(robot, "link", name="wrist_camera_optical_frame")
    # A tiny inertial so every loader keeps the frame as a body.
    inertial = ET.SubElement(optical, "inertial")
    ET.SubElement(inertial, "mass", value="0.001")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "inertia", ixx="1e-7", ixy="0", ixz="0", iyy="1e-7", iyz="0", izz="1e-7")
    joint = ET.SubElement(robot, "joint", name="wrist_camera_optical_joint", type="fixed")
    ET.SubElement(joint, "origin", xyz=_fmt((CAMERA_BOX[0] / 2, 0, 0)), rpy=_fmt(OPTICAL_RPY))
    ET.SubElement(joint, "parent", link="wrist_camera_link")
    ET.SubElement(joint, "child", link="wrist_camera_optical_frame")


def generate() -> str:
    src = source_urdf()
    text = src.read_text()
    root = ET.fromstring(text)
    for tag in ("gazebo", "transmission"):
        for el in root.findall(tag):
            root.remove(el)
    for joint in root.findall("joint"):
        name, jtype = joint.get("name"), joint.get("type")
        if name in ARM_JOINTS and jtype == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            limit.set("lower", _fmt([-np.pi]))
            limit.set("upper", _fmt([np.pi]))
            continue
        if jtype in ("fixed", "floating", "planar") or name in KEEP_MOVABLE:
            continue
        _bake_joint(joint, LEFT_ARM_PARKED.get(name, 0.0))
    for link in root.findall("link"):
        for coll in link.findall("collision"):
            for el in coll.findall("verbose"):
                coll.remove(el)
    _add_camera(root)
    ET.indent(root, space="  ")
    header = (
        '<?xml version="1.0"?>\n'
        "<!-- GENERATED by urdf/generate.py from example-robot-data's pr2_description/urdf/pr2.urdf.\n"
        "     Do not edit by hand: change the generator and re-run it. Movable joints: torso_lift_joint\n"
        "     and the 7 right-arm joints; a wrist depth camera is added on r_wrist_roll_link. -->\n"
    )
    body = ET.tostring(root, encoding="unicode")
    return header + body + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed file is out of date")
    args = parser.parse_args(argv)
    text = generate()
    if args.check:
        same = OUTPUT.exists() and OUTPUT.read_text() == text
        print("up to date" if same else f"{OUTPUT} is out of date: run python urdf/generate.py")
        return 0 if same else 1
    OUTPUT.write_text(text)
    print(f"wrote {OUTPUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

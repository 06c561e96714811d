"""Which link pairs of the robot are checked for self-collision.

A pair is skipped when the PR2's SRDF (from example-robot-data) disables it (adjacent links,
links that can never touch, links always in contact), or when both links are rigidly
attached to the same arm segment (the wrist camera, the gripper palm and the wrist roll link).
Only pairs with at least one link moving with the arm are of interest: the rest of the robot
is fixed.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from functools import lru_cache

from robot.description import example_robot_data_dir

# Links rigidly attached to r_wrist_roll_link (the camera mount and the gripper at its rest pose).
WRIST_GROUP = (
    "r_wrist_roll_link",
    "r_gripper_palm_link",
    "wrist_camera_link",
    "wrist_camera_optical_frame",
    "r_gripper_l_finger_link",
    "r_gripper_r_finger_link",
    "r_gripper_l_finger_tip_link",
    "r_gripper_r_finger_tip_link",
    "r_gripper_motor_accelerometer_link",
    "r_gripper_led_frame",
    "r_gripper_tool_frame",
    "r_gripper_l_finger_tip_frame",
    "r_gripper_motor_slider_link",
    "r_gripper_motor_screw_link",
)
# The camera body sits just past the wrist-flex link; they are neighbours on the chain.
EXTRA_DISABLED = (("wrist_camera_link", "r_wrist_flex_link"),)


@lru_cache(maxsize=1)
def disabled_pairs() -> frozenset[frozenset[str]]:
    """Unordered link-name pairs never checked for self-collision."""
    srdf = example_robot_data_dir() / "robots" / "pr2_description" / "srdf" / "pr2.srdf"
    pairs: set[frozenset[str]] = set()
    if srdf.is_file():
        for el in ET.parse(srdf).getroot().iter("disable_collisions"):
            a, b = el.get("link1"), el.get("link2")
            if a is not None and b is not None:
                pairs.add(frozenset((a, b)))
    for i, a in enumerate(WRIST_GROUP):
        for b in WRIST_GROUP[i + 1 :]:
            pairs.add(frozenset((a, b)))
    # The SRDF knows the gripper; the camera inherits the palm's exemptions.
    for pair in list(pairs):
        if "r_gripper_palm_link" in pair and len(pair) == 2:
            other = next(iter(pair - {"r_gripper_palm_link"}))
            pairs.add(frozenset(("wrist_camera_link", other)))
    for a, b in EXTRA_DISABLED:
        pairs.add(frozenset((a, b)))
    return frozenset(pairs)

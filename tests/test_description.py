import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from nvp.errors import ConfigError
from nvp.paths import PACKAGE_ROOT
from robot import description
from robot.description import RobotConfig, resolved_urdf, resolved_urdf_text
from robot.profile import load_profile

ARM_JOINTS = load_profile("pr2").joints


def test_committed_urdf_is_what_the_generator_produces():
    out = subprocess.run(
        [sys.executable, str(PACKAGE_ROOT / "urdf" / "generate.py"), "--check"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_resolved_urdf_has_no_package_paths_and_only_the_arm_moves():
    text = resolved_urdf_text(RobotConfig(held=(("torso_lift_joint", 0.2),)))
    assert "package://" not in text
    root = ET.fromstring(text)
    movable = [j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"]
    assert sorted(movable) == sorted(ARM_JOINTS)
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes and all(m.startswith("/") for m in meshes)
    import os

    assert all(os.path.exists(m) for m in meshes)
    names = {l.get("name") for l in root.findall("link")}
    assert {"wrist_camera_link", "wrist_camera_optical_frame"} <= names


def test_torso_height_moves_the_arm():
    import numpy as np

    from robot.kinematics import ArmKinematics

    low = ArmKinematics(RobotConfig(held=(("torso_lift_joint", 0.1),))).camera_pose(np.zeros(7))
    high = ArmKinematics(RobotConfig(held=(("torso_lift_joint", 0.3),))).camera_pose(np.zeros(7))
    np.testing.assert_allclose(high[:3, 3] - low[:3, 3], [0, 0, 0.2], atol=1e-9)


@pytest.mark.parametrize(
    "kw",
    [
        {"held": (("torso_lift_joint", 0.5),)},
        {"held": (("torso_lift_joint", float("nan")),)},
        {"base_xy": (0.0, float("inf"))},
    ],
)
def test_bad_robot_configuration(kw):
    with pytest.raises(ConfigError):
        RobotConfig(**kw)


def test_missing_example_robot_data_is_one_clear_error(monkeypatch):
    import builtins

    from nvp.errors import MissingDependencyError

    real_import = builtins.__import__

    def fake_import(name, *a, **k):
        if name.startswith("example_robot_data"):
            raise ImportError("No module named 'example_robot_data'")
        return real_import(name, *a, **k)

    description.example_robot_data_dir.cache_clear()
    monkeypatch.setattr(builtins, "__import__", fake_import)
    try:
        with pytest.raises(MissingDependencyError, match="example-robot-data"):
            description.example_robot_data_dir()
    finally:
        monkeypatch.undo()
        description.example_robot_data_dir.cache_clear()


def test_resolved_file_is_cached_per_configuration():
    a = resolved_urdf(RobotConfig(held=(("torso_lift_joint", 0.25),)))
    b = resolved_urdf(RobotConfig(held=(("torso_lift_joint", 0.25),)))
    c = resolved_urdf(RobotConfig(held=(("torso_lift_joint", 0.3),)))
    assert a == b != c and a.exists() and c.exists()

"""nvp.scene: tables, scene files (round trip, bad input) and resting poses."""

import json
from pathlib import Path

import numpy as np
import pytest

from nvp.errors import InputError
from nvp.geometry import make_transform, rotation_from_euler, transform_points
from nvp.scene import PlacedObject, Scene, Table, resting_pose

CUBE = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.05, 0.05) for z in (-0.02, 0.03)])


def test_table_top_and_contains() -> None:
    t = Table(center_xy=(1.0, 0.0), size_xy=(0.4, 0.2), height=0.7)
    np.testing.assert_array_equal(t.top_center, [1.0, 0.0, 0.7])
    assert t.contains_xy(np.array([1.19, 0.09, 5.0]))  # z is ignored
    assert not t.contains_xy(np.array([1.21, 0.0]))
    assert not t.contains_xy(np.array([1.0, -0.11]))
    assert t.contains_xy(np.array([1.15, 0.0]), margin=0.05)
    assert not t.contains_xy(np.array([1.16, 0.0]), margin=0.05)


def scene() -> Scene:
    pose = make_transform(rotation_from_euler(0.5, 0.1, 0.2), np.array([0.6, -0.2, 0.7]))
    return Scene(
        Table((0.7, -0.1), (0.6, 1.0), 0.66, 0.03), (PlacedObject("mug", pose), PlacedObject("bowl", np.eye(4))), "s1"
    )


def test_scene_json_round_trip(tmp_path: Path) -> None:
    s = scene()
    path = tmp_path / "s.json"
    path.write_text(json.dumps(s.to_json()))
    back = Scene.load(path)
    assert back.name == "s1" and back.table == s.table
    assert [o.name for o in back.objects] == ["mug", "bowl"]
    for a, b in zip(back.objects, s.objects):
        np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_array_equal(back.objects[0].position, [0.6, -0.2, 0.7])


def test_scene_json_defaults() -> None:
    s = Scene.from_json({"objects": [{"name": "cup", "pose": np.eye(4).tolist()}]}, "dir/kitchen.json")
    assert s.table == Table() and s.name == "kitchen" and s.objects[0].name == "cup"


@pytest.mark.parametrize(
    "data, message",
    [
        ({"objects": [{"name": "cup", "pose": np.eye(3).tolist()}]}, "finite 4x4 pose"),
        ({"objects": [{"name": "cup", "pose": [[float("nan")] * 4] * 4}]}, "finite 4x4 pose"),
        ({"objects": [{"name": "cup"}]}, "not a valid scene"),
        ({"objects": [{"name": "cup", "pose": "identity"}]}, "not a valid scene"),
        ({"table": {"height": "high"}}, "not a valid scene"),
        ({"table": {"size_xy": 3}}, "not a valid scene"),
    ],
)
def test_bad_scene_descriptions(data: dict, message: str) -> None:
    with pytest.raises(InputError, match=message) as err:
        Scene.from_json(data, "bad.json")
    assert str(err.value).startswith("bad.json")


def test_bad_scene_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        Scene.load(tmp_path / "missing.json")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        Scene.load(tmp_path / "broken.json")


@pytest.mark.parametrize("yaw, roll, pitch", [(0.0, 0.0, 0.0), (0.7, 0.0, 0.0), (0.3, np.pi / 2, 0.0), (1.0, 0.4, 0.2)])
def test_resting_pose_puts_the_lowest_point_on_the_table(yaw: float, roll: float, pitch: float) -> None:
    t = Table(height=0.65)
    T = resting_pose(CUBE, t, 0.5, -0.3, yaw=yaw, roll=roll, pitch=pitch)
    world = transform_points(T, CUBE)
    assert world[:, 2].min() == pytest.approx(0.65, abs=1e-12)
    np.testing.assert_allclose(T[:2, 3], [0.5, -0.3])
    np.testing.assert_allclose(T[:3, :3], rotation_from_euler(yaw, pitch, roll), atol=1e-12)
    if roll == 0.0 and pitch == 0.0:  # upright: the centroid 2 cm above its base
        assert T[2, 3] == pytest.approx(0.67)

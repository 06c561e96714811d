import numpy as np
import pytest

from nvp.errors import ConfigError
from nvp.geometry import make_transform
from nvp.scene import PlacedObject, Scene, Table
from perception.shapes import box as cube
from robot.kinematics import ArmKinematics
from robot.profile import load_profile
from robot.world import PyBulletWorld

READY_Q = load_profile("pr2").ready_q


def box_mesh(half: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """A box of half-extents ``half`` centred at the origin."""
    return cube(tuple(2 * h for h in half))


@pytest.fixture(scope="module")
def world():
    w = PyBulletWorld(scene=Scene(Table()))
    yield w
    w.close()


def test_ready_pose_is_collision_free(world):
    assert world.contacts(READY_Q) == []


def test_camera_pose_matches_pinocchio(world):
    kin = ArmKinematics()
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = kin.random_configuration(rng)
        np.testing.assert_allclose(world.camera_pose(q), kin.camera_pose(q), atol=1e-5)


def test_arm_into_the_table_is_a_collision(world):
    kin = ArmKinematics()
    # The arm reaching down with the camera 10 cm under the table top, above its middle.
    q = np.array([0.15, 0.76, 0.6, -0.17, 1.56, -0.29, -1.59])
    p = kin.camera_pose(q)[:3, 3]
    assert p[2] < Table().height - 0.05 and Table().contains_xy(p[:2], margin=0.1)
    assert any(c.other == "table" for c in world.contacts(q))


def test_self_collision_is_detected_and_adjacent_links_are_not(world):
    # Elbow folded fully with the forearm rolled into the shoulder housing.
    assert world.contacts(np.zeros(7)) == []
    q = np.array([0.0, 0.0, -1.6, -2.32, 0.0, -2.0, 0.0])
    cs = world.contacts(q)
    assert cs and all(c.other.startswith("robot:") or c.other in ("table", "floor") for c in cs)


def test_objects_are_obstacles():
    kin = ArmKinematics()
    q = READY_Q
    cam = kin.camera_pose(q)[:3, 3]
    scene = Scene(Table(), (PlacedObject("block", make_transform(translation=cam)),))
    with PyBulletWorld(scene=scene, meshes={"block": box_mesh((0.05, 0.05, 0.05))}) as w:
        cs = w.contacts(q)
        assert any(c.other.startswith("block") for c in cs)
    with pytest.raises(ConfigError, match="no mesh given"):
        PyBulletWorld(scene=scene, meshes={})


def test_segment_check_finds_a_collision_in_the_middle(world):
    # Both ends free, the straight joint-space segment between them dips the arm into the table.
    a = np.array([-0.73, 0.3, -3.71, -1.87, 2.8, -1.75, 2.21])
    b = np.array([0.18, 0.23, -1.71, -0.41, 1.14, -0.34, 1.62])
    assert not world.in_collision(a) and not world.in_collision(b)
    assert any(c.other == "table" for c in world.contacts((a + b) / 2))
    world.set_configuration(b)
    assert world.segment_in_collision(a, b)
    np.testing.assert_allclose(world.configuration(), b)  # the check leaves the arm where it was
    states = world.segment_states(a, b, 0.02)
    assert np.all(np.abs(np.diff(states, axis=0)) <= 0.02 + 1e-12)


def test_bad_configuration(world):
    with pytest.raises(ConfigError):
        world.set_configuration(np.full(7, np.nan))

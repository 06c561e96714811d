"""planning.episode.scenes: the default scene and the studies' scene generators."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from nvp.errors import InputError
from nvp.geometry import rotation_from_euler, transform_points
from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table
from perception.objects import ObjectDatabase
from planning.episode.scenes import REACH_REGION, default_scene, simulation_scenes, tabletop_scenes


@pytest.fixture(scope="module")
def db() -> ObjectDatabase:
    return ObjectDatabase.default().subset(["handlebottle", "mug", "cerealbox", "sodacan", "bowl", "cup", "teabox"])


def footprint(db: ObjectDatabase, o: PlacedObject) -> np.ndarray:
    """The object's world xy convex hull: (K, 2) vertices in order."""
    v = transform_points(o.pose, db.mesh(o.name)[0])[:, :2]
    return v[ConvexHull(v).vertices]


def separated(a: np.ndarray, b: np.ndarray) -> bool:
    """Two convex polygons do not intersect (an edge normal of one separates them)."""
    for poly in (a, b):
        e = np.roll(poly, -1, axis=0) - poly
        for n in np.c_[-e[:, 1], e[:, 0]]:
            if (a @ n).max() < (b @ n).min() or (b @ n).max() < (a @ n).min():
                return True
    return False


def assert_physical(db: ObjectDatabase, scene: Scene) -> None:
    """Every object stands on the table top (lowest point at its height) and no two footprints overlap."""
    for o in scene.objects:
        z = transform_points(o.pose, db.mesh(o.name)[0])[:, 2]
        assert z.min() == pytest.approx(scene.table.height, abs=1e-9), o.name
        np.testing.assert_allclose(o.pose[:3, :3].T @ o.pose[:3, :3], np.eye(3), atol=1e-12)
    hulls = [footprint(db, o) for o in scene.objects]
    for i in range(len(hulls)):
        for j in range(i):
            assert separated(hulls[i], hulls[j]), (scene.name, scene.objects[i].name, scene.objects[j].name)


def in_region(xy: np.ndarray, region: tuple[float, float, float, float]) -> bool:
    return bool(region[0] <= xy[0] <= region[1] and region[2] <= xy[1] <= region[3])


def poses(scenes: list[Scene]) -> list[tuple[str, bytes]]:
    return [(o.name, np.asarray(o.pose).tobytes()) for s in scenes for o in s.objects]


def test_default_scene(db: ObjectDatabase) -> None:
    scene = default_scene(db)
    assert scene.name == "default" and [o.name for o in scene.objects] == [
        "handlebottle",
        "mug",
        "cerealbox",
        "sodacan",
    ]
    bottle = scene.objects[0]
    np.testing.assert_allclose(bottle.position[:2], DEFAULT_INTEREST_XY)
    np.testing.assert_allclose(bottle.pose[:3, :3], rotation_from_euler(np.radians(120.0)), atol=1e-12)
    assert_physical(db, scene)
    assert poses([scene]) == poses([default_scene(db)])  # no randomness
    # Clutter the database lacks is left out; the object of interest is the database's.
    small = db.subset(["mug", "handlebottle", "bowl"], interest=["mug"])
    assert [o.name for o in default_scene(small).objects] == ["mug"]
    table = Table(height=0.8)
    assert default_scene(db, table).objects[0].position[2] > bottle.position[2] + 0.1


def test_simulation_scenes_layout(db: ObjectDatabase) -> None:
    n_yaws, per = 6, 2
    scenes = simulation_scenes(db, n_yaws=n_yaws, per_hypothesis=per, seed=3)
    assert len(scenes) == (n_yaws + 1) * per
    assert len({s.scene.name for s in scenes}) == len(scenes)
    for i, sim in enumerate(scenes):
        middle, *occluders = sim.scene.objects
        assert middle.name == sim.true_class
        np.testing.assert_allclose(middle.position[:2], DEFAULT_INTEREST_XY)
        if i < n_yaws * per:  # per_hypothesis scenes for every yaw bin, in order
            assert sim.true_class == "handlebottle" and sim.true_yaw_index == i // per
            yaw = 2 * np.pi * sim.true_yaw_index / n_yaws
            np.testing.assert_allclose(middle.pose[:3, :3], rotation_from_euler(yaw), atol=1e-12)
        else:  # then as many with a non-interest object in the middle
            assert sim.true_class in db.clutter and sim.true_yaw_index == -1
        assert 2 <= len(occluders) <= 4
        for o in occluders:
            assert o.name in db.clutter and o.name != middle.name
            assert in_region(o.position, REACH_REGION)
        assert_physical(db, sim.scene)


def test_simulation_occluders_stand_close_around_the_middle(db: ObjectDatabase) -> None:
    def radius(name: str) -> float:
        return 0.5 * float(np.hypot(*db.extent(name)[:2]))

    for sim in simulation_scenes(db, per_hypothesis=2, seed=1):
        middle, *occluders = sim.scene.objects
        for o in occluders:
            clearance = np.hypot(*(o.position[:2] - middle.position[:2])) - radius(o.name) - radius(middle.name)
            assert 0.02 - 1e-9 <= clearance <= 0.12 + 1e-9  # 2–12 cm between the bounding circles


def test_tabletop_scenes_layout(db: ObjectDatabase) -> None:
    table = Table()
    scenes = tabletop_scenes(db, n_setups=4, seed=2)
    assert [s.name for s in scenes] == [f"tabletop-{s:02d}" for s in range(4)]
    for scene in scenes:
        names = [o.name for o in scene.objects]
        assert sum(n in db.interest for n in names) == 2
        assert 8 <= sum(n in db.clutter for n in names) <= 10
        for o in scene.objects:
            if o.name in db.interest:  # within the arm's reach (which lies on the table)
                assert in_region(o.position, REACH_REGION) and table.contains_xy(o.position)
            else:  # anywhere on the table, 4 cm from its edges
                assert table.contains_xy(o.position, margin=0.04 - 1e-9)
        assert_physical(db, scene)


def test_generators_are_deterministic_per_seed(db: ObjectDatabase) -> None:
    a = [s.scene for s in simulation_scenes(db, per_hypothesis=1, seed=5)]
    b = [s.scene for s in simulation_scenes(db, per_hypothesis=1, seed=5)]
    c = [s.scene for s in simulation_scenes(db, per_hypothesis=1, seed=6)]
    assert poses(a) == poses(b) and poses(a) != poses(c)
    t1, t2, t3 = (tabletop_scenes(db, n_setups=2, seed=s) for s in (5, 5, 6))
    assert poses(t1) == poses(t2) and poses(t1) != poses(t3)


def test_bad_input(db: ObjectDatabase) -> None:
    no_interest = db.subset(["mug", "cerealbox"], interest=[])
    with pytest.raises(InputError, match="no object of interest"):
        simulation_scenes(no_interest)
    with pytest.raises(InputError, match="could not place"):
        tabletop_scenes(db, n_setups=1, others=(60, 60))

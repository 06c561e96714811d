"""planning.episode.scenes: the default scene and the studies' scene generators."""

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from nvp.errors import InputError
from nvp.geometry import rotation_from_euler, transform_points
from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table
from perception import shapes
from perception.objects import ObjectDatabase
from planning.episode.scenes import (
    REACH_REGION,
    default_scene,
    simulation_scenes,
    tabletop_layouts,
    tabletop_scenes,
)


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


def scene_digest(scenes: list[Scene]) -> str:
    h = hashlib.sha256()
    for s in scenes:
        for o in s.objects:
            h.update(o.name.encode())
            h.update(np.ascontiguousarray(o.pose, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


# Computed with the generators before large databases were handled (and with the original code in
# /tmp/base): the shipped database's scenes must stay the same to the bit, every result depends on them.
SIM_DIGESTS = ["a2367404fe5acd49", "5f20ab24bb177360", "fa331a31dac82248"]
TAB_DIGESTS = ["1568aafddd50c89d", "28aa66992aa2a1dd", "05823ce20711d16a"]


def test_default_database_scenes_unchanged() -> None:
    full = ObjectDatabase.default()
    for seed in range(3):
        sims = simulation_scenes(full, seed=seed)
        assert scene_digest([s.scene for s in sims]) == SIM_DIGESTS[seed]
        assert all(s.skipped == () and s.occluders_placed == s.occluders_asked for s in sims)
        assert scene_digest(tabletop_scenes(full, seed=seed)) == TAB_DIGESTS[seed]
        assert all(t.skipped == () for t in tabletop_layouts(full, seed=seed))


def _ply(path: Path, v: np.ndarray, t: np.ndarray) -> None:
    head = ["ply", "format ascii 1.0", f"element vertex {len(v)}"] + [f"property float {c}" for c in "xyz"]
    head += [f"element face {len(t)}", "property list uchar int vertex_indices", "end_header"]
    path.write_text(
        "\n".join(head + [" ".join(f"{c:.6f}" for c in p) for p in v] + [f"3 {a} {b} {c}" for a, b, c in t])
    )


def _stl(path: Path, v: np.ndarray, t: np.ndarray) -> None:
    out = ["solid m"]
    for tri in t:
        out += [
            "facet normal 0 0 0",
            "outer loop",
            *(f"vertex {a} {b} {c}" for a, b, c in v[tri]),
            "endloop",
            "endfacet",
        ]
    path.write_text("\n".join([*out, "endsolid m"]) + "\n")


@pytest.fixture(scope="module")
def big_db(tmp_path_factory: pytest.TempPathFactory) -> ObjectDatabase:
    """Real meshes at their real sizes (pybullet_data's bunny, duck, teddy, mug, a 1 m soccer ball) and
    crates of 0.5–1.4 m, beside the procedural handlebottle as the object of interest."""
    pybullet_data = pytest.importorskip("pybullet_data")
    d = tmp_path_factory.mktemp("bigdb")
    src = Path(pybullet_data.getDataPath())
    for f in ("bunny.obj", "duck.obj", "teddy2_VHACD_CHs.obj", "soccerball.obj"):
        shutil.copy(src / f, d / f)
    shutil.copy(src / "objects" / "mug.obj", d / "mug.obj")
    _ply(d / "bottle.ply", *shapes.handlebottle())
    for i, size in enumerate([(0.5, 0.4, 0.6), (0.8, 0.3, 0.5), (1.1, 0.5, 0.3), (1.4, 0.1, 0.1)]):
        (_ply if i % 2 else _stl)(d / f"crate{i}.{'ply' if i % 2 else 'stl'}", *shapes.box(size))
    (d / "objects.toml").write_text(
        "[models.bunny]\nscale = 0.1\n[models.duck]\nscale = 0.05\n"
        "[models.teddy]\nfile = 'teddy2_VHACD_CHs.obj'\nscale = 0.1\n"
    )
    return ObjectDatabase.from_directory(d, ["bottle"])


def test_large_objects_place_what_fits(big_db: ObjectDatabase) -> None:
    assert max(big_db.extent(n)[:2].max() for n in big_db.names) > 1.3
    table = Table()
    sims = simulation_scenes(big_db, per_hypothesis=1, seed=0)
    assert len(sims) == 7 and any(s.skipped for s in sims)
    for sim in sims:
        assert sim.occluders_placed <= sim.occluders_asked and 2 <= sim.occluders_asked <= 4
        assert sim.occluders_placed == sim.occluders_asked - sum(
            w == "no room left on the table" for _, w in sim.skipped
        )
        assert table.contains_xy(sim.scene.objects[0].position)
        assert_physical(big_db, sim.scene)
    layouts = tabletop_layouts(big_db, n_setups=2, seed=0)
    assert any(t.skipped for t in layouts)
    for t in layouts:
        assert len(t.scene.objects) <= t.interest_asked + t.others_asked
        assert sum(o.name == "bottle" for o in t.scene.objects) >= 1
        for o in t.scene.objects:
            assert table.contains_xy(o.position)
        assert_physical(big_db, t.scene)


def test_interest_that_does_not_fit_is_one_error(big_db: ObjectDatabase) -> None:
    huge = big_db.subset(big_db.names, interest=["crate3"])
    with pytest.raises(InputError, match="does not fit on the"):
        simulation_scenes(huge, per_hypothesis=1)
    with pytest.raises(InputError, match="does not fit on the"):
        tabletop_scenes(huge, n_setups=1)


def test_default_database_seed_the_old_search_gave_up_on() -> None:
    # Seed 10 stopped with "could not place 'watercan'" before; now its scene 47 gets a soda can instead.
    sims = simulation_scenes(ObjectDatabase.default(), seed=10)
    short = [(i, s.occluders_asked, s.occluders_placed, s.skipped) for i, s in enumerate(sims) if s.skipped]
    assert short == [(47, 4, 4, (("watercan", "replaced by 'sodacan'"),))]
    assert_physical(ObjectDatabase.default(), sims[47].scene)


def test_a_large_object_of_interest_moves_in_to_stay_on_the_table(big_db: ObjectDatabase) -> None:
    crate = big_db.subset(big_db.names, interest=["crate0"])  # 0.5 × 0.4 m: fits, but not 15 cm from the edge
    table = Table()
    r = 0.5 * float(np.hypot(*crate.extent("crate0")[:2]))
    for sim in simulation_scenes(crate, per_hypothesis=1, seed=0):
        middle = sim.scene.objects[0]
        assert middle.position[0] > DEFAULT_INTEREST_XY[0]  # moved away from the near edge
        assert table.contains_xy(middle.position, margin=min(r, 0.05) - 1e-9)
        if sim.true_class == "crate0":
            assert table.contains_xy(middle.position, margin=r - 1e-9)
        assert sim.occluders_placed <= sim.occluders_asked
        assert_physical(crate, sim.scene)

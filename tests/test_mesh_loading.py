"""Loading real meshes: sizes and units, objects.toml, scanned-mesh hygiene, formats, bad input."""

import json
import shutil
import struct
from pathlib import Path

import numpy as np
import open3d as o3d
import pybullet_data
import pytest

from launch_scripts.cli import main
from nvp.errors import InputError
from perception.mesh_loading import LoadOptions, clean_mesh
from perception.objects import DATA_DIR, ObjectDatabase, surface_centroid
from perception.shapes import box

PB = Path(pybullet_data.getDataPath())


def _write(path, v, t, colors=None):
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(v, float)), o3d.utility.Vector3iVector(t))
    if colors is not None:
        m.vertex_colors = o3d.utility.Vector3dVector(colors)
    if path.suffix == ".stl":
        m.compute_triangle_normals()
    assert o3d.io.write_triangle_mesh(str(path), m)


def _write_glb(path, v, t):
    """A minimal binary glTF (Open3D 0.20's own .glb writer makes files it cannot read back)."""
    vb, ib = np.asarray(v, np.float32).tobytes(), np.asarray(t, np.uint32).tobytes()
    binary = vb + ib
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(vb)},
            {"buffer": 0, "byteOffset": len(vb), "byteLength": len(ib)},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": len(v),
                "type": "VEC3",
                "min": np.min(v, 0).tolist(),
                "max": np.max(v, 0).tolist(),
            },
            {"bufferView": 1, "componentType": 5125, "count": int(np.size(t)), "type": "SCALAR"},
        ],
    }
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    out = struct.pack("<III", 0x46546C67, 2, 28 + len(js) + len(binary))
    out += struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(binary), 0x004E4942) + binary
    path.write_bytes(out)


def _cube(size=0.1):
    return box((size, size, size))


def _folder(tmp_path, sizes):
    for name, s in sizes.items():
        _write(tmp_path / f"{name}.ply", *_cube(s))
    return tmp_path


def _one_line(exc_info):
    text = str(exc_info.value)
    assert "\n" not in text
    return text


# ---------------------------------------------------------------- the shipped database is untouched
def test_default_database_loads_array_for_array_as_the_files_and_keeps_its_hash():
    db = ObjectDatabase.default(("handlebottle", "watercan"))
    for name in db.names:
        raw = o3d.io.read_triangle_mesh(str(DATA_DIR / f"{name}.ply"), enable_post_processing=False)
        v, t = np.asarray(raw.vertices), np.asarray(raw.triangles, dtype=np.int64)
        dv, dt = db.mesh(name)
        assert np.array_equal(dt, t)
        assert np.array_equal(dv, v - surface_centroid(v, t))  # what the loader did before hygiene
        assert not db.reports[name].changed
    # the trained models' cache keys and every recorded result are made of these arrays
    # (hash of the code before mesh_loading, computed with /tmp/base's checkout)
    assert db.content_hash() == "ef9db9222fa1f8eb"
    assert ObjectDatabase.default().content_hash() == "36262837aa8615e0"


def test_hygiene_on_every_shipped_mesh_is_a_no_op():
    for name in json.loads((DATA_DIR / "database.json").read_text())["models"]:
        raw = o3d.io.read_triangle_mesh(str(DATA_DIR / f"{name}.ply"), enable_post_processing=False)
        v, t = np.asarray(raw.vertices), np.asarray(raw.triangles, dtype=np.int64)
        v2, t2, actions = clean_mesh(v, t)
        assert actions == () and np.array_equal(v2, v) and np.array_equal(t2, t), name


# ---------------------------------------------------------------- sizes, units, objects.toml
def test_one_centimetre_to_three_metres_load_and_beyond_is_one_line_with_the_fix(tmp_path):
    db = ObjectDatabase.from_directory(_folder(tmp_path, {"tiny": 0.01, "broom": 1.41}), "broom")
    np.testing.assert_allclose([db.extent(n).max() for n in db.names], [1.41, 0.01])
    _write(tmp_path / "big.ply", *_cube(3.0))
    with pytest.raises(InputError) as e:  # 1 cm beside 1.41 m and 3 m: taken for a file in other units
        ObjectDatabase.from_directory(tmp_path, "broom")
    assert "tiny.ply" in _one_line(e) and "mixes units" in str(e.value) and "scale = 1 if that" in str(e.value)
    (tmp_path / "objects.toml").write_text("[models.tiny]\nscale = 1.0  # it is 1 cm\n")
    db = ObjectDatabase.from_directory(tmp_path, "broom")
    np.testing.assert_allclose([db.extent(n).max() for n in db.names], [1.41, 3.0, 0.01])
    _write(tmp_path / "shelf.ply", *_cube(3.5))
    with pytest.raises(InputError) as e:
        ObjectDatabase.from_directory(tmp_path, "broom")
    line = _one_line(e)
    assert "shelf.ply" in line and "3.5 m across" in line and "[models.shelf] scale = " in line


def test_a_folder_in_millimetres_needs_units_mm(tmp_path):
    _folder(tmp_path, {"cup": 110.0, "bowl": 169.0, "broom": 1410.0})
    with pytest.raises(InputError) as e:
        ObjectDatabase.from_directory(tmp_path, "cup")
    line = _one_line(e)
    assert "every mesh" in line and "probably in mm" in line and "units 'mm'" in line
    db = ObjectDatabase.from_directory(tmp_path, "cup", units="mm")
    np.testing.assert_allclose(db.extent("broom").max(), 1.41)
    assert db.reports["broom"].scale == 0.001
    (tmp_path / "cm").mkdir()
    db = ObjectDatabase.from_directory(_folder(tmp_path / "cm", {"a": 11.0, "b": 20.0}), "a", units="cm")
    np.testing.assert_allclose(db.extent("a").max(), 0.11)


def test_a_model_in_other_units_than_the_folder_is_named_with_its_scale(tmp_path):
    _folder(tmp_path, {"cup": 0.11, "bowl": 0.17, "mug": 0.12, "broom": 1410.0})
    with pytest.raises(InputError) as e:
        ObjectDatabase.from_directory(tmp_path, "cup")
    line = _one_line(e)
    assert "broom.ply" in line and "mixes units" in line and "probably in mm" in line
    assert "[models.broom] scale = 0.001" in line
    (tmp_path / "objects.toml").write_text("[models.broom]\nscale = 0.001\n")
    db = ObjectDatabase.from_directory(tmp_path, "cup")
    np.testing.assert_allclose(db.extent("broom").max(), 1.41)
    # a folder-wide unit and a per-model scale: the scale wins for its model
    (tmp_path / "objects.toml").write_text("[models.broom]\nscale = 1.0\n")
    for name, s in {"cup": 110.0, "bowl": 170.0, "mug": 120.0}.items():
        _write(tmp_path / f"{name}.ply", *_cube(s))
    _write(tmp_path / "broom.ply", *_cube(1.41))
    db = ObjectDatabase.from_directory(tmp_path, "cup", units="mm")
    np.testing.assert_allclose([db.extent(n).max() for n in ("cup", "broom")], [0.11, 1.41])


def test_objects_toml_picks_files_and_refuses_unknown_keys_and_missing_files(tmp_path):
    _write(tmp_path / "scan_final_v3.obj", *_cube(0.2))
    _write(tmp_path / "cup.stl", *_cube(0.1))
    (tmp_path / "objects.toml").write_text('[models.drill]\nfile = "scan_final_v3.obj"\n')
    db = ObjectDatabase.from_directory(tmp_path, "drill")
    assert set(db.names) == {"drill", "cup"} and db.reports["drill"].file.endswith("scan_final_v3.obj")
    (tmp_path / "objects.toml").write_text('[models.drill]\nfile = "nope.obj"\n')
    with pytest.raises(InputError) as e:
        ObjectDatabase.from_directory(tmp_path, "drill")
    assert "nope.obj" in _one_line(e) and "objects.toml" in str(e.value)
    (tmp_path / "objects.toml").write_text("[models.cup]\nscael = 0.5\n")
    with pytest.raises(InputError) as e:
        ObjectDatabase.from_directory(tmp_path, "cup")
    assert "unknown key(s) ['scael']" in _one_line(e)
    (tmp_path / "objects.toml").write_text("units = 'mm'\n")
    with pytest.raises(InputError, match=r"unknown key\(s\) \['units'\]"):
        ObjectDatabase.from_directory(tmp_path, "cup")
    (tmp_path / "objects.toml").write_text("[models.cup]\nscale = -1\n")
    with pytest.raises(InputError, match="positive number"):
        ObjectDatabase.from_directory(tmp_path, "cup")
    (tmp_path / "objects.toml").write_text("[models.cup\n")
    with pytest.raises(InputError, match="not valid TOML"):
        ObjectDatabase.from_directory(tmp_path, "cup")
    (tmp_path / "objects.toml").write_text("[models.ghost]\nscale = 0.5\n")
    with pytest.raises(InputError, match="'ghost'.*no mesh file"):
        ObjectDatabase.from_directory(tmp_path, "cup")


# ---------------------------------------------------------------- hygiene, step by step
def _bad_cube():
    """A closed cube with every flaw a scan has: split, degenerate, duplicate, flipped, debris."""
    v, t = _cube(0.1)
    vs, ts = v[t].reshape(-1, 3), np.arange(36).reshape(12, 3)  # every triangle its own corners
    ts = ts.copy()
    ts[3] = ts[3][[0, 2, 1]]  # one triangle wound the wrong way
    ts = np.vstack([ts, ts[5], [[0, 0, 1]]])  # a duplicate and a degenerate triangle
    debris = np.array([[0.3, 0.3, 0.3], [0.3001, 0.3, 0.3], [0.3, 0.3001, 0.3]])
    return np.vstack([vs, debris]), np.vstack([ts, [[36, 37, 38]]])


def test_each_hygiene_step_acts_on_a_crafted_scan():
    v, t = _bad_cube()
    v2, t2, actions = clean_mesh(v, t)
    text = "; ".join(actions)
    assert "merged 28 duplicate vertices" in text  # 36 corners → 8
    assert "dropped 1 degenerate triangles" in text and "dropped 1 duplicate triangles" in text
    assert "made the winding of" in text
    assert "dropped 1 small loose part(s)" in text
    assert "dropped 3 unreferenced vertices" in text
    assert len(v2) == 8 and len(t2) == 12
    # closed, consistently and outward wound: every edge used once in each direction, volume > 0
    directed = {tuple(e) for tri in t2 for e in (tri[[0, 1]], tri[[1, 2]], tri[[2, 0]])}
    assert all((b, a) in directed for a, b in directed)
    tri = v2[t2] - v2.mean(0)
    assert np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() > 0


def test_an_inside_out_closed_part_is_turned_outward_and_an_open_one_is_accepted():
    v, t = _cube(0.1)
    _, t2, actions = clean_mesh(v, t[:, [0, 2, 1]])
    assert "turned 1 inside-out closed part(s) outward" in actions and np.array_equal(t2, t)
    _, t3, actions = clean_mesh(v, t[:-2])  # a box without its lid: not watertight, kept
    assert actions == () and len(t3) == 10


def test_non_manifold_edges_are_removed():
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0], [0, 0, 0.1]], float)
    t = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # three triangles on the edge 0-1
    _, t2, actions = clean_mesh(v, t)
    assert any("non-manifold" in a for a in actions) and len(t2) == 2


def test_components_largest_main_all():
    v, t = _cube(0.1)
    hv, ht = box((0.02, 0.02, 0.06), center=(0.08, 0, 0))  # a handle: its own part, 13 % of the body
    dv, dt = box((0.002, 0.002, 0.002), center=(0.2, 0, 0))  # debris: 0.04 % of the body
    vv, tt = np.vstack([v, hv, dv]), np.vstack([t, ht + 8, dt + 16])
    assert len(clean_mesh(vv, tt, LoadOptions(components="all"))[1]) == 36
    assert len(clean_mesh(vv, tt)[1]) == 24  # main: the handle stays, the debris goes
    assert len(clean_mesh(vv, tt, LoadOptions(components="largest"))[1]) == 12


def test_meshes_over_the_triangle_budget_are_decimated(tmp_path):
    s = o3d.geometry.TriangleMesh.create_sphere(radius=0.1, resolution=100)  # 39 600 triangles
    _write(tmp_path / "ball.ply", np.asarray(s.vertices), np.asarray(s.triangles))
    _write(tmp_path / "cup.ply", *_cube(0.1))
    db = ObjectDatabase.from_directory(tmp_path, "ball", triangle_budget=2000)
    assert len(db.mesh("ball")[1]) <= 2000 and "decimated 39600 →" in db.reports["ball"].line()
    assert not db.reports["cup"].changed
    np.testing.assert_allclose(db.extent("ball").max(), 0.2, rtol=0.02)
    s = o3d.geometry.TriangleMesh.create_sphere(radius=0.1, resolution=120)  # 57 120 > 50 k
    v, t, actions = clean_mesh(np.asarray(s.vertices), np.asarray(s.triangles))
    assert len(t) <= 50_000 and any("budget 50000" in a for a in actions)


# ---------------------------------------------------------------- formats and real meshes
def test_formats_ply_with_colours_obj_with_materials_stl_dae_glb(tmp_path):
    v, t = _cube(0.1)
    _write(tmp_path / "painted.ply", v, t, colors=np.random.default_rng(0).random((8, 3)))
    _write(tmp_path / "box.stl", v * 1.5, t)
    _write_glb(tmp_path / "thing.glb", v * 2.0, t)
    for f in ("duck.obj", "duck.mtl", "duckCM.png"):
        shutil.copy(PB / f, tmp_path)
    shutil.copy(PB / "duck.dae", tmp_path / "duck_collada.dae")
    (tmp_path / "objects.toml").write_text(
        "[models.duck]\nscale = 0.05\n[models.duck_collada]\nscale = 0.0005  # the file is in cm\n"
    )
    db = ObjectDatabase.from_directory(tmp_path, "duck")
    assert set(db.names) == {"painted", "box", "thing", "duck", "duck_collada"}
    np.testing.assert_allclose([db.extent(n).max() for n in ("painted", "box", "thing")], [0.1, 0.15, 0.2])
    assert len(db.mesh("box")[0]) == 8  # the STL's per-triangle corners merged
    np.testing.assert_allclose(db.extent("duck"), db.extent("duck_collada"), atol=1e-6)
    assert len(db.mesh("duck")[1]) == len(db.mesh("duck_collada")[1]) == 4212


def test_pybullet_meshes_at_their_real_sizes(tmp_path):
    """Real scans and CAD (pybullet_data) with the scales their URDFs give them."""
    for f in ("bunny.obj", "duck.obj", "duck.mtl", "soccerball.obj", "l_finger.stl"):
        shutil.copy(PB / f, tmp_path)
    shutil.copy(PB / "teddy2_VHACD_CHs.obj", tmp_path)
    shutil.copy(PB / "lego" / "lego.obj", tmp_path)
    shutil.copy(PB / "domino" / "domino.obj", tmp_path)
    # in file units every one is 5 cm to 2 m: plausible sizes, so no loader can tell that the
    # bunny (1.97) and the duck (1.65) are in decimetres and centimetres × 5; the URDFs' scales say
    assert ObjectDatabase.from_directory(tmp_path, "bunny").extent("bunny").max() > 1.9
    (tmp_path / "objects.toml").write_text(
        "[models.bunny]\nscale = 0.1\n[models.duck]\nscale = 0.05\n[models.lego]\nscale = 0.1\n"
        '[models.teddy]\nfile = "teddy2_VHACD_CHs.obj"\nscale = 0.1\n'
        "[models.soccerball]\nscale = 0.22  # a real football, 22 cm\n"
    )
    db = ObjectDatabase.from_directory(tmp_path, "bunny")
    assert set(db.names) == {"bunny", "duck", "lego", "teddy", "soccerball", "l_finger", "domino"}
    sizes = {n: float(db.extent(n).max()) for n in db.names}
    assert 0.19 < sizes["bunny"] < 0.2 and 0.08 < sizes["duck"] < 0.09 and 0.05 < sizes["domino"] < 0.052
    assert 0.21 < sizes["soccerball"] < 0.23 and 0.09 < sizes["teddy"] < 0.1
    # the teddy's 15 convex pieces are all kept (not debris); the football's 1914 triangles and
    # 3567 quads are all read (Open3D alone skips an OBJ's quads: 1914 triangles in 362 patches)
    assert len(db.mesh("teddy")[1]) == 2432 and len(db.mesh("soccerball")[1]) == 1914 + 2 * 3567
    # pybullet's mug: 48 triangles and 408 quads, 12.2 cm across (its bottom disk alone is 0.9 cm tall)
    shutil.copy(PB / "objects" / "mug.obj", tmp_path)
    mug = ObjectDatabase.from_directory(tmp_path, "bunny")
    assert len(mug.mesh("mug")[1]) == 48 + 2 * 408 and 0.12 < mug.extent("mug").max() < 0.125
    assert "merged" in db.reports["l_finger"].line() and len(db.mesh("l_finger")[0]) < 1000


# ---------------------------------------------------------------- bad input: one line each
def test_bad_files_one_line_each_and_all_of_them_at_once(tmp_path):
    _folder(tmp_path, {"cup": 0.1, "bowl": 0.15})
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.random.default_rng(0).random((50, 3)) * 0.1))
    o3d.io.write_point_cloud(str(tmp_path / "scan.ply"), cloud)
    (tmp_path / "notes.stl").write_text("this is not a mesh\n")
    with pytest.raises(InputError) as e:
        ObjectDatabase.from_directory(tmp_path, "cup")
    lines = str(e.value).splitlines()
    assert len(lines) == 3
    assert "notes.stl" in lines[0] and "not a mesh" in lines[0]
    assert "points.obj" in lines[1] and "no triangles" in lines[1]
    assert "scan.ply" in lines[2] and "a point cloud: 50 points" in lines[2]


def test_two_files_of_one_model_name(tmp_path):
    _write(tmp_path / "cup.obj", *_cube(0.1))
    _write(tmp_path / "cup.ply", *_cube(0.1))
    _write(tmp_path / "bowl.ply", *_cube(0.15))
    with pytest.raises(InputError) as e:
        ObjectDatabase.from_directory(tmp_path, "cup")
    line = _one_line(e)
    assert "two files give the model 'cup'" in line and "cup.obj, cup.ply" in line
    (tmp_path / "objects.toml").write_text('[models.cup]\nfile = "cup.ply"\n')  # the fix the line gives
    assert ObjectDatabase.from_directory(tmp_path, "cup").reports["cup"].file.endswith("cup.ply")


def test_bad_options():
    with pytest.raises(InputError, match="unknown units 'inch'"):
        LoadOptions(units="inch")
    with pytest.raises(InputError, match="components"):
        LoadOptions(components="biggest")


# ---------------------------------------------------------------- the CLI
def test_cli_units_flag_and_errors_name_the_flags(tmp_path, capsys):
    _folder(tmp_path, {"cup": 110.0, "bowl": 169.0})
    for argv in (
        ["train", "--tiny", "--units", "mm"],
        ["episode", "--units", "cm"],
        ["benchmark", "simulation", "--units", "mm"],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--units applies to the meshes of --objects" in err[0]
    for argv in (
        ["train", "--tiny", "--objects", str(tmp_path), "--interest", "cup", "--no-eval"],
        ["benchmark", "tabletop", "--quick", "--objects", str(tmp_path), "--interest", "cup"],
        ["episode", "--quick", "--objects", str(tmp_path), "--interest", "cup"],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--objects" in err[0] and "units 'mm'" in err[0]


def test_units_reach_the_study_workers_and_old_runs_resume_as_metres(tmp_path):
    from launch_scripts.cmd_benchmark import _check_resume
    from planning.studies.orientation import OrientationConfig, orientation_tasks
    from planning.studies.simulation import StudyConfig, study_tasks
    from planning.studies.tabletop import TabletopConfig, tabletop_tasks

    assert StudyConfig().units == OrientationConfig().units == TabletopConfig().units == "m"
    assert study_tasks(StudyConfig(reps=1, units="mm"), 1)[0].payload["units"] == "mm"
    assert orientation_tasks(OrientationConfig(step_deg=180, units="cm"))[0].payload["units"] == "cm"
    assert tabletop_tasks(TabletopConfig(setups=1, reps=1, units="mm"))[0].payload["units"] == "mm"
    old = {"study": "simulation", "reps": 2}  # a config.json written before --units existed
    (tmp_path / "config.json").write_text(json.dumps(old))
    _check_resume(tmp_path, {**old, "units": "m"}, resume=True)  # accepted
    (tmp_path / "config.json").write_text(json.dumps(old))
    _check_resume(tmp_path, {**old, "units": "m", "planner": "sequential"}, resume=True)  # and before --planner
    (tmp_path / "config.json").write_text(json.dumps(old))
    with pytest.raises(InputError, match="another configuration"):
        _check_resume(tmp_path, {**old, "units": "m", "planner": "occlusion"}, resume=True)
    (tmp_path / "config.json").write_text(json.dumps(old))
    with pytest.raises(InputError, match="another configuration"):
        _check_resume(tmp_path, {**old, "units": "mm"}, resume=True)

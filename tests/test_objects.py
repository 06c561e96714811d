import numpy as np
import open3d as o3d
import pytest

from nvp.errors import InputError
from perception.objects import ObjectDatabase, surface_centroid
from perception.shapes import DEFAULT_BUILDERS, box


def test_default_database_has_interest_first_and_enough_models():
    db = ObjectDatabase.default(("handlebottle", "watercan"))
    assert len(db.names) >= 10
    assert db.names[:2] == ("handlebottle", "watercan") == db.interest
    assert set(db.clutter) == set(db.names) - {"handlebottle", "watercan"}
    assert ObjectDatabase.default().interest == ("handlebottle",)


def test_meshes_are_centred_metric_and_fit_the_camera_view():
    db = ObjectDatabase.default()
    for name in db.names:
        v, t = db.mesh(name)
        assert v.shape[1] == 3 and t.shape[1] == 3 and len(t) > 10
        np.testing.assert_allclose(surface_centroid(v, t), 0.0, atol=1e-9)
        assert 0.05 < db.extent(name).max() <= 0.25


def test_handle_breaks_the_rotational_symmetry_of_the_bottle():
    v, _ = ObjectDatabase.default().mesh("handlebottle")
    assert v[:, 0].max() > -v[:, 0].min() + 0.03  # the handle sticks out along +x only


def test_unknown_name_lists_the_known_ones():
    db = ObjectDatabase.default()
    with pytest.raises(InputError, match="known objects: .*mug"):
        db.mesh("teapot")
    with pytest.raises(InputError, match="known models"):
        ObjectDatabase.default(("teapot",))


def _write_obj(path, v, t):
    with open(path, "w") as f:
        for p in v:
            f.write(f"v {p[0]} {p[1]} {p[2]}\n")
        for tri in t:
            f.write(f"f {tri[0] + 1} {tri[1] + 1} {tri[2] + 1}\n")


def test_from_directory_loads_meshes_and_names_bad_files(tmp_path):
    v, t = box((0.1, 0.05, 0.2))
    _write_obj(tmp_path / "tallbox.obj", v, t)
    _write_obj(tmp_path / "flatbox.obj", v * np.array([1.0, 2.0, 0.3]), t)
    (tmp_path / "readme.txt").write_text("ignored")
    db = ObjectDatabase.from_directory(tmp_path, "tallbox")
    assert db.names == ("tallbox", "flatbox") and db.interest == ("tallbox",)
    np.testing.assert_allclose(db.extent("tallbox"), [0.1, 0.05, 0.2], atol=1e-9)

    _write_obj(tmp_path / "huge.obj", v * 1000.0, t)  # millimetres
    with pytest.raises(InputError, match="huge.obj.*metres"):
        ObjectDatabase.from_directory(tmp_path, "tallbox")
    (tmp_path / "huge.obj").unlink()
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n")
    with pytest.raises(InputError, match="points.obj"):
        ObjectDatabase.from_directory(tmp_path, "tallbox")
    (tmp_path / "points.obj").unlink()
    (tmp_path / "broken.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\n")
    with pytest.raises(InputError, match="broken.ply"):
        ObjectDatabase.from_directory(tmp_path, "tallbox")


def test_from_directory_reads_stl_and_ply(tmp_path):
    for name, build in (("cup", DEFAULT_BUILDERS["cup"]), ("ball", DEFAULT_BUILDERS["ball"])):
        v, t = build()
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
        m.compute_triangle_normals()
        o3d.io.write_triangle_mesh(str(tmp_path / f"{name}.{'stl' if name == 'cup' else 'ply'}"), m)
    db = ObjectDatabase.from_directory(tmp_path, ["ball"])
    assert set(db.names) == {"cup", "ball"} and db.names[0] == "ball"


def test_missing_directory_and_all_interest_are_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        ObjectDatabase.from_directory(tmp_path / "nope", "a")
    with pytest.raises(InputError, match="no mesh files"):
        ObjectDatabase.from_directory(tmp_path, "a")
    with pytest.raises(InputError, match="at least one"):
        ObjectDatabase.default().subset(["mug"], interest=["mug"])


DAE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="tet"><mesh>
    <source id="pos"><float_array id="pa" count="12">0 0 0 0.1 0 0 0 0.1 0 0 0 0.1</float_array>
      <technique_common><accessor source="#pa" count="4" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="verts"><input semantic="POSITION" source="#pos"/></vertices>
    <triangles count="4"><input semantic="VERTEX" source="#verts" offset="0"/><p>0 2 1 0 1 3 0 3 2 1 2 3</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="S"><node id="n"><instance_geometry url="#tet"/></node></visual_scene>
  </library_visual_scenes><scene><instance_visual_scene url="#S"/></scene>
</COLLADA>
"""


def test_from_directory_reads_collada(tmp_path):
    (tmp_path / "tetra.dae").write_text(DAE)
    v, t = box((0.1, 0.1, 0.1))
    _write_obj(tmp_path / "cube.obj", v, t)
    db = ObjectDatabase.from_directory(tmp_path, "tetra")
    assert db.names == ("tetra", "cube")
    assert db.mesh("tetra")[1].shape == (4, 3)
    np.testing.assert_allclose(db.extent("tetra"), 0.1, atol=1e-9)
    (tmp_path / "bad.dae").write_text("<COLLADA>not really</COLLADA>")
    with pytest.raises(InputError, match="bad.dae"):
        ObjectDatabase.from_directory(tmp_path, "tetra")

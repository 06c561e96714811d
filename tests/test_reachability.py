import json

import numpy as np
import pytest

from nvp.errors import InputError
from nvp.scene import Scene, Table
from nvp.sphere import planning_directions
from perception.camera import CameraConfig
from perception.objects import ObjectDatabase
from perception.shapes import box as box_mesh
from perception.viewing import model_bounding_radius, viewing_radius
from planning.motion.arm_stack import build_arm_stack
from planning.motion.object_reach import ObjectView, object_reachability
from planning.motion.reachability import reachability_at, summarize, validate_position
from planning.motion.reachability_report import object_table, write_position_report


@pytest.fixture(scope="module")
def stack():
    s = build_arm_stack(Scene(Table()))
    yield s
    s.close()


def test_summary_is_consistent_with_rows(stack, tmp_path):
    dirs = planning_directions()[::4]  # 11 viewpoints keep it quick
    radii = [0.3, 0.5]
    center = np.array([0.55, -0.30, 0.72])
    rows = reachability_at(stack, center, dirs, radii)
    assert len(rows) == len(dirs) * len(radii)
    s = summarize(rows, radii, len(dirs))
    for rho in radii:
        sel = [r for r in rows if r.radius == rho]
        assert s["reach_percent_by_radius"][f"{rho:g}"] == pytest.approx(
            100 * sum(r.reachable for r in sel) / len(dirs)
        )
        assert s["ik_success_percent_by_radius"][f"{rho:g}"] >= s["reach_percent_by_radius"][f"{rho:g}"]
    for i in range(len(dirs)):
        ok = [r.radius for r in rows if r.viewpoint == i and r.reachable]
        assert s["smallest_radius_by_viewpoint"][str(i)] == (min(ok) if ok else None)
        assert (s["best_radius_by_viewpoint"][str(i)] in ok) if ok else s["best_radius_by_viewpoint"][str(i)] is None
    # Some viewpoints fail (the far side of the object) and the report is still written.
    assert 0 < s["reachable_at_some_radius_percent"] < 100
    for r in rows:
        if r.reachable:
            assert r.position_error_mm <= 5 and r.orientation_error_deg <= 2 and r.manipulability > 0
        else:
            assert r.reason
    write_position_report(tmp_path, rows, s, center, "test")
    data = json.loads((tmp_path / "reachability.json").read_text())
    assert len(data["rows"]) == len(rows)
    assert (tmp_path / "viewsphere.png").stat().st_size > 1000
    assert "| 0.3 |" in (tmp_path / "summary.md").read_text()


@pytest.mark.parametrize(
    "center, radii, match",
    [
        ([2.0, 0.0, 0.72], [0.5], "off the table"),
        ([0.55, -0.3, 0.5], [0.5], "below the table"),
        ([np.nan, 0.0, 0.72], [0.5], "finite"),
        ([0.55, -0.3, 0.72], [0.0], "positive"),
        ([1.05, 0.45, 0.72], [0.3], "out of reach"),
    ],
)
def test_bad_positions(stack, center, radii, match):
    with pytest.raises(InputError, match=match):
        validate_position(stack, Table(), np.array(center), radii)


def test_cli_json(tmp_path, capsys):
    from launch_scripts.cli import main

    code = main(["reachability", "--radii", "0.4", "--out", str(tmp_path / "r"), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["reach_percent_by_radius"]) == {"0.4"}
    assert len(out["best_radius_by_viewpoint"]) == 42
    assert (tmp_path / "r" / "summary.md").exists()


def test_cli_bad_input_is_one_line(capsys):
    from launch_scripts.cli import main

    assert main(["reachability", "--position", "5,5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "off the table" in err[0]


def _write_box(path, size):
    import open3d as o3d  # heavy: only the tests that write mesh files

    v, t = box_mesh(size)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
    assert o3d.io.write_triangle_mesh(str(path), m)


@pytest.fixture(scope="module")
def large_objects(tmp_path_factory):
    """A folder with a 1.4 m box (a broom's size) and a 10 cm one, in centimetres."""
    d = tmp_path_factory.mktemp("large")
    _write_box(d / "broom.ply", (140.0, 8.0, 8.0))
    _write_box(d / "block.ply", (10.0, 10.0, 10.0))
    return d


def test_object_table_says_the_arm_cannot_see_a_large_object_whole(stack, large_objects):
    db = ObjectDatabase.from_directory(large_objects, (), units="cm")
    cam = CameraConfig()
    views = [
        ObjectView(n, db.mesh(n)[0], model_bounding_radius(db, n), viewing_radius(model_bounding_radius(db, n), cam))
        for n in db.names
    ]
    dirs = planning_directions()[::3]
    block, broom = sorted(object_reachability(stack, Table(), (0.55, -0.30), views, dirs), key=lambda o: o.name)
    assert broom.size_m == pytest.approx(1.4) and broom.viewing_radius > 1.0
    assert broom.reach_percent == 0.0 and not broom.sees_whole and broom.verdict == "cannot see whole"
    assert block.viewing_radius == 0.5 and block.sees_whole and block.reach_percent > 0
    assert block.center[2] == pytest.approx(Table().height + 0.05)  # resting on the table
    # The object boxes were taken away again.
    assert not any(o.name.startswith("perceived") for o in stack.ik.obstacles)
    md = object_table([block, broom], "large")
    assert "| broom | 1.400 |" in md and "cannot see whole" in md


def test_cli_object_table_for_a_folder(large_objects, tmp_path, capsys):
    from launch_scripts.cli import main

    out = tmp_path / "r"
    argv = ["reachability", "--radii", "0.5", "--objects", str(large_objects), "--units", "cm", "--out", str(out)]
    assert main([*argv, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    rows = {o["name"]: o for o in summary["objects"]}
    assert rows["broom"]["verdict"] == "cannot see whole" and rows["broom"]["viewing_radius_m"] > 1.0
    assert rows["block"]["sees_whole"] and rows["block"]["viewing_radius_m"] == 0.5
    assert "## Objects of the database" in (out / "summary.md").read_text()
    assert main(["reachability", "--objects", str(large_objects)]) == 2  # in metres the broom is 140 m: refused
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--objects" in err[0]

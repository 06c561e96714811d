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


@pytest.mark.parametrize("robot", ["pr2", "panda", "ur5"])
def test_cli_report_per_shipped_arm_names_the_profile(robot, tmp_path, capsys):
    from launch_scripts.cli import main

    out = tmp_path / robot
    argv = ["reachability", "--robot", robot, "--radii", "0.5", "--no-object-table", "--out", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["robot"] == robot
    assert 0 < summary["reach_percent_by_radius"]["0.5"] < 100
    text = (out / "summary.md").read_text()
    assert f"Robot: {robot} (" in text and "torso" not in text.replace("torso_lift_joint", "")
    if robot == "pr2":
        assert "held torso_lift_joint 0.30" in text


def test_cli_base_moves_the_arm(tmp_path, capsys):
    from launch_scripts.cli import main

    argv = ["reachability", "--robot", "panda", "--base", "0.2,-0.5,0.4", "--radii", "0.5", "--no-object-table"]
    assert main([*argv, "--out", str(tmp_path / "b"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["base"] == pytest.approx([0.2, -0.5, 0.4, 0.65])
    assert main(["reachability", "--base", "0.7,-0.3,0"]) == 2  # the PR2 inside the table
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "table" in err[0]


def test_cli_torso_is_the_pr2s(tmp_path, capsys):
    from launch_scripts.cli import main

    argv = ["reachability", "--torso", "0.2", "--radii", "0.5", "--no-object-table", "--out", str(tmp_path / "t")]
    assert main(argv) == 0
    assert "held torso_lift_joint 0.20" in (tmp_path / "t" / "summary.md").read_text()
    capsys.readouterr()
    assert main(["reachability", "--robot", "ur5", "--torso", "0.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--torso" in err[0] and "ur5" in err[0]
    assert main(["reachability", "--torso", "0.9"]) == 2  # out of the PR2's range
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--torso" in err[0] and "range" in err[0]


XARM_PROFILE = """
name = "xarm7"
description = "UFactory xArm 7 from example-robot-data, not a shipped profile"

[urdf]
source = "example-robot-data:xarm_description/urdf/xarm7.urdf"

[chain]
joints = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7"]

[camera]
parent = "link7"
xyz = [-0.07, 0.0, 0.03]
rpy = [0.0, -1.5707963267948966, 0.0]

[base]
xy = [0.25, -0.30]
z = 0.65

[ready]
q = [0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0]
"""


def test_cli_report_for_a_users_profile_file(tmp_path, capsys):
    """An arm of example-robot-data that does not ship as a profile, written in a temporary directory."""
    from launch_scripts.cli import main

    profile = tmp_path / "xarm7.toml"
    profile.write_text(XARM_PROFILE)
    out = tmp_path / "x"
    argv = ["reachability", "--robot", str(profile), "--radii", "0.5", "--no-object-table", "--out", str(out)]
    assert main([*argv, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["robot"] == "xarm7" and summary["reach_percent_by_radius"]["0.5"] > 0
    assert "Robot: xarm7 (7-DOF chain)" in (out / "summary.md").read_text()

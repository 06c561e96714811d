import json

import numpy as np
import pytest

from nvp.errors import InputError
from nvp.scene import Scene, Table
from nvp.sphere import planning_directions
from planning.motion.arm_stack import build_arm_stack
from planning.motion.reachability import reachability_at, summarize, validate_position
from planning.motion.reachability_report import write_position_report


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

import json
import math

import numpy as np
import pytest

from nvp.scene import Scene, Table
from nvp.sphere import planning_directions
from planning.motion.arm_stack import build_arm_stack
from planning.motion.base_placement import (
    BaseCandidate,
    Placement,
    PlacementConfig,
    base_touches_table,
    candidate_poses,
    move_base,
    placement_summary,
    search_base,
)
from planning.motion.reachability import reachability_at
from planning.motion.reachability_report import write_placement_report
from robot.description import robot_config
from robot.obstacles import check_base

CENTER = np.array([0.55, -0.30, 0.72])


@pytest.fixture
def panda():
    """A fresh Panda stack per test (0.3 s): the tests move its base."""
    s = build_arm_stack(Scene(Table()), robot=robot_config("panda"))
    yield s
    s.close()


def test_moving_the_base_equals_building_the_stack_there(panda):
    base = (0.15, -0.85, 0.9)
    move_base(panda, *base)
    fresh = build_arm_stack(Scene(Table()), robot=robot_config("panda", base))
    try:
        rng = np.random.default_rng(3)
        for _ in range(5):
            q = panda.kinematics.random_configuration(rng)
            moved = panda.world.camera_pose(q)
            assert np.allclose(moved, panda.kinematics.camera_pose(q), atol=1e-6)
            assert np.allclose(moved, fresh.world.camera_pose(q), atol=1e-6)
            assert panda.world.in_collision(q) == fresh.world.in_collision(q)
        pedestal = [o for o in panda.ik.obstacles if o.name == "pedestal"]
        assert len(pedestal) == 1 and np.allclose(pedestal[0].center[:2], base[:2])
        dirs = planning_directions()[::6]
        a = reachability_at(panda, CENTER, dirs, [0.5], True, np.random.default_rng(0))
        b = reachability_at(fresh, CENTER, dirs, [0.5], True, np.random.default_rng(0))
        assert [r.reachable for r in a] == [r.reachable for r in b]
        assert any(r.reachable for r in a)
    finally:
        fresh.close()


def test_candidates_stand_beside_the_table_facing_the_object(panda):
    table = Table()
    config = PlacementConfig(step=0.3, extent=0.45)
    poses = candidate_poses(table, CENTER, config, panda)
    assert len(poses) > 10
    far_x = table.center_xy[0] + table.size_xy[0] / 2
    for x, y, yaw in poses:
        assert not table.contains_xy((x, y)) and x < far_x
        check_base(robot_config("panda", (x, y, yaw)), table)  # raises if refused
        assert yaw == pytest.approx(math.atan2(CENTER[1] - y, CENTER[0] - x))
    xs = {round(p[0], 6) for p in poses}
    near = [p for p in poses if p[0] < table.center_xy[0] - table.size_xy[0] / 2]
    sides = [p for p in poses if p not in near]
    assert near and sides and len(xs) > 2


def test_a_pr2_pressed_against_the_table_touches_it():
    stack = build_arm_stack(Scene(Table()))
    try:
        assert not base_touches_table(stack)  # the default base stands 0.4 m before the table
        move_base(stack, 0.45, -0.30, 0.0)  # base and torso into the table's edge
        assert base_touches_table(stack)
    finally:
        stack.close()


def test_a_base_where_the_ready_pose_collides_is_flagged_and_ranks_last():
    stack = build_arm_stack(Scene(Table()))
    try:
        dirs = planning_directions()[::6]
        # The PR2 just before the near edge, facing the object: its shoulder is in the table's edge.
        placement = search_base(stack, Table(), CENTER, dirs, PlacementConfig(), None, [(0.30, -0.40, 0.38)])
        (cand,) = placement.candidates
        assert cand.status == "swept" and not cand.ready_free
        assert placement.default.ready_free and placement.best is placement.default
    finally:
        stack.close()
    free = BaseCandidate(0, 0, 0, "swept", (1,), 10.0, 10.0, 0.1)
    stuck = BaseCandidate(1, 0, 0, "swept", (1, 2, 3), 30.0, 30.0, 0.1, ready_free=False)
    skipped = BaseCandidate(2, 0, 0, "out of reach")
    assert Placement((0, 0, 0), PlacementConfig(), (stuck, skipped), free, 7).best is free
    assert Placement((0, 0, 0), PlacementConfig(), (skipped, stuck), skipped, 7).best is stuck


def test_search_picks_the_base_reaching_most_and_leaves_the_stack_there(panda, tmp_path):
    dirs = planning_directions()[::6]
    config = PlacementConfig(radius=0.5)
    # Near the default (reaches), far out to the side (out of reach), behind the near edge.
    poses = [(0.30, -0.30, 0.0), (-1.5, -2.5, 1.0), (0.10, -0.60, 0.5)]
    steps = []
    placement = search_base(panda, Table(), CENTER, dirs, config, lambda: steps.append(1), poses)
    assert len(steps) == (len(poses) + 1) * len(dirs)
    by_pose = {(c.x, c.y): c for c in placement.candidates}
    assert by_pose[(-1.5, -2.5)].status == "out of reach" and not by_pose[(-1.5, -2.5)].reachable
    best = placement.best
    assert best.score() == max(c.score() for c in (*placement.candidates, placement.default))
    assert len(best.reachable) > 0 and best.reach_percent == pytest.approx(100 * len(best.reachable) / len(dirs))
    assert placement.default.default and placement.default.x == pytest.approx(0.25)
    assert panda.kinematics.config.base[:3] == pytest.approx((best.x, best.y, best.yaw))
    # The score is the sweep's at that base.
    rows = reachability_at(panda, CENTER, dirs, [0.5], True, np.random.default_rng(0))
    assert tuple(r.viewpoint for r in rows if r.reachable) == best.reachable
    write_placement_report(tmp_path, placement, Table(), "Robot: panda")
    data = json.loads((tmp_path / "placement.json").read_text())
    assert data == json.loads(json.dumps(placement_summary(placement)))
    assert data["out_of_reach"] == 1 and data["best"]["reach_percent"] == best.reach_percent
    assert "**Best base:" in (tmp_path / "placement.md").read_text()
    assert (tmp_path / "placement_heatmap.png").stat().st_size > 1000


def test_cli_place_on_a_tiny_grid(tmp_path, capsys):
    from launch_scripts.cli import main

    out = tmp_path / "p"
    argv = ["reachability", "--robot", "ur5", "--place", "--place-step", "0.5", "--place-extent", "0.3"]
    argv += ["--radii", "0.5", "--no-object-table", "--out", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    place = summary["placement"]
    assert summary["robot"] == "ur5" and place["candidates"] >= 3
    assert summary["base"][:2] == pytest.approx([place["best"]["x"], place["best"]["y"]])
    # The report at the best base gives the search's figure at the working radius.
    assert summary["reach_percent_by_radius"]["0.5"] == pytest.approx(place["best"]["reach_percent"])
    assert place["best"]["reach_percent"] >= place["default"]["reach_percent"]
    assert "best of the base-placement search" in (out / "summary.md").read_text()
    for f in ("placement.json", "placement.md", "placement_heatmap.png"):
        assert (out / f).exists()


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--place", "--base", "0,0,0"], "--place or --base"),
        (["--place", "--place-step", "0"], "--place-step"),
        (["--place", "--place-yaw", "a"], "--place-yaw"),
    ],
)
def test_cli_place_bad_input_is_one_line(argv, match, capsys):
    from launch_scripts.cli import main

    assert main(["reachability", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]

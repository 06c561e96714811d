import numpy as np
import pytest

from nvp.errors import ConfigError
from nvp.sphere import great_circle_distances
from planning.model.motion_graph import MotionGraph, MotionGraphConfig
from planning.model.viewsphere import planning_viewpoints


def test_default_graph_costs_are_gcd_plus_g0_and_staying_costs_three():
    g = MotionGraph.build()
    assert len(g) == 42 and g.connected
    gcd = great_circle_distances(planning_viewpoints())
    off = ~np.eye(42, dtype=bool)
    np.testing.assert_allclose(g.cost[off], gcd[off] + 1.0, atol=1e-9)
    np.testing.assert_allclose(np.diag(g.cost), 3.0)
    assert g.move_cost(3, 3) == 3.0 and g.move_cost(3, 4) == pytest.approx(gcd[3, 4] + 1.0)
    assert g.movement(5, 5) == 0.0


def test_paper_formula_for_staying():
    g = MotionGraph.build(config=MotionGraphConfig(stay_extra=0.0))
    np.testing.assert_allclose(np.diag(g.cost), 1.0)


def test_short_steps_give_shortest_paths_over_the_graph():
    cfg = MotionGraphConfig(max_step_angle=0.5)
    g = MotionGraph.build(config=cfg)
    gcd = g.great_circle
    assert g.connected
    assert not g.adjacency[gcd > 0.5 + 1e-9].any()
    # Paths are at least as long as the great circle and obey the triangle inequality.
    assert np.all(g.path_length >= gcd - 1e-6)
    i, j, k = 0, 20, 41
    assert g.path_length[i, k] <= g.path_length[i, j] + g.path_length[j, k] + 1e-9
    # Some far pair needs a detour.
    assert np.any(g.path_length > gcd + 1e-3)


def test_disconnected_graph_reports_infinite_cost():
    d = np.array([[1.0, 0, 0.1], [0.9, 0.1, 0.1], [-1.0, 0, 0.1]])
    adj = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], dtype=bool)
    g = MotionGraph(d, adj)
    assert not g.connected
    assert np.isinf(g.cost[0, 2]) and np.isfinite(g.cost[0, 1])


def test_nearest_candidates():
    g = MotionGraph.build()
    cand = np.ones(42, dtype=bool)
    cand[0] = False
    near = g.nearest(0, cand)
    assert near.size >= 1
    assert np.isclose(g.path_length[0, near[0]], g.path_length[0, 1:].min())
    assert g.nearest(0, np.zeros(42, dtype=bool)).size == 0


@pytest.mark.parametrize("kw", [{"g0": 0.0}, {"stay_extra": -1.0}, {"max_step_angle": 0.0}])
def test_bad_config(kw):
    with pytest.raises(ConfigError):
        MotionGraphConfig(**kw)


def test_bad_directions():
    with pytest.raises(ConfigError):
        MotionGraph(np.zeros((3, 2)), np.zeros((3, 3), bool))

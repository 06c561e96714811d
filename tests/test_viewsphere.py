import numpy as np
import pytest

from nvp.errors import ConfigError
from nvp.sphere import great_circle_distances
from planning.model.viewsphere import (
    Viewsphere,
    default_viewsphere,
    fine_viewpoints,
    planning_viewpoints,
    template_viewpoints,
)


def test_point_set_sizes_and_unit_norm():
    for pts, n in ((planning_viewpoints(), 42), (template_viewpoints(), 48), (fine_viewpoints(), 128)):
        assert pts.shape == (n, 3)
        np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 1.0, atol=1e-12)


def test_planning_viewpoints_are_strictly_above_the_table_plane():
    assert planning_viewpoints()[:, 2].min() > 0.0
    assert planning_viewpoints(min_elevation_deg=20)[:, 2].min() > np.sin(np.radians(20))


def test_near_uniform_spacing():
    # Nearest-neighbour angles vary little on a near-uniform set.
    for pts in (planning_viewpoints(), template_viewpoints(), fine_viewpoints()):
        d = great_circle_distances(pts) + np.eye(len(pts)) * 10
        nn = d.min(axis=1)
        assert nn.max() / nn.min() < 1.6


def test_fine_viewpoints_are_not_template_viewpoints():
    assert np.degrees(great_circle_distances(fine_viewpoints(), template_viewpoints()).min()) > 3.0


def test_great_circle_is_a_metric_on_the_unit_sphere():
    vs = default_viewsphere()
    g = vs.great_circle
    assert np.allclose(g, g.T) and np.allclose(np.diag(g), 0.0, atol=1e-6)
    i, j, k = 0, 10, 30
    assert g[i, k] <= g[i, j] + g[j, k] + 1e-12
    assert np.isclose(great_circle_distances(np.array([[1.0, 0, 0]]), np.array([[-1.0, 0, 0]]))[0, 0], np.pi)


def test_nearest_and_positions():
    vs = default_viewsphere(radius=0.4)
    d = vs.directions[7] + 0.01
    assert vs.nearest(d) == 7
    c = np.array([0.5, -0.3, 0.7])
    np.testing.assert_allclose(np.linalg.norm(vs.positions(c) - c, axis=1), 0.4)


@pytest.mark.parametrize("rho", [0.0, -1.0, float("nan")])
def test_bad_radius(rho):
    with pytest.raises(ConfigError):
        Viewsphere(planning_viewpoints(), rho)

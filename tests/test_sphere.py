"""nvp.sphere: the point sets behind every viewsphere, and great-circle distances."""

import numpy as np
import pytest

from nvp.sphere import (
    FINE_AZIMUTH_OFFSET,
    fibonacci_cap,
    fibonacci_sphere,
    fine_directions,
    great_circle_distances,
    nearest_direction,
    planning_directions,
    template_directions,
)


def test_fibonacci_sphere_is_unit_ordered_and_balanced() -> None:
    p = fibonacci_sphere(200)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-12)
    assert np.all(np.diff(p[:, 2]) > 0)  # south pole to north
    assert np.linalg.norm(p.mean(axis=0)) < 0.01  # spread over the whole sphere
    # equal-area: as many points above z = 0.5 as the cap's share of the area (1/4)
    assert abs((p[:, 2] > 0.5).mean() - 0.25) < 0.01
    np.testing.assert_allclose(fibonacci_sphere(1), [[1.0, 0.0, 0.0]], atol=1e-12)


def test_azimuth_offset_turns_the_lattice_about_z() -> None:
    a, b = fibonacci_sphere(30), fibonacci_sphere(30, azimuth_offset=0.4)
    np.testing.assert_allclose(b[:, 2], a[:, 2])
    c, s = np.cos(0.4), np.sin(0.4)
    np.testing.assert_allclose(b, a @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]), atol=1e-12)
    np.testing.assert_allclose(fine_directions(), fibonacci_sphere(128, FINE_AZIMUTH_OFFSET))


def test_fibonacci_cap_stays_in_its_zone() -> None:
    p = fibonacci_cap(50, z_min=0.2, z_max=0.9)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-12)
    assert p[:, 2].min() > 0.2 and p[:, 2].max() <= 0.9 and np.all(np.diff(p[:, 2]) > 0)
    assert planning_directions(42)[:, 2].min() > 0.0
    assert planning_directions(42, min_elevation_deg=30)[:, 2].min() > 0.5
    assert template_directions().shape == (48, 3) and fine_directions().shape == (128, 3)


@pytest.mark.parametrize("call", [lambda: fibonacci_sphere(0), lambda: fibonacci_cap(0)])
def test_at_least_one_point(call) -> None:
    with pytest.raises(ValueError, match="at least one point"):
        call()


@pytest.mark.parametrize("zone", [(0.5, 0.5), (0.6, 0.2), (-1.5, 0.0), (0.0, 1.2)])
def test_bad_zone(zone: tuple[float, float]) -> None:
    with pytest.raises(ValueError, match="z_min < z_max"):
        fibonacci_cap(10, *zone)


def test_great_circle_distances_and_nearest() -> None:
    a = np.array([[1.0, 0, 0], [0, 2.0, 0]])  # not unit: normalised
    b = np.array([[0, 0, 1.0], [-1.0, 0, 0], [1.0, 1.0, 0]])
    d = great_circle_distances(a, b)
    np.testing.assert_allclose(d, [[np.pi / 2, np.pi, np.pi / 4], [np.pi / 2, np.pi / 2, np.pi / 4]], atol=1e-7)
    sq = great_circle_distances(a)
    assert sq.shape == (2, 2)
    np.testing.assert_allclose(sq, [[0, np.pi / 2], [np.pi / 2, 0]], atol=1e-7)
    assert nearest_direction(b, np.array([0.9, 1.1, 0.1])) == 2
    assert nearest_direction(b, np.array([-5.0, 0.0, 0.2])) == 1

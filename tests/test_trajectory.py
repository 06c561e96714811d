import numpy as np
import pytest

from nvp.errors import ConfigError
from robot.trajectory import time_parameterize


def test_limits_are_respected_and_waypoints_hit():
    rng = np.random.default_rng(0)
    W = rng.uniform(-2, 2, size=(5, 7))
    v = np.full(7, 1.0)
    a = np.full(7, 2.0)
    tr = time_parameterize(W, v, a, dt=0.005)
    assert tr.times[0] == 0 and np.all(np.diff(tr.times) > 0)
    np.testing.assert_allclose(tr.positions[0], W[0])
    np.testing.assert_allclose(tr.positions[-1], W[-1])
    for w in W:
        assert np.min(np.linalg.norm(tr.positions - w, axis=1)) < 1e-9
    assert np.all(np.abs(tr.velocities) <= v + 1e-9)
    acc = np.diff(tr.velocities, axis=0) / np.diff(tr.times)[:, None]
    # Finite differences of a trapezoid are bounded by the limit (small slack for the kinks).
    assert np.all(np.abs(acc) <= a * 1.05 + 1e-6)
    # Positions are consistent with velocities.
    np.testing.assert_allclose(
        np.diff(tr.positions, axis=0),
        0.5 * (tr.velocities[1:] + tr.velocities[:-1]) * np.diff(tr.times)[:, None],
        atol=2e-3,
    )


def test_duration_of_a_single_joint_move():
    # 1 rad at v = 1, a = 2: 0.5 s accelerating, 0.5 s cruising, 0.5 s braking.
    W = np.zeros((2, 7))
    W[1, 0] = 1.0
    tr = time_parameterize(W, np.ones(7), np.full(7, 2.0))
    assert tr.duration == pytest.approx(1.5, abs=1e-9)
    assert tr.sample(0.75)[0] == pytest.approx(0.5, abs=1e-3)


def test_bad_limits():
    with pytest.raises(ConfigError):
        time_parameterize(np.zeros((2, 7)), np.zeros(7), np.ones(7))

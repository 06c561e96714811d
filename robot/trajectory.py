"""Time parameterisation of joint-space paths under velocity and acceleration limits.

Each straight segment between two waypoints is timed with a trapezoidal (or triangular)
velocity profile of the joint that needs longest, the other joints scaled to it, and the arm
comes to rest at every waypoint. The robot therefore follows exactly the collision-checked
straight segments, and no joint ever exceeds its velocity or acceleration limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nvp.errors import ConfigError


@dataclass(frozen=True)
class Trajectory:
    """A timed joint trajectory.

    Attributes:
        times: (K,) seconds from the start, increasing, times[0] = 0.
        positions: (K, n) joint positions.
        velocities: (K, n) joint velocities.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def sample(self, t: float) -> np.ndarray:
        """Joint positions (n,) at time t (linear between stored samples, clamped to the ends)."""
        return _interpolate(t, self.times, self.positions)

    def sample_velocity(self, t: float) -> np.ndarray:
        """Joint velocities (n,) at time t (linear between stored samples, clamped to the ends)."""
        return _interpolate(t, self.times, self.velocities)


def _interpolate(t: float, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(n,) the rows of ``values`` (K, n) linearly interpolated at time t, clamped to the ends."""
    return np.array([np.interp(t, times, values[:, j]) for j in range(values.shape[1])])


def _segment_profile(distance: float, v_max: float, a_max: float) -> tuple[float, float, float]:
    """(duration, peak speed, acceleration time) of a rest-to-rest profile over ``distance``."""
    if distance <= 0:
        return 0.0, 0.0, 0.0
    t_acc = v_max / a_max
    if a_max * t_acc**2 >= distance:  # triangular: never reaches v_max
        t_acc = float(np.sqrt(distance / a_max))
        return 2 * t_acc, a_max * t_acc, t_acc
    cruise = (distance - a_max * t_acc**2) / v_max
    return 2 * t_acc + cruise, v_max, t_acc


def time_parameterize(waypoints: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, dt: float = 0.02) -> Trajectory:
    """Times a waypoint path (K, n) rest to rest at every waypoint.

    Args:
        waypoints: (K, n) joint positions, K ≥ 1.
        v_max: (n,) velocity limits, rad/s (> 0).
        a_max: (n,) acceleration limits, rad/s² (> 0).
        dt: sampling period of the returned trajectory, s.
    """
    W = np.atleast_2d(np.asarray(waypoints, dtype=float))
    v_max = np.broadcast_to(np.asarray(v_max, dtype=float), W.shape[1:])
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), W.shape[1:])
    if np.any(~np.isfinite(W)) or np.any(v_max <= 0) or np.any(a_max <= 0) or dt <= 0:
        raise ConfigError("time parameterisation needs finite waypoints and positive limits and step")
    times, pos, vel = [0.0], [W[0]], [np.zeros(W.shape[1])]
    t0 = 0.0
    for a, b in zip(W[:-1], W[1:]):
        delta = b - a
        dist = np.abs(delta)
        if dist.max() <= 1e-12:
            continue
        # Progress s ∈ [0, 1] along the segment; joint j moves dist_j·s. Each joint's limits
        # bound ds/dt ≤ v_j/dist_j and d²s/dt² ≤ a_j/dist_j; the tightest joint sets the profile.
        moving = dist > 1e-12
        sv = float(np.min(v_max[moving] / dist[moving]))
        sa = float(np.min(a_max[moving] / dist[moving]))
        T, s_peak, t_acc = _segment_profile(1.0, sv, sa)
        n = max(2, int(np.ceil(T / dt)) + 1)
        for t in np.linspace(0.0, T, n)[1:]:
            if t < t_acc:
                s, sd = 0.5 * sa * t * t, sa * t
            elif t > T - t_acc:
                r = T - t
                s, sd = 1.0 - 0.5 * sa * r * r, sa * r
            else:
                s, sd = 0.5 * sa * t_acc**2 + s_peak * (t - t_acc), s_peak
            times.append(t0 + t)
            pos.append(a + s * delta)
            vel.append(sd * delta)
        pos[-1], vel[-1] = b.copy(), np.zeros_like(b)
        t0 += T
    return Trajectory(np.asarray(times), np.asarray(pos), np.asarray(vel))

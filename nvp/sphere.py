"""Near-uniform point sets on the unit sphere and great-circle distances.

These are the primitives behind every viewsphere in the stack (planning viewpoints,
VP-Tree template viewpoints, the fine viewpoints of the nominal observation model).
They live here, below both perception and planning, so neither has to import the other;
``planning.model.viewsphere`` names the sets the paper uses.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from nvp.typing import FloatArray

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))


def fibonacci_sphere(n: int, azimuth_offset: float = 0.0) -> FloatArray:
    """n near-uniform unit vectors on the whole sphere (a Fibonacci lattice).

    Args:
        n: Number of points (≥ 1).
        azimuth_offset: Rotation of the lattice about z (rad), to decorrelate two lattices.

    Returns:
        (n, 3) float64 unit vectors, ordered from the south pole (z ≈ −1) to the north.
    """
    if n < 1:
        raise ValueError(f"need at least one point, got {n}")
    i = np.arange(n, dtype=float)
    z = -1.0 + (2.0 * i + 1.0) / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = GOLDEN_ANGLE * i + azimuth_offset
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def fibonacci_cap(n: int, z_min: float = 0.0, z_max: float = 1.0, azimuth_offset: float = 0.0) -> FloatArray:
    """n near-uniform unit vectors on the spherical zone z_min < z ≤ z_max (equal-area spiral).

    With z_min = 0 this is the upper hemisphere: every point strictly above the z = 0 plane.

    Returns:
        (n, 3) float64 unit vectors, ordered by increasing z.
    """
    if n < 1:
        raise ValueError(f"need at least one point, got {n}")
    if not -1.0 <= z_min < z_max <= 1.0:
        raise ValueError(f"need -1 <= z_min < z_max <= 1, got {z_min}, {z_max}")
    i = np.arange(n, dtype=float)
    z = z_min + (z_max - z_min) * (i + 0.5) / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = GOLDEN_ANGLE * i + azimuth_offset
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def great_circle_distances(a: npt.ArrayLike, b: npt.ArrayLike | None = None) -> FloatArray:
    """Great-circle distance (rad, on the unit sphere) between every row of a and of b.

    Args:
        a: (N, 3) directions (normalised internally).
        b: (M, 3) directions; defaults to ``a``.

    Returns:
        (N, M) float64 angles in [0, π].
    """
    u: FloatArray = np.asarray(a, dtype=float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v: FloatArray = u if b is None else np.asarray(b, dtype=float) / np.linalg.norm(b, axis=-1, keepdims=True)
    angles: FloatArray = np.arccos(np.clip(u @ v.T, -1.0, 1.0))
    return angles


def nearest_direction(directions: npt.ArrayLike, query: npt.ArrayLike) -> int:
    """Index of the row of ``directions`` (N, 3) closest in angle to ``query`` (3,)."""
    q = np.asarray(query, dtype=float)
    q = q / np.linalg.norm(q)
    return int(np.argmax(np.asarray(directions) @ q))


# The paper's point sets (the named sets are re-exported by planning.model.viewsphere).
N_PLANNING = 42
N_TEMPLATE = 48
N_FINE = 128
# The fine lattice is turned about z so that no fine viewpoint lands on a template one:
# this offset maximises the smallest angle between a fine and a template viewpoint
# (3.7°, found by a 0.5° scan over [0, 2π)).
FINE_AZIMUTH_OFFSET = 3.3336


def template_directions(n: int = N_TEMPLATE) -> FloatArray:
    """The VP-Tree template viewpoints {v_1 … v_G}: (n, 3) unit directions on the whole sphere."""
    return fibonacci_sphere(n)


def fine_directions(n: int = N_FINE) -> FloatArray:
    """The fine viewpoints V° of the nominal observation model: (n, 3) unit directions."""
    return fibonacci_sphere(n, azimuth_offset=FINE_AZIMUTH_OFFSET)


def planning_directions(n: int = N_PLANNING, min_elevation_deg: float = 0.0) -> FloatArray:
    """The planning viewpoints X: (n, 3) unit directions with elevation > min_elevation_deg."""
    return fibonacci_cap(n, z_min=float(np.sin(np.radians(min_elevation_deg))))

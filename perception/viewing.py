"""How far the camera must stand for an object to fit the view: the viewing-radius rule.

An object fits the view when its bounding sphere — radius R about the point the camera faces
(the model's surface centroid, which the templates, h° and the detector all face) — lies inside
the camera's field of view. The view is a pyramid whose narrower half-angle is
θ = min(fov_x, fov_y) / 2; a sphere of radius R centred on its axis at distance d touches the
pyramid's narrow sides when d·sin θ = R, so it fits from

    d_fit(R) = R / sin θ

on. The viewing radius of the object is

    ρ(R) = max(ρ_base, m · d_fit(R)),

ρ_base the working radius (0.5 m, :data:`nvp.defaults.WORKING_RADIUS`) and m the margin
(:data:`FIT_MARGIN`, 1.1: 10 % of room between the sphere and the image's narrow edges, for a
centroid estimate off by a few centimetres and the range noise). Every model of the shipped
database keeps ρ_base with it (the largest, the watering can, R = 0.162 m, needs 0.466 m; any
margin up to 1.18 would do), and so do the extents the episodes observe of them (at most 0.171 m
in 39 free-camera and 39 arm tabletop episodes, where 1.1 binds from 0.174 m on; a margin of 1.15
would have moved some of them), so the default behaviour is unchanged (docs/perception.md).

Interface::

    R = model_bounding_radius(db, "broom")           # m, about the model's centroid
    rho = viewing_radius(R, CameraConfig())          # ≥ 0.5 m
    radii = viewing_radii(db, CameraConfig())        # {name: ρ} for every model of D
    R_obs = bounding_radius(points, centroid)        # an observed cluster's extent (run time)
"""

from __future__ import annotations

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.errors import InputError
from perception.camera import CameraConfig
from perception.objects import ObjectDatabase

FIT_MARGIN: float = 1.1


def narrow_half_angle(camera: CameraConfig) -> float:
    """θ, half the camera's narrower field of view, radians (22.5° for the 58° × 45° default)."""
    return float(np.radians(min(camera.fov_x_deg, camera.fov_y_deg)) / 2.0)


def fit_distance(bounding_radius: float, camera: CameraConfig) -> float:
    """d_fit(R) = R / sin θ: the distance from which a sphere of radius R fits the view, m.

    Raises:
        InputError: R is not a finite number ≥ 0.
    """
    r = float(bounding_radius)
    if not np.isfinite(r) or r < 0:
        raise InputError(f"an object's bounding radius must be a finite number of metres ≥ 0, got {bounding_radius}")
    return r / float(np.sin(narrow_half_angle(camera)))


def viewing_radius(
    bounding_radius: float,
    camera: CameraConfig,
    base: float = WORKING_RADIUS,
    margin: float = FIT_MARGIN,
) -> float:
    """ρ(R) = max(ρ_base, m · R / sin θ): the radius to view an object of bounding radius R from, m.

    Args:
        bounding_radius: R, the radius of the object's bounding sphere about the point faced, m.
        camera: the depth camera (its narrower field of view counts).
        base: ρ_base, the radius smaller objects are viewed from, m.
        margin: m ≥ 1, room left between the sphere and the image's narrow edges.

    Raises:
        InputError: a negative or non-finite R, base or a margin below 1.
    """
    if not np.isfinite(base) or base <= 0:
        raise InputError(f"the base viewing radius must be a positive number of metres, got {base}")
    if not np.isfinite(margin) or margin < 1.0:
        raise InputError(f"the viewing margin must be a number ≥ 1, got {margin}")
    return max(float(base), float(margin) * fit_distance(bounding_radius, camera))


def bounding_radius(points: np.ndarray, center: np.ndarray | None = None) -> float:
    """R = max ‖p − c‖: the bounding sphere of points about a centre, m (0 for no points).

    Args:
        points: (N, 3) float64 points (non-finite rows are ignored).
        center: (3,) the centre c (default: the finite points' mean).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return 0.0
    c = p.mean(axis=0) if center is None else np.asarray(center, dtype=float)
    return float(np.sqrt(((p - c) ** 2).sum(axis=1).max()))


def model_bounding_radius(db: ObjectDatabase, name: str) -> float:
    """R of a model: its bounding sphere about its surface centroid (the model frame's origin), m.

    The templates, h° and the run-time detector all face that centroid, so this is the sphere
    that has to fit. The sphere of the vertices bounds every triangle.
    """
    vertices = db.mesh(name)[0]
    return bounding_radius(vertices, np.zeros(3))


def viewing_radii(
    db: ObjectDatabase,
    camera: CameraConfig,
    base: float = WORKING_RADIUS,
    margin: float = FIT_MARGIN,
) -> dict[str, float]:
    """{name: ρ(R_name)} for every model of D, in ``db.names`` order, m."""
    return {n: viewing_radius(model_bounding_radius(db, n), camera, base, margin) for n in db.names}


def bounding_radii(db: ObjectDatabase) -> dict[str, float]:
    """{name: R_name} for every model of D, in ``db.names`` order, m."""
    return {n: model_bounding_radius(db, n) for n in db.names}

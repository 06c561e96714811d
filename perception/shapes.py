"""Procedural household meshes for the default object database (nothing is downloaded).

Every model is built from surfaces of revolution (a 2-D profile turned about z), boxes,
tori (handles) and thin cylinders (spouts), with numpy and Open3D primitives. Parts may
overlap: the depth camera ray-casts, so hidden surfaces never show. Sizes are metres,
z up, and every model fits in a 0.25 m cube so that it stays inside the camera's field of
view down to a 0.3 m viewing radius.

``python -m perception.shapes`` rewrites the shipped meshes in ``perception/data/``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]  # (V, 3) float64 vertices, (T, 3) int64 triangles

DATA_DIR = Path(__file__).resolve().parent / "data"


def lathe(profile: list[tuple[float, float]], segments: int = 32) -> Mesh:
    """Surface of revolution of a profile about the z axis.

    Args:
        profile: [(r, z), ...] from one end to the other; r = 0 entries become poles.
        segments: Number of angular segments.

    Returns:
        (V, 3) vertices and (T, 3) triangles (outward orientation is not guaranteed).
    """
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    verts: list[np.ndarray] = []
    rings: list[np.ndarray] = []  # vertex indices of each profile point (1 for a pole)
    n = 0
    for r, z in profile:
        if r <= 0.0:
            verts.append(np.array([[0.0, 0.0, z]]))
            rings.append(np.array([n]))
            n += 1
        else:
            verts.append(np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(segments, z)]))
            rings.append(np.arange(n, n + segments))
            n += segments
    tris = []
    k = np.arange(segments)
    k1 = (k + 1) % segments
    for a, b in zip(rings[:-1], rings[1:]):
        if len(a) == 1 and len(b) == 1:
            continue
        if len(a) == 1:
            tris.append(np.column_stack([np.full(segments, a[0]), b[k1], b[k]]))
        elif len(b) == 1:
            tris.append(np.column_stack([a[k], a[k1], np.full(segments, b[0])]))
        else:
            tris.append(np.column_stack([a[k], a[k1], b[k1]]))
            tris.append(np.column_stack([a[k], b[k1], b[k]]))
    return np.vstack(verts), np.vstack(tris).astype(np.int64)


def box(size: tuple[float, float, float], center: Sequence[float] = (0.0, 0.0, 0.0)) -> Mesh:
    """An axis-aligned box (12 triangles) of the given extents centred at ``center``."""
    sx, sy, sz = (s / 2.0 for s in size)
    v = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)]) + np.asarray(center)
    t = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return v, t


def subdivided_box(
    size: tuple[float, float, float], center: Sequence[float] = (0.0, 0.0, 0.0), step: float = 0.02
) -> Mesh:
    """A box whose faces are split into a grid (cell ≈ ``step``), for even area sampling."""
    import open3d as o3d  # heavy (seconds to import): only when the meshes are (re)built

    m = o3d.geometry.TriangleMesh.create_box(*size)
    m.translate(-np.asarray(size) / 2.0 + np.asarray(center))
    iters = int(np.clip(np.ceil(np.log2(max(size) / step)), 0, 4))
    if iters:
        m = m.subdivide_midpoint(number_of_iterations=iters)
    return np.asarray(m.vertices), np.asarray(m.triangles).astype(np.int64)


def torus(
    ring_radius: float,
    tube_radius: float,
    center: Sequence[float],
    axis: str = "y",
    keep: Callable[[np.ndarray], np.ndarray] | None = None,
    radial: int = 40,
    tubular: int = 12,
) -> Mesh:
    """A torus (a handle), ring in the plane normal to ``axis``; ``keep(centroids)`` drops triangles."""
    import open3d as o3d  # heavy (seconds to import): only when the meshes are (re)built

    m = o3d.geometry.TriangleMesh.create_torus(ring_radius, tube_radius, radial, tubular)
    v = np.asarray(m.vertices).copy()
    t = np.asarray(m.triangles).astype(np.int64)
    if axis == "y":
        v = v[:, [0, 2, 1]]
    elif axis == "x":
        v = v[:, [2, 0, 1]]
    v = v + np.asarray(center)
    if keep is not None:
        t = t[keep(v[t].mean(axis=1))]
    return v, t


def cylinder_between(p0: Sequence[float], p1: Sequence[float], radius: float, segments: int = 16) -> Mesh:
    """A closed cylinder (a spout or a nozzle) from point p0 to point p1."""
    a0, a1 = np.asarray(p0, float), np.asarray(p1, float)
    length = float(np.linalg.norm(a1 - a0))
    v, t = lathe([(0.0, 0.0), (radius, 0.0), (radius, length), (0.0, length)], segments)
    z = (a1 - a0) / length
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return v @ np.column_stack([x, y, z]).T + a0, t


def merge(*meshes: Mesh) -> Mesh:
    """Concatenates meshes (no boolean union: overlaps are hidden when ray-cast)."""
    verts, tris, n = [], [], 0
    for v, t in meshes:
        verts.append(np.asarray(v, float))
        tris.append(np.asarray(t, np.int64) + n)
        n += len(v)
    return np.vstack(verts), np.vstack(tris)


def hollow(outer: list[tuple[float, float]], wall: float) -> list[tuple[float, float]]:
    """Profile of an open-topped vessel: up the outside, over the rim, down the inside."""
    inner = [(max(r - wall, 0.0), z + (wall if i == 0 else 0.0)) for i, (r, z) in enumerate(outer)]
    inner[-1] = (inner[-1][0], outer[-1][1])
    return [(0.0, outer[0][1])] + outer + inner[::-1][:-1] + [(0.0, outer[0][1] + wall)]


# ---------------------------------------------------------------- the default models


def handlebottle() -> Mesh:
    """A bottle with a side handle (object of interest: its yaw is identifiable by the handle)."""
    body = lathe(
        [
            (0.0, 0.0),
            (0.040, 0.0),
            (0.042, 0.010),
            (0.042, 0.120),
            (0.034, 0.145),
            (0.018, 0.165),
            (0.014, 0.172),
            (0.014, 0.200),
            (0.0, 0.200),
        ],
        36,
    )
    handle = torus(0.036, 0.008, (0.042, 0.0, 0.090), "y", keep=lambda c: c[:, 0] > 0.036)
    return merge(body, handle)


def watercan() -> Mesh:
    """A watering can: a barrel, a long spout with a rose, and a top handle (object of interest)."""
    body = lathe(
        [(0.0, 0.0), (0.060, 0.0), (0.062, 0.010), (0.062, 0.110), (0.052, 0.125), (0.020, 0.130), (0.0, 0.130)], 36
    )
    spout = cylinder_between((0.045, 0.0, 0.030), (0.130, 0.0, 0.140), 0.009)
    rose = lathe([(0.0, 0.0), (0.012, 0.0), (0.022, 0.022), (0.0, 0.024)], 16)
    d = np.array([0.085, 0.0, 0.110]) / np.linalg.norm([0.085, 0.0, 0.110])
    x = np.cross([0.0, 1.0, 0.0], d)
    R = np.column_stack([x / np.linalg.norm(x), [0.0, 1.0, 0.0], d])
    rose = (rose[0] @ R.T + np.array([0.130, 0.0, 0.140]), rose[1])
    handle = torus(0.050, 0.008, (-0.015, 0.0, 0.125), "y", keep=lambda c: c[:, 2] > 0.126)
    return merge(body, spout, rose, handle)


def mug() -> Mesh:
    """An open mug with a side handle (clutter that resembles the handle bottle from the side)."""
    outer = [(0.040, 0.0), (0.041, 0.005), (0.041, 0.095)]
    body = lathe(hollow(outer, 0.004), 36)
    handle = torus(0.030, 0.007, (0.041, 0.0, 0.050), "y", keep=lambda c: c[:, 0] > 0.039)
    return merge(body, handle)


def bowl() -> Mesh:
    """A round open bowl."""
    a = np.linspace(0.0, np.pi / 2.0 * 0.9, 10)
    outer = [(0.03, 0.0)] + [(0.03 + 0.055 * np.sin(t), 0.008 + 0.055 * (1 - np.cos(t))) for t in a[1:]]
    return lathe(hollow(outer, 0.005), 40)


def sodacan() -> Mesh:
    """A drink can with rims."""
    return lathe(
        [(0.0, 0.003), (0.026, 0.0), (0.033, 0.012), (0.033, 0.108), (0.027, 0.120), (0.028, 0.122), (0.0, 0.120)], 32
    )


def cerealbox() -> Mesh:
    """A tall cereal box."""
    return subdivided_box((0.16, 0.06, 0.22), (0.0, 0.0, 0.11))


def teabox() -> Mesh:
    """A small flat box."""
    return subdivided_box((0.13, 0.08, 0.06), (0.0, 0.0, 0.03))


def cup() -> Mesh:
    """A tapered open plastic cup."""
    outer = [(0.028, 0.0), (0.030, 0.004), (0.042, 0.110)]
    return lathe(hollow(outer, 0.003), 36)


def vase() -> Mesh:
    """A vase with a bulging body and a flared neck."""
    z = np.linspace(0.0, 0.20, 14)
    r = 0.035 + 0.025 * np.sin(np.pi * z / 0.16) * (z < 0.16) + 0.018 * ((z - 0.16) / 0.04) * (z >= 0.16)
    r = np.maximum(r, 0.022)
    return lathe([(0.0, 0.0)] + list(zip(r.tolist(), z.tolist())) + [(0.0, 0.20)], 32)


def ball() -> Mesh:
    """A ball."""
    a = np.linspace(0.0, np.pi, 16)
    return lathe([(0.045 * np.sin(t), 0.045 * (1 - np.cos(t))) for t in a], 32)


def spraybottle() -> Mesh:
    """A spray bottle: a flat body, a neck and a trigger head pointing forward."""
    body = subdivided_box((0.08, 0.045, 0.14), (0.0, 0.0, 0.07))
    neck = cylinder_between((0.0, 0.0, 0.13), (0.0, 0.0, 0.165), 0.014)
    head = subdivided_box((0.07, 0.03, 0.035), (0.02, 0.0, 0.18), step=0.015)
    trigger = subdivided_box((0.012, 0.02, 0.035), (0.035, 0.0, 0.148), step=0.01)
    return merge(body, neck, head, trigger)


def pitcher() -> Mesh:
    """A jug: a wide closed body, a spout lip and a large back handle."""
    body = lathe([(0.0, 0.0), (0.048, 0.0), (0.052, 0.06), (0.044, 0.15), (0.0, 0.15)], 36)
    lip = cylinder_between((0.03, 0.0, 0.135), (0.065, 0.0, 0.155), 0.012)
    handle = torus(0.045, 0.009, (-0.05, 0.0, 0.085), "y", keep=lambda c: c[:, 0] < -0.046)
    return merge(body, lip, handle)


DEFAULT_BUILDERS: Final[Mapping[str, Callable[[], Mesh]]] = {
    "handlebottle": handlebottle,
    "watercan": watercan,
    "mug": mug,
    "bowl": bowl,
    "sodacan": sodacan,
    "cerealbox": cerealbox,
    "teabox": teabox,
    "cup": cup,
    "vase": vase,
    "ball": ball,
    "spraybottle": spraybottle,
    "pitcher": pitcher,
}


def write_default_database(directory: Path = DATA_DIR) -> None:
    """Writes every default model as a binary PLY plus ``database.json`` (the model order)."""
    import open3d as o3d  # heavy (seconds to import): only when the meshes are (re)built

    directory.mkdir(parents=True, exist_ok=True)
    for name, build in DEFAULT_BUILDERS.items():
        v, t = build()
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
        m.remove_duplicated_vertices()
        m.remove_degenerate_triangles()
        m.remove_unreferenced_vertices()
        path: Any = str(directory / f"{name}.ply")  # str: Open3D 0.18 takes only str (≥ 0.19 stubs: PathLike)
        o3d.io.write_triangle_mesh(path, m, write_ascii=False, write_vertex_normals=False, write_vertex_colors=False)
    manifest = {
        "models": list(DEFAULT_BUILDERS),
        "interest": ["handlebottle", "watercan"],
        "note": "generated by `python -m perception.shapes`; units metres, z up",
    }
    (directory / "database.json").write_text(json.dumps(manifest, indent=2) + "\n")


if __name__ == "__main__":
    write_default_database()
    print(f"wrote {len(DEFAULT_BUILDERS)} models to {DATA_DIR}")

"""Kinematic reachability of the viewsphere around table-top positions (``nvp reachability``).

For an object position c and a list of radii, every planning viewpoint x ∈ X(ρ) is tested:
IK onto the viewpoint (mink), then a collision check of the solution in the pybullet world
(self, body, table, objects). The report gives, per radius, the percentage of viewpoints
reachable and collision-free, the mean manipulability of the reachable ones; per viewpoint,
the smallest reachable radius and the best one (the reachable radius with the highest
manipulability) — the figures a REACH or Reuleaux report gives — and, for a grid of positions,
the reachable fraction across the table. (``planning.motion.object_reach`` does the same for
the objects of a database at their viewing radii.)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from nvp.errors import InputError
from nvp.scene import Table
from planning.motion.arm_stack import ArmStack


@dataclass(frozen=True)
class ViewpointReach:
    """One (viewpoint, radius) test."""

    viewpoint: int
    radius: float
    azimuth_deg: float
    elevation_deg: float
    ik_success: bool
    collision_free: bool
    position_error_mm: float
    orientation_error_deg: float
    roll_error_deg: float
    manipulability: float
    ik_time_ms: float
    reason: str

    @property
    def reachable(self) -> bool:
        return self.ik_success and self.collision_free


def validate_position(
    stack: ArmStack, table: Table, center: np.ndarray, radii: Sequence[float], check_reach: bool = True
) -> np.ndarray:
    """Checks an object position and radii (and, with ``check_reach``, that the arm at its base
    can reach some radius of them); raises InputError with what is wrong."""
    c = np.asarray(center, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise InputError(f"object position must be three finite numbers, got {np.asarray(center).tolist()}")
    bad = [r for r in radii if not np.isfinite(r) or r <= 0]
    if bad or not len(radii):
        raise InputError(f"radii must be positive numbers of metres, got {list(radii)}")
    if not table.contains_xy(c[:2]):
        lo = np.asarray(table.center_xy) - np.asarray(table.size_xy) / 2
        hi = np.asarray(table.center_xy) + np.asarray(table.size_xy) / 2
        raise InputError(
            f"object position ({c[0]:.2f}, {c[1]:.2f}) is off the table "
            f"(x in [{lo[0]:.2f}, {hi[0]:.2f}], y in [{lo[1]:.2f}, {hi[1]:.2f}] m)"
        )
    if c[2] < table.height:
        raise InputError(f"object centroid z = {c[2]:.2f} m is below the table top ({table.height:.2f} m)")
    if not check_reach:
        return c
    shoulder, reach = stack.kinematics.reach_bound()
    dist = float(np.linalg.norm(c - shoulder))
    if dist > reach + max(radii):
        raise InputError(
            f"object position is {dist:.2f} m from the arm's first joint: out of reach for every "
            f"radius up to {max(radii):.2f} m (the camera reaches {reach:.2f} m)"
        )
    return c


def reachability_at(
    stack: ArmStack,
    center: np.ndarray,
    directions: np.ndarray,
    radii: Sequence[float],
    check_collisions: bool = True,
    rng: np.random.Generator | None = None,
    on_step: Callable[[], None] | None = None,
) -> list[ViewpointReach]:
    """Tests every (viewpoint, radius) pair for an object centroid ``center`` (3,).

    The IK is warm-started from the solution for the same viewpoint at the previous radius
    (radii in the given order), else from the ready pose; failures never stop the sweep.
    """
    rng = rng or np.random.default_rng(0)
    rows: list[ViewpointReach] = []
    for i, d in enumerate(directions):
        az = float(np.degrees(np.arctan2(d[1], d[0])))
        el = float(np.degrees(np.arcsin(np.clip(d[2], -1, 1))))
        q_warm = stack.kinematics.config.profile.ready_q
        for rho in radii:
            t0 = time.perf_counter()
            res = stack.ik.solve_viewpoint(center, d, float(rho), q_start=q_warm, rng=rng)
            ik_ms = 1e3 * (time.perf_counter() - t0)
            free, reason, manip = False, res.reason, float("nan")
            if res.success:
                q_warm = res.q
                manip = stack.kinematics.manipulability(res.q)
                contacts = stack.world.contacts(res.q) if check_collisions else []
                free = not contacts
                if contacts:
                    reason = f"in collision: {contacts[0].link} touches {contacts[0].other}"
            rows.append(
                ViewpointReach(
                    i,
                    float(rho),
                    az,
                    el,
                    res.success,
                    free,
                    1e3 * res.position_error,
                    float(np.degrees(res.orientation_error)),
                    float(np.degrees(res.roll_error)),
                    manip,
                    ik_ms,
                    reason,
                )
            )
            if on_step is not None:
                on_step()
    return rows


def summarize(rows: Sequence[ViewpointReach], radii: Sequence[float], n_viewpoints: int) -> dict:
    """Per-radius and per-viewpoint figures of a sweep (JSON-ready; radii as strings)."""
    by_radius = {}
    for rho in radii:
        sel = [r for r in rows if abs(r.radius - rho) < 1e-9]
        reach = [r for r in sel if r.reachable]
        by_radius[f"{rho:g}"] = {
            "ik_success_percent": 100.0 * sum(r.ik_success for r in sel) / n_viewpoints,
            "reach_percent": 100.0 * len(reach) / n_viewpoints,
            "mean_manipulability": float(np.mean([r.manipulability for r in reach])) if reach else None,
            "median_ik_time_ms": float(np.median([r.ik_time_ms for r in sel])) if sel else None,
        }
    best, smallest = {}, {}
    for i in range(n_viewpoints):
        reach = [r for r in rows if r.viewpoint == i and r.reachable]
        best[str(i)] = max(reach, key=lambda r: (r.manipulability, -r.radius)).radius if reach else None
        smallest[str(i)] = min(r.radius for r in reach) if reach else None
    any_reach = sum(v is not None for v in best.values())
    return {
        "reach_percent_by_radius": {k: v["reach_percent"] for k, v in by_radius.items()},
        "ik_success_percent_by_radius": {k: v["ik_success_percent"] for k, v in by_radius.items()},
        "mean_manipulability_by_radius": {k: v["mean_manipulability"] for k, v in by_radius.items()},
        "median_ik_time_ms_by_radius": {k: v["median_ik_time_ms"] for k, v in by_radius.items()},
        "best_radius_by_viewpoint": best,
        "smallest_radius_by_viewpoint": smallest,
        "reachable_at_some_radius_percent": 100.0 * any_reach / n_viewpoints,
        "viewpoints": n_viewpoints,
        "radii": [float(r) for r in radii],
    }


def table_grid(table: Table, nx: int, ny: int, margin: float = 0.08) -> np.ndarray:
    """(nx·ny, 2) table positions on a regular grid ``margin`` inside the edges."""
    lo = np.asarray(table.center_xy) - np.asarray(table.size_xy) / 2 + margin
    hi = np.asarray(table.center_xy) + np.asarray(table.size_xy) / 2 - margin
    xs, ys = np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny)
    return np.array([(x, y) for x in xs for y in ys])

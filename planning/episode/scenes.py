"""Table-top scenes: the embedded default scene and the experiments' scene generators.

Scenes are built from an object database (``perception.objects.ObjectDatabase``: the names
and meshes) so every object rests on the table at its pose. World frame: the robot's base at
the origin facing +x; the default table in front of it (``nvp.scene.Table``). Objects are
placed in the part of the table the right arm can look at (``REACH_REGION``).

Databases of large objects: the generators place what fits. Where the fixed search of the
procedural database would give up on an object, they search 4× longer, then try the other
clutter objects from the smallest up, then skip it; every scene records what was asked, what
was placed and what was skipped and why. Objects placed that way keep their footprint on the
table, and the occluders placed that way leave at least half the circle around the object
under test free (it stays visible from part of the viewsphere). Only an object of interest
that does not fit on the empty table, or a count of objects that the table could not hold
even were they all 10 cm across, is an error. With the default database no object ever
needs this, so its scenes are the same for every seed as before the rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nvp.errors import InputError
from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table, resting_pose
from perception.objects import ObjectDatabase

# (x_min, x_max, y_min, y_max) of the table area in front of the right arm, metres.
REACH_REGION = (0.42, 0.88, -0.66, 0.08)


def _place(
    db: ObjectDatabase, table: Table, name: str, x: float, y: float, yaw: float, roll: float = 0.0
) -> PlacedObject:
    v, _ = db.mesh(name)
    return PlacedObject(name, resting_pose(v, table, x, y, yaw=yaw, roll=roll))


def default_scene(db: ObjectDatabase, table: Table | None = None) -> Scene:
    """The embedded default scene: a handlebottle among three household occluders.

    The handlebottle (yaw 120°) stands at the default interest position (0.55, −0.30); a mug,
    a cereal box and a soda can stand around it; those of the three that ``db`` does not have are
    left out (the object of interest is ``db``'s first, or the handlebottle).
    """
    table = table or Table()
    interest = db.interest[0] if db.interest else "handlebottle"
    x, y = DEFAULT_INTEREST_XY
    layout = [(interest, x, y, np.radians(120.0))]
    clutter = [n for n in ("mug", "cerealbox", "sodacan") if n in db.names and n != interest]
    offsets = [(0.10, 0.17, 0.6), (0.20, -0.12, 0.3), (-0.02, -0.22, 0.0)]
    for name, (dx, dy, yaw) in zip(clutter, offsets):
        layout.append((name, x + dx, y + dy, yaw))
    return Scene(table, tuple(_place(db, table, *o) for o in layout), "default")


def _footprint(db: ObjectDatabase, name: str) -> float:
    e = db.extent(name)
    return 0.5 * float(np.hypot(e[0], e[1]))


# The random search gives up on an object after ``tries`` draws; a fallback search is this much longer.
_FALLBACK_SEARCH = 4
# Random sequential placement of equal discs jams at this covered fraction of the plane (Feder 1980).
_JAMMING = 0.547
# The reference object of the table's capacity: a count of objects this small that does not fit is an error.
_SMALL_RADIUS = 0.05


@dataclass
class Placement:
    """What one generator call placed: the objects, and the names it skipped or swapped, with why."""

    objects: list[PlacedObject] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)


def _free_half(
    x: float, y: float, r: float, placed: list[tuple[float, float, float]], center: tuple[float, float]
) -> bool:
    """Whether the occluders in ``placed`` (after the first, the object under test at ``center``) plus a new
    one at (x, y) of radius r leave at least half of the directions around ``center`` unblocked."""
    cx, cy = center
    arcs = []
    for px, py, pr in [*placed[1:], (x, y, r)]:
        d = float(np.hypot(px - cx, py - cy))
        half = np.pi / 2 if d <= pr else float(np.arcsin(pr / d))
        a = float(np.arctan2(py - cy, px - cx))
        arcs.append((a - half, a + half))
    grid = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    blocked = np.zeros(grid.size, dtype=bool)
    for lo, hi in arcs:
        blocked |= np.mod(grid - lo, 2 * np.pi) <= hi - lo
    return bool(blocked.mean() <= 0.5)


def _draw_spot(
    rng: np.random.Generator,
    r: float,
    region: tuple[float, float, float, float],
    gap: float,
    near: tuple[float, float, float, float] | None,
) -> tuple[float, float]:
    if near is None:
        return rng.uniform(region[0], region[1]), rng.uniform(region[2], region[3])
    ang, dist = rng.uniform(0, 2 * np.pi), near[2] + r + rng.uniform(gap, near[3])
    return near[0] + dist * np.cos(ang), near[1] + dist * np.sin(ang)


def _fallback(
    db: ObjectDatabase,
    table: Table,
    rng: np.random.Generator,
    name: str,
    substitutes: list[str],
    placed: list[tuple[float, float, float]],
    region: tuple[float, float, float, float],
    gap: float,
    tries: int,
    near: tuple[float, float, float, float] | None,
) -> tuple[PlacedObject | None, str]:
    """Where the plain search gave up on ``name``: a longer search for it, then for each substitute from the
    smallest up; the placement keeps the footprint on the table and (around ``near``) half the circle free.
    Returns the object placed (or None) and what happened, in words."""
    half_xy = np.asarray(table.size_xy) / 2
    for cand in [name, *sorted((n for n in substitutes if n != name), key=lambda n: (_footprint(db, n), n))]:
        r = _footprint(db, cand)
        if np.any(half_xy - r < 0):  # its footprint cannot be on the table anywhere
            continue
        for _ in range((_FALLBACK_SEARCH if cand == name else 1) * tries):
            x, y = _draw_spot(rng, r, region, gap, near)
            if not (region[0] <= x <= region[1] and region[2] <= y <= region[3]):
                continue
            if np.any(np.abs(np.array([x, y]) - np.asarray(table.center_xy)) > half_xy - r):
                continue
            if not all(np.hypot(x - px, y - py) >= r + pr + gap for px, py, pr in placed):
                continue
            if near is not None and not _free_half(x, y, r, placed, (near[0], near[1])):
                continue
            placed.append((x, y, r))
            obj = _place(db, table, cand, x, y, rng.uniform(0, 2 * np.pi))
            return obj, ("placed after a longer search" if cand == name else f"replaced by '{cand}'")
    return None, "no room left on the table"


def _scatter(
    db: ObjectDatabase,
    table: Table,
    rng: np.random.Generator,
    names: list[str],
    placed: list[tuple[float, float, float]],
    region: tuple[float, float, float, float],
    gap: float = 0.02,
    tries: int = 3000,
    near: tuple[float, float, float, float] | None = None,
    substitutes: list[str] | None = None,
    out: Placement | None = None,
) -> Placement:
    """Places ``names`` at random non-overlapping spots (bounding circles ``gap`` apart).

    ``near`` = (cx, cy, r_c, clearance_max) puts each object around (cx, cy), a footprint of
    radius r_c, with a clearance between the two footprints in [gap, clearance_max]. An object
    the plain search cannot place goes to ``_fallback`` (with ``substitutes``, the names that may
    stand in for it); what it did is added to ``out.skipped``.
    """
    out = out if out is not None else Placement()
    for name in names:
        r = _footprint(db, name)
        for _ in range(tries):
            x, y = _draw_spot(rng, r, region, gap, near)
            if not (region[0] <= x <= region[1] and region[2] <= y <= region[3]):
                continue
            if all(np.hypot(x - px, y - py) >= r + pr + gap for px, py, pr in placed):
                placed.append((x, y, r))
                out.objects.append(_place(db, table, name, x, y, rng.uniform(0, 2 * np.pi)))
                break
        else:
            obj, why = _fallback(db, table, rng, name, substitutes or [], placed, region, gap, tries, near)
            if obj is not None:
                out.objects.append(obj)
            out.skipped.append((name, why))
    return out


def _on_table(db: ObjectDatabase, table: Table, name: str, x: float, y: float) -> bool:
    r = _footprint(db, name)
    return bool(np.all(np.abs(np.array([x, y]) - np.asarray(table.center_xy)) <= np.asarray(table.size_xy) / 2 - r))


def _inward(table: Table, xy: tuple[float, float], r: float) -> tuple[float, float]:
    """``xy`` moved the least along each axis so a footprint of radius ``r`` there stays on the table
    (``xy`` itself, unchanged, when it already does)."""
    c, h = np.asarray(table.center_xy), np.asarray(table.size_xy) / 2
    if np.all(np.abs(np.asarray(xy) - c) <= h - r):
        return xy
    lo, hi = c - np.maximum(h - r, 0.0), c + np.maximum(h - r, 0.0)
    p = np.clip(np.asarray(xy, dtype=float), lo, hi)
    return float(p[0]), float(p[1])


def check_fits(db: ObjectDatabase, table: Table, name: str) -> None:
    """One clear error when the object of interest ``name`` cannot stand on the empty table at all."""
    e = db.extent(name)
    if min(e[0], e[1]) > min(table.size_xy) or max(e[0], e[1]) > max(table.size_xy):
        raise InputError(
            f"the object of interest '{name}' ({e[0]:.2f} × {e[1]:.2f} m) does not fit on the "
            f"{table.size_xy[0]:.2f} × {table.size_xy[1]:.2f} m table"
        )


def _check_capacity(n: int, region: tuple[float, float, float, float], gap: float) -> None:
    """An error when ``n`` objects could not stand in ``region`` even were they all 10 cm across."""
    rr = _SMALL_RADIUS + gap / 2
    area = (region[1] - region[0] + 2 * rr) * (region[3] - region[2] + 2 * rr)
    most = int(_JAMMING * area / (np.pi * rr**2))
    if n > most:
        raise InputError(
            f"could not place {n} objects on the table without overlap (it holds about {most} objects "
            f"10 cm across); use fewer objects"
        )


@dataclass(frozen=True)
class SimulationScene:
    """A Table I scene: the object in the middle is the one under test.

    Attributes:
        scene: the scene; ``scene.objects[0]`` is the object under test.
        true_class: its class (an object of interest, or a clutter name for H(c∅)).
        true_yaw_index: the yaw bin of an object of interest (−1 for the null hypothesis).
        occluders_asked: the occluders drawn for it (``len(scene.objects) − 1`` were placed).
        skipped: (occluder name, what happened instead) for each one the plain search could not place
            (large objects): placed after a longer search, replaced by a smaller one, or left out.
    """

    scene: Scene
    true_class: str
    true_yaw_index: int
    occluders_asked: int = 0
    skipped: tuple[tuple[str, str], ...] = ()

    @property
    def occluders_placed(self) -> int:
        return len(self.scene.objects) - 1


def simulation_scenes(
    db: ObjectDatabase,
    n_yaws: int = 6,
    per_hypothesis: int = 10,
    occluders: tuple[int, int] = (2, 4),
    seed: int = 0,
    table: Table | None = None,
) -> list[SimulationScene]:
    """The paper's simulation study: ``per_hypothesis`` scenes for every yaw hypothesis of the
    (first) object of interest and as many with a non-interest object in the middle (H(c∅)),
    each with 2–4 random occluders around it (2–12 cm between their footprints and its). The
    object under test stands at ``DEFAULT_INTEREST_XY``, or as little further in as keeps a
    large one's footprint on the table.
    Occluders too large to fit are searched for longer, replaced by smaller clutter or left out
    (recorded on each scene)."""
    if not db.interest:
        raise InputError("the database has no object of interest")
    table = table or Table()
    rng = np.random.default_rng(seed)
    interest = db.interest[0]
    check_fits(db, table, interest)
    x, y = _inward(table, DEFAULT_INTEREST_XY, _footprint(db, interest))
    out = []
    cases = [(interest, k) for k in range(n_yaws) for _ in range(per_hypothesis)]
    cases += [(str(rng.choice(db.clutter)), -1) for _ in range(per_hypothesis)]
    # A clutter object too large to stand in the middle (its footprint over the table's edge) is redrawn
    # among those that fit (the default database has none too large: its draws stay as they were).
    fits = [n for n in db.clutter if _on_table(db, table, n, x, y)] or [
        min(db.clutter, key=lambda n: _footprint(db, n))
    ]
    cases = [(n if k >= 0 or n in fits else str(rng.choice(fits)), k) for n, k in cases]
    for i, (name, k) in enumerate(cases):
        yaw = 2 * np.pi * k / n_yaws if k >= 0 else rng.uniform(0, 2 * np.pi)
        middle = _place(db, table, name, x, y, yaw)
        placed = [(x, y, _footprint(db, name))]
        n_occ = int(rng.integers(occluders[0], occluders[1] + 1))
        pool = [n for n in db.clutter if n != name] or list(db.clutter)
        names = [str(n) for n in rng.choice(pool, n_occ)]
        got = _scatter(db, table, rng, names, placed, REACH_REGION, near=(x, y, placed[0][2], 0.12), substitutes=pool)
        scene = Scene(table, (middle, *got.objects), f"sim-{i:03d}")
        out.append(SimulationScene(scene, name, k, n_occ, tuple(got.skipped)))
    return out


@dataclass(frozen=True)
class TabletopScene:
    """A Table II set-up and what its generator placed.

    Attributes:
        scene: the table.
        interest_asked / others_asked: the objects of interest and other objects drawn for it.
        skipped: (name, what happened instead) for each one the plain search could not place.
    """

    scene: Scene
    interest_asked: int
    others_asked: int
    skipped: tuple[tuple[str, str], ...] = ()


def tabletop_layouts(
    db: ObjectDatabase,
    n_setups: int = 12,
    interest_instances: int = 2,
    others: tuple[int, int] = (8, 10),
    seed: int = 0,
    table: Table | None = None,
) -> list[TabletopScene]:
    """``tabletop_scenes`` with the record of what each set-up got (see there)."""
    table = table or Table()
    for name in db.interest:
        check_fits(db, table, name)
    rng = np.random.default_rng(seed)
    scenes = []
    for s in range(n_setups):
        placed: list[tuple[float, float, float]] = []
        interest = [str(rng.choice(db.interest)) for _ in range(interest_instances)]
        n_other = int(rng.integers(others[0], others[1] + 1))
        clutter = [str(n) for n in rng.choice(db.clutter, n_other)]
        lo = np.asarray(table.center_xy) - np.asarray(table.size_xy) / 2 + 0.04
        hi = np.asarray(table.center_xy) + np.asarray(table.size_xy) / 2 - 0.04
        region = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        _check_capacity(interest_instances + n_other, region, 0.02)
        # The objects of interest go into the reachable region, the clutter anywhere.
        got = _scatter(db, table, rng, interest, placed, REACH_REGION, gap=0.03)
        if not got.objects and interest:
            raise InputError(f"could not place the object of interest '{interest[0]}' in the arm's reach")
        _scatter(db, table, rng, clutter, placed, region, gap=0.02, substitutes=list(db.clutter), out=got)
        scenes.append(
            TabletopScene(
                Scene(table, tuple(got.objects), f"tabletop-{s:02d}"), len(interest), n_other, tuple(got.skipped)
            )
        )
    return scenes


def tabletop_scenes(
    db: ObjectDatabase,
    n_setups: int = 12,
    interest_instances: int = 2,
    others: tuple[int, int] = (8, 10),
    seed: int = 0,
    table: Table | None = None,
) -> list[Scene]:
    """The paper's real-world protocol: ``n_setups`` tables, each with ``interest_instances``
    objects of interest (random yaw) and 8–10 other objects anywhere on the table (4 cm from the
    edges; the far part of the table is beyond the arm's reach — the episode reports what it
    could not see). Objects too large to fit are searched for longer, replaced by smaller
    clutter or left out (``tabletop_layouts`` records which)."""
    return [t.scene for t in tabletop_layouts(db, n_setups, interest_instances, others, seed, table)]

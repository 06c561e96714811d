"""Table-top scenes: the embedded default scene and the experiments' scene generators.

Scenes are built from an object database (``perception.objects.ObjectDatabase``: the names
and meshes) so every object rests on the table at its pose. World frame: the robot's base at
the origin facing +x; the default table in front of it (``nvp.scene.Table``). Objects are
placed in the part of the table the right arm can look at (``REACH_REGION``).
"""

from __future__ import annotations

from dataclasses import dataclass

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
) -> list[PlacedObject]:
    """Places ``names`` at random non-overlapping spots (bounding circles ``gap`` apart).

    ``near`` = (cx, cy, r_c, clearance_max) puts each object around (cx, cy), a footprint of
    radius r_c, with a clearance between the two footprints in [gap, clearance_max].
    """
    out: list[PlacedObject] = []
    for name in names:
        r = _footprint(db, name)
        for _ in range(tries):
            if near is None:
                x, y = rng.uniform(region[0], region[1]), rng.uniform(region[2], region[3])
            else:
                ang, dist = rng.uniform(0, 2 * np.pi), near[2] + r + rng.uniform(gap, near[3])
                x, y = near[0] + dist * np.cos(ang), near[1] + dist * np.sin(ang)
            if not (region[0] <= x <= region[1] and region[2] <= y <= region[3]):
                continue
            if all(np.hypot(x - px, y - py) >= r + pr + gap for px, py, pr in placed):
                placed.append((x, y, r))
                out.append(_place(db, table, name, x, y, rng.uniform(0, 2 * np.pi)))
                break
        else:
            raise InputError(f"could not place '{name}' on the table without overlap; use fewer objects")
    return out


@dataclass(frozen=True)
class SimulationScene:
    """A Table I scene: the object in the middle is the one under test.

    Attributes:
        scene: the scene; ``scene.objects[0]`` is the object under test.
        true_class: its class (an object of interest, or a clutter name for H(c∅)).
        true_yaw_index: the yaw bin of an object of interest (−1 for the null hypothesis).
    """

    scene: Scene
    true_class: str
    true_yaw_index: int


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
    each with 2–4 random occluders around it (2–12 cm between their footprints and its)."""
    if not db.interest:
        raise InputError("the database has no object of interest")
    table = table or Table()
    rng = np.random.default_rng(seed)
    x, y = DEFAULT_INTEREST_XY
    interest = db.interest[0]
    out = []
    cases = [(interest, k) for k in range(n_yaws) for _ in range(per_hypothesis)]
    cases += [(str(rng.choice(db.clutter)), -1) for _ in range(per_hypothesis)]
    for i, (name, k) in enumerate(cases):
        yaw = 2 * np.pi * k / n_yaws if k >= 0 else rng.uniform(0, 2 * np.pi)
        middle = _place(db, table, name, x, y, yaw)
        placed = [(x, y, _footprint(db, name))]
        n_occ = int(rng.integers(occluders[0], occluders[1] + 1))
        names = [str(n) for n in rng.choice([n for n in db.clutter if n != name] or list(db.clutter), n_occ)]
        others = _scatter(db, table, rng, names, placed, REACH_REGION, near=(x, y, placed[0][2], 0.12))
        out.append(SimulationScene(Scene(table, (middle, *others), f"sim-{i:03d}"), name, k))
    return out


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
    could not see)."""
    table = table or Table()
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
        # The objects of interest go into the reachable region, the clutter anywhere.
        objs = _scatter(db, table, rng, interest, placed, REACH_REGION, gap=0.03)
        objs += _scatter(db, table, rng, clutter, placed, region, gap=0.02)
        scenes.append(Scene(table, tuple(objs), f"tabletop-{s:02d}"))
    return scenes

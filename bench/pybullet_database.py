"""The second object database: pybullet_data's real meshes at their real sizes (issue 11, item 7).

Writes the database as a user would have it, a folder of mesh files and an ``objects.toml``
giving each model its scale, so that the CLI uses it unchanged::

    python bench/pybullet_database.py DIR [--models 12|24|48]
    nvp train --objects DIR --interest bunny,mug
    nvp benchmark simulation --objects DIR --interest bunny

and reports the detector on it (or on the shipped database), per model::

    python bench/pybullet_database.py evaluate DIR|default [--interest bunny,mug] [--out FILE.json]

**Which models.** First the named real scans and CAD models of pybullet_data, each at the scale
the URDF that ships with it gives its visual mesh (``<mesh filename=... scale=...>``; two
exceptions, said in ``NAMED``): the Stanford bunny, the duck, the teddy, the mug, a football,
a lego brick, a jenga block, a domino, a tray, a 5 cm cube and a 6 cm ball. Then the objects of
``random_urdfs/`` in their numbered order (000, 001, ...) until the database has ``--models``
models. Every candidate is read by the project's loader (``perception.mesh_loading``); one it
refuses, one not table-top sized (largest extent outside 2–65 cm) or a byte-identical copy of
one already in is skipped, with the reason printed. The files of pybullet_data considered and
left out by hand are in ``LEFT_OUT``, with why. The same pybullet_data gives the same folder.

**Files.** A mesh whose URDF only scales it uniformly is copied as it ships (with its .mtl;
textures are not copied: the camera measures depth only) and its scale goes in objects.toml.
A mesh the URDF also rotates (``<origin rpy>``: the lego brick, the domino) or scales unevenly
(the jenga block: a unit cube scaled 15 × 5 × 3 cm) is written as an OBJ with that transform
applied, since objects.toml holds one scale per model; the file says so in its first line.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import InputError
from nvp.geometry import rotation_from_euler
from nvp.sphere import fine_directions
from perception.mesh_loading import MANIFEST, load_mesh_file, summary_lines
from perception.objects import ObjectDatabase
from perception.pipeline import PerceptionConfig, load_or_train
from perception.reports import QUERY_RADII
from perception.training import class_accuracy, classify_renders

# Table-top sized: the largest extent of a model the database takes, metres. The loader itself
# takes 1 cm to 3 m; below 2 cm an object is a few voxels of the 1 cm grid, above 65 cm it is
# furniture or an arena rather than something that stands on a table.
TABLETOP_M = (0.02, 0.65)
SIZES = (12, 24, 48)
INTEREST = ("bunny", "mug")  # the real scan, and a mug (its handle makes its yaw identifiable)
NOISY_SIGMA = 0.005  # as `nvp train`'s evaluation (perception.reports.evaluate)
EVAL_SEED = 1  # as perception.reports.evaluate: clean seed+0, noisy seed+1, radius k seed+2+k


@dataclass(frozen=True)
class Named:
    """A named pybullet_data model.

    Attributes:
        name: the model name in the database.
        urdf: the URDF (relative to pybullet_data) whose first visual mesh is the model, or None.
        mesh: the mesh file when there is no URDF.
        scale: overrides the URDF's scale (None: the URDF's), with ``why``.
        why: where a scale not taken from the URDF comes from.
    """

    name: str
    urdf: str | None = None
    mesh: str | None = None
    scale: float | None = None
    why: str = ""


NAMED: tuple[Named, ...] = (
    Named(
        "bunny",
        mesh="bunny.obj",
        scale=0.1,
        why="no URDF in pybullet_data gives it a scale; 0.1 makes the figurine 19.7 cm tall "
        "(the file is 1.97 units: read in metres it would be a 2 m bunny)",
    ),
    Named("duck", urdf="duck_vhacd.urdf"),
    Named("teddy", urdf="teddy_vhacd.urdf"),
    Named("mug", urdf="objects/mug.urdf"),
    Named(
        "soccerball",
        urdf="soccerball.urdf",
        scale=0.22,
        why="its URDF's scale is 1, a 1 m ball (pybullet_examples/soccerball.py loads it with "
        "globalScaling 0.1-0.9); a real football is 22 cm across",
    ),
    Named("lego", urdf="lego/lego.urdf"),
    Named("jenga", urdf="jenga/jenga.urdf"),
    Named("domino", urdf="domino/domino.urdf"),
    Named("tray", urdf="tray/tray.urdf"),
    Named("cube", urdf="cube_small.urdf"),
    Named("sphere", urdf="sphere_small.urdf"),
)

LEFT_OUT: tuple[tuple[str, str], ...] = (
    ("teddy_large.urdf", "the teddy at scale 3 (2.8 m): not a table-top object (teddy_vhacd.urdf's 0.1 is in)"),
    ("duck.dae", "the duck again (a COLLADA copy of duck.obj)"),
    ("duck_vhacd.obj, lego/lego_vhacd.obj, objects/mug_col.obj", "convex decompositions of models already in"),
    ("tray/traybox.urdf, tray/tray_textured2.urdf", "the tray again (other textures)"),
    ("sphere2*.urdf, sphere_transparent.urdf, sphere_with_restitution.urdf", "1 m balls (sphere_small.urdf is in)"),
    ("cube.urdf, cube_*.urdf (but cube_small.urdf)", "1 m cubes (cube_small.urdf's 5 cm cube is in)"),
    ("toys/concave_box.urdf", "a 2 × 2 × 0.2 m open box, an arena"),
    ("table/, table_square/, kiva_shelf/", "furniture"),
    ("plane*.urdf, cloth_z_up.urdf, stadium.sdf, samurai.urdf", "ground planes, a cloth, scenes"),
    ("torus/", "a deformable body (torus_deform.urdf simulates a .vtk); no URDF scales its mesh"),
    ("toys/cube, cylinder, prism, shape_sorter .obj; stone.obj", "no URDF gives them a scale"),
    ("l_finger*.stl and every robot's meshes", "parts of robots"),
)


def pybullet_root() -> Path:
    """The pybullet_data folder."""
    # optional dependency of the benchmarks only (shipped with pybullet, which robot/ uses)
    import pybullet_data

    return Path(pybullet_data.getDataPath())


@dataclass(frozen=True)
class Source:
    """Where one model comes from and how its file is made.

    Attributes:
        name: model name.
        mesh: the mesh file in pybullet_data.
        scale: (3,) the URDF's (or the override's) scale per axis.
        rpy: (3,) the URDF visual origin's roll, pitch, yaw (rad).
        origin: a short text for objects.toml saying where the scale comes from.
    """

    name: str
    mesh: Path
    scale: tuple[float, float, float]
    rpy: tuple[float, float, float]
    origin: str

    @property
    def uniform(self) -> bool:
        """Whether the URDF only scales the mesh, evenly (then the file is copied as it ships)."""
        return len(set(self.scale)) == 1 and not any(self.rpy)


def _floats(text: str | None, n: int, default: float) -> tuple[float, ...]:
    if not text:
        return (default,) * n
    vals = tuple(float(x) for x in text.split())
    return vals * n if len(vals) == 1 else vals


def urdf_visual(urdf: Path) -> tuple[Path, tuple[float, float, float], tuple[float, float, float]]:
    """The first visual mesh of a URDF: (file, (3,) scale, (3,) rpy)."""
    root = ET.parse(urdf).getroot()
    for visual in root.iter("visual"):
        mesh = visual.find("geometry/mesh")
        if mesh is None:
            continue
        origin = visual.find("origin")
        sx, sy, sz = _floats(mesh.get("scale"), 3, 1.0)
        r, p, y = _floats(origin.get("rpy") if origin is not None else None, 3, 0.0)
        return urdf.parent / str(mesh.get("filename")), (sx, sy, sz), (r, p, y)
    raise InputError(f"{urdf} has no visual mesh")


def named_source(item: Named, root: Path) -> Source:
    """The Source of a named model (its URDF's visual mesh, scale and rotation)."""
    if item.urdf is None:
        assert item.mesh is not None and item.scale is not None
        s = item.scale
        return Source(item.name, root / item.mesh, (s, s, s), (0.0, 0.0, 0.0), item.why)
    mesh, scale, rpy = urdf_visual(root / item.urdf)
    text = f'{item.urdf}: <mesh filename="{mesh.name}" scale="{" ".join(f"{v:g}" for v in scale)}">'
    if any(rpy):
        text += f', <origin rpy="{" ".join(f"{v:g}" for v in rpy)}">'
    if item.scale is not None:
        scale, text = (item.scale,) * 3, f"{text}; scale {item.scale:g} instead: {item.why}"
    return Source(item.name, mesh, scale, rpy, text)


def random_sources(root: Path) -> list[Source]:
    """Every object of random_urdfs/, in numbered order (their URDFs scale them by 0.015)."""
    out = []
    for urdf in sorted((root / "random_urdfs").glob("*/*.urdf")):
        mesh, scale, rpy = urdf_visual(urdf)
        rel = urdf.relative_to(root)
        origin = f'{rel}: <mesh filename="{mesh.name}" scale="{" ".join(f"{v:g}" for v in scale)}">'
        out.append(Source(f"random{urdf.stem}", mesh, scale, rpy, origin))
    return out


def _write_obj(path: Path, v: np.ndarray, t: np.ndarray, header: str) -> None:
    lines = [f"# {header}"]
    lines += [f"v {a:.9g} {b:.9g} {c:.9g}" for a, b, c in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in t]
    path.write_text("\n".join(lines) + "\n")


def _mtl_of(mesh: Path) -> Path | None:
    if mesh.suffix.lower() != ".obj":
        return None
    with mesh.open("rb") as f:
        for line in f:
            if line.startswith(b"mtllib "):
                mtl = mesh.parent / line.split(maxsplit=1)[1].decode(errors="replace").strip()
                return mtl if mtl.is_file() else None
    return None


@dataclass(frozen=True)
class Entry:
    """A model written into the folder: its file, the scale objects.toml gives it, and why."""

    name: str
    file: str
    scale: float
    origin: str


def place(src: Source, folder: Path) -> tuple[Entry, float]:
    """Writes one model's file into ``folder``; (its objects.toml entry, its size in metres).

    Raises:
        InputError: the loader refuses it, or it is not table-top sized (the line says why).
    """
    # the loader's verdict first, on the file as pybullet_data ships it, at the URDF's scale
    s_max = max(src.scale)
    v, t, report = load_mesh_file(src.mesh, src.name, s_max)
    if not TABLETOP_M[0] <= report.extent_m <= TABLETOP_M[1]:
        lo, hi = TABLETOP_M
        raise InputError(f"{report.extent_m:.3g} m across at scale {s_max:g}: not table-top sized ({lo}-{hi} m)")
    target = folder / (src.mesh.name if src.uniform else f"{src.name}.obj")
    if target.exists():
        raise InputError(f"{target.name} is already in {folder} (from another model)")
    if src.uniform:
        shutil.copy(src.mesh, target)
        mtl = _mtl_of(src.mesh)
        if mtl is not None:
            shutil.copy(mtl, folder / mtl.name)
        return Entry(src.name, src.mesh.name, src.scale[0], src.origin), report.extent_m
    raw, tri, _ = load_mesh_file(src.mesh, src.name, 1.0, clean=False)
    even = len(set(src.scale)) == 1
    # an even scale stays in objects.toml; an uneven one is applied (the file is then in metres)
    v_out = (raw if even else raw * np.asarray(src.scale)) @ rotation_from_euler(
        src.rpy[2], src.rpy[1], src.rpy[0]
    ).T  # URDF: Rz·Ry·Rx
    how = f"rotated by rpy ({' '.join(f'{a:g}' for a in src.rpy)})" if any(src.rpy) else "not rotated"
    unit = "file units" if even else f"metres (its URDF scale {' '.join(f'{a:g}' for a in src.scale)} applied)"
    _write_obj(target, v_out, tri, f"from pybullet_data/{src.mesh.relative_to(pybullet_root())}, {how}, in {unit}")
    return Entry(src.name, target.name, src.scale[0] if even else 1.0, src.origin), report.extent_m


def _toml(entries: Sequence[Entry]) -> str:
    lines = [
        "# pybullet_data's real meshes at their real sizes, written by bench/pybullet_database.py.",
        "# scale = metres per file unit, from the URDF that ships with each mesh (as said per model).",
    ]
    for e in entries:
        lines += ["", f"[models.{e.name}]  # {e.origin}", f'file = "{e.file}"', f"scale = {e.scale:g}"]
    return "\n".join(lines) + "\n"


def write_database(folder: Path, n_models: int, log: Any = print) -> list[Entry]:
    """Writes the ``n_models``-model database into ``folder`` (created; must be empty or absent).

    Returns:
        The models written, in order (the named models first, then random_urdfs/ in order).

    Raises:
        InputError: ``folder`` holds files already, or pybullet_data has too few usable models.
    """
    if n_models < len(INTEREST) + 1:
        raise InputError(f"a database needs at least {len(INTEREST) + 1} models, got {n_models}")
    folder.mkdir(parents=True, exist_ok=True)
    if any(folder.iterdir()):
        raise InputError(f"{folder} is not empty; give a new or empty folder")
    root = pybullet_root()
    entries: list[Entry] = []
    seen: dict[str, str] = {}
    candidates = [named_source(n, root) for n in NAMED] + random_sources(root)
    for src in candidates:
        if len(entries) == n_models:
            break
        digest = hashlib.sha256(src.mesh.read_bytes()).hexdigest()
        if digest in seen:
            log(f"skip {src.name}: {src.mesh.name} is byte-identical to {seen[digest]}'s file")
            continue
        try:
            entry, extent = place(src, folder)
        except InputError as exc:
            log(f"skip {src.name} ({src.mesh.relative_to(root)}): {exc}")
            continue
        seen[digest] = src.name
        entries.append(entry)
        log(f"take {src.name} from {src.mesh.relative_to(root)}, {100 * extent:.3g} cm across")
    if len(entries) < n_models:
        raise InputError(f"pybullet_data gave {len(entries)} usable models, fewer than {n_models}")
    (folder / MANIFEST).write_text(_toml(entries))
    return entries


# ---------------------------------------------------------------- the detector on it, per model
def evaluate_per_model(
    db: ObjectDatabase, cfg: PerceptionConfig, views: int = 128, workers: int = 1, progress: bool = False
) -> dict[str, Any]:
    """`nvp train`'s evaluation (perception.reports.evaluate: the same renders, seeds and
    conditions), broken down per model: clean, σ = 0.5 cm and by query radius.

    Returns:
        {"aggregate": {condition: accuracy}, "per_model": {model: {condition: accuracy}},
        "errors": {model: {condition: {wrong answer: fraction of the model's queries}}} (the
        answer "no observation": too few points), "queries_per_condition"}.
    """
    dirs = fine_directions()
    if views < len(dirs):
        dirs = dirs[np.linspace(0, len(dirs) - 1, views).round().astype(int)]
    tree = load_or_train(db, cfg, progress=progress, workers=workers, vptree_only=True)[0]

    def run(radius: float, sigma: float, k: int, desc: str) -> np.ndarray:
        return classify_renders(
            tree, db, cfg.camera, cfg.features, dirs, radius, sigma, EVAL_SEED + k, workers, progress, desc
        )

    tops = {"clean": run(1.0, 0.0, 0, "clean"), "sigma 0.5 cm": run(1.0, NOISY_SIGMA, 1, "noisy")}
    for k, r in enumerate(QUERY_RADII):
        if r != 1.0:
            tops[f"rho {r:g} m"] = run(float(r), 0.0, 2 + k, f"rho {r:g}")
    per_model = {n: {c: float(np.mean(top[m, :, 0] == m)) for c, top in tops.items()} for m, n in enumerate(db.names)}
    errors: dict[str, dict[str, dict[str, float]]] = {}
    for m, n in enumerate(db.names):
        errors[n] = {}
        for c, top in tops.items():
            wrong = top[m, :, 0][top[m, :, 0] != m]
            vals, counts = np.unique(wrong, return_counts=True)
            order = np.argsort(-counts, kind="stable")
            errors[n][c] = {
                ("no observation" if vals[i] < 0 else db.names[vals[i]]): float(counts[i] / top.shape[1]) for i in order
            }
    return {
        "aggregate": {c: class_accuracy(top) for c, top in tops.items()},
        "per_model": per_model,
        "errors": errors,
        "queries_per_condition": int(len(db.names) * len(dirs)),
    }


def markdown(result: dict[str, Any]) -> str:
    """The per-model table (percent)."""
    conds = list(result["aggregate"])
    lines = ["| model | " + " | ".join(conds) + " | most confused with (clean) |"]
    lines.append("| --- " * (len(conds) + 2) + "|")
    for n, row in result["per_model"].items():
        cells = " | ".join(f"{100 * row[c]:.0f} %" for c in conds)
        top = next(iter(result["errors"][n]["clean"].items()), None)
        lines.append(f"| {n} | {cells} | {f'{top[0]} ({100 * top[1]:.0f} %)' if top else '–'} |")
    lines.append("| **all** | " + " | ".join(f"**{100 * result['aggregate'][c]:.1f} %**" for c in conds) + " | |")
    return "\n".join(lines)


def _evaluate_main(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="pybullet_database.py evaluate", description=evaluate_per_model.__doc__)
    p.add_argument("folder", help="a database folder, or 'default' for the shipped database")
    p.add_argument("--interest", default=None, help="objects of interest (default bunny,mug; shipped: theirs)")
    p.add_argument("--views", type=int, default=128, help="fine viewpoints (default all 128)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--out", type=Path, default=None, help="also write the result as JSON here")
    a = p.parse_args(argv)
    if a.folder == "default":
        db = ObjectDatabase.default(a.interest or "handlebottle,watercan")
    else:
        db = ObjectDatabase.from_directory(a.folder, a.interest or ",".join(INTEREST))
    t0 = time.perf_counter()
    result = evaluate_per_model(db, PerceptionConfig(), a.views, a.workers, progress=sys.stderr.isatty())
    result.update(database=db.source, content_hash=db.content_hash(), eval_s=round(time.perf_counter() - t0, 1))
    if a.out:
        a.out.write_text(json.dumps(result, indent=2) + "\n")
    print(markdown(result))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: write a database (default) or ``evaluate`` one."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv[:1] == ["evaluate"]:
            return _evaluate_main(argv[1:])
        p = argparse.ArgumentParser(prog="pybullet_database.py", description=__doc__.split("\n\n")[0])
        p.add_argument("folder", type=Path, help="the folder to write (new or empty)")
        p.add_argument("--models", type=int, default=12, help=f"number of models (default 12; {SIZES} measured)")
        a = p.parse_args(argv)
        entries = write_database(a.folder, a.models)
        for item, why in LEFT_OUT:
            print(f"left out {item}: {why}")
        db = ObjectDatabase.from_directory(a.folder, ",".join(INTEREST))
        print(f"{a.folder}: {len(entries)} models, objects.toml written; as the loader reads the folder:")
        for line in summary_lines(db.reports.values()):
            print(f"  {line}")
        print(f"interest: {','.join(INTEREST)}; content hash {db.content_hash()}")
        return 0
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""Reading object meshes from files: formats, units, scanned-mesh hygiene, one-line errors.

Interface used by :class:`perception.objects.ObjectDatabase`::

    meshes, reports = load_directory("my_meshes/", LoadOptions(units="mm"))
    v, t, report = load_mesh_file(Path("bunny.obj"), "bunny", scale=1.0, options=LoadOptions())
    print(report.line())   # "bunny: 453 → 453 vertices, 902 → 902 triangles; clean"

Formats: ``.ply`` (vertex colours are read and ignored: depth only), ``.obj`` (materials and
textures are ignored), ``.stl``, ``.gltf``/``.glb`` through Open3D; ``.dae`` (COLLADA), and
whatever Open3D fails on, through assimp (shipped with coal, pinocchio's collision library).

Hygiene, in this order, each step applied only when it finds something (so a clean mesh comes
out array-for-array as it went in): merge duplicate vertices, drop degenerate triangles (two
equal corners) and duplicate triangles, decimate above ``triangle_budget`` (Open3D's quadric
decimation; first, so the other steps work on the smaller mesh and clean its output), drop
triangles on non-manifold edges, make the winding consistent within each connected part and
outward for closed parts, keep the connected parts (``components``: by default every part but
loose debris), drop unreferenced vertices. Meshes need not be watertight.

A folder may hold an ``objects.toml`` (see docs/perception.md)::

    [models.broom]
    file = "broom_scan_final.obj"   # default: the file whose stem is the model name
    scale = 0.001                    # metres per file unit for this model (overrides units)
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import InputError

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".dae", ".glb", ".gltf")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
# A model whose largest extent (after units and scale) is outside this range (metres) is refused:
# it is most likely in other units, or not an object an arm's camera can look at.
MIN_EXTENT_M = 0.01
MAX_EXTENT_M = 3.0
# A model this many times larger or smaller than the median of the folder is taken for a file in
# other units (cm vs m is 100×, mm vs m 1000×; real table-top objects span less than this).
MIXED_UNITS_RATIO = 50.0
MANIFEST = "objects.toml"
MANIFEST_KEYS = ("file", "scale")
COMPONENTS = ("main", "largest", "all")


@dataclass(frozen=True)
class LoadOptions:
    """How a folder of meshes is read.

    Attributes:
        units: the unit of the files' coordinates, "m", "cm" or "mm" (objects.toml's per-model
            ``scale`` overrides it).
        components: which connected parts are kept: "main" (every part of at least
            ``min_part_fraction`` of the largest part's area: handles, studs and patches stay,
            a scan's loose debris goes), "largest" (the largest part only) or "all".
        min_part_fraction: the smallest part "main" keeps, as a fraction of the largest part's
            area (0.005: the smallest real parts measured were 1 % of the largest, a lego stud).
        triangle_budget: meshes with more triangles are decimated to this many (quadric).
    """

    units: str = "m"
    components: str = "main"
    min_part_fraction: float = 0.005
    triangle_budget: int = 50_000

    def __post_init__(self) -> None:
        if self.units not in UNITS:
            raise InputError(f"unknown units '{self.units}'; choose one of {', '.join(UNITS)}")
        if self.components not in COMPONENTS:
            raise InputError(f"unknown components policy '{self.components}'; choose one of {', '.join(COMPONENTS)}")
        if not 0.0 <= self.min_part_fraction < 1.0:
            raise InputError(f"min_part_fraction must be in [0, 1), got {self.min_part_fraction}")
        if self.triangle_budget < 4:
            raise InputError(f"triangle_budget must be at least 4, got {self.triangle_budget}")


@dataclass(frozen=True)
class MeshReport:
    """What loading did to one model's mesh.

    Attributes:
        name: the model name.
        file: the mesh file.
        scale: metres per file unit applied.
        vertices_in, triangles_in: counts as read.
        vertices_out, triangles_out: counts as kept.
        actions: what hygiene did, one short phrase each (empty: the mesh was clean).
        extent_m: the largest axis-aligned extent after scaling, metres.
    """

    name: str
    file: str
    scale: float
    vertices_in: int
    triangles_in: int
    vertices_out: int
    triangles_out: int
    actions: tuple[str, ...] = ()
    extent_m: float = 0.0

    @property
    def changed(self) -> bool:
        """Whether hygiene altered the mesh."""
        return bool(self.actions)

    def line(self) -> str:
        """One line for a person: counts before → after and what was done."""
        scale = "" if self.scale == 1.0 else f", scale {self.scale:g}"
        return (
            f"{self.name}: {self.vertices_in} → {self.vertices_out} vertices, {self.triangles_in} → "
            f"{self.triangles_out} triangles, {self.extent_m:.3g} m across{scale}; "
            f"{'; '.join(self.actions) if self.actions else 'clean'}"
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "name": self.name,
            "file": self.file,
            "scale": self.scale,
            "vertices": [self.vertices_in, self.vertices_out],
            "triangles": [self.triangles_in, self.triangles_out],
            "extent_m": self.extent_m,
            "actions": list(self.actions),
        }


@dataclass
class _Mesh:
    """A mesh being cleaned: arrays plus the phrases saying what was done."""

    v: np.ndarray
    t: np.ndarray
    actions: list[str] = field(default_factory=list)


def _open3d() -> Any:
    # heavy (seconds to import): only when a mesh file is read or cleaned
    import open3d as o3d

    return o3d


def _assimp_reason(message: str) -> str:
    """The reason line of coal's assimp error (it wraps it in source locations and a hint)."""
    lines = [ln.strip() for ln in message.strip().splitlines() if ln.strip()]
    for i, ln in enumerate(lines):
        if ln.startswith("message: Could not load resource") and i + 1 < len(lines):
            return lines[i + 1]
    return lines[-1] if lines else "unknown error"


def _obj_has_polygons(path: Path) -> bool:
    """Whether an OBJ file has faces of more than three corners.

    Open3D 0.20 reads only an OBJ's triangles and silently skips its quads and polygons
    (pybullet's mug keeps 48 of its 456 faces), so such files are read through assimp, which
    triangulates them.
    """
    try:
        with path.open("rb") as f:
            return any(line.startswith(b"f ") and len(line.split()) > 4 for line in f)
    except OSError:
        return False


def _read_arrays(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 and (T, 3) int64 as the file gives them, or a one-line InputError."""
    suffix = path.suffix.lower()
    errors: list[str] = []
    v: np.ndarray | None = None
    t: np.ndarray | None = None
    if suffix != ".dae":
        try:
            o3d = _open3d()
            # str: Open3D 0.18 takes only str (its ≥ 0.19 stubs ask for a PathLike)
            name: Any = str(path)
            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                m = o3d.io.read_triangle_mesh(name, enable_post_processing=False, print_progress=False)
            v, t = np.asarray(m.vertices, dtype=float), np.asarray(m.triangles, dtype=np.int64).reshape(-1, 3)
        except Exception as exc:  # Open3D raises RuntimeError on some files
            errors.append(f"open3d: {exc}")
    if v is None or t is None or len(t) == 0 or (suffix == ".obj" and _obj_has_polygons(path)):
        try:
            # assimp reads COLLADA and some files Open3D cannot; heavy, so only then
            import coal

            model = coal.MeshLoader().load(str(path), np.ones(3))
            va = np.asarray(model.vertices(), dtype=float).reshape(-1, 3)
            tris = (model.tri_indices(i) for i in range(model.num_tris))
            ta = np.array([[tr[0], tr[1], tr[2]] for tr in tris], dtype=np.int64).reshape(-1, 3)
            if len(ta) or v is None:
                v, t = va, ta
        except Exception as exc:
            reason = _assimp_reason(str(exc))
            if "no meshes" in reason.lower():  # assimp parsed the file and found no faces in it
                v, t = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
            errors.append(f"assimp: {reason}")
    if v is None or t is None or (len(v) == 0 and len(t) == 0 and not any("no meshes" in e.lower() for e in errors)):
        why = "; ".join(errors) if errors else "no vertices"
        raise InputError(f"mesh file {path} is not a mesh Open3D or assimp can read ({why}); give a triangle mesh")
    if len(t) == 0 and len(v) == 0 and suffix in (".ply", ".pcd", ".xyz"):
        o3d = _open3d()
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            v = np.asarray(o3d.io.read_point_cloud(str(path)).points, dtype=float)
    if len(t) == 0:
        what = "a point cloud" if len(v) else "empty"
        raise InputError(
            f"mesh file {path} has no triangles ({what}: {len(v)} points); give a triangle mesh "
            f"(mesh a scan's points first, e.g. by Poisson surface reconstruction)"
        )
    return v, t


def _merge_duplicate_vertices(m: _Mesh) -> None:
    o3d = _open3d()
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m.v), o3d.utility.Vector3iVector(m.t))
    mesh.remove_duplicated_vertices()
    v = np.asarray(mesh.vertices, dtype=float)
    if len(v) < len(m.v):
        m.actions.append(f"merged {len(m.v) - len(v)} duplicate vertices")
        m.v, m.t = v, np.asarray(mesh.triangles, dtype=np.int64).reshape(-1, 3)


def _drop_bad_triangles(m: _Mesh) -> None:
    """Degenerate (two equal corners) and duplicate (same corners, any order) triangles."""
    t = m.t
    degenerate = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])
    if degenerate.any():
        m.actions.append(f"dropped {int(degenerate.sum())} degenerate triangles")
        t = t[~degenerate]
    _, first = np.unique(np.sort(t, axis=1), axis=0, return_index=True)
    if len(first) < len(t):
        m.actions.append(f"dropped {len(t) - len(first)} duplicate triangles")
        t = t[np.sort(first)]
    m.t = t


def _drop_non_manifold(m: _Mesh) -> None:
    """Triangles on edges shared by more than two triangles (Open3D keeps the larger ones)."""
    o3d = _open3d()
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m.v), o3d.utility.Vector3iVector(m.t))
    if mesh.is_edge_manifold(allow_boundary_edges=True):
        return
    mesh.remove_non_manifold_edges()
    t = np.asarray(mesh.triangles, dtype=np.int64).reshape(-1, 3)
    m.actions.append(f"dropped {len(m.t) - len(t)} triangles on non-manifold edges")
    m.t = t


def _parts(m: _Mesh) -> tuple[np.ndarray, np.ndarray]:
    """(T,) connected-part label of each triangle and (P,) surface area of each part."""
    o3d = _open3d()
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m.v), o3d.utility.Vector3iVector(m.t))
    labels, _, areas = mesh.cluster_connected_triangles()
    return np.asarray(labels, dtype=np.int64), np.asarray(areas, dtype=float)


def _orient(m: _Mesh) -> None:
    """Consistent winding within each part, and outward for every closed part (normals = winding)."""
    o3d = _open3d()
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m.v), o3d.utility.Vector3iVector(m.t))
    if not mesh.orient_triangles():
        m.actions.append("winding left as read (the surface is not orientable)")
    else:
        t = np.asarray(mesh.triangles, dtype=np.int64).reshape(-1, 3)
        turned = int((~np.all(t == m.t, axis=1)).sum()) if t.shape == m.t.shape else len(t)
        if turned:
            m.actions.append(f"made the winding of {turned} triangles consistent")
            m.t = t


def _turn_outward(m: _Mesh, labels: np.ndarray) -> None:
    """Every closed part (each edge shared by two of its triangles) with negative volume is flipped."""
    n_parts = int(labels.max()) + 1
    edges = np.sort(np.concatenate([m.t[:, [0, 1]], m.t[:, [1, 2]], m.t[:, [2, 0]]]), axis=1)
    key = edges[:, 0] * len(m.v) + edges[:, 1]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    open_edge = (counts[inverse] != 2).reshape(3, -1).any(axis=0)  # per triangle
    closed = np.bincount(labels, weights=open_edge, minlength=n_parts) == 0
    tri = m.v[m.t] - m.v.mean(axis=0)  # parts are closed: their volume does not depend on the origin
    signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    volume = np.bincount(labels, weights=signed, minlength=n_parts)
    inward = np.flatnonzero(closed & (volume < 0.0))
    if len(inward):
        sel = np.isin(labels, inward)
        m.t = m.t.copy()
        m.t[sel] = m.t[sel][:, [0, 2, 1]]
        m.actions.append(f"turned {len(inward)} inside-out closed part(s) outward")


def _keep_parts(m: _Mesh, options: LoadOptions, labels: np.ndarray, areas: np.ndarray) -> None:
    if options.components == "all" or len(areas) <= 1:
        return
    if options.components == "largest":
        keep = np.array([int(np.argmax(areas))])
    else:
        keep = np.flatnonzero(areas >= options.min_part_fraction * areas.max())
    if len(keep) < len(areas):
        dropped = len(areas) - len(keep)
        share = 100.0 * (1.0 - areas[keep].sum() / areas.sum())
        m.actions.append(f"dropped {dropped} small loose part(s) ({share:.2g} % of the surface)")
        m.t = m.t[np.isin(labels, keep)]


def _decimate(m: _Mesh, budget: int) -> None:
    if len(m.t) <= budget:
        return
    o3d = _open3d()
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m.v), o3d.utility.Vector3iVector(m.t))
    small = mesh.simplify_quadric_decimation(target_number_of_triangles=budget)
    small.remove_degenerate_triangles()
    small.remove_duplicated_triangles()
    small.remove_unreferenced_vertices()
    m.actions.append(f"decimated {len(m.t)} → {len(small.triangles)} triangles (quadric, budget {budget})")
    m.v, m.t = np.asarray(small.vertices, dtype=float), np.asarray(small.triangles, dtype=np.int64).reshape(-1, 3)


def _drop_unreferenced(m: _Mesh) -> None:
    used = np.unique(m.t)
    if len(used) == len(m.v):
        return
    remap = np.full(len(m.v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    m.actions.append(f"dropped {len(m.v) - len(used)} unreferenced vertices")
    m.v, m.t = m.v[used], remap[m.t]


def clean_mesh(
    v: np.ndarray, t: np.ndarray, options: LoadOptions | None = None
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Scanned-mesh hygiene (see the module docstring); a clean mesh comes back unchanged.

    Args:
        v: (V, 3) float64 vertices.
        t: (T, 3) int64 triangles.
        options: the components policy and the triangle budget.

    Returns:
        (V', 3) vertices, (T', 3) triangles and what was done, one phrase per step that acted.

    Raises:
        InputError: nothing is left (every triangle was degenerate).
    """
    options = options or LoadOptions()
    m = _Mesh(np.asarray(v, dtype=float), np.asarray(t, dtype=np.int64))
    _merge_duplicate_vertices(m)
    _drop_bad_triangles(m)
    if len(m.t) == 0:
        raise InputError("every triangle is degenerate")
    _decimate(m, options.triangle_budget)
    _drop_non_manifold(m)
    _orient(m)
    labels, areas = _parts(m)  # the winding does not change which triangles touch
    _turn_outward(m, labels)
    _keep_parts(m, options, labels, areas)
    _drop_unreferenced(m)
    return m.v, m.t, tuple(m.actions)


def load_mesh_file(
    path: Path, name: str, scale: float, options: LoadOptions | None = None, clean: bool = True
) -> tuple[np.ndarray, np.ndarray, MeshReport]:
    """Reads, checks and cleans one mesh file; vertices in metres (file units × ``scale``).

    ``clean=False`` skips the hygiene (for files known to be clean: the shipped database).

    Raises:
        InputError: one line naming the file (unreadable, no triangles, NaN, bad indices).
    """
    v, t = _read_arrays(path)
    if not np.all(np.isfinite(v)):
        raise InputError(f"mesh file {path} has NaN or infinite vertex coordinates")
    if t.min() < 0 or t.max() >= len(v):
        raise InputError(f"mesh file {path} has triangles referencing missing vertices")
    try:
        v2, t2, actions = clean_mesh(v * scale if scale != 1.0 else v, t, options) if clean else (v * scale, t, ())
    except InputError as exc:
        raise InputError(f"mesh file {path}: {exc}; give a triangle mesh") from None
    extent = float((v2.max(axis=0) - v2.min(axis=0)).max())
    return v2, t2, MeshReport(name, str(path), scale, len(v), len(t), len(v2), len(t2), actions, extent)


def read_manifest(folder: Path) -> dict[str, tuple[Path | None, float | None]]:
    """objects.toml of ``folder``: {model: (file or None, scale or None)} ({} without one).

    Raises:
        InputError: malformed TOML, an unknown key, a bad scale or a file that is not there.
    """
    path = folder / MANIFEST
    if not path.is_file():
        return {}
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    unknown = sorted(set(data) - {"models"})
    if unknown:
        raise InputError(f"{path}: unknown key(s) {unknown}; the file holds [models.NAME] tables")
    models = data.get("models", {})
    if not isinstance(models, dict):
        raise InputError(f"{path}: 'models' must be a table of [models.NAME] tables")
    out: dict[str, tuple[Path | None, float | None]] = {}
    for name, entry in models.items():
        if not isinstance(entry, dict):
            raise InputError(f"{path}: [models.{name}] must be a table with keys {', '.join(MANIFEST_KEYS)}")
        bad = sorted(set(entry) - set(MANIFEST_KEYS))
        if bad:
            raise InputError(f"{path}: [models.{name}] has unknown key(s) {bad}; known: {', '.join(MANIFEST_KEYS)}")
        file: Path | None = None
        if "file" in entry:
            file = folder / str(entry["file"])
            if not file.is_file():
                raise InputError(f"{path}: [models.{name}] names file '{entry['file']}', which is not in {folder}")
        scale: float | None = None
        if "scale" in entry:
            s = entry["scale"]
            if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) or s <= 0:
                raise InputError(f"{path}: [models.{name}] scale must be a positive number, got {s!r}")
            scale = float(s)
        out[str(name)] = (file, scale)
    return out


def _model_files(folder: Path, manifest: dict[str, tuple[Path | None, float | None]]) -> dict[str, Path]:
    """{model: file}: every mesh file by stem, with objects.toml's choices; clashing stems refused."""
    chosen = {name: f for name, (f, _) in manifest.items() if f is not None}
    claimed = {f.resolve() for f in chosen.values()}
    by_stem: dict[str, list[Path]] = {}
    for f in sorted(folder.iterdir()):
        if f.is_file() and f.suffix.lower() in MESH_SUFFIXES and f.resolve() not in claimed:
            by_stem.setdefault(f.stem, []).append(f)
    files: dict[str, Path] = {}
    for stem, paths in by_stem.items():
        if stem in chosen:
            continue  # objects.toml picked this model's file; the other files of that stem are ignored
        if len(paths) > 1:
            names = ", ".join(p.name for p in paths)
            raise InputError(
                f"two files give the model '{stem}' in {folder} ({names}); rename one, or pick one "
                f'in {folder / MANIFEST}: [models.{stem}] file = "{paths[0].name}"'
            )
        files[stem] = paths[0]
    files.update(chosen)
    missing = sorted(set(manifest) - set(files))
    if missing:
        raise InputError(f"{folder / MANIFEST} names model(s) {missing} that have no mesh file in {folder}")
    return files


def _fix_factor(extent: float, target: float) -> float:
    """The power-of-ten factor (units) that brings ``extent`` into range, nearest ``target``."""
    options = [k for k in (1e-3, 1e-2, 1e-1, 1.0, 10.0, 1e2, 1e3) if MIN_EXTENT_M <= extent * k <= MAX_EXTENT_M]
    if not options:
        return MAX_EXTENT_M / extent
    return min(options, key=lambda k: abs(math.log(extent * k / target)))


def _unit_name(scale: float) -> str | None:
    return next((u for u, s in UNITS.items() if math.isclose(s, scale, rel_tol=1e-9)), None)


def _check_sizes(folder: Path, reports: dict[str, MeshReport], units: str, scaled: set[str]) -> list[str]:
    """One line per model of the wrong size or in other units than the rest of the folder.

    A model ``scaled`` (given a scale in objects.toml) is taken at its word on units.
    """
    if not reports:
        return []
    ext = {n: r.extent_m for n, r in reports.items()}
    median = float(np.median(list(ext.values())))
    bad = {n for n, e in ext.items() if not MIN_EXTENT_M <= e <= MAX_EXTENT_M}
    if len(bad) == len(ext) and len(ext) > 1:
        k = _fix_factor(median, 0.2)
        unit = _unit_name(UNITS[units] * k)
        if unit and all(MIN_EXTENT_M <= e * k <= MAX_EXTENT_M for e in ext.values()):
            lo, hi = min(ext.values()), max(ext.values())
            return [
                f"every mesh in {folder} is out of the {MIN_EXTENT_M}–{MAX_EXTENT_M} m a model may measure "
                f"({lo:.4g}–{hi:.4g} m with the files read in {units}): the files are probably in {unit}; "
                f"load the folder with units '{unit}'"
            ]
    lines = []
    for n, r in reports.items():
        e = ext[n]
        others = [x for m, x in ext.items() if m != n]
        ref = float(np.median(others)) if len(others) >= 2 else 0.2
        ratio = e / ref
        outlier = len(others) >= 2 and n not in scaled and not 1.0 / MIXED_UNITS_RATIO < ratio < MIXED_UNITS_RATIO
        if not outlier and n not in bad:
            continue
        k = _fix_factor(e, ref)
        fix = (
            f"give it its scale in {folder / MANIFEST}: [models.{n}] scale = {r.scale * k:g}"
            if k != 1.0
            else f"check its scale in {folder / MANIFEST}"
        )
        unit = _unit_name(r.scale * k)
        why = f", so its file is probably in {unit}" if unit else ""
        if outlier:
            lines.append(
                f"mesh file {r.file} (model '{n}') is {e:.4g} m across (file coordinates × {r.scale:g} = metres), "
                f"{ratio:.3g}× the median of the other {len(others)} models ({ref:.3g} m){why}: "
                f"the folder mixes units; {fix}"
                + (f" (or scale = {r.scale:g} if that is its real size)" if n not in bad else "")
            )
        else:
            lines.append(
                f"mesh file {r.file} (model '{n}') is {e:.4g} m across (file coordinates × {r.scale:g} = metres); "
                f"a model must be {MIN_EXTENT_M}–{MAX_EXTENT_M} m across{why}: load the folder with other units "
                f"or {fix}"
            )
    return lines


def load_directory(
    folder: str | Path, options: LoadOptions | None = None
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, MeshReport]]:
    """Every mesh of a folder, in metres and cleaned: ({name: (V, T)}, {name: report}).

    Every file is read before any error is raised, so one InputError says everything wrong
    with the folder, one line per problem.

    Raises:
        InputError: a missing folder, no mesh files, a bad objects.toml, clashing model names,
            unreadable or triangle-less files, sizes out of range or mixed units.
    """
    options = options or LoadOptions()
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"object directory {folder} does not exist")
    manifest = read_manifest(folder)
    files = _model_files(folder, manifest)
    if not files:
        raise InputError(f"no mesh files ({', '.join(MESH_SUFFIXES)}) in {folder}")
    meshes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    reports: dict[str, MeshReport] = {}
    problems: list[str] = []
    for name, path in files.items():
        scale = manifest.get(name, (None, None))[1] or UNITS[options.units]
        try:
            v, t, report = load_mesh_file(path, name, scale, options)
        except InputError as exc:
            problems.append(str(exc))
            continue
        meshes[name], reports[name] = (v, t), report
    scaled = {n for n, (_, scale) in manifest.items() if scale is not None}
    problems += _check_sizes(folder, reports, options.units, scaled)
    if problems:
        raise InputError("\n".join(problems))
    return meshes, reports


def summary_lines(reports: Iterable[MeshReport], changed_only: bool = False) -> list[str]:
    """One line per model (``changed_only``: only those hygiene altered)."""
    return [r.line() for r in reports if r.changed or not changed_only]

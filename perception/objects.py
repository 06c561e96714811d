"""The object database D and the objects of interest I ⊂ D.

Interface used by the other layers::

    db = ObjectDatabase.default(interest=("handlebottle",))   # shipped models, nothing downloaded
    db = ObjectDatabase.from_directory("my_meshes/", interest=("drill",))
    db.names      # D, the objects of interest first, so Z indices follow the paper (l ≤ |I|)
    db.interest   # I
    V, T = db.mesh("mug")   # (V, 3) float64 vertices (model frame, metres), (T, 3) int64 triangles

Model frame: the origin is the model's surface centroid (area-weighted), axes as the file
gives them (z up). An unknown name raises :class:`~nvp.errors.InputError` listing the known
ones; an unreadable file, a mesh without triangles or an absurd size raises an InputError
naming the file.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import InputError

DATA_DIR = Path(__file__).resolve().parent / "data"
MESH_SUFFIXES = (".ply", ".obj", ".stl", ".dae")
# A model whose largest extent is outside this range (metres) is refused: it is most likely
# in millimetres (too big) or not a table-top object.
MIN_EXTENT_M = 0.01
MAX_EXTENT_M = 1.0


def surface_centroid(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted centroid (3,) of a triangle surface (independent of the tessellation)."""
    tri = vertices[triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() <= 0.0:
        return vertices.mean(axis=0)
    return (tri.mean(axis=1) * area[:, None]).sum(axis=0) / area.sum()


def _read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Reads a mesh file into (V, 3) float64, (T, 3) int64, raising InputError naming the file."""
    suffix = path.suffix.lower()
    v: np.ndarray | None = None
    t: np.ndarray | None = None
    errors = []
    if suffix in (".ply", ".obj", ".stl"):
        try:
            import open3d as o3d  # heavy (seconds to import): only when a mesh file is read

            # str: Open3D 0.18 takes only str (its ≥ 0.19 stubs ask for a PathLike)
            name: Any = str(path)
            m = o3d.io.read_triangle_mesh(name, enable_post_processing=False, print_progress=False)
            v, t = np.asarray(m.vertices, dtype=float), np.asarray(m.triangles, dtype=np.int64)
        except Exception as exc:  # Open3D raises RuntimeError on some files
            errors.append(f"open3d: {exc}")
    if (v is None or t is None or len(t) == 0) and suffix in (".dae", ".obj", ".stl", ".ply"):
        try:  # assimp (shipped with coal, the collision library pinocchio uses) reads COLLADA
            import coal  # heavy, and only for the files Open3D cannot read (COLLADA)

            model = coal.MeshLoader().load(str(path), np.ones(3))
            v = np.asarray(model.vertices(), dtype=float).reshape(-1, 3)
            tris = (model.tri_indices(i) for i in range(model.num_tris))
            t = np.array([[tr[0], tr[1], tr[2]] for tr in tris], dtype=np.int64).reshape(-1, 3)
        except Exception as exc:
            errors.append(f"assimp: {exc}")
    if v is None or t is None:
        raise InputError(f"cannot read mesh file {path}: {'; '.join(errors) or 'unsupported format'}")
    if len(t) == 0:
        raise InputError(f"mesh file {path} has no triangles (a point cloud or an empty file?); give a triangle mesh")
    if not np.all(np.isfinite(v)):
        raise InputError(f"mesh file {path} has NaN or infinite vertex coordinates")
    if t.min() < 0 or t.max() >= len(v):
        raise InputError(f"mesh file {path} has triangles referencing missing vertices")
    extent = float((v.max(axis=0) - v.min(axis=0)).max())
    if not MIN_EXTENT_M <= extent <= MAX_EXTENT_M:
        raise InputError(
            f"mesh file {path} is {extent:.4g} units across; models must be in metres "
            f"and between {MIN_EXTENT_M} and {MAX_EXTENT_M} m (rescale the file)"
        )
    return v, t


@dataclass(frozen=True)
class ObjectDatabase:
    """The database D of object models with the objects of interest I listed first.

    Attributes:
        names: D, model names; ``names[:len(interest)] == interest``.
        interest: I, the objects of interest.
        source: Where the models came from (a directory), for messages.
    """

    names: tuple[str, ...]
    interest: tuple[str, ...]
    _meshes: dict[str, tuple[np.ndarray, np.ndarray]] = field(repr=False, compare=False)
    source: str = "default"

    def __post_init__(self) -> None:
        if tuple(self.names[: len(self.interest)]) != tuple(self.interest):
            raise InputError("ObjectDatabase: the objects of interest must come first in names")

    @staticmethod
    def from_meshes(
        meshes: dict[str, tuple[np.ndarray, np.ndarray]], interest: Sequence[str], source: str = "memory"
    ) -> ObjectDatabase:
        """Builds a database from {name: (V, T)}; vertices are re-centred on the surface centroid.

        Raises:
            InputError: An object of interest is not among the models, or no models are given.
        """
        if not meshes:
            raise InputError(f"no object models found in {source}")
        interest = tuple(dict.fromkeys(str(n) for n in interest))
        unknown = [n for n in interest if n not in meshes]
        if unknown:
            raise InputError(f"unknown object(s) of interest {unknown}; known models: {sorted(meshes)}")
        if len(interest) == len(meshes):
            raise InputError(
                "every model is an object of interest; the database needs at least one "
                "other model (clutter) for the null hypothesis"
            )
        ordered = {}
        for name in list(interest) + [n for n in meshes if n not in interest]:
            v, t = meshes[name]
            v = np.asarray(v, dtype=float)
            t = np.asarray(t, dtype=np.int64)
            v = v - surface_centroid(v, t)
            v.setflags(write=False)
            t.setflags(write=False)
            ordered[name] = (v, t)
        return ObjectDatabase(tuple(ordered), interest, ordered, source)

    @staticmethod
    def from_directory(path: str | Path, interest: Sequence[str] | str) -> ObjectDatabase:
        """Loads every .ply/.obj/.stl/.dae mesh of a directory (name = file stem, units metres).

        Args:
            path: The directory.
            interest: Names of the objects of interest (a sequence or "a,b").

        Raises:
            InputError: A missing directory, an unreadable or absurd mesh (naming the file),
                duplicate names or an unknown object of interest.
        """
        path = Path(path)
        if not path.is_dir():
            raise InputError(f"object directory {path} does not exist")
        if isinstance(interest, str):
            interest = [s.strip() for s in interest.split(",") if s.strip()]
        meshes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for f in sorted(path.iterdir()):
            if f.suffix.lower() not in MESH_SUFFIXES or not f.is_file():
                continue
            if f.stem in meshes:
                raise InputError(f"two mesh files are named '{f.stem}' in {path}; names must be unique")
            meshes[f.stem] = _read_mesh(f)
        if not meshes:
            raise InputError(f"no mesh files ({', '.join(MESH_SUFFIXES)}) in {path}")
        return ObjectDatabase.from_meshes(meshes, interest, str(path))

    @staticmethod
    def default(interest: Sequence[str] | str = ("handlebottle",)) -> ObjectDatabase:
        """The shipped household database (12 procedural models, see ``perception.shapes``)."""
        manifest = json.loads((DATA_DIR / "database.json").read_text())
        if isinstance(interest, str):
            interest = [s.strip() for s in interest.split(",") if s.strip()]
        unknown = [n for n in interest if n not in manifest["models"]]
        if unknown:
            raise InputError(f"unknown object(s) of interest {unknown}; known models: {manifest['models']}")
        meshes = {n: _read_mesh(DATA_DIR / f"{n}.ply") for n in manifest["models"]}
        return ObjectDatabase.from_meshes(meshes, interest, "default")

    # ------------------------------------------------------------------ queries
    def index(self, name: str) -> int:
        """0-based model index l − 1 of ``name`` in D (objects of interest first)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"unknown object '{name}'; known objects: {list(self.names)}") from None

    def mesh(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(V, 3) float64 vertices in the model frame and (T, 3) int64 triangles of ``name``."""
        if name not in self._meshes:
            raise InputError(f"unknown object '{name}'; known objects: {list(self.names)}")
        return self._meshes[name]

    def extent(self, name: str) -> np.ndarray:
        """(3,) axis-aligned extent of the model, metres."""
        v = self.mesh(name)[0]
        return v.max(axis=0) - v.min(axis=0)

    @property
    def clutter(self) -> tuple[str, ...]:
        """D ∖ I, the models that are not of interest."""
        return self.names[len(self.interest) :]

    def subset(self, names: Iterable[str], interest: Sequence[str] | None = None) -> ObjectDatabase:
        """A smaller database (e.g. for tests) with the given models."""
        names = list(names)
        interest = tuple(n for n in (self.interest if interest is None else interest) if n in names)
        return ObjectDatabase.from_meshes({n: self.mesh(n) for n in names}, interest, self.source)

    def content_hash(self) -> str:
        """A hash of the names, the interest set and the geometry (cache keys)."""
        h = hashlib.sha256()
        h.update(json.dumps([self.names, self.interest]).encode())
        for n in self.names:
            v, t = self._meshes[n]
            h.update(np.ascontiguousarray(v, dtype=np.float64).round(9).tobytes())
            h.update(np.ascontiguousarray(t, dtype=np.int64).tobytes())
        return h.hexdigest()[:16]

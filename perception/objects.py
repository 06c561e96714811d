"""The object database D and the objects of interest I ⊂ D.

Interface used by the other layers::

    db = ObjectDatabase.default(interest=("handlebottle",))   # shipped models, nothing downloaded
    db = ObjectDatabase.from_directory("my_meshes/", interest=("drill",))
    db.names      # D, the objects of interest first, so Z indices follow the paper (l ≤ |I|)
    db.interest   # I
    V, T = db.mesh("mug")   # (V, 3) float64 vertices (model frame, metres), (T, 3) int64 triangles

Model frame: the origin is the model's surface centroid (area-weighted), axes as the file
gives them (z up). An unknown name raises :class:`~nvp.errors.InputError` listing the known
ones; an unreadable file, a mesh without triangles, a size outside 0.01–3 m or a folder that
mixes units raises an InputError naming the file (see :mod:`perception.mesh_loading`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nvp.errors import InputError
from perception.mesh_loading import LoadOptions, MeshReport, load_directory, load_mesh_file

DATA_DIR = Path(__file__).resolve().parent / "data"


def surface_centroid(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted centroid (3,) of a triangle surface (independent of the tessellation)."""
    tri = vertices[triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() <= 0.0:
        return vertices.mean(axis=0)
    return (tri.mean(axis=1) * area[:, None]).sum(axis=0) / area.sum()


@dataclass(frozen=True)
class ObjectDatabase:
    """The database D of object models with the objects of interest I listed first.

    Attributes:
        names: D, model names; ``names[:len(interest)] == interest``.
        interest: I, the objects of interest.
        source: Where the models came from (a directory), for messages.
        reports: What loading did to each model's mesh ({name: report}; empty for meshes
            given in memory).
    """

    names: tuple[str, ...]
    interest: tuple[str, ...]
    _meshes: dict[str, tuple[np.ndarray, np.ndarray]] = field(repr=False, compare=False)
    source: str = "default"
    reports: dict[str, MeshReport] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if tuple(self.names[: len(self.interest)]) != tuple(self.interest):
            raise InputError("ObjectDatabase: the objects of interest must come first in names")

    @staticmethod
    def from_meshes(
        meshes: dict[str, tuple[np.ndarray, np.ndarray]],
        interest: Sequence[str],
        source: str = "memory",
        reports: dict[str, MeshReport] | None = None,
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
        kept = {n: (reports or {})[n] for n in ordered if n in (reports or {})}
        return ObjectDatabase(tuple(ordered), interest, ordered, source, kept)

    @staticmethod
    def from_directory(
        path: str | Path,
        interest: Sequence[str] | str,
        units: str = "m",
        components: str = "main",
        triangle_budget: int = 50_000,
    ) -> ObjectDatabase:
        """Loads every mesh of a directory (name = file stem, or as objects.toml says), cleaned.

        See :mod:`perception.mesh_loading` for the formats, the hygiene and objects.toml;
        :attr:`reports` says what was done to each mesh.

        Args:
            path: The directory.
            interest: Names of the objects of interest (a sequence or "a,b").
            units: The files' unit, "m", "cm" or "mm" (objects.toml's per-model scale overrides).
            components: Connected parts kept: "main" (drop loose debris, parts under 0.5 % of
                the largest part's area), "largest" or "all".
            triangle_budget: Meshes with more triangles are decimated to this many.

        Raises:
            InputError: A missing directory, unreadable or triangle-less meshes, sizes outside
                0.01–3 m or mixed units (one line each, naming the file), clashing names, a bad
                objects.toml or an unknown object of interest.
        """
        if isinstance(interest, str):
            interest = [s.strip() for s in interest.split(",") if s.strip()]
        options = LoadOptions(units=units, components=components, triangle_budget=triangle_budget)
        meshes, reports = load_directory(path, options)
        return ObjectDatabase.from_meshes(meshes, interest, str(path), reports)

    @staticmethod
    def default(interest: Sequence[str] | str = ("handlebottle",)) -> ObjectDatabase:
        """The shipped household database (12 procedural models, see ``perception.shapes``).

        Its meshes are clean (tests/test_mesh_loading.py runs the hygiene on each and asserts
        it finds nothing), so they are read without it (4 ms instead of 60 ms) and their
        arrays, and every cache key made of them, are those of the files.
        """
        manifest = json.loads((DATA_DIR / "database.json").read_text())
        if isinstance(interest, str):
            interest = [s.strip() for s in interest.split(",") if s.strip()]
        unknown = [n for n in interest if n not in manifest["models"]]
        if unknown:
            raise InputError(f"unknown object(s) of interest {unknown}; known models: {manifest['models']}")
        meshes, reports = {}, {}
        for n in manifest["models"]:
            v, t, reports[n] = load_mesh_file(DATA_DIR / f"{n}.ply", n, 1.0, LoadOptions(), clean=False)
            meshes[n] = (v, t)
        return ObjectDatabase.from_meshes(meshes, interest, "default", reports)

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
        return ObjectDatabase.from_meshes({n: self.mesh(n) for n in names}, interest, self.source, self.reports)

    def content_hash(self) -> str:
        """A hash of the names, the interest set and the geometry (cache keys)."""
        h = hashlib.sha256()
        h.update(json.dumps([self.names, self.interest]).encode())
        for n in self.names:
            v, t = self._meshes[n]
            h.update(np.ascontiguousarray(v, dtype=np.float64).round(9).tobytes())
            h.update(np.ascontiguousarray(t, dtype=np.int64).tobytes())
        return h.hexdigest()[:16]

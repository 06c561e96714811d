"""Atomic, code-free artefact I/O (JSON and npz only, never pickle) and configuration hashing."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from nvp.errors import CacheError


def _to_jsonable(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): _to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def to_jsonable(obj: Any) -> Any:
    """Converts dataclasses, numpy arrays and scalars, paths and tuples into JSON-ready values."""
    return _to_jsonable(obj)


def config_hash(*configs: Any, length: int = 12) -> str:
    """A stable short hash of one or more configurations (dataclasses, dicts, scalars).

    Cached artefacts are keyed by it, so a changed configuration never reuses a stale cache.
    """
    text = json.dumps([_to_jsonable(c) for c in configs], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def _atomic_write(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` through a temporary file and a rename (never a half file)."""
    _atomic_write(Path(path), lambda f: f.write(data))


def atomic_write_text(path: str | Path, text: str) -> None:
    """Writes text atomically (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any, indent: int | None = 2) -> None:
    """Writes ``obj`` (dataclasses and numpy values allowed) as JSON, atomically."""
    atomic_write_text(path, json.dumps(_to_jsonable(obj), indent=indent, sort_keys=False) + "\n")


def save_npz_atomic(path: str | Path, **arrays: npt.ArrayLike) -> None:
    """Saves arrays to a compressed ``.npz`` atomically. Object arrays are refused (no pickle)."""
    for key, value in arrays.items():
        if np.asarray(value).dtype == object:
            raise TypeError(f"array '{key}' has dtype object, which would need pickle; convert it first")
        if key == "allow_pickle":  # newer numpy takes it as savez's own flag and saves nothing
            raise TypeError("an array cannot be named 'allow_pickle' (numpy reads it as an option); rename it")
    # numpy's stub lets **kwds fill savez_compressed(allow_pickle: bool); the check above rules that out
    _atomic_write(Path(path), lambda f: np.savez_compressed(f, **arrays))  # type: ignore[arg-type]


def load_npz(path: str | Path) -> dict[str, npt.NDArray[Any]]:
    """Loads every array of an ``.npz`` file without pickle.

    Raises:
        CacheError: The file is missing, truncated or not an npz archive.
    """
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:  # OSError, ValueError, EOFError, zipfile.BadZipFile, ...
        raise CacheError(f"cannot read {path}: {exc}") from exc


def append_jsonl(path: str | Path, record: Any) -> None:
    """Appends one JSON record as a line and flushes it to disk (results survive an interrupt)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps(_to_jsonable(record), separators=(",", ":")) + "\n"
    with open(path, "a", encoding="utf-8") as f:
        f.write(line)
        f.flush()
        os.fsync(f.fileno())


def read_jsonl(path: str | Path) -> list[Any]:
    """Reads a JSONL file; a truncated last line (from an interrupted write) is ignored."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return records

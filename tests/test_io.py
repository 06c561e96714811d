"""nvp.io: atomic writes that leave the old file whole, round trips, corrupt files, config hashes."""

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from nvp.errors import CacheError
from nvp.io import (
    append_jsonl,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    config_hash,
    load_npz,
    read_jsonl,
    save_npz_atomic,
    to_jsonable,
)


@dataclass(frozen=True)
class Cfg:
    n: int = 3
    rate: float = 0.5
    names: tuple[str, ...] = ("a", "b")


def leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.endswith(".tmp"))


def test_atomic_writes_create_parents_and_replace(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "dir" / "f.txt"
    atomic_write_text(path, "first ü")
    assert path.read_text(encoding="utf-8") == "first ü"
    atomic_write_bytes(path, b"second")
    assert path.read_bytes() == b"second"
    assert leftovers(path.parent) == []


@pytest.mark.parametrize("failure", [OSError("disk full"), KeyboardInterrupt()])
def test_a_failure_midway_keeps_the_old_file_and_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failure: BaseException
) -> None:
    path = tmp_path / "policy.npz"
    save_npz_atomic(path, a=np.arange(3))
    before = path.read_bytes()
    real = np.savez_compressed

    def half_then_fail(f, **arrays):  # writes part of an archive, then the process is interrupted
        real(f, **arrays)
        f.truncate(10)
        raise failure

    monkeypatch.setattr(np, "savez_compressed", half_then_fail)
    with pytest.raises(type(failure)):
        save_npz_atomic(path, a=np.arange(1000))
    assert path.read_bytes() == before
    np.testing.assert_array_equal(load_npz(path)["a"], np.arange(3))
    assert leftovers(tmp_path) == []


def test_a_failed_rename_keeps_the_old_text(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "r.json"
    atomic_write_json(path, {"v": 1})

    def broken_replace(src, dst):
        raise OSError("rename failed")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="rename failed"):
        atomic_write_json(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 1}
    assert leftovers(tmp_path) == []


def test_json_round_trip_of_dataclasses_numpy_and_paths(tmp_path: Path) -> None:
    obj = {
        "cfg": Cfg(),
        "arr": np.array([[1, 2], [3, 4]]),
        "i": np.int64(7),
        "f": np.float32(0.25),
        "b": np.bool_(True),
        "p": Path("/x/y"),
        1: (1, 2),
    }
    expected = {
        "cfg": {"n": 3, "rate": 0.5, "names": ["a", "b"]},
        "arr": [[1, 2], [3, 4]],
        "i": 7,
        "f": 0.25,
        "b": True,
        "p": "/x/y",
        "1": [1, 2],
    }
    assert to_jsonable(obj) == expected
    path = tmp_path / "o.json"
    atomic_write_json(path, obj)
    assert json.loads(path.read_text()) == expected
    assert type(json.loads(path.read_text())["i"]) is int


def test_npz_round_trip_and_no_pickle(tmp_path: Path) -> None:
    path = tmp_path / "a.npz"
    arrays = {"v": np.linspace(0, 1, 7), "k": np.array([3, 1], dtype=np.int64), "m": np.eye(2, dtype=bool)}
    save_npz_atomic(path, **arrays)
    back = load_npz(path)
    assert set(back) == set(arrays)
    for k, v in arrays.items():
        np.testing.assert_array_equal(back[k], v)
        assert back[k].dtype == v.dtype
    with pytest.raises(TypeError, match="'o' has dtype object"):
        save_npz_atomic(tmp_path / "b.npz", o=np.array([{"x": 1}], dtype=object))
    assert not (tmp_path / "b.npz").exists()


def test_npz_with_a_pickled_array_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pickled.npz"
    np.savez(path, o=np.array([{"x": 1}], dtype=object))
    with pytest.raises(CacheError, match="cannot read"):
        load_npz(path)


@pytest.mark.parametrize("content", [None, b"", b"garbage", b"PK\x03\x04 truncated zip"])
def test_missing_or_corrupt_npz_is_a_cache_error(tmp_path: Path, content: bytes | None) -> None:
    path = tmp_path / "c.npz"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(CacheError, match=str(path.name)):
        load_npz(path)


def test_truncated_npz_is_a_cache_error(tmp_path: Path) -> None:
    path = tmp_path / "t.npz"
    save_npz_atomic(path, v=np.arange(10_000))
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(CacheError):
        load_npz(path)


def test_jsonl_appends_and_ignores_a_truncated_last_line(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "r.jsonl"
    assert read_jsonl(path) == []
    append_jsonl(path, {"k": 1, "a": np.array([1.5])})
    append_jsonl(path, Cfg(n=4))
    assert read_jsonl(path) == [{"k": 1, "a": [1.5]}, {"n": 4, "rate": 0.5, "names": ["a", "b"]}]
    assert path.read_text().count("\n") == 2
    with open(path, "a", encoding="utf-8") as f:
        f.write('{"k": 3, "unfinis')  # an interrupted write
    assert [r.get("k") for r in read_jsonl(path)] == [1, None]
    with open(path, "a", encoding="utf-8") as f:
        f.write("\n\n")  # blank lines are skipped
    assert len(read_jsonl(path)) == 2


def test_config_hash_is_stable_and_sensitive() -> None:
    h = config_hash(Cfg(), {"x": 1})
    assert h == config_hash(Cfg(), {"x": 1}) and len(h) == 12 and set(h) <= set("0123456789abcdef")
    # the key of a cached artefact does not depend on the process (no salted hash())
    assert config_hash({"x": 1}) == hashlib.sha256(b'[{"x":1}]').hexdigest()[:12]
    assert config_hash({"a": 1, "b": 2}) == config_hash({"b": 2, "a": 1})  # key order does not matter
    assert config_hash(Cfg(n=4), {"x": 1}) != h
    assert config_hash(Cfg(), {"x": 2}) != h
    assert config_hash({"x": 1}, Cfg()) != h  # argument order does
    assert config_hash(np.array([1.0, 2.0])) == config_hash([1.0, 2.0])
    assert len(config_hash(Cfg(), length=20)) == 20

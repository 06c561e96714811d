"""nvp.paths: where caches and run outputs go."""

from pathlib import Path

import pytest

from nvp.paths import PACKAGE_ROOT, cache_dir, runs_dir


def test_package_root_holds_the_packages() -> None:
    assert (PACKAGE_ROOT / "nvp" / "paths.py").is_file() and (PACKAGE_ROOT / "planning").is_dir()


def test_cache_dir_order_of_precedence(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path / "explicit"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "explicit" and cache_dir().is_dir()
    sub = cache_dir("policies", "v1")
    assert sub == tmp_path / "explicit" / "policies" / "v1" and sub.is_dir()  # created
    monkeypatch.delenv("NVP_CACHE_DIR")
    assert cache_dir("a") == tmp_path / "xdg" / "nvp" / "a"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == tmp_path / "home" / ".cache" / "nvp" and cache_dir().is_dir()
    monkeypatch.setenv("NVP_CACHE_DIR", "")  # empty counts as unset
    assert cache_dir() == tmp_path / "home" / ".cache" / "nvp"


def test_runs_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NVP_RUNS_DIR", str(tmp_path / "r"))
    assert runs_dir() == tmp_path / "r"
    monkeypatch.delenv("NVP_RUNS_DIR")
    assert runs_dir() == Path("runs")

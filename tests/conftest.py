"""Shared test set-up: every test session gets its own cache and runs directories, so tests
never read or write the user's caches (``~/.cache/nvp``) or ``./runs``."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _isolated_dirs(tmp_path_factory):
    old = {k: os.environ.get(k) for k in ("NVP_CACHE_DIR", "NVP_RUNS_DIR")}
    os.environ["NVP_CACHE_DIR"] = str(tmp_path_factory.mktemp("nvp-cache"))
    os.environ["NVP_RUNS_DIR"] = str(tmp_path_factory.mktemp("nvp-runs"))
    yield
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="session")
def small_objects(tmp_path_factory):
    """A factory: a directory holding copies of a few shipped meshes (``--objects DIR``)."""
    import shutil

    from nvp.paths import PACKAGE_ROOT

    made = {}

    def make(*names: str):
        if names not in made:
            d = tmp_path_factory.mktemp("objects")
            for m in names:
                shutil.copy(PACKAGE_ROOT / "perception" / "data" / f"{m}.ply", d / f"{m}.ply")
            made[names] = d
        return made[names]

    return make

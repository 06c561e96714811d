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

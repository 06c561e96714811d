"""Shared test set-up: every test session gets its own cache and runs directories, so tests
never read or write the user's caches (``~/.cache/nvp``) or ``./runs``.

Fixtures for the perception tests: ``tiny_trained``, the tiny perception training
(``PerceptionConfig.tiny()`` on three models, in this process), trained once per session in
its own temporary cache directory ``tiny_cache``.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from nvp.paths import PACKAGE_ROOT
from perception.objects import ObjectDatabase
from perception.observation_model import ObservationModel
from perception.pipeline import PerceptionConfig, TrainingInfo, load_or_train
from perception.vptree import VPTree

TINY_MODELS = ("handlebottle", "mug", "cerealbox")
TinyTrained = tuple[ObjectDatabase, PerceptionConfig, VPTree, ObservationModel, TrainingInfo]


@pytest.fixture(autouse=True, scope="session")
def _isolated_dirs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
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
def small_objects(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """A factory: a directory holding copies of a few shipped meshes (``--objects DIR``)."""
    made: dict[tuple[str, ...], Path] = {}

    def make(*names: str) -> Path:
        if names not in made:
            d = tmp_path_factory.mktemp("objects")
            for m in names:
                shutil.copy(PACKAGE_ROOT / "perception" / "data" / f"{m}.ply", d / f"{m}.ply")
            made[names] = d
        return made[names]

    return make


@pytest.fixture(scope="session")
def tiny_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The cache directory of the tiny perception training (NVP_CACHE_DIR for the session)."""
    path = tmp_path_factory.mktemp("nvp-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NVP_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="session")
def tiny_trained(tiny_cache: Path) -> TinyTrained:
    """(db, config, VP-Tree, observation model, training info) of the tiny training."""
    db = ObjectDatabase.default(("handlebottle",)).subset(TINY_MODELS)
    cfg = PerceptionConfig.tiny()
    tree, model, info = load_or_train(db, cfg, progress=False, workers=1, with_info=True)
    return db, cfg, tree, model, info


@pytest.fixture
def procs() -> Iterator[list]:
    """Processes a ROS test starts (``helpers_ros.start``), stopped in reverse order at its end."""
    from helpers_ros import stop  # the ROS tests' helpers: only where a test starts ROS processes

    started: list = []
    yield started
    for p in reversed(started):
        stop(p)

"""Shared tiny perception training for the perception tests (not a test module).

The artefacts are trained once per test session in a temporary NVP_CACHE_DIR (never the
user's cache) with ``PerceptionConfig.tiny()`` on three models, in this process.
"""

from __future__ import annotations

import numpy as np
import pytest

TINY_MODELS = ("handlebottle", "mug", "cerealbox")


@pytest.fixture(scope="session")
def tiny_cache(tmp_path_factory):
    path = tmp_path_factory.mktemp("nvp-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NVP_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="session")
def tiny_trained(tiny_cache):
    from perception.objects import ObjectDatabase
    from perception.pipeline import PerceptionConfig, load_or_train

    db = ObjectDatabase.default(("handlebottle",)).subset(TINY_MODELS)
    cfg = PerceptionConfig.tiny()
    tree, model, info = load_or_train(db, cfg, progress=False, workers=1, with_info=True)
    return db, cfg, tree, model, info


def yaw(a: float) -> np.ndarray:
    from nvp.geometry import rotation_from_euler

    return rotation_from_euler(a)

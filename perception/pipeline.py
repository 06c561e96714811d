"""Configuration of the whole perception stack and the cached training entry point.

``load_or_train(db, config)`` returns the trained (VPTree, ObservationModel) for a database,
from ``cache_dir("perception")`` when a matching artefact exists, else it trains and saves
them. Keys: the VP-Tree by a hash of the database geometry, the camera, the features, the
templates, the tree configuration and the seed; the observation model additionally by its
own configuration. A corrupt or outdated cache file is rebuilt with a warning.

Training runs on the task engine (``backend="process"`` or ``"ray"``, optionally on a Ray
cluster at ``ray_address``). While an artefact is built, every finished task is kept in
``cache_dir("perception") / "partial-<key>"`` (:func:`partial_dir`); an interrupted training
resumes from there, and the folder is deleted once the artefact is saved.

Use the same :class:`CameraConfig` (resolution, field of view) at run time as in training.
"""

from __future__ import annotations

import contextlib
import shutil
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal, overload

from nvp.errors import CacheError
from nvp.io import config_hash
from nvp.paths import cache_dir
from nvp.sweep import ray_session, resolve_workers
from perception.camera import CameraConfig
from perception.features import FeatureConfig
from perception.nominal_model import BUILD_VERSION, build_observation_model
from perception.objects import ObjectDatabase
from perception.observation_model import FORMAT_VERSION as OM_VERSION
from perception.observation_model import ObservationModel, ObservationModelConfig
from perception.training import TemplateConfig, template_radii, train_vptree
from perception.vptree import FORMAT_VERSION as TREE_VERSION
from perception.vptree import VPTree, VPTreeConfig


@dataclass(frozen=True)
class PerceptionConfig:
    """Every parameter of the detector and its observation model (defaults: the paper's)."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    templates: TemplateConfig = field(default_factory=TemplateConfig)
    vptree: VPTreeConfig = field(default_factory=VPTreeConfig)
    observation: ObservationModelConfig = field(default_factory=ObservationModelConfig)
    seed: int = 0

    @staticmethod
    def tiny() -> PerceptionConfig:
        """A small configuration that trains in seconds (tests): 12 templates, 16 fine views, 2 renders."""
        return PerceptionConfig(
            templates=TemplateConfig(n_views=12, noise_sigmas=(0.0,)),
            features=FeatureConfig(),
            vptree=VPTreeConfig(branching=8, levels=3),
            observation=ObservationModelConfig(n_fine_views=16, renders_per_view=2, n_null_yaws=4),
        )


@dataclass(frozen=True)
class TrainingInfo:
    """What ``load_or_train`` did: whether each artefact came from the cache, and timings (s)."""

    tree_cached: bool
    model_cached: bool
    tree_s: float
    model_s: float
    tree_path: str
    model_path: str


def tree_key(db: ObjectDatabase, cfg: PerceptionConfig) -> str:
    """The VP-Tree's cache key: a hash of the database geometry and every training input."""
    return config_hash(
        "vptree",
        TREE_VERSION,
        db.content_hash(),
        cfg.camera,
        cfg.features,
        cfg.templates,
        cfg.vptree,
        cfg.seed,
        # models rendered from further than the template radius (large objects): only when there are
        # any, so the keys of databases without them stay what they were
        *([larger] if (larger := _larger_template_radii(db, cfg)) else []),
    )


def _larger_template_radii(db: ObjectDatabase, cfg: PerceptionConfig) -> list[tuple[str, float]]:
    radii = template_radii(db, cfg.templates, cfg.camera)
    return [(n, r) for n, r in zip(db.names, radii) if r != cfg.templates.radius]


def model_key(db: ObjectDatabase, cfg: PerceptionConfig) -> str:
    """The observation model's cache key: the tree's key and the model's configuration."""
    return config_hash("obsmodel", OM_VERSION, BUILD_VERSION, tree_key(db, cfg), cfg.observation)


def partial_dir(key: str) -> Path:
    """Where the finished tasks of the artefact with cache key ``key`` are kept while it is built."""
    return cache_dir("perception") / f"partial-{key}"


@overload
def load_or_train(
    db: ObjectDatabase,
    config: PerceptionConfig | None = None,
    seed: int | None = None,
    progress: bool = True,
    workers: int = 0,
    with_info: Literal[False] = False,
    vptree_only: Literal[False] = False,
    backend: str = "process",
    ray_address: str | None = None,
) -> tuple[VPTree, ObservationModel]: ...


@overload
def load_or_train(
    db: ObjectDatabase,
    config: PerceptionConfig | None = None,
    seed: int | None = None,
    progress: bool = True,
    workers: int = 0,
    *,
    with_info: Literal[True],
    vptree_only: Literal[False] = False,
    backend: str = "process",
    ray_address: str | None = None,
) -> tuple[VPTree, ObservationModel, TrainingInfo]: ...


@overload
def load_or_train(
    db: ObjectDatabase,
    config: PerceptionConfig | None = None,
    seed: int | None = None,
    progress: bool = True,
    workers: int = 0,
    with_info: bool = False,
    vptree_only: bool = False,
    backend: str = "process",
    ray_address: str | None = None,
) -> tuple[VPTree, ObservationModel | None] | tuple[VPTree, ObservationModel | None, TrainingInfo]: ...


def load_or_train(
    db: ObjectDatabase,
    config: PerceptionConfig | None = None,
    seed: int | None = None,
    progress: bool = True,
    workers: int = 0,
    with_info: bool = False,
    vptree_only: bool = False,
    backend: str = "process",
    ray_address: str | None = None,
) -> tuple[VPTree, ObservationModel | None] | tuple[VPTree, ObservationModel | None, TrainingInfo]:
    """The trained VP-Tree and observation model of ``db``, cached by configuration hash.

    Args:
        db: The object database.
        config: The perception configuration (defaults: the paper's values).
        seed: Overrides ``config.seed``.
        progress: Show tqdm progress bars while training.
        workers: Processes for training (0 = all cores).
        with_info: Also return a :class:`TrainingInfo`.
        vptree_only: Skip the observation model (returned as None); for detector studies.
        backend: The task engine's backend for training, ``"process"`` or ``"ray"``.
        ray_address: A running Ray cluster's address (default: a local Ray instance).

    Returns:
        (VPTree, ObservationModel), or (VPTree, ObservationModel, TrainingInfo) with ``with_info``.
    """
    cfg = config or PerceptionConfig()
    if seed is not None:
        cfg = replace(cfg, seed=int(seed))
    folder = cache_dir("perception")
    tk, mk = tree_key(db, cfg), model_key(db, cfg)
    tree_path, model_path = folder / f"vptree-{tk}.npz", folder / f"obsmodel-{mk}.npz"

    with contextlib.ExitStack() as stack:
        started = False

        def engine_ready() -> None:
            """Starts Ray (the ray backend) before the first build, once for every build of this call."""
            nonlocal started
            if backend == "ray" and not started:
                stack.enter_context(ray_session(ray_address, resolve_workers(workers)))
                started = True

        t0 = time.perf_counter()
        tree: VPTree | None = None
        tree_cached = False
        if tree_path.exists():
            try:
                tree, tree_cached = VPTree.load(tree_path, expected_key=tk), True
            except CacheError as exc:
                warnings.warn(f"rebuilding the VP-Tree: {exc}", stacklevel=2)
        if tree is None:
            engine_ready()
            partial = partial_dir(tk)
            tree = train_vptree(
                db,
                cfg.templates,
                cfg.camera,
                cfg.features,
                cfg.vptree,
                cfg.seed,
                workers,
                progress,
                tk,
                backend=backend,
                ray_address=ray_address,
                store=partial,
                store_key=tk,
            )
            tree.save(tree_path)
            shutil.rmtree(partial, ignore_errors=True)
        tree_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        model: ObservationModel | None = None
        model_cached = False
        if vptree_only:
            info = TrainingInfo(tree_cached, False, tree_s, 0.0, str(tree_path), "")
            return (tree, None, info) if with_info else (tree, None)
        if model_path.exists():
            try:
                model, model_cached = ObservationModel.load(model_path, expected_key=mk), True
            except CacheError as exc:
                warnings.warn(f"rebuilding the observation model: {exc}", stacklevel=2)
        if model is None:
            engine_ready()
            partial = partial_dir(mk)
            model = build_observation_model(
                tree,
                db,
                cfg.camera,
                cfg.features,
                cfg.observation,
                cfg.seed,
                workers,
                progress,
                mk,
                backend=backend,
                ray_address=ray_address,
                store=partial,
                store_key=mk,
            )
            model.save(model_path)
            shutil.rmtree(partial, ignore_errors=True)
        model_s = time.perf_counter() - t0
        if with_info:
            return (
                tree,
                model,
                TrainingInfo(tree_cached, model_cached, tree_s, model_s, str(tree_path), str(model_path)),
            )
    return tree, model

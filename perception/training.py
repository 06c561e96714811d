"""Training of the VP-Tree from rendered templates, parallel rendering, and detector evaluation.

Templates: every model of D is rendered alone, in its model frame, from the G template
viewpoints v_g on a viewsphere of radius ρ = 1 m (camera at ρ·v_g looking at the centroid,
image up = model z). Each viewpoint is rendered once per σ in
``TemplateConfig.noise_sigmas`` (clean and noisy copies: entries of the same template
(l, g)), which makes the tree robust to sensor noise. Evaluation queries are always fresh
renders (new noise, and by default the fine viewpoints, none of which is a template one).

Work is spread over processes (``workers``; 0 = all cores) with a tqdm progress bar; each
worker limits Open3D to one thread.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from nvp.geometry import look_at_transform
from nvp.sphere import template_directions
from perception.camera import CameraConfig, DepthCamera
from perception.features import FeatureConfig, extract_features
from perception.objects import ObjectDatabase
from perception.vptree import VPTree, VPTreeConfig


@dataclass(frozen=True)
class TemplateConfig:
    """How the VP-Tree templates are rendered.

    Attributes:
        n_views: G, template viewpoints (near-uniform on the whole sphere).
        radius: ρ of the template viewsphere, metres (paper: 1 m).
        noise_sigmas: One entry per viewpoint per σ (metres); 0 = a clean render. Noisy
            copies make the tree robust to noise (σ = 0.5 cm queries: 78 % → 88 %, docs/perception.md).
    """

    n_views: int = 48
    radius: float = 1.0
    noise_sigmas: tuple[float, ...] = (0.0, 0.005, 0.01)


def view_pose(direction: np.ndarray, radius: float, target: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) optical-frame pose at target + radius·direction looking at the target (up = +z)."""
    t = np.zeros(3) if target is None else np.asarray(target, float)
    d = np.asarray(direction, float)
    return look_at_transform(t + radius * d / np.linalg.norm(d), t)


# ---------------------------------------------------------------- worker processes
_STATE: dict = {}


def _init_worker(
    meshes: list[tuple[np.ndarray, np.ndarray]],
    camera: CameraConfig,
    features: FeatureConfig,
    extra: dict | None = None,
) -> None:
    import open3d as o3d

    o3d.utility.set_max_threads(1)
    _STATE.clear()
    _STATE.update(meshes=meshes, camera=DepthCamera(camera), features=features, extra=extra or {})


def _render_features_task(task: tuple) -> list[np.ndarray]:
    """Worker: features of model m rendered from the given directions (one seed per task)."""
    m, directions, radius, sigma, seed = task
    v, t = _STATE["meshes"][m]
    cam: DepthCamera = _STATE["camera"]
    rng = np.random.default_rng(seed)
    out = []
    for d in directions:
        cloud = cam.render_model(v, t, view_pose(d, radius), rng, noise_sigma=sigma)
        out.append(extract_features(cloud.points_cam, _STATE["features"]).descriptors)
    return out


def resolve_workers(workers: int) -> int:
    """0 → the number of usable cores."""
    if workers and workers > 0:
        return int(workers)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_parallel(
    fn: Callable,
    tasks: Sequence,
    db: ObjectDatabase,
    camera: CameraConfig,
    features: FeatureConfig,
    workers: int = 0,
    progress: bool = True,
    desc: str = "",
    extra: dict | None = None,
) -> list:
    """Maps ``fn`` over ``tasks`` in worker processes (in order), with a tqdm bar.

    With one worker everything runs in this process (no start-up cost; used by tests).
    """
    from tqdm import tqdm

    meshes = [db.mesh(n) for n in db.names]
    n = resolve_workers(workers)
    bar = tqdm(total=len(tasks), desc=desc, disable=not progress, unit="task", leave=False)
    results = []
    if n == 1 or len(tasks) <= 1:
        saved = dict(_STATE)
        _init_worker(meshes, camera, features, extra)
        try:
            for t in tasks:
                results.append(fn(t))
                bar.update()
        finally:
            import open3d as o3d

            o3d.utility.set_max_threads(0)
            _STATE.clear()
            _STATE.update(saved)
        bar.close()
        return results
    ctx = mp.get_context("spawn")  # not fork: Open3D's thread pool does not survive a fork
    with (
        _main_module_hidden(),
        ProcessPoolExecutor(
            n, mp_context=ctx, initializer=_init_worker, initargs=(meshes, camera, features, extra)
        ) as pool,
    ):
        for r in pool.map(fn, tasks, chunksize=1):
            results.append(r)
            bar.update()
    bar.close()
    return results


@contextlib.contextmanager
def _main_module_hidden():
    """Keeps spawned workers from re-running the caller's script.

    A spawned worker normally re-imports ``__main__`` (so scripts need an
    ``if __name__ == "__main__"`` guard). The worker functions live in ``perception``
    modules, so the main module is hidden while the workers start.
    """
    main = sys.modules.get("__main__")
    saved = {k: getattr(main, k) for k in ("__file__", "__spec__") if main is not None and hasattr(main, k)}
    try:
        for k in saved:
            if k == "__spec__":
                main.__spec__ = None
            else:
                delattr(main, k)
        yield
    finally:
        for k, v in saved.items():
            setattr(main, k, v)


# ---------------------------------------------------------------- templates and the tree
def template_tasks(
    db: ObjectDatabase, cfg: TemplateConfig, seed: int, chunk: int = 8
) -> tuple[list[tuple], list[tuple[int, int]]]:
    """Render tasks (model, directions, radius, σ, seed) and their (model, first view) labels."""
    dirs = template_directions(cfg.n_views)
    tasks, labels = [], []
    for si, sigma in enumerate(cfg.noise_sigmas):
        for m in range(len(db.names)):
            for start in range(0, len(dirs), chunk):
                task_seed = int(np.random.SeedSequence([seed, 1, si, m, start]).generate_state(1)[0])
                tasks.append((m, dirs[start : start + chunk], cfg.radius, float(sigma), task_seed))
                labels.append((m, start))
    return tasks, labels


def train_vptree(
    db: ObjectDatabase,
    templates: TemplateConfig,
    camera: CameraConfig,
    features: FeatureConfig,
    tree_cfg: VPTreeConfig,
    seed: int = 0,
    workers: int = 0,
    progress: bool = True,
    key: str = "",
) -> VPTree:
    """Renders the templates of every model and trains the VP-Tree on their features."""
    tasks, labels = template_tasks(db, templates, seed)
    res = run_parallel(_render_features_task, tasks, db, camera, features, workers, progress, "templates")
    descs, entry_of, entry_model, entry_view = [], [], [], []
    for (m, start), feats in zip(labels, res):
        for k, f in enumerate(feats):
            e = len(entry_model)
            entry_model.append(m)
            entry_view.append(start + k)
            descs.append(f)
            entry_of.append(np.full(len(f), e))
    X = np.vstack(descs)
    return VPTree.train(
        X,
        np.concatenate(entry_of),
        np.array(entry_model),
        np.array(entry_view),
        tree_cfg,
        np.random.default_rng([seed, 2]),
        db.names,
        templates.n_views,
        key,
    )


# ---------------------------------------------------------------- evaluation
def _classify_task(task: tuple) -> list[tuple[int, int]]:
    """Worker: (top model, top view) of fresh renders of model m (-1 when no observation)."""
    m, directions, radius, sigma, seed = task
    tree: VPTree = _STATE["extra"]["tree"]
    out = []
    for desc in _render_features_task((m, directions, radius, sigma, seed)):
        top = tree.top(desc)
        out.append((-1, -1) if top is None else (top[0], top[1]))
    return out


def classify_renders(
    tree: VPTree,
    db: ObjectDatabase,
    camera: CameraConfig,
    features: FeatureConfig,
    directions: np.ndarray,
    radius: float,
    sigma: float,
    seed: int,
    workers: int = 0,
    progress: bool = True,
    desc: str = "queries",
) -> np.ndarray:
    """Top matches of fresh renders of every model from every direction.

    Returns:
        (|D|, len(directions), 2) int64 (model index, view index) of the top template; −1 = no observation.
    """
    chunk = 16
    tasks, labels = [], []
    for m in range(len(db.names)):
        for s in range(0, len(directions), chunk):
            task_seed = int(np.random.SeedSequence([seed, 3, m, s]).generate_state(1)[0])
            tasks.append((m, directions[s : s + chunk], radius, float(sigma), task_seed))
            labels.append((m, s))
    res = run_parallel(_classify_task, tasks, db, camera, features, workers, progress, desc, {"tree": tree})
    out = np.full((len(db.names), len(directions), 2), -1, np.int64)
    for (m, s), r in zip(labels, res):
        out[m, s : s + len(r)] = np.array(r, dtype=np.int64).reshape(-1, 2)
    return out


def class_accuracy(top: np.ndarray) -> float:
    """Fraction of queries whose top match is the right model (no observation counts as wrong)."""
    truth = np.arange(top.shape[0])[:, None]
    return float(np.mean(top[:, :, 0] == truth))


def confusion_matrix(top: np.ndarray) -> np.ndarray:
    """(|D|, |D| + 1) row-normalised class confusion; last column = no observation."""
    n = top.shape[0]
    cm = np.zeros((n, n + 1))
    for m in range(n):
        pred = top[m, :, 0]
        cm[m] = np.bincount(np.where(pred < 0, n, pred), minlength=n + 1)
    return cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)


def timed(fn: Callable, *a, **k):
    t0 = time.perf_counter()
    r = fn(*a, **k)
    return r, time.perf_counter() - t0

"""Training of the VP-Tree from rendered templates, parallel rendering, and detector evaluation.

Templates: every model of D is rendered alone, in its model frame, from the G template
viewpoints v_g on a viewsphere of radius ρ = 1 m (camera at ρ·v_g looking at the centroid,
image up = model z). Each viewpoint is rendered once per σ in
``TemplateConfig.noise_sigmas`` (clean and noisy copies: entries of the same template
(l, g)), which makes the tree robust to sensor noise. Evaluation queries are always fresh
renders (new noise, and by default the fine viewpoints, none of which is a template one).

Work is spread by the task engine (:func:`nvp.sweep.map_tasks`; ``workers``, 0 = all cores,
1 = in this process; ``backend="ray"`` for a Ray cluster at ``ray_address``) with a tqdm
progress bar; each worker process limits Open3D to one thread. A task is a
:class:`RenderTask`; what the tasks share (meshes, camera, features, a trained tree) is passed
to each as an argument, never kept in module state. With a ``store`` directory each finished
task's result is kept there, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nvp.geometry import look_at_transform
from nvp.sphere import template_directions
from nvp.sweep import map_tasks
from perception.camera import CameraConfig, DepthCamera
from perception.features import FeatureConfig, extract_features
from perception.objects import ObjectDatabase
from perception.shapes import Mesh
from perception.viewing import viewing_radii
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


# ---------------------------------------------------------------- render tasks (run by nvp.sweep)
@dataclass(frozen=True)
class RenderSetup:
    """What every render task shares: the meshes of D, the camera and the features.

    Attributes:
        meshes: One (vertices, triangles) per model of D, in D's order, in the model frame.
        camera: The depth camera (each task builds its own :class:`DepthCamera` from it).
        features: The FPFH feature configuration.
    """

    meshes: tuple[Mesh, ...]
    camera: CameraConfig
    features: FeatureConfig

    @staticmethod
    def of(db: ObjectDatabase, camera: CameraConfig, features: FeatureConfig) -> RenderSetup:
        return RenderSetup(tuple(db.mesh(n) for n in db.names), camera, features)


@dataclass(frozen=True)
class RenderTask:
    """Renders of model ``model`` from each of ``directions`` (one seed for the whole task).

    Attributes:
        model: Index l − 1 of the model in D.
        directions: (K, 3) unit directions object → camera, model frame.
        radius: Viewing radius ρ, metres.
        sigma: Range noise σ, metres (0 = clean).
        seed: Seed of the task's noise generator.
    """

    model: int
    directions: np.ndarray
    radius: float
    sigma: float
    seed: int


def task_seed(*entropy: int) -> int:
    """A task's seed, derived from the run's seed and the task's place in it."""
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])


def single_threaded_open3d() -> None:
    """Worker-process set-up: one Open3D thread per worker (the workers are the parallelism)."""
    import open3d as o3d  # heavy (seconds to import): only in training workers

    o3d.utility.set_max_threads(1)


def render_features(setup: RenderSetup, task: RenderTask) -> list[np.ndarray]:
    """Worker: the FPFH descriptors (n_i, 33) of each render of the task."""
    v, t = setup.meshes[task.model]
    cam = DepthCamera(setup.camera)
    rng = np.random.default_rng(task.seed)
    out = []
    for d in task.directions:
        cloud = cam.render_model(v, t, view_pose(d, task.radius), rng, noise_sigma=task.sigma)
        out.append(extract_features(cloud.points_cam, setup.features).descriptors)
    return out


# ---------------------------------------------------------------- templates and the tree
def template_radii(db: ObjectDatabase, cfg: TemplateConfig, camera: CameraConfig) -> list[float]:
    """Each model's template radius: ``cfg.radius``, or its viewing radius when that is larger."""
    return list(viewing_radii(db, camera, base=cfg.radius).values())


def template_tasks(
    db: ObjectDatabase, cfg: TemplateConfig, seed: int, chunk: int = 8, camera: CameraConfig | None = None
) -> tuple[list[RenderTask], list[tuple[int, int]]]:
    """The template render tasks and their (model, first view) labels.

    Each model is rendered from ``cfg.radius`` or, for a model too large to fit the view from
    there, from its viewing radius (:func:`perception.viewing.viewing_radius`, with ``camera``).
    """
    dirs = template_directions(cfg.n_views)
    radii = template_radii(db, cfg, camera or CameraConfig())
    tasks, labels = [], []
    for si, sigma in enumerate(cfg.noise_sigmas):
        for m in range(len(db.names)):
            for start in range(0, len(dirs), chunk):
                seed_k = task_seed(seed, 1, si, m, start)
                tasks.append(RenderTask(m, dirs[start : start + chunk], radii[m], float(sigma), seed_k))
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
    backend: str = "process",
    ray_address: str | None = None,
    store: Path | None = None,
    store_key: str = "",
) -> VPTree:
    """Renders the templates of every model and trains the VP-Tree on their features.

    Args:
        db: The object database D.
        templates, camera, features, tree_cfg: The training configuration.
        seed: Training seed (every render task's seed derives from it).
        workers: Parallel workers (0 = all cores, 1 = in this process).
        progress: Show a tqdm bar.
        key: The cache key stored with the tree.
        backend: ``"process"`` or ``"ray"`` (the task engine's backends).
        ray_address: A running Ray cluster's address (default: a local instance).
        store: A directory keeping each finished render task (an interrupted run resumes).
        store_key: What identifies this training in the store (e.g. the tree's cache key).
    """
    tasks, labels = template_tasks(db, templates, seed, camera=camera)
    setup = RenderSetup.of(db, camera, features)
    res = map_tasks(
        render_features,
        tasks,
        setup,
        workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        desc="templates",
        initializer=single_threaded_open3d,
        store=store,
        store_key=store_key,
    )
    descs: list[np.ndarray] = []
    entry_of: list[np.ndarray] = []
    entry_model: list[int] = []
    entry_view: list[int] = []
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
def classify(context: tuple[RenderSetup, VPTree], task: RenderTask) -> list[tuple[int, int]]:
    """Worker: (top model, top view) of each fresh render of the task ((−1, −1): no observation)."""
    setup, tree = context
    out = []
    for desc in render_features(setup, task):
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
    backend: str = "process",
    ray_address: str | None = None,
    store: Path | None = None,
    store_key: str = "",
) -> np.ndarray:
    """Top matches of fresh renders of every model from every direction.

    Args:
        tree: The trained VP-Tree.
        db: The object database D.
        camera, features: As in training.
        directions: (K, 3) unit directions object → camera.
        radius: Query viewing radius ρ, metres.
        sigma: Range noise σ, metres.
        seed: Seed of the query renders.
        workers: Parallel workers (0 = all cores, 1 = in this process).
        progress: Show a tqdm bar (``desc`` labels it).
        backend: ``"process"`` or ``"ray"``.
        ray_address: A running Ray cluster's address (default: a local instance).
        store: A directory keeping each finished query task (an interrupted run resumes).
        store_key: What identifies these queries in the store.

    Returns:
        (|D|, len(directions), 2) int64 (model index, view index) of the top template; −1 = no observation.
    """
    chunk = 16
    tasks, labels = [], []
    for m in range(len(db.names)):
        for s in range(0, len(directions), chunk):
            tasks.append(RenderTask(m, directions[s : s + chunk], radius, float(sigma), task_seed(seed, 3, m, s)))
            labels.append((m, s))
    context = (RenderSetup.of(db, camera, features), tree)
    res = map_tasks(
        classify,
        tasks,
        context,
        workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        desc=desc,
        initializer=single_threaded_open3d,
        store=store,
        store_key=store_key,
    )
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

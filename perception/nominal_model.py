"""Building the nominal observation model h°(z | v, c, ψ) from renders.

For every model c ∈ D and fine viewpoint v ∈ V° (radius ``config.radius``, or the model's viewing radius
when it is too large to fit the view from there: :mod:`perception.viewing`) the rays are cast
once: one clean render is kept (voxel-thinned to at most ``max_stored_points``) for the planning
model's occlusion mapping, and ``renders_per_view`` noisy renders (fresh range noise on the same
hits) are each cropped to every partial occlusion state ψ (:func:`perception.occlusion.occlude`)
and classified:

* ``crop_features="shared"`` (default): all crops of a render at once
  (:func:`perception.crop_detection.detect_crops`: one voxel grid, each crop's own keypoints and
  neighbour filters, features of the whole render, one scoring pass);
* ``crop_features="per-crop"``: the run-time detector on each crop (the original build).

Each crop's count goes to the occlusion state the detector measures on it (``file_under=
"measured"``, what a run-time update looks up) or to the state it was cropped to
(``"intended"``, the original build); a crop measured fully occluded is not counted, one with
nothing to classify counts as "no observation" (:func:`perception.observation_space.count_slot`).
The counts are smoothed into h° by :meth:`perception.observation_model.ObservationModel.from_counts`.

The renders run as tasks of the task engine (:func:`nvp.sweep.map_tasks`), four viewpoints of
one model per task, each task seeded from (seed, model, first viewpoint).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nvp.sphere import fine_directions
from nvp.sweep import map_tasks
from perception.camera import CameraConfig, DepthCamera
from perception.crop_detection import detect_crops
from perception.detector import Detector
from perception.features import FeatureConfig
from perception.objects import ObjectDatabase
from perception.observation_model import ObservationModel, ObservationModelConfig
from perception.observation_space import count_slot, n_observations
from perception.occlusion import FULL, N_STATES, occlude
from perception.training import RenderSetup, RenderTask, single_threaded_open3d, task_seed, view_pose
from perception.viewing import viewing_radii
from perception.vptree import VPTree

VIEWS_PER_TASK = 4
# How h° is computed from a configuration; part of the cache key (perception.pipeline.model_key), so a
# cached model built the old way is rebuilt. 2: crops classified together, exact to the detector's input.
BUILD_VERSION = 2


@dataclass(frozen=True)
class NominalSetup:
    """What every h° task shares.

    Attributes:
        render: Meshes, camera and features.
        tree: The trained VP-Tree.
        n_interest: |I| (the first |I| models of D are the objects of interest).
        config: The observation model's configuration.
    """

    render: RenderSetup
    tree: VPTree
    n_interest: int
    config: ObservationModelConfig

    @property
    def n_observations(self) -> int:
        return n_observations(self.tree.n_views, len(self.render.meshes), self.n_interest)


def count_observations(setup: NominalSetup, task: RenderTask) -> tuple[np.ndarray, np.ndarray]:
    """Worker: the counts and clean clouds of one model from the task's fine viewpoints.

    Each viewpoint's rays are cast once; the clean cloud and the ``renders_per_view`` noisy
    ones are drawn from those hits (:class:`perception.camera.RayHits`, the same clouds as
    rendering each time).

    Returns:
        counts (K, |Ψ|, |Z| + 1) int32 (last slot: no observation; ψ = full stays 0) and
        clouds (K, max_stored_points, 3) float32 clean points in the v-camera frame (NaN padded).
    """
    cfg = setup.config
    nz = setup.n_observations
    det = Detector(setup.tree, None, setup.render.features, cfg.occlusion, n_interest=setup.n_interest)
    v, t = setup.render.meshes[task.model]
    cam = DepthCamera(setup.render.camera)
    rng = np.random.default_rng(task.seed)
    counts = np.zeros((len(task.directions), N_STATES, nz + 1), np.int32)
    clouds = np.full((len(task.directions), cfg.max_stored_points, 3), np.nan, np.float32)
    states = range(N_STATES - 1)
    for i, d in enumerate(task.directions):
        hits = cam.model_hits(v, t, view_pose(d, task.radius))
        clean = hits.cloud().points_cam
        if len(clean):
            cells = np.unique(np.floor(clean / cfg.occlusion.voxel_size).astype(np.int64), axis=0, return_index=True)[1]
            keep = clean[cells]
            if len(keep) > cfg.max_stored_points:
                keep = keep[rng.choice(len(keep), cfg.max_stored_points, replace=False)]
            clouds[i, : len(keep)] = keep
        for _ in range(cfg.renders_per_view):
            pts = hits.cloud(rng, task.sigma).points_cam
            if cfg.crop_features == "shared":
                crops = detect_crops(pts, states, setup.tree, det.features, cfg.occlusion, setup.n_interest)
            else:
                crops = []
                for psi in states:
                    crop = occlude(pts, psi, cfg.occlusion) if psi else pts
                    obs = det.observe_camera_points(crop)
                    crops.append((obs.z, obs.psi if obs.z is not None else det.measure_state(crop)))
            for psi, (z, measured) in zip(states, crops):
                row = measured if cfg.file_under == "measured" else psi
                if row != FULL:
                    counts[i, row, count_slot(z, nz)] += 1
    return counts, clouds


def build_observation_model(
    tree: VPTree,
    db: ObjectDatabase,
    camera: CameraConfig,
    features: FeatureConfig,
    config: ObservationModelConfig,
    seed: int = 0,
    workers: int = 0,
    progress: bool = True,
    key: str = "",
    backend: str = "process",
    ray_address: str | None = None,
    store: Path | None = None,
    store_key: str = "",
) -> ObservationModel:
    """Renders, crops and classifies every (v, c, ψ) in worker processes and smooths the counts.

    Args:
        tree: The trained VP-Tree (trained on ``db``).
        db: The object database D.
        camera, features: As in training (the same camera must be used at run time).
        config: |V°|, renders, radius, noise, smoothing, occlusion states.
        seed: Training seed (every task's seed derives from it).
        workers: Processes (0 = all cores, 1 = in this process).
        progress: Show a tqdm bar.
        key: The cache key stored with the model.
        backend, ray_address: The task engine's backend (:func:`nvp.sweep.map_tasks`).
        store: A directory keeping each finished render task (an interrupted build resumes).
        store_key: What identifies this build in the store (e.g. the model's cache key).
    """
    counts, clouds = nominal_counts(
        tree, db, camera, features, config, seed, workers, progress, None, backend, ray_address, store, store_key
    )
    fine = fine_directions(config.n_fine_views)
    radii = model_radii(db, camera, config)
    return ObservationModel.from_counts(
        counts, clouds, fine, db.names, len(db.interest), tree.n_views, config, key, radii
    )


def model_radii(db: ObjectDatabase, camera: CameraConfig, config: ObservationModelConfig) -> np.ndarray:
    """(|D|,) each model's fine viewsphere radius: ``config.radius`` or its viewing radius if larger."""
    return np.array(list(viewing_radii(db, camera, base=config.radius).values()))


def nominal_counts(
    tree: VPTree,
    db: ObjectDatabase,
    camera: CameraConfig,
    features: FeatureConfig,
    config: ObservationModelConfig,
    seed: int = 0,
    workers: int = 0,
    progress: bool = True,
    models: Sequence[int] | None = None,
    backend: str = "process",
    ray_address: str | None = None,
    store: Path | None = None,
    store_key: str = "",
) -> tuple[np.ndarray, np.ndarray]:
    """The counts and clean clouds of :func:`build_observation_model`, optionally of some models only.

    Args:
        models: Indices into ``db.names`` (default: all); a model's tasks and seeds do not depend
            on which others are built, so its counts are the same as in the whole build.

    Returns:
        counts (V°, len(models), |Ψ|, |Z| + 1) int32 and clouds (V°, len(models), P, 3) float32.
    """
    fine = fine_directions(config.n_fine_views)
    setup = NominalSetup(RenderSetup.of(db, camera, features), tree, len(db.interest), config)
    nz = setup.n_observations
    chosen = list(range(len(db.names))) if models is None else [int(m) for m in models]
    radii = model_radii(db, camera, config)
    tasks, labels = [], []
    for k, m in enumerate(chosen):
        for s in range(0, len(fine), VIEWS_PER_TASK):
            directions = fine[s : s + VIEWS_PER_TASK]
            tasks.append(RenderTask(m, directions, float(radii[m]), config.noise_sigma, task_seed(seed, 4, m, s)))
            labels.append((k, s))
    res = map_tasks(
        count_observations,
        tasks,
        setup,
        workers,
        progress=progress,
        desc="observation model",
        initializer=single_threaded_open3d,
        backend=backend,
        ray_address=ray_address,
        store=store,
        store_key=store_key,
    )
    counts = np.zeros((len(fine), len(chosen), N_STATES, nz + 1), np.int32)
    clouds = np.full((len(fine), len(chosen), config.max_stored_points, 3), np.nan, np.float32)
    for (k, s), (c, cl) in zip(labels, res):
        counts[s : s + len(c), k] = c
        clouds[s : s + len(c), k] = cl
    return counts, clouds

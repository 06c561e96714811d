"""Building the nominal observation model h°(z | v, c, ψ) from renders.

For every model c ∈ D and fine viewpoint v ∈ V° (radius ``config.radius``): one clean render
is kept (voxel-thinned to at most ``max_stored_points``) for the planning model's occlusion
mapping, and ``renders_per_view`` noisy renders are each cropped to every partial occlusion
state ψ (:func:`perception.occlusion.occlude`) and passed through the run-time detector
(occlusion check, features, VP-Tree), so a crop the detector would call "no observation" is
counted as such (:func:`perception.observation_space.count_slot`). The counts are smoothed
into h° by :meth:`perception.observation_model.ObservationModel.from_counts`.

The renders run as tasks of the task engine (:func:`nvp.sweep.map_tasks`), four viewpoints of
one model per task, each task seeded from (seed, model, first viewpoint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nvp.sphere import fine_directions
from nvp.sweep import map_tasks
from perception.camera import CameraConfig, DepthCamera
from perception.detector import Detector
from perception.features import FeatureConfig
from perception.objects import ObjectDatabase
from perception.observation_model import ObservationModel, ObservationModelConfig
from perception.observation_space import count_slot, n_observations
from perception.occlusion import N_STATES, occlude
from perception.training import RenderSetup, RenderTask, single_threaded_open3d, task_seed, view_pose
from perception.vptree import VPTree

VIEWS_PER_TASK = 4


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
    for i, d in enumerate(task.directions):
        pose = view_pose(d, task.radius)
        clean = cam.render_model(v, t, pose, rng, noise_sigma=0.0).points_cam
        if len(clean):
            cells = np.unique(np.floor(clean / cfg.occlusion.voxel_size).astype(np.int64), axis=0, return_index=True)[1]
            keep = clean[cells]
            if len(keep) > cfg.max_stored_points:
                keep = keep[rng.choice(len(keep), cfg.max_stored_points, replace=False)]
            clouds[i, : len(keep)] = keep
        for _ in range(cfg.renders_per_view):
            pts = cam.render_model(v, t, pose, rng, noise_sigma=task.sigma).points_cam
            for psi in range(N_STATES - 1):
                obs = det.observe_camera_points(occlude(pts, psi, cfg.occlusion) if psi else pts)
                counts[i, psi, count_slot(obs.z, nz)] += 1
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
    """
    fine = fine_directions(config.n_fine_views)
    setup = NominalSetup(RenderSetup.of(db, camera, features), tree, len(db.interest), config)
    nz = setup.n_observations
    tasks, labels = [], []
    for m in range(len(db.names)):
        for s in range(0, len(fine), VIEWS_PER_TASK):
            directions = fine[s : s + VIEWS_PER_TASK]
            tasks.append(RenderTask(m, directions, config.radius, config.noise_sigma, task_seed(seed, 4, m, s)))
            labels.append((m, s))
    res = map_tasks(
        count_observations,
        tasks,
        setup,
        workers,
        progress=progress,
        desc="observation model",
        initializer=single_threaded_open3d,
    )
    counts = np.zeros((len(fine), len(db.names), N_STATES, nz + 1), np.int32)
    clouds = np.full((len(fine), len(db.names), config.max_stored_points, 3), np.nan, np.float32)
    for (m, s), (c, cl) in zip(labels, res):
        counts[s : s + len(c), m] = c
        clouds[s : s + len(c), m] = cl
    return ObservationModel.from_counts(counts, clouds, fine, db.names, len(db.interest), tree.n_views, config, key)

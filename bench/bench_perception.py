"""Perception benchmark: render, features, VP-Tree query, one whole measurement, training.

``python -m bench perception``. Trains the default database from scratch in a temporary
cache (so training times are real, and the user's cache is untouched), then times the
run-time pieces on a five-object table scene with the default camera.
"""

from __future__ import annotations

import os
import resource
import tempfile
import time
from typing import TYPE_CHECKING

import numpy as np

from bench.common import Timing, peak_rss_mb, time_calls, usable_cores

if TYPE_CHECKING:
    from nvp.scene import Scene
    from perception.objects import ObjectDatabase

# Targets, seconds (issue 3, benchmarks; the observation model: issue 11, ≤ 60 s on 2 cores).
TARGETS = {"render": 5e-3, "query": 2e-3, "measurement": 20e-3, "vptree_train": 120.0, "model_train": 60.0}


def _met(value: float, target: float) -> str:
    return "yes" if value <= target else "**no**"


def training_lines(
    workers: int,
    tree_s: float,
    model_s: float,
    total_s: float,
    worker_cpu_s: float,
    main_cpu_s: float,
    load_before: float,
    load_after: float,
) -> list[str]:
    """The training table and the CPU-time paragraph, from what was measured.

    Args:
        workers: Worker processes training was given (one: it runs in the main process).
        tree_s, model_s, total_s: Wall times, s. worker_cpu_s, main_cpu_s: CPU time (user + system) of
            the worker processes and of the main process during training, s.
        load_before, load_after: 1-minute load average before and after training.
    """
    cpu = worker_cpu_s + main_cpu_s
    return [
        f"| training ({workers} worker processes, from scratch) | time | target | met |",
        "| --- | --- | --- | --- |",
        f"| VP-Tree (templates + k-means) | {tree_s:.1f} s | ≤ {TARGETS['vptree_train']:g} s | "
        f"{_met(tree_s, TARGETS['vptree_train'])} |",
        f"| observation model h° | {model_s:.1f} s | ≤ {TARGETS['model_train']:g} s | "
        f"{_met(model_s, TARGETS['model_train'])} |",
        f"| total | {total_s:.1f} s | | |",
        "",
        f"Training used {cpu:.0f} CPU-seconds ({worker_cpu_s:.0f} in worker processes, {main_cpu_s:.0f} in the "
        f"main process), i.e. {cpu / workers:.0f} s for each of the {workers} worker(s): the wall time training "
        f"would take if each had a core of its own and nothing else ran. The 1-minute load average was "
        f"{load_before:.1f} before and {load_after:.1f} after training ({os.cpu_count()} cores in the machine; "
        "other jobs sharing them make the wall times above longer).",
    ]


def _scene(db: ObjectDatabase) -> Scene:
    from nvp.scene import DEFAULT_INTEREST_XY, PlacedObject, Scene, Table, resting_pose

    table = Table()
    spec = [
        ("handlebottle", *DEFAULT_INTEREST_XY, 0.7),
        ("mug", 0.70, -0.45, 0.2),
        ("cerealbox", 0.85, -0.05, 1.2),
        ("watercan", 0.62, 0.10, 2.5),
        ("bowl", 0.45, -0.05, 0.0),
    ]
    objs = tuple(PlacedObject(n, resting_pose(db.mesh(n)[0], table, x, y, yaw)) for n, x, y, yaw in spec)
    return Scene(table, objs, "bench")


def _poses(target: np.ndarray, radius: float, n: int, seed: int = 0) -> list[np.ndarray]:
    from nvp.geometry import look_at_transform
    from nvp.sphere import planning_directions

    dirs = planning_directions()
    dirs = dirs[dirs[:, 2] > 0.35]
    rng = np.random.default_rng(seed)
    return [look_at_transform(target + radius * dirs[i], target) for i in rng.choice(len(dirs), n)]


def run() -> str:
    from nvp.geometry import rotation_from_euler
    from nvp.sphere import planning_directions
    from perception.camera import DepthCamera
    from perception.detector import Detector
    from perception.features import extract_features
    from perception.objects import ObjectDatabase
    from perception.pipeline import PerceptionConfig, load_or_train
    from perception.segmentation import segment

    db = ObjectDatabase.default(("handlebottle", "watercan"))
    cfg = PerceptionConfig()
    saved = os.environ.get("NVP_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["NVP_CACHE_DIR"] = tmp
        try:
            workers = usable_cores()
            cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            self0 = resource.getrusage(resource.RUSAGE_SELF)
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            tree, model, info = load_or_train(db, cfg, progress=False, workers=workers, with_info=True)
            total_train = time.perf_counter() - t0
            cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            self1 = resource.getrusage(resource.RUSAGE_SELF)
            worker_cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
            main_cpu = (self1.ru_utime - self0.ru_utime) + (self1.ru_stime - self0.ru_stime)
            load1 = os.getloadavg()[0]
        finally:
            if saved is None:
                os.environ.pop("NVP_CACHE_DIR", None)
            else:
                os.environ["NVP_CACHE_DIR"] = saved
    rss_self, rss_children = peak_rss_mb(), peak_rss_mb(children=True)

    scene = _scene(db)
    cam = DepthCamera(cfg.camera)
    det = Detector(tree, db, cfg.features, cfg.observation.occlusion)
    target = scene.objects[0].position
    rng = np.random.default_rng(0)
    rows: list[tuple[str, Timing, float | None]] = []

    rho = 0.5
    poses = _poses(target, rho, 60)
    it = iter(poses * 10)
    cam.render(scene, db, poses[0], rng)  # builds the ray-casting scene once
    t_render = time_calls(lambda: cam.render(scene, db, next(it), rng), 200)
    size = f"{cfg.camera.width}×{cfg.camera.height}"
    rows.append((f"render ({len(scene.objects)} objects + table, {size}, ρ = {rho:g} m)", t_render, TARGETS["render"]))

    clouds: dict[float, list[np.ndarray]] = {r: [] for r in (0.3, rho, 1.0)}
    for r in clouds:
        for pose in _poses(target, r, 40, seed=int(10 * r)):
            c = cam.render(scene, db, pose, rng)
            clouds[r].append(c.points_world[c.object_index == 0])
    for r in (0.3, 1.0):
        pts = [det.camera_frame_points(p, np.eye(4)) for p in clouds[r]]
        k = iter(pts * 10)
        rows.append(
            (
                f"features of the object's cloud at ρ = {r} m",
                time_calls(lambda k=k: extract_features(next(k), cfg.features), 100),
                None,
            )
        )
    descs = [extract_features(det.camera_frame_points(p, np.eye(4)), cfg.features).descriptors for p in clouds[rho]]
    k = iter(descs * 10)
    t_query = time_calls(lambda: tree.top(next(k)), 200)
    rows.append(("VP-Tree query (top match, excluding features)", t_query, TARGETS["query"]))

    k = iter(poses * 10)

    def measurement() -> object:
        pose = next(k)
        cloud = cam.render(scene, db, pose, rng)
        clusters = segment(cloud.points_world, scene.table)
        if not clusters:
            return None
        c = min(clusters, key=lambda c: np.linalg.norm(c.centroid[:2] - target[:2]))
        return det.observe(c.points_world, pose, centroid=target)

    t_meas = time_calls(measurement, 100)
    rows.append(("one whole measurement (render + segment + features + query + ψ)", t_meas, TARGETS["measurement"]))

    hyps: list[tuple[str | None, np.ndarray]] = [
        ("handlebottle", rotation_from_euler(a)) for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)
    ]
    hyps.append((None, np.eye(3)))
    dirs = planning_directions()
    t_h = time_calls(lambda: model.planning_model(dirs, hyps), 5)
    rows.append((f"planning model h ({len(dirs)} viewpoints × {len(hyps)} hypotheses, ψ = none)", t_h, None))

    lines = [
        "## Perception",
        "",
        f"Default database ({len(db.names)} models, I = {{{', '.join(db.interest)}}}), default configuration "
        f"(G = {tree.n_views}, {tree.n_entries} template entries, VP-Tree k = {cfg.vptree.branching}, "
        f"{cfg.vptree.levels} levels, {tree.n_nodes} nodes; |V°| = {model.nominal.shape[0]}, "
        f"{cfg.observation.renders_per_view} renders per (v, c), |Ψ| = {model.nominal.shape[2]}, "
        f"|Z| = {model.n_observations}).",
        "",
        "| step | median | p95 | target | met |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, t, target_s in rows:
        met = "" if target_s is None else _met(t.median, target_s)
        tgt = "" if target_s is None else f"≤ {1e3 * target_s:g} ms"
        lines.append(f"| {name} | {1e3 * t.median:.2f} ms | {1e3 * t.p95:.2f} ms | {tgt} | {met} |")
    lines += [
        "",
        *training_lines(workers, info.tree_s, info.model_s, total_train, worker_cpu, main_cpu, load0, load1),
        "",
        f"Peak memory of the training run: {rss_self:.0f} MiB (main process), {rss_children:.0f} MiB "
        f"(largest worker process).",
    ]
    return "\n".join(lines) + "\n"

"""Perception benchmark: render, features, VP-Tree query, one whole measurement, training.

``python -m bench perception``. Trains the default database from scratch in a temporary
cache (so training times are real, and the user's cache is untouched), then times the
run-time pieces on a five-object table scene with the 160 × 120 camera.
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from bench.common import peak_rss_mb, time_calls

TARGETS = {"render": 5e-3, "query": 2e-3, "measurement": 20e-3, "vptree_train": 120.0, "model_train": 600.0}


def _scene(db):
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


def _poses(target, radius, n, seed=0):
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
            import resource

            cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            tree, model, info = load_or_train(db, cfg, progress=False, workers=0, with_info=True)
            total_train = time.perf_counter() - t0
            cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            worker_cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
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
    rows = []

    poses = _poses(target, 0.5, 60)
    it = iter(poses * 10)
    cam.render(scene, db, poses[0], rng)  # builds the ray-casting scene once
    t_render = time_calls(lambda: cam.render(scene, db, next(it), rng), 200)
    rows.append(("render (5 objects + table, 160×120, ρ = 0.5 m)", t_render, TARGETS["render"]))

    clouds = {r: [] for r in (0.3, 0.5, 1.0)}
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
                time_calls(lambda: extract_features(next(k), cfg.features), 100),
                None,
            )
        )
    descs = [extract_features(det.camera_frame_points(p, np.eye(4)), cfg.features).descriptors for p in clouds[0.5]]
    k = iter(descs * 10)
    t_query = time_calls(lambda: tree.top(next(k)), 200)
    rows.append(("VP-Tree query (top match, excluding features)", t_query, TARGETS["query"]))

    k = iter(poses * 10)

    def measurement():
        pose = next(k)
        cloud = cam.render(scene, db, pose, rng)
        clusters = segment(cloud.points_world, scene.table)
        if not clusters:
            return None
        c = min(clusters, key=lambda c: np.linalg.norm(c.centroid[:2] - target[:2]))
        return det.observe(c.points_world, pose, centroid=target)

    t_meas = time_calls(measurement, 100)
    rows.append(("one whole measurement (render + segment + features + query + ψ)", t_meas, TARGETS["measurement"]))

    hyps = [("handlebottle", rotation_from_euler(a)) for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)]
    hyps.append((None, np.eye(3)))
    t_h = time_calls(lambda: model.planning_model(planning_directions(), hyps), 5)
    rows.append(("planning model h (42 viewpoints × 7 hypotheses, ψ = none)", t_h, None))

    lines = [
        "## Perception",
        "",
        f"Default database ({len(db.names)} models, I = {{{', '.join(db.interest)}}}), default configuration "
        f"(G = {tree.n_views}, {tree.n_entries} template entries, VP-Tree k = {cfg.vptree.branching}, "
        f"{cfg.vptree.levels} levels, {tree.n_nodes} nodes; |V°| = {model.nominal.shape[0]}, "
        f"{cfg.observation.renders_per_view} renders per (v, c), |Ψ| = 16, |Z| = {model.n_observations}).",
        "",
        "| step | median | p95 | target | met |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, t, target_s in rows:
        met = "" if target_s is None else ("yes" if t.median <= target_s else "**no**")
        tgt = "" if target_s is None else f"≤ {1e3 * target_s:g} ms"
        lines.append(f"| {name} | {1e3 * t.median:.2f} ms | {1e3 * t.p95:.2f} ms | {tgt} | {met} |")
    lines += [
        "",
        "| training (2 cores, from scratch) | time | target | met |",
        "| --- | --- | --- | --- |",
        f"| VP-Tree (templates + k-means) | {info.tree_s:.1f} s | ≤ 120 s | "
        f"{'yes' if info.tree_s <= TARGETS['vptree_train'] else '**no**'} |",
        f"| observation model h° | {info.model_s:.1f} s | ≤ 600 s | "
        f"{'yes' if info.model_s <= TARGETS['model_train'] else '**no**'} |",
        f"| total | {total_train:.1f} s | | |",
        "",
        f"The worker processes used {worker_cpu:.0f} CPU-seconds in all, i.e. "
        f"{worker_cpu / 2:.0f} s of wall time on two otherwise idle cores; the 1-minute load average "
        f"was {load0:.1f} before and {load1:.1f} after training (other jobs share these 2 cores, so the "
        "wall times above can exceed that).",
        "",
        f"Peak memory of the training run: {rss_self:.0f} MiB (main process), {rss_children:.0f} MiB "
        f"(largest worker process).",
    ]
    return "\n".join(lines) + "\n"

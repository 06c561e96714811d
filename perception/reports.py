"""Detector reports: accuracies, the confusion matrix (paper Fig. 3), accuracy vs noise
(Fig. 4), the scale check (accuracy vs query radius) and the observation model (Fig. 5).

Every query is a fresh render (new noise; by default the 128 fine viewpoints, none of
which is a template viewpoint), never a stored template.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from nvp.geometry import look_at_transform, rotation_from_euler
from nvp.io import atomic_write_json
from nvp.scene import PlacedObject, Scene, Table, resting_pose
from nvp.sphere import fine_directions, planning_directions, template_directions
from perception.camera import DepthCamera
from perception.detector import Detector
from perception.objects import ObjectDatabase
from perception.observation_model import Hypothesis, ObservationModel
from perception.pipeline import PerceptionConfig
from perception.segmentation import segment
from perception.training import class_accuracy, classify_renders, confusion_matrix
from perception.vptree import VPTree

if TYPE_CHECKING:
    from matplotlib.figure import Figure

QUERY_RADII = (0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
NOISE_SIGMAS = tuple(float(s) for s in np.logspace(np.log10(0.0005), np.log10(0.05), 9))  # 0.05–5 cm


def evaluate(
    tree: VPTree,
    db: ObjectDatabase,
    cfg: PerceptionConfig,
    views: int = 128,
    radii: Sequence[float] = QUERY_RADII,
    noisy_sigma: float = 0.005,
    seed: int = 1,
    workers: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    """The accuracies ``nvp train`` reports.

    Args:
        views: Use this many of the fine viewpoints (evenly subsampled from the 128).
        radii: Query radii of the scale check, metres (clean renders).

    Returns:
        {"novel_view_accuracy", "novel_view_accuracy_noisy", "accuracy_by_query_radius",
        "per_model_accuracy", "eval_views", "queries"}.
    """
    dirs = _subsample(fine_directions(), views)

    def run(radius: float, sigma: float, desc: str, k: int) -> np.ndarray:
        return classify_renders(
            tree, db, cfg.camera, cfg.features, dirs, radius, sigma, seed + k, workers, progress, desc
        )

    clean = run(1.0, 0.0, "clean queries", 0)
    noisy = run(1.0, noisy_sigma, "noisy queries", 1)
    by_radius = {}
    for k, r in enumerate(radii):
        top = clean if r == 1.0 else run(float(r), 0.0, f"queries at {r} m", 2 + k)
        by_radius[f"{r:g}"] = class_accuracy(top)
    per_model = {n: float(np.mean(clean[m, :, 0] == m)) for m, n in enumerate(db.names)}
    return {
        "novel_view_accuracy": class_accuracy(clean),
        "novel_view_accuracy_noisy": class_accuracy(noisy),
        "noisy_sigma": noisy_sigma,
        "accuracy_by_query_radius": by_radius,
        "per_model_accuracy": per_model,
        "eval_views": len(dirs),
        "queries": int(clean.shape[0] * clean.shape[1]),
    }


def _subsample(dirs: np.ndarray, n: int) -> np.ndarray:
    if n >= len(dirs):
        return dirs
    return dirs[np.linspace(0, len(dirs) - 1, n).round().astype(int)]


def confusion_and_noise(
    tree: VPTree,
    db: ObjectDatabase,
    cfg: PerceptionConfig,
    sigmas: Sequence[float] = NOISE_SIGMAS,
    views: int = 64,
    seed: int = 11,
    workers: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    """Confusion matrix (camera-default noise; template and fine viewpoints) and accuracy vs σ."""
    dirs = np.vstack([template_directions(tree.n_views), _subsample(fine_directions(), views)])
    top = classify_renders(
        tree, db, cfg.camera, cfg.features, dirs, 1.0, cfg.camera.noise_sigma, seed, workers, progress, "confusion"
    )
    acc = []
    fine = _subsample(fine_directions(), views)
    for k, s in enumerate(sigmas):
        t = classify_renders(
            tree,
            db,
            cfg.camera,
            cfg.features,
            fine,
            1.0,
            float(s),
            seed + 1 + k,
            workers,
            progress,
            f"σ = {100 * s:.2g} cm",
        )
        acc.append(class_accuracy(t))
    return {
        "confusion": confusion_matrix(top).tolist(),
        "confusion_accuracy": class_accuracy(top),
        "confusion_sigma": cfg.camera.noise_sigma,
        "sigmas": list(sigmas),
        "accuracy_vs_sigma": acc,
        "noise_views": len(fine),
        "names": list(db.names),
    }


# ---------------------------------------------------------------- figures
def _plt() -> Any:
    """matplotlib.pyplot on the file-only Agg backend."""
    import matplotlib  # heavy (over a second to import): only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # heavy, as above

    return plt


def plot_confusion(confusion: np.ndarray, names: Sequence[str], path: str | Path, title: str = "") -> Path:
    """Fig. 3-like class confusion matrix (rows: true model; last column: no observation)."""
    plt = _plt()
    cm = np.asarray(confusion)
    fig, ax = plt.subplots(figsize=(7.5, 6.2))
    im = ax.imshow(cm, cmap="viridis", vmin=0, vmax=1)
    ax.set_xticks(range(cm.shape[1]), list(names) + ["none"][: cm.shape[1] - len(names)], rotation=60, ha="right")
    ax.set_yticks(range(len(names)), names)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            if cm[i, j] >= 0.01:
                ax.text(
                    j,
                    i,
                    f"{100 * cm[i, j]:.0f}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="black" if cm[i, j] > 0.6 else "white",
                )
    ax.set_xlabel("top VP-Tree match")
    ax.set_ylabel("query model")
    ax.set_title(title or "VP-Tree class confusion (%)")
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    return _save(fig, path)


def plot_accuracy_vs_noise(
    sigmas: Sequence[float], accuracy: Sequence[float], path: str | Path, baseline: Mapping[float, float] | None = None
) -> Path:
    """Fig. 4-like class accuracy vs σ (log scale)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.semilogx(100 * np.asarray(sigmas), 100 * np.asarray(accuracy), "o-", label="VP-Tree (this project)")
    if baseline:
        ax.semilogx(
            [100 * s for s in baseline],
            [100 * a for a in baseline.values()],
            "s--",
            color="gray",
            label="flat bag-of-words baseline (issue)",
        )
    ax.set_xlabel("noise σ along the ray (cm)")
    ax.set_ylabel("class accuracy (%)")
    ax.set_ylim(0, 100)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower left")
    fig.tight_layout()
    return _save(fig, path)


def plot_accuracy_vs_radius(radii: Sequence[float], accuracy: Sequence[float], path: str | Path) -> Path:
    """Class accuracy of clean queries vs viewing radius (templates at 1 m)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 3.4))
    ax.plot(radii, 100 * np.asarray(accuracy), "o-")
    ax.set_xlabel("query radius ρ (m)")
    ax.set_ylabel("class accuracy (%)")
    ax.set_ylim(0, 100)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_observation_model(
    model: ObservationModel,
    directions: np.ndarray,
    hypotheses: Sequence[Hypothesis],
    labels: Sequence[str],
    path: str | Path,
    psi: int = 0,
) -> Path:
    """Fig. 5-like: h_z(x, c, r, ψ) for each hypothesis as a (viewpoint × observation) image."""
    plt = _plt()
    h = model.planning_model(directions, hypotheses, psi)
    M = h.shape[1]
    fig, axes = plt.subplots(1, M, figsize=(2.1 * M + 1, 4.2), sharey=True)
    axes = np.atleast_1d(axes)
    vmax = np.log10(h.max())
    vmin = np.log10(h.min())
    for j, ax in enumerate(axes):
        im = ax.imshow(np.log10(h[:, j]), aspect="auto", cmap="magma", vmin=vmin, vmax=vmax, interpolation="nearest")
        ax.set_title(labels[j], fontsize=9)
        ax.set_xlabel("observation z")
        G = model.n_views
        for k in range(1, model.n_interest + 1):
            ax.axvline(k * G - 0.5, color="cyan", lw=0.5)
    axes[0].set_ylabel("planning viewpoint x")
    fig.colorbar(im, ax=list(axes), label="log10 h_z(x, c, r, ψ)", fraction=0.03)
    fig.suptitle("Observation model h for the planning viewpoints and hypotheses")
    return _save(fig, path)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def scene_check(
    tree: VPTree,
    db: ObjectDatabase,
    cfg: PerceptionConfig,
    radii: Sequence[float] = (0.4, 0.6, 1.0),
    scenes: int = 6,
    views: int = 4,
    seed: int = 21,
) -> dict[str, Any]:
    """Class accuracy on table scenes: five objects (both objects of interest + three random
    clutter models, random yaws), the camera at ρ from random upper-hemisphere viewpoints
    (elevation > 17°) aimed at each object in turn, RANSAC/Euclidean segmentation
    (``perception.segmentation``), the cluster nearest the object, and the detector facing the
    object's centroid. Neighbours occlude and the table cuts the object's bottom off, unlike
    the object-alone queries of :func:`evaluate`.

    Returns:
        {"scene_accuracy_by_radius": {ρ: accuracy}, "scene_measurements": per radius count}.
    """
    rng = np.random.default_rng(seed)
    det = Detector(tree, db, cfg.features, cfg.observation.occlusion)
    cam = DepthCamera(cfg.camera)
    table = Table()
    dirs = planning_directions()
    dirs = dirs[dirs[:, 2] > 0.3]
    xy = [(0.55, -0.30), (0.60, 0.05), (0.85, -0.35), (0.85, 0.05), (0.70, -0.15)]
    hits: dict[float, list[bool]] = {float(r): [] for r in radii}
    for _ in range(scenes):
        names = list(db.interest[:2]) + list(rng.choice(db.clutter, 5 - len(db.interest[:2]), replace=False))
        objs = tuple(
            PlacedObject(n, resting_pose(db.mesh(n)[0], table, x, y, rng.uniform(0, 2 * np.pi)))
            for n, (x, y) in zip(names, xy)
        )
        scene = Scene(table, objs)
        for o in objs:
            for r in hits:
                for d in dirs[rng.choice(len(dirs), views, replace=False)]:
                    target = o.position
                    pose = look_at_transform(target + r * d, target)
                    clusters = segment(cam.render(scene, db, pose, rng).points_world, table)
                    if not clusters:
                        hits[r].append(False)
                        continue
                    c = min(clusters, key=lambda c: np.linalg.norm(c.centroid[:2] - target[:2]))
                    hits[r].append(det.observe(c.points_world, pose, centroid=target).model == o.name)
    return {
        "scene_accuracy_by_radius": {f"{r:g}": float(np.mean(v)) for r, v in hits.items()},
        "scene_measurements": {f"{r:g}": len(v) for r, v in hits.items()},
    }


# The flat bag-of-FPFH-words baseline quoted in the issue (19-object household database).
BASELINE_NOISE: Final[Mapping[float, float]] = {0.0005: 0.97, 0.005: 0.65, 0.01: 0.23}


def write_report(
    tree: VPTree,
    model: ObservationModel,
    db: ObjectDatabase,
    cfg: PerceptionConfig,
    folder: Path,
    summary: dict[str, Any],
    workers: int = 0,
    progress: bool = True,
) -> list[str]:
    """Writes the detector report: figures under ``folder/figures`` and ``perception_report.json``.

    Returns:
        The written paths.
    """
    folder = Path(folder)
    fig = folder / "figures"
    extra = confusion_and_noise(tree, db, cfg, workers=workers, progress=progress)
    paths = [
        plot_confusion(
            np.array(extra["confusion"]),
            db.names,
            fig / "perception_confusion.png",
            f"VP-Tree class confusion (%), σ = {100 * extra['confusion_sigma']:g} cm",
        ),
        plot_accuracy_vs_noise(
            extra["sigmas"], extra["accuracy_vs_sigma"], fig / "perception_noise.png", BASELINE_NOISE
        ),
    ]
    if "accuracy_by_query_radius" in summary:
        r = summary["accuracy_by_query_radius"]
        paths.append(plot_accuracy_vs_radius([float(k) for k in r], list(r.values()), fig / "perception_scale.png"))
    c = db.interest[0]
    yaws = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    hyps = [(c, rotation_from_euler(a)) for a in yaws] + [(None, np.eye(3))]
    labels = [f"{c} {np.degrees(a):.0f}°" for a in yaws] + ["c∅ (null)"]
    paths.append(plot_observation_model(model, planning_directions(), hyps, labels, fig / "perception_h.png"))
    report = dict(summary)
    report.update(extra)
    report.update(scene_check(tree, db, cfg))
    report_path = folder / "perception_report.json"
    atomic_write_json(report_path, report)
    return [str(p) for p in paths] + [str(report_path)]

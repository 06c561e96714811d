"""Aggregating study results into the paper's tables (with 95 % confidence intervals) and figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planning.episode.detection_stack import DetectionStack


def true_index(stack: DetectionStack, true_class: str, yaw_index: int, roll_index: int = 0) -> int:
    """Hypothesis index of a scene's truth (yaw bin ``yaw_index`` of ``true_class``, or H(c∅))."""
    hyps = stack.hypotheses
    if yaw_index < 0 or true_class not in hyps.interest:
        return hyps.null_index
    n_roll = stack.config.n_roll
    return hyps.index(true_class, yaw_index * n_roll + roll_index)


def mean_ci(values: Sequence[float]) -> dict:
    """Mean and the half-width of its 95 % normal confidence interval."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"mean": None, "ci95": None, "n": 0}
    half = 1.96 * a.std(ddof=1) / np.sqrt(a.size) if a.size > 1 else float("nan")
    return {"mean": float(a.mean()), "ci95": float(half), "n": int(a.size)}


def aggregate(records: Sequence[dict], labels: Sequence[str], methods: Sequence[str]) -> dict:
    """Per method: confusion (true × predicted, %), per-true-hypothesis means, overall figures."""
    m = len(labels)
    out: dict[str, Any] = {"hypotheses": list(labels), "methods": {}}
    occluders = scene_counts(records, "scene", "occluders", "occluders_asked")
    if occluders is not None:  # a simulation study's records: how many occluders each scene got
        out["occluders"] = occluders
    for method in methods:
        rs = [r for r in records if r["method"] == method]
        if not rs:
            continue
        conf = np.zeros((m, m))
        per_true = {}
        for t in range(m):
            sel = [r for r in rs if r["true"] == t]
            for r in sel:
                conf[t, r["decided"]] += 1
            if sel:
                conf[t] *= 100.0 / len(sel)
            per_true[labels[t]] = {
                k: mean_ci([r[k] for r in sel]) for k in ("measurements", "movement", "decision_cost", "total_cost")
            }
        entry = {
            "overall_total_cost": mean_ci([r["total_cost"] for r in rs]),
            "accuracy": float(np.mean([r["decided"] == r["true"] for r in rs])),
            "mean_measurements": float(np.mean([r["measurements"] for r in rs])),
            "mean_movement": float(np.mean([r["movement"] for r in rs])),
            "mean_decision_cost": float(np.mean([r["decision_cost"] for r in rs])),
            "episodes": len(rs),
            "confusion_percent": conf.round(2).tolist(),
            "per_true_hypothesis": per_true,
        }
        if any(r.get("unreachable") for r in rs) or any(r.get("joint_path_length") for r in rs):
            entry["mean_unreachable_viewpoints"] = float(np.mean([r.get("unreachable", 0) for r in rs]))
            entry["mean_joint_path_length"] = float(np.mean([r.get("joint_path_length", 0.0) for r in rs]))
        if any("orientation_error_deg" in r for r in rs):
            errs = [r["orientation_error_deg"] for r in rs if r.get("orientation_error_deg") is not None]
            entry["orientation_error_deg"] = mean_ci(errs)
        out["methods"][method] = entry
    return out


def scene_counts(records: Sequence[dict], scene_key: str, placed_key: str, asked_key: str) -> dict | None:
    """How many objects each scene of a study got (``placed_key``) of those asked (``asked_key``): per scene,
    the mean, and the scenes that got fewer (large objects left out). None for records without them."""
    per: dict[int, tuple[int, int]] = {}
    for r in records:
        if placed_key in r:
            per[int(r[scene_key])] = (int(r[placed_key]), int(r.get(asked_key, r[placed_key])))
    if not per:
        return None
    placed = [p for p, _ in per.values()]
    return {
        "per_scene": {str(k): per[k][0] for k in sorted(per)},
        "mean": float(np.mean(placed)),
        "mean_asked": float(np.mean([a for _, a in per.values()])),
        "scenes_short": sum(p < a for p, a in per.values()),
    }


def _fmt(ci: dict, digits: int = 2) -> str:
    if ci["mean"] is None:
        return "-"
    if ci["ci95"] is None or not np.isfinite(ci["ci95"]):
        return f"{ci['mean']:.{digits}f}"
    return f"{ci['mean']:.{digits}f} ± {ci['ci95']:.{digits}f}"


NAMES = {
    "static": "Static",
    "random": "Random",
    "gmi": "Greedy MI",
    "nvp": "NVP",
    "nvp-occlusion": "NVP, occlusion-aware",
}


def markdown_table(agg: dict, title: str, unit: str = "episodes") -> str:
    """The paper's layout (rows: true hypothesis; columns: predicted %, then average costs)."""
    labels = agg["hypotheses"]
    short = [
        ("H(∅)" if l == "null" else "H(" + l.split("@", 1)[1].replace("yaw", "").replace(",roll", "/") + "°)")
        for l in labels
    ]
    head = (
        "| method | true | "
        + " | ".join(f"pred {s}" for s in short)
        + " | measurements | movement | decision cost | total cost |"
    )
    lines = [f"### {title}", "", head, "|" + " --- |" * (len(labels) + 6)]
    for method, e in agg["methods"].items():
        for t, lab in enumerate(labels):
            row = e["confusion_percent"][t]
            pt = e["per_true_hypothesis"][lab]
            lines.append(
                f"| {NAMES.get(method, method)} | {short[t]} | "
                + " | ".join(f"{v:.1f}" for v in row)
                + f" | {_fmt(pt['measurements'])} | {_fmt(pt['movement'])} | {_fmt(pt['decision_cost'])} "
                f"| {_fmt(pt['total_cost'])} |"
            )
        lines.append(
            f"| {NAMES.get(method, method)} | **overall** | "
            + " | ".join("" for _ in labels)
            + f" | {e['mean_measurements']:.2f} | {e['mean_movement']:.2f} | {e['mean_decision_cost']:.2f} "
            f"| **{_fmt(e['overall_total_cost'])}** |"
        )
    lines += ["", "Overall average total cost (95 % CI), accuracy, episodes:", ""]
    for method, e in agg["methods"].items():
        extra = ""
        if "mean_unreachable_viewpoints" in e:
            extra = (
                f"; unreachable viewpoints per episode {e['mean_unreachable_viewpoints']:.2f}, joint-space path "
                f"{e['mean_joint_path_length']:.2f} rad"
            )
        if "orientation_error_deg" in e:
            extra += f"; orientation error {_fmt(e['orientation_error_deg'], 1)}°"
        lines.append(
            f"- {NAMES.get(method, method)}: {_fmt(e['overall_total_cost'])}, accuracy "
            f"{100 * e['accuracy']:.1f} %, {e['episodes']} {unit}{extra}"
        )
    return "\n".join(lines) + "\n"


def plot_study(agg: dict, path: Path, title: str) -> None:
    """Overall total cost per method (95 % CI) and each method's confusion matrix."""
    import matplotlib  # heavy: only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    methods = list(agg["methods"])
    n = len(methods)
    fig, axes = plt.subplots(1, n + 1, figsize=(3.6 * (n + 1), 3.6))
    means = [agg["methods"][m]["overall_total_cost"]["mean"] for m in methods]
    cis = [agg["methods"][m]["overall_total_cost"]["ci95"] or 0 for m in methods]
    axes[0].bar([NAMES.get(m, m) for m in methods], means, yerr=cis, capsize=4, color="tab:blue")
    axes[0].set_ylabel("overall average total cost")
    axes[0].set_title(title, fontsize=9)
    axes[0].tick_params(axis="x", labelsize=8)
    labels = agg["hypotheses"]
    for ax, m in zip(axes[1:], methods):
        C = np.array(agg["methods"][m]["confusion_percent"])
        ax.imshow(C, vmin=0, vmax=100, cmap="Blues")
        ax.set_title(f"{NAMES.get(m, m)}: true (rows) × decided (%)", fontsize=8)
        ticks = np.arange(len(labels))
        short = ["∅" if l == "null" else l.split("@", 1)[1].replace("yaw", "") for l in labels]
        if len(labels) <= 9:
            ax.set_xticks(ticks, short, fontsize=6)
            ax.set_yticks(ticks, short, fontsize=6)
            for i in range(len(labels)):
                for j in range(len(labels)):
                    if C[i, j] >= 1:
                        ax.text(
                            j,
                            i,
                            f"{C[i, j]:.0f}",
                            ha="center",
                            va="center",
                            fontsize=5,
                            color="white" if C[i, j] > 50 else "black",
                        )
        else:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

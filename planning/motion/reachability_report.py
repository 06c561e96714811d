"""Writing a reachability sweep: JSON, Markdown summary and PNG plots."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from nvp.io import atomic_write_json, atomic_write_text, to_jsonable
from nvp.scene import Table
from planning.motion.object_reach import ObjectReach
from planning.motion.reachability import ViewpointReach


def markdown_summary(summary: dict, rows: Sequence[ViewpointReach], center: np.ndarray, header: str = "") -> str:
    lines = [
        "# Reachability report",
        "",
        header,
        "",
        f"Object centroid: ({center[0]:.3f}, {center[1]:.3f}, {center[2]:.3f}) m (world). "
        f"{summary['viewpoints']} planning viewpoints in the upper hemisphere.",
        "",
        "| radius (m) | IK success (%) | reachable + collision-free (%) | mean manipulability | median IK time (ms) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for k in summary["reach_percent_by_radius"]:
        m = summary["mean_manipulability_by_radius"][k]
        lines.append(
            f"| {k} | {summary['ik_success_percent_by_radius'][k]:.1f} | {summary['reach_percent_by_radius'][k]:.1f} "
            f"| {'-' if m is None else f'{m:.4f}'} | {summary['median_ik_time_ms_by_radius'][k]:.1f} |"
        )
    lines += [
        "",
        f"Reachable at some radius: {summary['reachable_at_some_radius_percent']:.1f} % of the viewpoints.",
        "",
        "| viewpoint | azimuth (°) | elevation (°) | best radius (m) | smallest radius (m) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for i in range(summary["viewpoints"]):
        r0 = next(r for r in rows if r.viewpoint == i)
        b, s = summary["best_radius_by_viewpoint"][str(i)], summary["smallest_radius_by_viewpoint"][str(i)]
        best, smallest = "-" if b is None else b, "-" if s is None else s
        lines.append(f"| {i} | {r0.azimuth_deg:.0f} | {r0.elevation_deg:.0f} | {best} | {smallest} |")
    return "\n".join(lines) + "\n"


def object_table(objects: Sequence[ObjectReach], database: str = "") -> str:
    """The Markdown table of which objects the arm can see whole, at their viewing radii."""
    if not objects:
        return ""
    lines = [
        "## Objects of the database" + (f" ({database})" if database else ""),
        "",
        "Each object resting upright at the position (its own centroid height), viewed from its viewing "
        "radius (the distance at which its bounding sphere fits the camera's narrower field of view, "
        "with the margin, and never below the working radius); its bounding box is an obstacle.",
        "",
        "| object | size (m) | bounding radius (m) | viewing radius (m) | upper viewsphere reached (%) | verdict |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for o in objects:
        lines.append(
            f"| {o.name} | {o.size_m:.3f} | {o.bounding_radius:.3f} | {o.viewing_radius:.3f} "
            f"| {o.reach_percent:.1f} | {o.verdict} |"
        )
    return "\n".join(lines) + "\n"


def plot_viewsphere(rows: Sequence[ViewpointReach], radii: Sequence[float], path: Path, title: str = "") -> None:
    """One polar panel per radius: azimuth around, 90° − elevation outwards, green = reachable."""
    import matplotlib  # heavy: only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    n = len(radii)
    fig, axes = plt.subplots(1, n, subplot_kw={"projection": "polar"}, figsize=(3.2 * n, 3.6))
    axes = np.atleast_1d(axes)
    for ax, rho in zip(axes, radii):
        sel = [r for r in rows if abs(r.radius - rho) < 1e-9]
        colors = ["tab:green" if r.reachable else ("tab:orange" if r.ik_success else "tab:red") for r in sel]
        ax.scatter([np.radians(r.azimuth_deg) for r in sel], [90 - r.elevation_deg for r in sel], c=colors, s=28)
        ax.set_rmax(90)
        ax.set_yticks([30, 60, 90])
        ax.set_yticklabels(["60°", "30°", "0°"], fontsize=7)
        ax.set_title(f"ρ = {rho:g} m: {100 * np.mean([r.reachable for r in sel]):.0f} %", fontsize=10)
        ax.tick_params(labelsize=7)
    fig.suptitle(
        (title + "\n" if title else "") + "green: reachable, orange: IK ok but in collision, red: IK failed "
        "(azimuth 0° = world +x, the robot's forward)",
        fontsize=8,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_heatmap(grid_xy: np.ndarray, values: np.ndarray, table: Table, path: Path, label: str) -> None:
    """Table-top heat map of a per-position value (percent)."""
    import matplotlib  # heavy: only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    xs, ys = np.unique(grid_xy[:, 0]), np.unique(grid_xy[:, 1])
    V = np.full((len(ys), len(xs)), np.nan)
    for (x, y), v in zip(grid_xy, values):
        V[np.searchsorted(ys, y), np.searchsorted(xs, x)] = v
    fig, ax = plt.subplots(figsize=(5, 6))
    lo = np.asarray(table.center_xy) - np.asarray(table.size_xy) / 2
    hi = np.asarray(table.center_xy) + np.asarray(table.size_xy) / 2
    dx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.05
    dy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.05
    im = ax.imshow(
        V,
        origin="lower",
        extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy),
        vmin=0,
        vmax=100,
        cmap="viridis",
        aspect="equal",
    )
    ax.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]], "k-", lw=1)
    ax.plot([0], [0], "r^", ms=10)
    ax.annotate("robot base", (0, 0), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_xlim(min(-0.1, lo[0] - 0.05), hi[0] + 0.05)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    fig.colorbar(im, ax=ax, label=label)
    ax.set_title("table-top reachability")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def object_summary(o: ObjectReach) -> dict:
    """One object's row of the JSON report."""
    return {
        "name": o.name,
        "size_m": o.size_m,
        "bounding_radius_m": o.bounding_radius,
        "viewing_radius_m": o.viewing_radius,
        "center": list(o.center),
        "reach_percent": o.reach_percent,
        "reachable_viewpoints": list(o.reachable),
        "within_depth_range": o.within_depth_range,
        "sees_whole": o.sees_whole,
        "verdict": o.verdict,
    }


def write_position_report(
    out: Path,
    rows: Sequence[ViewpointReach],
    summary: dict,
    center: np.ndarray,
    header: str,
    objects: Sequence[ObjectReach] = (),
    database: str = "",
) -> None:
    """reachability.json, summary.md (with the objects' table when ``objects`` are given) and viewsphere.png."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(
        out / "reachability.json", {"center": center, "summary": summary, "rows": [to_jsonable(r) for r in rows]}
    )
    text = markdown_summary(summary, rows, center, header)
    if objects:
        text += "\n" + object_table(objects, database)
    atomic_write_text(out / "summary.md", text)
    plot_viewsphere(
        rows,
        summary["radii"],
        out / "viewsphere.png",
        f"object at ({center[0]:.2f}, {center[1]:.2f}, {center[2]:.2f}) m",
    )

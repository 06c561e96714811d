"""Writing a reachability sweep: JSON, Markdown summary and PNG plots."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nvp.io import atomic_write_json, atomic_write_text, to_jsonable
from nvp.scene import Table
from planning.motion.base_placement import BaseCandidate, Placement, placement_summary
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
        "(azimuth 0° = world +x)",
        fontsize=8,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _percent_grid(ax: Any, V: np.ndarray, xs: np.ndarray, ys: np.ndarray, half: float, table: Table) -> Any:
    """Draws (Y, X) percentages over grid centres ``xs``, ``ys`` (cells of half-width ``half`` when
    a direction has one centre) with the table's outline; returns the image (for a colour bar)."""
    dx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else half
    dy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else half
    im = ax.imshow(
        V,
        origin="lower",
        extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy),
        vmin=0,
        vmax=100,
        cmap="viridis",
        aspect="equal",
    )
    lo = np.asarray(table.center_xy) - np.asarray(table.size_xy) / 2
    hi = np.asarray(table.center_xy) + np.asarray(table.size_xy) / 2
    ax.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]], "k-", lw=1)
    return im


def plot_heatmap(
    grid_xy: np.ndarray,
    values: np.ndarray,
    table: Table,
    path: Path,
    label: str,
    base_xy: tuple[float, float] = (0.0, 0.0),
) -> None:
    """Table-top heat map of a per-position value (percent); the robot base at ``base_xy``."""
    import matplotlib  # heavy: only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    xs, ys = np.unique(grid_xy[:, 0]), np.unique(grid_xy[:, 1])
    V = np.full((len(ys), len(xs)), np.nan)
    for (x, y), v in zip(grid_xy, values):
        V[np.searchsorted(ys, y), np.searchsorted(xs, x)] = v
    fig, ax = plt.subplots(figsize=(5, 6))
    im = _percent_grid(ax, V, xs, ys, 0.05, table)
    lo = np.asarray(table.center_xy) - np.asarray(table.size_xy) / 2
    hi = np.asarray(table.center_xy) + np.asarray(table.size_xy) / 2
    ax.plot([base_xy[0]], [base_xy[1]], "r^", ms=10)
    ax.annotate("robot base", base_xy, textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_xlim(min(base_xy[0] - 0.1, lo[0] - 0.05), hi[0] + 0.05)
    ax.set_ylim(min(base_xy[1] - 0.1, lo[1] - 0.05), max(base_xy[1] + 0.1, hi[1] + 0.05))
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
        (header.split(";")[0] + "\n" if header else "")
        + f"object at ({center[0]:.2f}, {center[1]:.2f}, {center[2]:.2f}) m",
    )


def plot_base_heatmap(placement: Placement, table: Table, path: Path, title: str = "") -> None:
    """Heat map over base positions: % of the viewpoints reached at the radius from each.

    Cells are the grid's base positions (the best heading of each when several were tried);
    grey crosses: the base touches the table; grey dots: out of reach. The object, the best
    base (star, with its heading) and the default base (triangle) are marked.
    """
    import matplotlib  # heavy: only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    cands = placement.candidates
    xs = np.unique(np.round([c.x for c in cands], 9))
    ys = np.unique(np.round([c.y for c in cands], 9))
    V = np.full((len(ys), len(xs)), np.nan)
    for c in cands:
        if c.status != "swept":
            continue
        i, j = np.searchsorted(ys, round(c.y, 9)), np.searchsorted(xs, round(c.x, 9))
        V[i, j] = max(c.reach_percent, 0.0 if np.isnan(V[i, j]) else V[i, j])
    fig, ax = plt.subplots(figsize=(6, 6.5))
    im = _percent_grid(ax, V, xs, ys, placement.config.step / 2, table)
    for status, marker in (("base touches the table", "x"), ("out of reach", ".")):
        pts = [(c.x, c.y) for c in cands if c.status == status]
        if pts:
            ax.plot(*np.array(pts).T, marker, color="0.6", ls="none", ms=6, label=status)
    cx, cy, _ = placement.center
    ax.plot([cx], [cy], "o", color="tab:red", ms=7, label="object")
    best, default = placement.best, placement.default
    ax.plot(
        [default.x], [default.y], "^", color="tab:orange", ms=10, label=f"default base {default.reach_percent:.0f} %"
    )
    ax.plot([best.x], [best.y], "*", color="tab:red", ms=14, label=f"best base {best.reach_percent:.0f} %")
    ax.arrow(best.x, best.y, 0.12 * np.cos(best.yaw), 0.12 * np.sin(best.yaw), color="tab:red", width=0.004)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.legend(fontsize=7, loc="upper right")
    fig.colorbar(
        im, ax=ax, label=f"% of the {placement.n_viewpoints} viewpoints reached at ρ = {placement.config.radius:g} m"
    )
    ax.set_title(title or "base placement", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def placement_markdown(placement: Placement, header: str = "", top: int = 10) -> str:
    """The Markdown report of a base-placement search: the best and default bases, the top candidates."""
    s = placement_summary(placement)
    best, default = placement.best, placement.default

    def pose(c: BaseCandidate) -> str:
        return f"({c.x:.2f}, {c.y:.2f}) m, yaw {np.degrees(c.yaw):.0f}°"

    lines = [
        "# Base placement",
        "",
        header,
        "",
        f"Object centroid ({s['center'][0]:.3f}, {s['center'][1]:.3f}, {s['center'][2]:.3f}) m; "
        f"{s['viewpoints']} planning viewpoints at ρ = {s['radius_m']:g} m"
        + (
            f" (the IK warm-started through {', '.join(f'{r:g}' for r in s['warm_radii_m'])} m first)"
            if s["warm_radii_m"]
            else ""
        )
        + f". Grid: {s['step_m']:g} m steps, "
        f"{s['extent_m']:g} m around the table's near side and sides, heading to the object "
        f"(offsets {', '.join(f'{v:g}°' for v in s['yaw_offsets_deg'])}): {s['candidates']} base poses, "
        f"{s['swept']} swept, {s['base_touches_table']} with the base touching the table, "
        f"{s['out_of_reach']} out of reach; at {s['ready_in_collision']} of the swept ones the profile's ready "
        "pose collides (an episode cannot start there: ranked last).",
        "",
        f"**Best base: {pose(best)}: {best.reach_percent:.1f} % of the viewpoints reached**"
        + (" (the default base)" if best.default else "")
        + ".",
        "",
        f"Default base {pose(default)}: "
        + (f"{default.reach_percent:.1f} %." if default.status == "swept" else f"{default.status}."),
        "",
        "| rank | base x (m) | base y (m) | yaw (°) | reached (%) | IK success (%) | mean manipulability "
        "| ready pose free |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    ranked = sorted((c for c in placement.candidates if c.status == "swept"), key=lambda c: c.score(), reverse=True)
    for k, c in enumerate(ranked[:top], 1):
        m = "-" if c.mean_manipulability is None else f"{c.mean_manipulability:.4f}"
        lines.append(
            f"| {k} | {c.x:.2f} | {c.y:.2f} | {np.degrees(c.yaw):.0f} | {c.reach_percent:.1f} "
            f"| {c.ik_success_percent:.1f} | {m} | {'yes' if c.ready_free else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def write_placement_report(out: Path, placement: Placement, table: Table, header: str = "") -> None:
    """placement.json, placement.md and placement_heatmap.png of a base-placement search."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "placement.json", placement_summary(placement))
    atomic_write_text(out / "placement.md", placement_markdown(placement, header))
    plot_base_heatmap(placement, table, out / "placement_heatmap.png", header.split(";")[0])

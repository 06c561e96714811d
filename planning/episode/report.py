"""Turning an episode log into results: per-object costs against the truth, JSON, figures.

Per object (the paper's accounting): measurement cost = g₀ × measurements incorporated into
its belief, movement = great-circle length of the policy's moves for it, decision cost =
λ·J_D(decided, true) when the truth is known; total = the three added.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from nvp.geometry import matrix_to_quaternion, quaternion_distance
from nvp.scene import Scene
from perception.objects import ObjectDatabase
from planning.episode.detection_stack import DetectionStack
from planning.episode.episode import EpisodeLog
from robot._quiet import import_pybullet, quiet_c_output
from robot.description import RobotConfig
from robot.profile import PROFILE_DIR, SHIPPED, load_profile
from robot.world import PyBulletWorld

MATCH_RADIUS = 0.08  # m, a track matches the true object whose centre is nearest within this (x, y)


def true_hypothesis(stack: DetectionStack, name: str, pose: np.ndarray) -> int:
    """Index of the hypothesis closest to an object's truth (its class and nearest orientation bin)."""
    return stack.hypotheses.nearest(name, np.asarray(pose)[:3, :3])


def match_truth(log: EpisodeLog, scene: Scene) -> dict[int, int]:
    """Greedy one-to-one matching of tracks to scene objects by (x, y) distance."""
    pairs = []
    for oid in log.tracks:
        c = log.grid.object_centroid(oid)[:2]
        for k, obj in enumerate(scene.objects):
            d = float(np.linalg.norm(obj.position[:2] - c))
            if d <= MATCH_RADIUS:
                pairs.append((d, oid, k))
    out: dict[int, int] = {}
    used: set[int] = set()
    for _, oid, k in sorted(pairs):
        if oid not in out and k not in used:
            out[oid] = k
            used.add(k)
    return out


def episode_results(log: EpisodeLog, stack: DetectionStack, scene: Scene | None = None) -> dict[str, Any]:
    """JSON-ready results: per-object costs and decisions, totals, the truth when known."""
    g0 = float(stack.problem.g0)
    hyps = stack.hypotheses
    matched = match_truth(log, scene) if scene is not None else {}
    objects = []
    for oid, tr in sorted(log.tracks.items()):
        # the final estimate: the decided class at the refined pose's orientation bin (the decision
        # itself unless the refinement converged)
        estimate = tr.decided if tr.estimate is None else tr.estimate
        rec = {
            "id": oid,
            "centroid": log.grid.object_centroid(oid).round(4).tolist(),
            "decision": None if tr.decided is None else hyps[tr.decided].label,
            "decided_index": tr.decided,
            "interest": None if tr.decided is None else not hyps[tr.decided].is_null,
            "measurements": tr.measurements,
            "measurement_cost": g0 * tr.measurements,
            "movement": round(tr.movement, 6),
            "path": tr.path,
            "unreachable_viewpoints": tr.unreachable,
            "beliefs": [b.round(6).tolist() for b in tr.beliefs],
            "pose": None if tr.pose is None else np.round(tr.pose, 6).tolist(),
            "refine": tr.refine_info,
            "estimate_index": estimate,
            "estimate": None if estimate is None else hyps[estimate].label,
            "truth": None,
            "decision_cost": None,
            "estimate_decision_cost": None,
        }
        if scene is not None and oid in matched:
            obj = scene.objects[matched[oid]]
            t = true_hypothesis(stack, obj.name, obj.pose)
            rec["truth"] = {"object_index": matched[oid], "name": obj.name, "hypothesis": hyps[t].label, "index": t}
            if tr.decided is not None:
                rec["decision_cost"] = float(stack.problem.decision_cost[tr.decided, t])
                rec["estimate_decision_cost"] = float(stack.problem.decision_cost[estimate, t])
                if tr.pose is not None and hyps[t].cls == hyps[tr.decided].cls:
                    q_true = matrix_to_quaternion(np.asarray(obj.pose)[:3, :3])
                    rec["orientation_error_deg"] = float(
                        np.degrees(quaternion_distance(q_true, matrix_to_quaternion(tr.pose[:3, :3])))
                    )
                    rec["position_error_m"] = float(np.linalg.norm(tr.pose[:3, 3] - obj.position))
        rec["total_cost"] = rec["measurement_cost"] + rec["movement"] + (rec["decision_cost"] or 0.0)
        rec["estimate_total_cost"] = rec["measurement_cost"] + rec["movement"] + (rec["estimate_decision_cost"] or 0.0)
        objects.append(rec)
    missed = []
    if scene is not None:
        seen = set(matched.values())
        missed = [
            {"object_index": k, "name": o.name, "interest": o.name in hyps.interest}
            for k, o in enumerate(scene.objects)
            if k not in seen
        ]
    totals = {
        k: float(sum(o[k] or 0.0 for o in objects))
        for k in ("measurement_cost", "movement", "decision_cost", "total_cost")
    }
    totals["measurements"] = int(sum(o["measurements"] for o in objects))
    return {
        "objects": objects,
        "missed": missed,
        "totals": totals,
        "summary": {
            "objects_seen": len(objects),
            "decided": sum(o["decision"] is not None for o in objects),
            "decided_interest": sum(bool(o["interest"]) for o in objects),
            "correct": sum(o["truth"] is not None and o["decided_index"] == o["truth"]["index"] for o in objects),
            "estimates_correct": sum(
                o["truth"] is not None and o["estimate_index"] == o["truth"]["index"] for o in objects
            ),
            "with_truth": sum(o["truth"] is not None for o in objects),
            "missed": len(missed),
            "wall_s": round(log.wall_s, 3),
            "joint_path_length": round(log.joint_path_length, 4),
            "explore_moves": log.explore_moves,
            "explored_fraction": round(log.grid.explored_fraction(), 4),
            "stop_reason": log.stop_reason,
        },
    }


def robot_record(config: RobotConfig) -> dict[str, Any]:
    """What a run records of its arm: the profile (name, and the spec that loads it again: a
    shipped name or the profile file), the base (x, y, yaw, z) and the held joints' values."""
    p = config.profile
    shipped = p.name in SHIPPED and p.path == str(PROFILE_DIR / f"{p.name}.toml")
    return {
        "profile": p.name,
        "spec": p.name if shipped else p.path,
        "description": p.description,
        "joints": list(p.joints),
        "base": [round(v, 6) for v in config.base],
        "held": {k: round(v, 6) for k, v in sorted(config.held_values.items())},
    }


def robot_from_record(record: dict[str, Any] | None) -> RobotConfig:
    """The RobotConfig a :func:`robot_record` describes (None: the default PR2)."""
    if not record:
        return RobotConfig()
    x, y, yaw, z = (float(v) for v in record["base"])
    return RobotConfig(
        load_profile(record["spec"]),
        base_xy=(x, y),
        base_yaw=yaw,
        base_z=z,
        held=tuple(sorted((str(k), float(v)) for k, v in record.get("held", {}).items())),
    )


# ----------------------------------------------------------------------------------- figures
def _mpl() -> Any:
    """matplotlib's pyplot on the Agg backend."""
    import matplotlib  # heavy: only when a figure is made

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    return plt


def plot_beliefs(results: dict[str, Any], labels: list[str], path: Path) -> None:
    """Belief over measurements, one panel per object."""
    plt = _mpl()
    objs = [o for o in results["objects"] if o["beliefs"]]
    n = max(1, len(objs))
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.9 * rows), squeeze=False)
    for ax in axes.ravel()[len(objs) :]:
        ax.axis("off")
    for ax, o in zip(axes.ravel(), objs):
        B = np.array(o["beliefs"])
        steps = np.arange(1, len(B) + 1)
        for m in range(B.shape[1]):
            ax.plot(steps, B[:, m], marker="o", ms=3, label=labels[m])
        truth = f", truth {o['truth']['hypothesis']}" if o.get("truth") else ""
        ax.set_title(f"object {o['id']}: {o['decision']}{truth}", fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("measurement", fontsize=8)
        ax.set_ylabel("p(H)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes.ravel()[0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_paths(results: dict[str, Any], directions: np.ndarray, path: Path) -> None:
    """Each object's sequence of viewpoints on the viewsphere (azimuth around, 90° − elevation out)."""
    plt = _mpl()
    objs = [o for o in results["objects"] if o["path"]]
    n = max(1, len(objs))
    cols = min(4, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(
        rows, cols, subplot_kw={"projection": "polar"}, figsize=(3.2 * cols, 3.4 * rows), squeeze=False
    )
    az = np.arctan2(directions[:, 1], directions[:, 0])
    r = 90 - np.degrees(np.arcsin(np.clip(directions[:, 2], -1, 1)))
    for ax in axes.ravel()[len(objs) :]:
        ax.axis("off")
    for ax, o in zip(axes.ravel(), objs):
        ax.scatter(az, r, s=8, c="lightgrey")
        if o["unreachable_viewpoints"]:
            u = np.array(o["unreachable_viewpoints"])
            ax.scatter(az[u], r[u], s=20, c="tab:red", marker="x", label="unreachable")
        p = np.array(o["path"])
        ax.plot(az[p], r[p], "-o", c="tab:blue", ms=4)
        ax.scatter(az[p[0]], r[p[0]], s=40, c="tab:green", zorder=3, label="first")
        ax.set_rmax(90)
        ax.set_yticks([30, 60, 90])
        ax.set_yticklabels(["60°", "30°", "0°"], fontsize=6)
        ax.tick_params(labelsize=6)
        ax.set_title(f"object {o['id']} ({o['measurements']} measurements)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_scene_picture(
    results: dict[str, Any],
    scene: Scene | None,
    db: ObjectDatabase,
    path: Path,
    robot_q: np.ndarray | None = None,
    robot: RobotConfig | None = None,
) -> None:
    """A picture like the paper's Fig. 7: decided objects of interest green (drawn at their
    estimated pose), others red, undecided grey; rendered with pybullet's CPU renderer.

    The arm drawn is ``robot``, else the one the results record (``results["robot"]``,
    :func:`robot_record`), else the default PR2; at ``robot_q`` if given."""
    plt = _mpl()
    p = import_pybullet()
    world = PyBulletWorld(robot or robot_from_record(results.get("robot")))
    try:
        cid = world.cid
        if robot_q is not None:
            world.set_configuration(robot_q)
        table = scene.table if scene is not None else None
        if table is not None:
            t = table
            world.add_box(
                "table",
                np.array([t.center_xy[0], t.center_xy[1], t.height - t.thickness / 2]),
                np.array([t.size_xy[0] / 2, t.size_xy[1] / 2, t.thickness / 2]),
                np.eye(3),
                (0.6, 0.45, 0.3, 1),
            )
        matched = {o["truth"]["object_index"]: o for o in results["objects"] if o.get("truth")}
        if scene is not None:
            for k, obj in enumerate(scene.objects):
                o = matched.get(k)
                color: tuple[float, float, float, float]
                if o is None or o["decision"] is None:
                    color = (0.6, 0.6, 0.6, 1.0)
                elif o["interest"]:
                    color = (0.55, 0.85, 0.55, 0.35)  # the true object, faint; the estimate drawn below
                else:
                    color = (0.85, 0.15, 0.15, 1.0)
                v, f = db.mesh(obj.name)
                world.add_mesh(obj.name, v, f, np.asarray(obj.pose), color)
        for o in results["objects"]:
            if o["interest"] and o["pose"] is not None:
                cls = o["decision"].split("@")[0]
                v, f = db.mesh(cls)
                world.add_mesh(f"estimate-{o['id']}", v, f, np.asarray(o["pose"]), (0.1, 0.8, 0.1, 1))
        center = (
            np.array([*scene.table.center_xy, scene.table.height]) if scene is not None else np.array([0.7, -0.2, 0.65])
        )
        view = p.computeViewMatrix([center[0] - 0.75, center[1] - 0.55, center[2] + 0.75], center.tolist(), [0, 0, 1])
        proj = p.computeProjectionMatrixFOV(50, 4 / 3, 0.05, 5.0)
        with quiet_c_output():
            _, _, rgb, _, _ = p.getCameraImage(640, 480, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=cid)
        img = np.reshape(np.asarray(rgb, dtype=np.uint8), (480, 640, 4))[:, :, :3]
        fig, ax = plt.subplots(figsize=(8, 6))
        ax.imshow(img)
        ax.axis("off")
        ax.set_title(
            "green: decided of interest (estimated pose, solid; truth faint), red: not of interest, "
            "grey: undecided or unseen",
            fontsize=8,
        )
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
    finally:
        world.close()

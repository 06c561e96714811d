"""Planners compared on the same cluttered tables (issue 16): per planner the detection rates, both
cost accountings, measurements, movement and time, with 95 % intervals; and the paired differences
of each planner against the sequential one over the episodes they share (same set-up, repetition
and seed), with which of them are significant.

Intervals: means ± 1.96·s/√n over objects (as the paper's tables); rates ± the normal (Wald)
interval of a proportion; paired differences per episode (the episode's mean over its objects)
± the t interval of their mean. A difference is *significant* when its 95 % interval excludes 0
(for the rates: a two-proportion z-test at 5 %).

Each decision is scored twice: as the hypothesis the policy decided, and as the final estimate (the
decided class at the orientation bin of the ICP-refined pose, ``estimate_index``; the paper: "the
final decision includes both a class and a continuous pose estimate"). Records from before the
estimate was kept have only the first; their summaries leave the estimate's figures out.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import stats

from planning.episode.detection_stack import DetectionStack
from planning.studies.report import mean_ci

QUANTITIES = (
    ("total_cost", "cost per object, the paper's accounting"),
    ("own_total_cost", "cost per object, ours (only measurements chosen for it)"),
    ("estimate_total_cost", "cost per object, the paper's accounting, yaw of the refined pose"),
    ("own_estimate_total_cost", "cost per object, ours, yaw of the refined pose"),
    ("measurements", "measurements per object (paper's)"),
    ("own_measurements", "measurements per object (ours)"),
    ("movement", "movement per object"),
)


# the final estimates' rates (records from before the estimate have none), beside the decisions'
ESTIMATE_RATES = (
    ("estimate_true_positive", "true positives, yaw of the refined pose"),
    ("estimate_true_negative", "true negatives, final estimates"),
)
RATES = (("true_positive", "true positives"), ("true_negative", "true negatives"), *ESTIMATE_RATES)


def _rate(hits: list[bool]) -> dict[str, Any]:
    n = len(hits)
    if n == 0:
        return {"percent": None, "ci95": None, "n": 0, "k": 0}
    p = float(np.mean(hits))
    return {"percent": 100.0 * p, "ci95": 100.0 * 1.96 * np.sqrt(p * (1 - p) / n), "n": n, "k": int(sum(hits))}


def _objects(records: list[dict], stack: DetectionStack) -> list[dict]:
    """The evaluated objects with a truth match and a decision, with their record's episode key."""
    out = []
    for rec in records:
        for o in rec["objects"]:
            if o["true"] is None or o["decided_index"] is None:
                continue
            out.append(o | {"episode": (rec["setup"], rec["rep"]), "null": stack.hypotheses[o["true"]].is_null})
    return out


def single_object_records(records: list[dict]) -> list[dict]:
    """NVP's lines of a single-object study (Table I) as the comparison's episode records: one
    object per episode, keyed (scene, repetition); both accountings are the same there (every
    measurement was chosen for the one object)."""
    out = []
    for r in records:
        if r["method"] != "nvp":
            continue
        o = {
            "true": r["true"],
            "decided_index": r["decided"],
            "measurements": r["measurements"],
            "own_measurements": r["measurements"],
            "movement": r["movement"],
            "total_cost": r["total_cost"],
            "own_total_cost": r["total_cost"],
        }
        psis = [int(p) for p in r.get("psis", [])]
        out.append(
            {
                "planner": r.get("planner", "sequential"),
                "setup": r["scene"],
                "rep": r["rep"],
                "summary": {"wall_s": r["wall_s"]},
                "objects": [o],
                "plan_s": r.get("plan_s", []),
                "plan_cpu_s": r.get("plan_cpu_s", []),
                "own_psi": {str(k): psis.count(k) for k in sorted(set(psis))},
            }
        )
    return out


def planner_summary(records: list[dict], stack: DetectionStack) -> dict[str, Any]:
    """One planner's figures over its records."""
    objs = _objects(records, stack)
    pos = [o for o in objs if not o["null"]]
    neg = [o for o in objs if o["null"]]
    out: dict[str, Any] = {
        "episodes": len(records),
        "objects": len(objs),
        "true_positive": _rate([o["decided_index"] == o["true"] for o in pos]),
        "true_negative": _rate([stack.hypotheses[o["decided_index"]].is_null for o in neg]),
        "episode_wall_s": mean_ci([r["summary"]["wall_s"] for r in records]),
    }
    if objs and all("estimate_index" in o for o in objs):
        out["estimate_true_positive"] = _rate([o["estimate_index"] == o["true"] for o in pos])
        out["estimate_true_negative"] = _rate([stack.hypotheses[o["estimate_index"]].is_null for o in neg])
    for key, _ in QUANTITIES:
        if all(key in o for o in objs):
            out[key] = mean_ci([float(o[key]) for o in objs])
    for key in ("plan_s", "plan_cpu_s"):
        plan = [s for r in records for s in r.get(key, [])]
        if plan:
            out[key] = {"steps": len(plan), "median": float(np.median(plan)), "max": float(np.max(plan))}
    own = sum(sum(r.get("own_psi", {}).values()) for r in records)
    if own:
        out["own_measurements_psi"] = {
            "measurements": own,
            "psi_none": sum(r.get("own_psi", {}).get("0", 0) for r in records),
            "psi_full": sum(r.get("own_psi", {}).get("15", 0) for r in records),
            # None: the records do not say (the single-object study's lines keep ψ, not z)
            "no_observation": (
                sum(r.get("own_no_observation", 0) for r in records)
                if any("own_no_observation" in r for r in records)
                else None
            ),
        }
    served = np.array([r.get("others_moves", [0, 0]) for r in records]).reshape(-1, 2).sum(axis=0)
    if served[0]:
        out["others_moves"] = {"moves": int(served[0]), "changed": int(served[1])}
    passing = sum(r.get("in_passing", 0) for r in records)
    if passing:
        out["in_passing"] = int(passing)
    pairs = [p for r in records for p in r.get("psi_predicted_measured", [])]
    if pairs:
        a = np.asarray(pairs)
        out["psi_prediction"] = {
            "moves": len(a),
            "agree": float(np.mean(a[:, 0] == a[:, 1])),
            "predicted_none": int(np.sum(a[:, 0] == 0)),
            "measured_none": int(np.sum(a[:, 1] == 0)),
            "both_none": int(np.sum((a[:, 0] == 0) & (a[:, 1] == 0))),
        }
    return out


def _episode_means(records: list[dict], stack: DetectionStack, key: str) -> dict[tuple[int, int], float]:
    by: dict[tuple[int, int], list[float]] = {}
    for o in _objects(records, stack):
        by.setdefault(o["episode"], []).append(float(o[key]))
    return {k: float(np.mean(v)) for k, v in by.items()}


def paired_difference(base: list[dict], other: list[dict], stack: DetectionStack, key: str) -> dict[str, Any] | None:
    """other − base of the per-episode mean of ``key`` over the episodes both have: mean, 95 % t
    interval, n, significant."""
    a, b = _episode_means(base, stack, key), _episode_means(other, stack, key)
    shared = sorted(set(a) & set(b))
    if len(shared) < 2:
        return None
    d = np.array([b[k] - a[k] for k in shared])
    half = float(stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)))
    return {
        "mean": float(d.mean()),
        "ci95": half,
        "n": len(d),
        "significant": bool(abs(d.mean()) > half),
    }


def rate_difference(base: dict[str, Any], other: dict[str, Any]) -> dict[str, Any] | None:
    """other − base of a rate (percent points) with the two-proportion z-test's p-value."""
    if not base["n"] or not other["n"]:
        return None
    p1, p2 = base["k"] / base["n"], other["k"] / other["n"]
    pool = (base["k"] + other["k"]) / (base["n"] + other["n"])
    se = np.sqrt(pool * (1 - pool) * (1 / base["n"] + 1 / other["n"]))
    p_value = 1.0 if se == 0 else float(2 * stats.norm.sf(abs(p2 - p1) / se))
    return {"points": 100.0 * (p2 - p1), "p_value": p_value, "significant": p_value < 0.05}


def compare_planners(records: list[dict], stack: DetectionStack) -> dict[str, Any]:
    """Per planner :func:`planner_summary`; every other planner's differences to ``sequential``
    (``differences``), and the joint planner's to the occlusion planner it builds on
    (``joint_vs_occlusion``: what counting the other objects in view changes)."""
    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(r.get("planner", "sequential"), []).append(r)
    out: dict[str, Any] = {"planners": {p: planner_summary(rs, stack) for p, rs in by.items()}, "differences": {}}
    if "sequential" in by:
        for p in by:
            if p != "sequential":
                out["differences"][p] = _differences(by, out["planners"], "sequential", p, stack)
    if "occlusion" in by and "joint" in by:
        out["joint_vs_occlusion"] = _differences(by, out["planners"], "occlusion", "joint", stack)
    return out


def _differences(
    by: dict[str, list[dict]], summaries: dict[str, Any], base: str, other: str, stack: DetectionStack
) -> dict[str, Any]:
    """``other`` − ``base``: every quantity's paired difference, the rates' and the episode time's."""
    diff: dict[str, Any] = {
        k: paired_difference(by[base], by[other], stack, k)
        for k, _ in QUANTITIES
        if k in summaries[base] and k in summaries[other]
    }
    for rate, _ in RATES:
        if rate in summaries[base] and rate in summaries[other]:
            diff[rate] = rate_difference(summaries[base][rate], summaries[other][rate])
    diff["episode_wall_s"] = _paired_wall(by[base], by[other])
    return diff


def _paired_wall(base: list[dict], other: list[dict]) -> dict[str, Any] | None:
    a = {(r["setup"], r["rep"]): r["summary"]["wall_s"] for r in base}
    b = {(r["setup"], r["rep"]): r["summary"]["wall_s"] for r in other}
    shared = sorted(set(a) & set(b))
    if len(shared) < 2:
        return None
    d = np.array([b[k] - a[k] for k in shared])
    half = float(stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)))
    return {"mean": float(d.mean()), "ci95": half, "n": len(d), "significant": bool(abs(d.mean()) > half)}


def _pm(v: dict[str, Any] | None, digits: int = 2) -> str:
    if v is None or v.get("mean") is None:
        return "–"
    ci = v.get("ci95")
    if ci is None or not np.isfinite(ci):
        return f"{v['mean']:.{digits}f}"
    return f"{v['mean']:.{digits}f} ± {ci:.{digits}f}"


def _rate_text(v: dict[str, Any]) -> str:
    return "–" if v["percent"] is None else f"{v['percent']:.1f} ± {v['ci95']:.1f} % ({v['k']}/{v['n']})"


def comparison_markdown(cmp: dict[str, Any]) -> str:
    """The comparison as a Markdown table (planners as columns) and the differences to sequential."""
    names = list(cmp["planners"])
    rows = [
        ("episodes", [str(cmp["planners"][p]["episodes"]) for p in names]),
        ("objects evaluated", [str(cmp["planners"][p]["objects"]) for p in names]),
        ("true positives (right class and yaw)", [_rate_text(cmp["planners"][p]["true_positive"]) for p in names]),
        ("true negatives", [_rate_text(cmp["planners"][p]["true_negative"]) for p in names]),
    ]
    rows += [
        (label, [_rate_text(cmp["planners"][p][key]) if key in cmp["planners"][p] else "–" for p in names])
        for key, label in ESTIMATE_RATES
        if any(key in cmp["planners"][p] for p in names)
    ]
    rows += [
        (label, [_pm(cmp["planners"][p].get(key)) for p in names])
        for key, label in QUANTITIES
        if any(key in cmp["planners"][p] for p in names)
    ]
    rows.append(("time per episode, s", [_pm(cmp["planners"][p]["episode_wall_s"], 1) for p in names]))
    for key, label in (("plan_s", "wall"), ("plan_cpu_s", "CPU")):
        plan = [cmp["planners"][p].get(key) for p in names]
        rows.append(
            (
                f"planning step (prediction + policy), {label} s: median / max",
                [f"{v['median']:.3f} / {v['max']:.3f} ({v['steps']} steps)" if v else "–" for v in plan],
            )
        )
    own = [cmp["planners"][p].get("own_measurements_psi") for p in names]
    rows.append(
        (
            "own measurements: ψ none / full / no observation",
            [
                f"{v['psi_none']} / {v['psi_full']} / {'–' if v['no_observation'] is None else v['no_observation']} "
                f"of {v['measurements']}"
                if v
                else "–"
                for v in own
            ],
        )
    )
    served = [cmp["planners"][p].get("others_moves") for p in names]
    if any(served):
        rows.append(
            (
                "moves other than the current object's own policy's choice",
                [f"{v['changed']} of {v['moves']}" if v else "–" for v in served],
            )
        )
    passing = [cmp["planners"][p].get("in_passing") for p in names]
    if any(passing):
        rows.append(("objects decided while the camera served another", [str(v) if v else "–" for v in passing]))
    lines = ["| | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    lines += [f"| {label} | " + " | ".join(vals) + " |" for label, vals in rows]
    pairs = [(p, "sequential", diff) for p, diff in cmp["differences"].items()]
    if "joint_vs_occlusion" in cmp:
        pairs.append(("joint", "occlusion", cmp["joint_vs_occlusion"]))
    for p, base, diff in pairs:
        lines += ["", f"Differences {p} − {base} (paired by episode; 95 % intervals):", ""]
        for key, label in QUANTITIES:
            d = diff.get(key)
            if d is not None:
                sig = "significant" if d["significant"] else "not significant"
                lines.append(f"- {label}: {d['mean']:+.2f} ± {d['ci95']:.2f} ({d['n']} episodes, {sig})")
        for rate, label in RATES:
            d = diff.get(rate)
            if d is not None:
                sig = "significant" if d["significant"] else "not significant"
                lines.append(f"- {label}: {d['points']:+.1f} points (p = {d['p_value']:.2f}, {sig})")
        w = diff["episode_wall_s"]
        if w is not None:
            sig = "significant" if w["significant"] else "not significant"
            lines.append(f"- time per episode: {w['mean']:+.1f} ± {w['ci95']:.1f} s ({sig}; wall time, load-dependent)")
        pred = cmp["planners"][p].get("psi_prediction") if base == "sequential" else None
        if pred:
            lines.append(
                f"- ψ̂ at the targets the {p} planner moved to vs the ψ then measured: {pred['moves']} moves, "
                f"{100 * pred['agree']:.0f} % the same state; predicted none {pred['predicted_none']}, "
                f"measured none {pred['measured_none']}, both {pred['both_none']}"
            )
    return "\n".join(lines) + "\n"

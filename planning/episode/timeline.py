"""An episode's state after each of its steps, as the viewer draws it (no drawing here).

From a recorded run (:class:`planning.episode.recording.ViewRecord`): after step k, which object
is under evaluation, each object's state (the colours of the paper's Fig. 7: evaluating,
undecided, of interest, not of interest), the viewpoints of the evaluated object visited and
found unreachable so far, its belief, the step's observation (z, ψ), and the costs so far.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planning.episode.recording import ViewRecord

MATCH_RADIUS = 0.08  # m, as planning.episode.report matches tracks to the truth
MEASURE_KINDS = ("measure", "measure_turned", "measure_unturned")
FOCUS_KINDS = ("measure", "move", "unreachable")  # steps of the object under evaluation (i)
OWN_KINDS = (*FOCUS_KINDS, "decide")  # steps whose object is the one to show
EVALUATING, UNDECIDED, INTEREST, NOT_INTEREST, UNSEEN = "evaluating", "undecided", "interest", "not_interest", "unseen"


@dataclass(frozen=True)
class StepState:
    """The episode after step ``k``.

    Attributes:
        k: the step (index into the step records).
        kind: the step's kind (measure, measure_turned, move, unreachable, decide, explore, ...).
        focus: the object under evaluation (i), or the object just decided; a step about another
            object (measured after turning to it, a failed turn) keeps i (None: none).
        step_object: the object the step itself concerns (None: none).
        step_z: the step's observation z, when it is a measurement (None: no observation, an
            empty or unmatched cloud).
        step_psi: the step's occlusion state ψ, when it is a measurement.
        states: per track id, its state (:data:`EVALUATING`, :data:`UNDECIDED`, :data:`INTEREST`,
            :data:`NOT_INTEREST`); tracks not seen yet are absent.
        decided_pose: per track decided of interest, (4, 4) its estimated pose (when refined).
        visited: the focus object's measured viewpoints so far, in order.
        unreachable: the focus object's viewpoints found unreachable so far.
        belief: (M,) the focus object's latest belief (None: not measured yet).
        measurements: the focus object's measurements so far.
        z: the focus object's latest observation (None: none).
        psi: its occlusion state ψ.
        radius: the focus object's latest viewing radius, m (None: not known yet).
        focus_cost: the focus object's cost so far: g₀·measurements + movement (+ λ·J_D once decided).
        total_cost: every object's cost so far.
        decision: the focus object's decision label (None: undecided).
        decisions: per track decided so far, its decision label.
    """

    k: int
    kind: str
    focus: int | None
    states: dict[int, str]
    step_object: int | None = None
    step_z: int | None = None
    step_psi: int | None = None
    decided_pose: dict[int, np.ndarray] = field(default_factory=dict)
    visited: tuple[int, ...] = ()
    unreachable: tuple[int, ...] = ()
    belief: np.ndarray | None = None
    measurements: int = 0
    z: int | None = None
    psi: int | None = None
    radius: float | None = None
    focus_cost: float = 0.0
    total_cost: float = 0.0
    decision: str | None = None
    decisions: dict[int, str] = field(default_factory=dict)


class Timeline:
    """The state after every step of a recorded run.

    Args:
        record: the run.

    Attributes:
        labels: the hypotheses' labels.
        truth_of: per track id, the index of the scene object it matched (the truth), if any.
        centroid: per track id, (3,) its centroid estimate at the end of the episode.
    """

    def __init__(self, record: ViewRecord) -> None:
        self.record = record
        ep = record.episode
        self.labels: list[str] = list(ep.get("hypotheses", []))
        objs = {int(o["id"]): o for o in ep.get("objects", [])}
        self.objects = objs
        self.truth_of = {oid: int(o["truth"]["object_index"]) for oid, o in objs.items() if o.get("truth")}
        self.centroid = {oid: np.asarray(o["centroid"], dtype=float) for oid, o in objs.items()}
        self.viewpoints = np.asarray(ep.get("viewpoints", []), dtype=float).reshape(-1, 3)
        self._estimate_missing(record.steps)
        self.states = self._replay(record.steps)

    def _estimate_missing(self, steps: list[dict[str, Any]]) -> None:
        """Centroids and truth matches of the objects without a final record (an episode still
        running): the centroid from the latest measurement (the camera faces it at distance ρ)
        or decision, the truth the nearest scene object within :data:`MATCH_RADIUS` in (x, y)."""
        for s in steps:
            oid = s.get("object")
            if oid is None or int(oid) in self.objects:
                continue
            if s.get("kind") == "decide" and s.get("centroid") is not None:
                self.centroid[int(oid)] = np.asarray(s["centroid"], dtype=float)
            elif s.get("kind") in MEASURE_KINDS and s.get("rho") is not None:
                cam = np.asarray(s["camera_pose"], dtype=float)
                self.centroid[int(oid)] = cam[:3, 3] + float(s["rho"]) * cam[:3, 2]
        positions = [np.asarray(o.pose, dtype=float)[:2, 3] for o in self.record.scene.objects]
        for oid, c in self.centroid.items():
            if oid in self.truth_of or not positions:
                continue
            d = [float(np.linalg.norm(p - c[:2])) for p in positions]
            j = int(np.argmin(d))
            if d[j] <= MATCH_RADIUS and j not in self.truth_of.values():
                self.truth_of[oid] = j

    def __len__(self) -> int:
        return len(self.states)

    def __getitem__(self, k: int) -> StepState:
        return self.states[k]

    def _replay(self, steps: list[dict[str, Any]]) -> list[StepState]:
        g0 = self.record.g0
        seen: set[int] = set()
        decided: dict[int, str] = {}
        decided_label: dict[int, str] = {}
        poses: dict[int, np.ndarray] = {}
        visited: dict[int, list[int]] = {}
        unreachable: dict[int, list[int]] = {}
        belief: dict[int, np.ndarray] = {}
        meas: dict[int, int] = {}
        movement: dict[int, float] = {}
        obs: dict[int, tuple[int | None, int]] = {}
        radius: dict[int, float] = {}
        current: int | None = None
        out = []
        for k, s in enumerate(steps):
            kind = str(s.get("kind", ""))
            oid = s.get("object")
            oid = None if oid is None else int(oid)
            if oid is not None:
                seen.add(oid)
                if "movement" in s:
                    movement[oid] = float(s["movement"])
                r = s.get("rho")
                if isinstance(r, (int, float)) and np.isfinite(r):
                    radius[oid] = float(r)
            if kind in FOCUS_KINDS and oid is not None:
                current = oid
            if kind in MEASURE_KINDS and oid is not None:
                visited.setdefault(oid, []).append(int(s["viewpoint"]))
                belief[oid] = np.asarray(s["belief"], dtype=float)
                meas[oid] = int(s.get("measurements", meas.get(oid, 0) + 1))
                obs[oid] = (_int_or_none(s.get("z")), int(s["psi"]))
            if kind == "unreachable" and oid is not None:
                unreachable.setdefault(oid, []).append(int(s["viewpoint"]))
            if kind == "decide" and oid is not None:
                decided[oid] = INTEREST if s.get("interest") else NOT_INTEREST
                decided_label[oid] = str(s.get("decision"))
                meas[oid] = int(s.get("measurements", meas.get(oid, 0)))
                if s.get("interest") and s.get("pose") is not None:
                    poses[oid] = np.asarray(s["pose"], dtype=float)
                if current == oid:
                    current = None
            focus = oid if kind in OWN_KINDS or current is None else current
            states = {j: decided.get(j, UNDECIDED) for j in seen}
            if focus is not None and focus not in decided:
                states[focus] = EVALUATING
            cost = {j: g0 * meas.get(j, 0) + movement.get(j, 0.0) + self._decision_cost(j, decided) for j in seen}
            z, psi = obs.get(focus, (None, None)) if focus is not None else (None, None)
            out.append(
                StepState(
                    k=k,
                    kind=kind,
                    focus=focus,
                    states=states,
                    step_object=oid,
                    step_z=_int_or_none(s.get("z")) if kind in MEASURE_KINDS else None,
                    step_psi=int(s["psi"]) if kind in MEASURE_KINDS else None,
                    decided_pose=dict(poses),
                    visited=tuple(visited.get(focus, ())) if focus is not None else (),
                    unreachable=tuple(unreachable.get(focus, ())) if focus is not None else (),
                    belief=belief.get(focus) if focus is not None else None,
                    measurements=meas.get(focus, 0) if focus is not None else 0,
                    z=z,
                    psi=psi,
                    radius=radius.get(focus) if focus is not None else None,
                    focus_cost=cost.get(focus, 0.0) if focus is not None else 0.0,
                    total_cost=float(sum(cost.values())),
                    decision=decided_label.get(focus) if focus is not None else None,
                    decisions=dict(decided_label),
                )
            )
        return out

    def _decision_cost(self, oid: int, decided: dict[int, str]) -> float:
        """λ·J_D of a decided object against the truth (0 undecided or without a truth)."""
        if oid not in decided:
            return 0.0
        c = self.objects.get(oid, {}).get("decision_cost")
        return float(c) if c is not None else 0.0

    def object_state(self, state: StepState, scene_index: int) -> str:
        """The state of scene object ``scene_index`` after ``state``'s step (:data:`UNSEEN`:
        no track has matched it yet)."""
        for oid, j in self.truth_of.items():
            if j == scene_index and oid in state.states:
                return state.states[oid]
        return UNSEEN


def _int_or_none(value: Any) -> int | None:
    """A step record's z: an int, or None for "no observation" (a cloud the detector could not match)."""
    return None if value is None else int(value)

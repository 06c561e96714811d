"""Fault injection on the simulated arm's wire (pure Python; the node applies it).

A fault specification is a short string, comma-separated ``NAME[:VALUE][@P]`` items, e.g.
``drop_cloud:0.2,delay_cloud:0.5,stall_joint_states:2.0@0.3``. Two kinds of faults:

* **rate faults** — VALUE is the probability per message (per capture for the camera
  faults, per joint-state message for the joint faults, per trajectory for ``arm_ignore``);
  default 1 (every one). ``@P`` is not accepted.
* **valued faults** — VALUE is the fault's size (seconds, radians, a fraction; see
  :data:`FAULTS`), and ``@P`` the probability per opportunity (default 1: every one).

``delay_cloud`` and ``delay_pose`` take a fixed delay ``S`` or a random one ``A-B`` (uniform,
seconds). A pose without its cloud is ``drop_cloud``; a cloud without its pose, ``drop_pose``.
:func:`parse_faults` turns the string into a :class:`FaultSpec` (one clear
:class:`~nvp.errors.InputError` line for a bad one); :class:`FaultInjector` draws, with its own
seeded generator, which fault strikes when, and counts every injection by name.

Not injected here: a real process kill and restart of the simulated arm (``arm_gone`` makes the
node fall silent and come back, which is what the wire sees; the fault-matrix test also kills
and restarts the process) and network partitions between other nodes. A camera clock that is
off the joint states' is ``clock_drift`` (a constant offset) and ``clock_rate`` (an offset that
grows at VALUE seconds per second from the arm's first commanded motion, so that an episode
starts in sync and drifts out); both together add.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from nvp.errors import InputError

# name: (kind, what VALUE is, default VALUE, when it strikes)
FAULTS: dict[str, tuple[str, str, str, str]] = {
    "drop_cloud": ("rate", "probability", "1", "per capture: the pose goes out without its cloud"),
    "drop_pose": ("rate", "probability", "1", "per capture: the cloud goes out without its pose"),
    "dup_cloud": ("rate", "probability", "1", "per capture: the cloud is published twice"),
    "dup_pose": ("rate", "probability", "1", "per capture: the pose is published twice"),
    "reorder": ("rate", "probability", "1", "per capture: held back and published after the next capture"),
    "delay_cloud": ("valued", "seconds (S or A-B)", "0.5", "per capture: the cloud is published late"),
    "delay_pose": ("valued", "seconds (S or A-B)", "0.5", "per capture: the pose is published late"),
    "nan_cloud": ("rate", "probability", "1", "per capture: NaN and inf points in a cloud claiming is_dense"),
    "empty_cloud": ("rate", "probability", "1", "per capture: a cloud with no points"),
    "frame_cloud": ("rate", "probability", "1", "per capture: the cloud in an unknown frame"),
    "big_cloud": ("rate", "probability", "1", "per capture: the cloud tiled beyond fault_big_cloud_points"),
    "fields_cloud": ("rate", "probability", "1", "per capture: fields named u, v, w instead of x, y, z"),
    "stall_joint_states": ("valued", "seconds", "2.0", "per capture: no joint states for S s after it"),
    "missing_joint": ("rate", "probability", "1", "per joint state: the last arm joint left out"),
    "nan_joint": ("rate", "probability", "1", "per joint state: a NaN position"),
    "limit_joint": ("rate", "probability", "1", "per joint state: a position 0.5 rad beyond its upper limit"),
    "arm_stop": ("valued", "fraction of the duration", "0.5", "per trajectory: the arm halts part way"),
    "arm_ignore": ("rate", "probability", "1", "per trajectory: accepted but never executed"),
    "arm_offset": ("valued", "radians", "0.1", "per trajectory: executed with the first joint off by VALUE"),
    "clock_drift": ("valued", "seconds", "-1.0", "always: the camera's stamps run VALUE s off the joint states'"),
    "clock_rate": ("valued", "s per s", "0.1", "always: the camera's stamps drift VALUE s per s from the first motion"),
    "arm_gone": ("valued", "seconds", "5.0", "per trajectory: the arm falls silent for S s (no states, no captures)"),
}

CAMERA_FAULTS = ("drop_cloud", "drop_pose", "dup_cloud", "dup_pose", "reorder")
CLOUD_CORRUPTIONS = ("nan_cloud", "empty_cloud", "frame_cloud", "big_cloud", "fields_cloud")
JOINT_FAULTS = ("missing_joint", "nan_joint", "limit_joint")


@dataclass(frozen=True)
class Fault:
    """One fault of a specification.

    Attributes:
        name: A key of :data:`FAULTS`.
        value: Probability (rate faults) or size (valued faults: the lower end of a random delay).
        high: The upper end of a random delay (``A-B``); equal to ``value`` otherwise.
        probability: Per-opportunity probability of a valued fault (1 for rate faults: ``value`` is it).
    """

    name: str
    value: float
    high: float
    probability: float = 1.0

    def text(self) -> str:
        kind = FAULTS[self.name][0]
        v = f"{self.value:g}" if self.high == self.value else f"{self.value:g}-{self.high:g}"
        return f"{self.name}:{v}" + ("" if kind == "rate" or self.probability == 1.0 else f"@{self.probability:g}")


@dataclass(frozen=True)
class FaultSpec:
    """A parsed fault specification: at most one :class:`Fault` per name."""

    faults: tuple[Fault, ...] = ()

    def get(self, name: str) -> Fault | None:
        return next((f for f in self.faults if f.name == name), None)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def text(self) -> str:
        return ",".join(f.text() for f in self.faults)


def _number(text: str, item: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"fault '{item}': {what} must be a number, got '{text}'") from None
    if not math.isfinite(v):
        raise InputError(f"fault '{item}': {what} must be finite, got '{text}'")
    return v


def _probability(v: float, item: str) -> float:
    if not 0.0 <= v <= 1.0:
        raise InputError(f"fault '{item}': a probability is between 0 and 1, got {v:g}")
    return v


def parse_faults(spec: str) -> FaultSpec:
    """Parses ``NAME[:VALUE][@P],...`` (see the module docstring); '' is no faults.

    Raises:
        InputError: An unknown name, a bad number, a probability outside [0, 1], a negative
            time, ``@P`` on a rate fault or a name given twice — one line naming the item.
    """
    out: list[Fault] = []
    for raw in spec.split(","):
        item = raw.strip()
        if not item:
            continue
        head, _, prob_text = item.partition("@")
        name, _, value_text = head.partition(":")
        name = name.strip()
        if name not in FAULTS:
            raise InputError(f"unknown fault '{name}' in '{item}'; known: {', '.join(FAULTS)}")
        if any(f.name == name for f in out):
            raise InputError(f"fault '{name}' is given twice")
        kind, what, default, _ = FAULTS[name]
        value_text = value_text.strip() or default
        if name in ("delay_cloud", "delay_pose") and "-" in value_text.lstrip("-"):
            a, _, b = value_text.partition("-")
            low, high = _number(a, item, "the delay's low end"), _number(b, item, "the delay's high end")
            if low > high:
                raise InputError(f"fault '{item}': a random delay is LOW-HIGH with LOW ≤ HIGH")
        else:
            low = high = _number(value_text, item, what)
        if kind == "rate":
            if prob_text:
                raise InputError(f"fault '{item}': {name} takes a probability as its value, not @P")
            out.append(Fault(name, _probability(low, item), high))
            continue
        p = _probability(_number(prob_text, item, "@P"), item) if prob_text else 1.0
        if name in ("delay_cloud", "delay_pose", "stall_joint_states", "arm_gone") and low < 0:
            raise InputError(f"fault '{item}': {what} must be ≥ 0")
        if name == "arm_stop" and not 0.0 <= low < 1.0:
            raise InputError(f"fault '{item}': arm_stop's fraction is in [0, 1)")
        out.append(Fault(name, low, high, p))
    return FaultSpec(tuple(out))


def describe_faults() -> str:
    """One line per fault: ``NAME:VALUE`` (what VALUE is, its default) — when it strikes."""
    return "\n".join(f"  {n}:{w.split(' ')[0]} (default {d}) — {when}" for n, (_, w, d, when) in FAULTS.items())


class FaultInjector:
    """Draws the faults of a :class:`FaultSpec` with its own generator and counts them.

    Attributes:
        spec: The faults.
        counts: Injections so far by fault name.
    """

    def __init__(self, spec: FaultSpec, seed: int = 0) -> None:
        self.spec = spec
        self.rng = np.random.default_rng(seed)
        self.counts: Counter[str] = Counter()

    def strikes(self, name: str) -> Fault | None:
        """The fault ``name`` if it strikes at this opportunity (counted), else None."""
        f = self.spec.get(name)
        if f is None:
            return None
        p = f.value if FAULTS[name][0] == "rate" else f.probability
        if p <= 0.0 or (p < 1.0 and self.rng.random() >= p):
            return None
        self.counts[name] += 1
        return f

    def delay(self, fault: Fault) -> float:
        """The delay of a struck ``delay_*`` fault, s (fixed, or uniform in [value, high])."""
        return fault.value if fault.high == fault.value else float(self.rng.uniform(fault.value, fault.high))

    def clock_offset_ns(self, elapsed: float = 0.0) -> int:
        """The camera's stamp offset ``elapsed`` s after the arm's first motion began, ns: ``clock_drift``'s
        constant plus ``clock_rate`` × ``elapsed``; 0 without either. Each call is a capture
        stamped off, counted under each clock fault present."""
        drift, rate = self.spec.get("clock_drift"), self.spec.get("clock_rate")
        for f in (drift, rate):
            if f is not None:
                self.counts[f.name] += 1
        offset = (0.0 if drift is None else drift.value) + (0.0 if rate is None else rate.value * elapsed)
        return int(round(offset * 1e9))


def corrupt_cloud(name: str, points: np.ndarray, big_points: int) -> np.ndarray:
    """The (N, 3) points of a corrupted cloud: ``nan_cloud`` (some NaN, one inf), ``empty_cloud``
    (none) or ``big_cloud`` (the cloud tiled to at least ``big_points``); other corruptions
    (frame, fields) change the message, not the points."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if name == "nan_cloud":
        out = pts.copy() if len(pts) else np.zeros((4, 3))
        out[:: max(1, len(out) // 10)] = np.nan
        out[-1, 0] = np.inf
        return out
    if name == "empty_cloud":
        return np.zeros((0, 3))
    if name == "big_cloud":
        base = pts if len(pts) else np.zeros((1, 3))
        return np.tile(base, (int(np.ceil(big_points / len(base))), 1))[: max(big_points, len(base))]
    return pts


def offset_positions(positions: np.ndarray, offset: float, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(K, n) ``positions`` with joint 0 shifted by ``offset`` rad, ramping from 0 at the first
    point to ``offset`` at the last, clipped inside the limits (the arm ends off its goal)."""
    P = np.array(positions, dtype=float)
    ramp = np.linspace(0.0, 1.0, len(P)) if len(P) > 1 else np.ones(1)
    if not lower[0] + 1e-3 <= P[-1, 0] + offset <= upper[0] - 1e-3:
        offset = -offset  # no room that way: the other way
    P[:, 0] = np.clip(P[:, 0] + offset * ramp, lower[0] + 1e-3, upper[0] - 1e-3)
    return P

"""A flat POMDP (one observed state) as the Cassandra format holds it, and its ``.pomdp`` writer.

:class:`FlatPomdp` is what :func:`planning.formats.cassandra.read_pomdp` returns;
:func:`pomdp_text` / :func:`write_pomdp` write one back as a ``.pomdp`` file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nvp.io import atomic_write_text
from nvp.typing import FloatArray
from planning.model.pomdp import Momdp


@dataclass(frozen=True)
class FlatPomdp:
    """A flat POMDP (reward convention).

    Attributes:
        states, actions, observations: Names.
        transition: (A, S, S) T(s' | s, a). observation: (A, S, Z) O(z | s', a).
        reward: (A, S) expected immediate reward R(s, a).
        discount: γ. start: (S,) b₀. value_sign: +1 for reward files, −1 for cost files.
    """

    states: tuple[str, ...]
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    transition: FloatArray
    observation: FloatArray
    reward: FloatArray
    discount: float
    start: FloatArray
    value_sign: float = 1.0

    def to_momdp(self) -> Momdp:
        """The same problem as a Momdp with one observed state."""
        na = len(self.actions)
        return Momdp(
            self.reward[None, :, :],
            np.ones((1, na), bool),
            np.zeros((1, na), np.int64),
            self.observation,
            self.transition,
            self.discount,
            np.ones(1),
            self.start,
            ("s",),
            self.states,
            self.actions,
            self.observations,
            self.value_sign,
        )


def pomdp_text(problem: FlatPomdp, comment: str = "") -> str:
    """The Cassandra text of a flat POMDP, one entry per line, only the non-zero entries.

    ``T: a : s : s' p`` and ``O: a : s' : z p`` (``O: * : …`` when every action observes alike),
    ``R: a : s : * : * r`` and the start as a distribution; numbers with 17 significant digits, so
    reading the text back gives the same arrays. A cost problem (value_sign −1) is written as
    ``values: cost`` with its costs.
    """
    sign = problem.value_sign
    lines = [f"# {line}" for line in comment.splitlines()] + [
        f"discount: {problem.discount!r}",
        "values: " + ("reward" if sign > 0 else "cost"),
        "states: " + " ".join(problem.states),
        "actions: " + " ".join(problem.actions),
        "observations: " + " ".join(problem.observations),
        "start: " + " ".join(repr(float(p)) for p in problem.start),
        "",
    ]
    s_names, a_names, z_names = problem.states, problem.actions, problem.observations
    t, o = problem.transition, problem.observation
    lines += [f"T: {a_names[a]} : {s_names[s]} : {s_names[e]} {float(t[a, s, e])!r}" for a, s, e in zip(*np.nonzero(t))]
    same = np.all(o == o[0], axis=0)
    for a, e, z in zip(*np.nonzero(o)):
        if not same[e, z]:
            lines.append(f"O: {a_names[a]} : {s_names[e]} : {z_names[z]} {float(o[a, e, z])!r}")
        elif a == 0:
            lines.append(f"O: * : {s_names[e]} : {z_names[z]} {float(o[a, e, z])!r}")
    r = sign * problem.reward
    lines += [f"R: {a_names[a]} : {s_names[s]} : * : * {float(r[a, s])!r}" for a, s in zip(*np.nonzero(r))]
    return "\n".join(lines) + "\n"


def write_pomdp(problem: FlatPomdp, path: str | Path, comment: str = "") -> Path:
    """Writes :func:`pomdp_text` of ``problem`` to ``path`` (atomically); returns the path."""
    out = Path(path)
    atomic_write_text(out, pomdp_text(problem, comment))
    return out

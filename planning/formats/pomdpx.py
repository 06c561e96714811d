"""POMDPX (the XML format of the APPL / SARSOP toolkit) in mixed-observability form.

:func:`write_pomdpx` writes the active-detection problem as the authors did: a fully observed
state variable ``viewpoint`` (the X viewpoints plus an absorbing ``term``), a hidden static
``hypothesis``, one observation variable ``detection`` (Z values), one action variable (moves
``move_v<i>`` then decisions ``decide_<label>``) and one reward variable with rewards = −costs
and the same discount the solver uses, so the C++ SARSOP (``pomdpsol file.pomdpx``) and this
package's solver report comparable values. Moves to masked (unreachable) viewpoints cannot be
left out of a POMDPX action set: they end the episode (go to ``term``) and cost ``MASK_PENALTY``
times the largest cost, so no optimal policy takes them.

:func:`read_pomdpx` reads POMDPX files back, factored ones included (several state variables,
fully observed or hidden, several observation and reward variables, conditional tables of type
TBL with ``*`` and ``-`` instances, ``identity`` and ``uniform``): the fully observed variables'
joint value is the MOMDP's x, the hidden ones' joint value its y
(:mod:`planning.formats.pomdpx_factored`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import numpy.typing as npt

from nvp.errors import ModelFileError
from nvp.io import atomic_write_text
from planning.formats.pomdpx_factored import FileIndex, read_factored
from planning.model.pomdp import ActiveDetectionPomdp, Momdp

MASK_PENALTY = 100.0
VIEW, HYP, OBS, ACT, REW = "viewpoint", "hypothesis", "detection", "action", "reward"


def _fmt(values: npt.ArrayLike) -> str:
    return " ".join(f"{float(v):.10g}" for v in np.ravel(values))


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    e = ET.SubElement(parent, tag, attrib)
    if text is not None:
        e.text = text
    return e


def _cond_prob(parent: ET.Element, var: str, parents: str, entries: list[tuple[str, str]]) -> None:
    cp = _sub(parent, "CondProb")
    _sub(cp, "Var", var)
    _sub(cp, "Parent", parents)
    par = _sub(cp, "Parameter", type="TBL")
    for inst, table in entries:
        e = _sub(par, "Entry")
        _sub(e, "Instance", inst)
        _sub(e, "ProbTable", table)


def pomdpx_text(problem: ActiveDetectionPomdp, description: str | None = None) -> str:
    """The POMDPX document of an active-detection problem (see the module doc)."""
    nx, m, nz = problem.h.shape
    views = [f"v{i}" for i in range(nx)] + ["term"]
    hyps = [f"h{i}" for i in range(m)]
    moves = [f"move_v{i}" for i in range(nx)]
    decides = [f"decide_h{i}" for i in range(m)]
    finite = problem.move_cost[np.isfinite(problem.move_cost)]
    penalty = MASK_PENALTY * max(float(finite.max()), float(problem.decision_cost.max()), 1.0)
    root = ET.Element(
        "pomdpx",
        {
            "version": "0.1",
            "id": "nvp-active-detection",
            "xmlns:xsi": "http://www.w3.org/2001/XMLSchema-instance",
            "xsi:noNamespaceSchemaLocation": "pomdpx.xsd",
        },
    )
    labels = ", ".join(f"h{i}={lab}" for i, lab in enumerate(problem.labels))
    _sub(
        root,
        "Description",
        description
        or (
            f"nvp active object detection: {nx} viewpoints (+ term), {m} hypotheses ({labels}), {nz} observations; "
            f"observation model source: {problem.source}; rewards are minus costs"
        ),
    )
    _sub(root, "Discount", f"{problem.discount:.10g}")
    var = _sub(root, "Variable")
    sv = _sub(var, "StateVar", vnamePrev=f"{VIEW}_0", vnameCurr=f"{VIEW}_1", fullyObs="true")
    _sub(sv, "ValueEnum", " ".join(views))
    sv = _sub(var, "StateVar", vnamePrev=f"{HYP}_0", vnameCurr=f"{HYP}_1", fullyObs="false")
    _sub(sv, "ValueEnum", " ".join(hyps))
    _sub(_sub(var, "ObsVar", vname=OBS), "ValueEnum", " ".join(f"z{i}" for i in range(nz)))
    _sub(_sub(var, "ActionVar", vname=ACT), "ValueEnum", " ".join(moves + decides))
    _sub(var, "RewardVar", vname=REW)
    init = _sub(root, "InitialStateBelief")
    _cond_prob(init, f"{VIEW}_0", "null", [("-", _fmt(np.append(problem.start, 0.0)))])
    _cond_prob(init, f"{HYP}_0", "null", [("-", _fmt(problem.prior))])
    trans = _sub(root, "StateTransitionFunction")
    entries = []
    for a in range(nx):
        for v in range(nx):
            dest = views[a] if problem.mask[a] else "term"
            entries.append((f"{moves[a]} {views[v]} {dest}", "1.0"))
        entries.append((f"{moves[a]} term term", "1.0"))
    entries += [(f"{d} * term", "1.0") for d in decides]
    _cond_prob(trans, f"{VIEW}_1", f"{ACT} {VIEW}_0", entries)
    _cond_prob(trans, f"{HYP}_1", f"{ACT} {HYP}_0", [("* - -", "identity")])
    obs = _sub(root, "ObsFunction")
    entries = [(f"* {views[v]} - -", _fmt(problem.h[v])) for v in range(nx)]
    entries.append(("* term * z0", "1.0"))
    _cond_prob(obs, OBS, f"{ACT} {VIEW}_1 {HYP}_1", entries)
    rew = _sub(_sub(root, "RewardFunction"), "Func")
    _sub(rew, "Var", REW)
    _sub(rew, "Parent", f"{ACT} {VIEW}_0 {HYP}_0")
    par = _sub(rew, "Parameter", type="TBL")

    def value(inst: str, table: str) -> None:
        e = _sub(par, "Entry")
        _sub(e, "Instance", inst)
        _sub(e, "ValueTable", table)

    for a in range(nx):
        for v in range(nx):
            c = problem.move_cost[v, a] if problem.mask[a] else penalty
            value(f"{moves[a]} {views[v]} *", f"{-c:.10g}")
    for d in range(m):
        for v in range(nx):
            value(f"{decides[d]} {views[v]} -", _fmt(-problem.decision_cost[d]))
    value("* term *", "0")
    ET.indent(root, space=" ")
    return '<?xml version="1.0" encoding="ISO-8859-1"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_pomdpx(problem: ActiveDetectionPomdp, path: str | Path, description: str | None = None) -> Path:
    """Writes the problem as POMDPX (atomically) and returns the path."""
    path = Path(path)
    atomic_write_text(path, pomdpx_text(problem, description))
    return path


# ---------------------------------------------------------------------------------------------
# Reading


def read_pomdpx(path: str | Path) -> Momdp:
    """Reads a POMDPX file, factored or not, into a :class:`Momdp` (rewards, as the file counts them).

    The fully observed state variables' joint value is x, the hidden ones' joint value is y, the
    observation variables' joint value is z; see :mod:`planning.formats.pomdpx_factored` for what
    is read and what the MOMDP needs of a file.

    Raises:
        ModelFileError: Missing, malformed or of an unsupported shape (one line with the file).
    """
    return read_pomdpx_indexed(path)[0]


def read_pomdpx_indexed(path: str | Path) -> tuple[Momdp, FileIndex]:
    """:func:`read_pomdpx` and the :class:`FileIndex` of the MOMDP's observed states and actions in the
    file (for writing policies in the file's terms: a split action maps back to its file action)."""
    p = str(path)
    try:
        root = ET.parse(p).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(f"cannot parse the POMDPX file: {exc}", p) from exc
    try:
        discount = float((root.findtext("Discount") or "").strip())
    except ValueError:
        raise ModelFileError("missing or bad <Discount>", p) from None
    return read_factored(root, p, discount)

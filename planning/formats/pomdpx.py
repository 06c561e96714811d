"""POMDPX (the XML format of the APPL / SARSOP toolkit) in mixed-observability form.

:func:`write_pomdpx` writes the active-detection problem as the authors did: a fully observed
state variable ``viewpoint`` (the X viewpoints plus an absorbing ``term``), a hidden static
``hypothesis``, one observation variable ``detection`` (Z values), one action variable (moves
``move_v<i>`` then decisions ``decide_<label>``) and one reward variable with rewards = −costs
and the same discount the solver uses, so the C++ SARSOP (``pomdpsol file.pomdpx``) and this
package's solver report comparable values. Moves to masked (unreachable) viewpoints cannot be
left out of a POMDPX action set: they end the episode (go to ``term``) and cost ``MASK_PENALTY``
times the largest cost, so no optimal policy takes them.

:func:`read_pomdpx` reads POMDPX files of that shape back (tables of type TBL with ``*`` and
``-`` instances, ``identity`` and ``uniform``): at most one fully observed and exactly one
hidden state variable, one observation, one action and any number of reward variables
(summed). An absorbing zero-reward observed value becomes the solver's terminal state.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from nvp.errors import ModelFileError
from nvp.io import atomic_write_text
from nvp.typing import FloatArray
from planning.model.pomdp import TERMINAL, ActiveDetectionPomdp, Momdp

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


@dataclass
class _Var:
    names: list[str]
    kind: str  # "state", "obs", "action"
    observed: bool = False


def _values(elem: ET.Element, path: str) -> list[str]:
    enum = elem.find("ValueEnum")
    if enum is not None and enum.text and enum.text.split():
        return enum.text.split()
    num = elem.find("NumValues")
    if num is not None and num.text and num.text.strip().isdigit() and int(num.text) > 0:
        return [f"s{i}" for i in range(int(num.text))]
    raise ModelFileError(f"variable {elem.attrib} needs a <ValueEnum> or a positive <NumValues>", path)


def _index(token: str, names: list[str], what: str, path: str) -> int:
    if token in names:
        return names.index(token)
    if token.startswith("s") and token[1:].isdigit() and int(token[1:]) < len(names):
        return int(token[1:])
    if token.isdigit() and int(token) < len(names):
        return int(token)
    raise ModelFileError(f"unknown value {token!r} of {what}; known: {' '.join(names[:12])}", path)


def _table(
    elem: ET.Element,
    var: str,
    sizes: dict[str, int],
    names: dict[str, list[str]],
    path: str,
    value_tag: str = "ProbTable",
) -> tuple[list[str], FloatArray]:
    """A CondProb / Func element → (dimension order parents…var, dense array)."""
    v = (elem.findtext("Var") or "").strip()
    parents = (elem.findtext("Parent") or "").split()
    parents = [] if parents == ["null"] else parents
    dims = parents + [v]
    for d in dims:
        if d not in sizes:
            raise ModelFileError(f"unknown variable {d!r} in the table of {var}", path)
    shape = tuple(sizes[d] for d in dims)
    arr = np.zeros(shape)
    param = elem.find("Parameter")
    if param is None or param.attrib.get("type", "TBL") != "TBL":
        raise ModelFileError(f'table of {var}: only <Parameter type="TBL"> is supported', path)
    for entry in param.findall("Entry"):
        inst = (entry.findtext("Instance") or "").split()
        text = (entry.findtext(value_tag) or "").split()
        if len(inst) != len(dims):
            raise ModelFileError(f"table of {var}: instance {' '.join(inst)!r} needs {len(dims)} values", path)
        index: list[int | slice] = []
        free: list[int] = []
        for k, (tok, d) in enumerate(zip(inst, dims)):
            if tok == "*":
                index.append(slice(None))
            elif tok == "-":
                index.append(slice(None))
                free.append(k)
            else:
                index.append(_index(tok, names[d], d, path))
        target_shape = tuple(shape[k] for k in free)
        if text == ["identity"]:
            if len(free) != 2 or target_shape[0] != target_shape[1]:
                raise ModelFileError(f"table of {var}: 'identity' needs two '-' of equal size", path)
            block = np.eye(target_shape[0])
        elif text == ["uniform"]:
            block = np.full(target_shape, 1.0 / (target_shape[-1] if target_shape else 1))
        else:
            try:
                nums = np.array([float(t) for t in text])
            except ValueError:
                raise ModelFileError(f"table of {var}: non-numeric entry in {' '.join(text[:6])!r}", path) from None
            if nums.size == 1 and not free:
                block = nums[0]
            elif nums.size != int(np.prod(target_shape)):
                raise ModelFileError(
                    f"table of {var}: instance {' '.join(inst)!r} needs "
                    f"{int(np.prod(target_shape))} numbers, got {nums.size}",
                    path,
                )
            else:
                block = nums.reshape(target_shape)
        view = arr[tuple(index)]
        # '*' dimensions broadcast; '-' dimensions take the block in order.
        order = [k for k, tok in enumerate(inst) if tok in ("*", "-")]
        expand = tuple(slice(None) if k in free else None for k in order)
        arr[tuple(index)] = np.broadcast_to(np.asarray(block)[expand] if free else block, view.shape)
    return dims, arr


def _canonical(dims: list[str], arr: FloatArray, want: list[str], sizes: dict[str, int]) -> FloatArray:
    """Reorders a table to ``want`` dimensions, broadcasting the ones it does not depend on."""
    for d in dims:
        if d not in want:
            raise ValueError(d)
    perm = [dims.index(d) for d in want if d in dims]
    out = np.transpose(arr, perm)
    shape = [sizes[d] if d in dims else 1 for d in want]
    return np.broadcast_to(out.reshape(shape), tuple(sizes[d] for d in want))


def read_pomdpx(path: str | Path) -> Momdp:
    """Reads a POMDPX file (see the module doc for the supported shape) into a :class:`Momdp`.

    Raises:
        ModelFileError: Missing, malformed or of an unsupported shape.
    """
    p = str(path)
    try:
        root = ET.parse(p).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(f"cannot parse the POMDPX file: {exc}", p) from exc
    try:
        discount = float((root.findtext("Discount") or "").strip())
    except ValueError:
        raise ModelFileError("missing or bad <Discount>", p) from None
    var = root.find("Variable")
    if var is None:
        raise ModelFileError("missing <Variable>", p)
    states = var.findall("StateVar")
    obs_vars, act_vars = var.findall("ObsVar"), var.findall("ActionVar")
    observed = [s for s in states if s.attrib.get("fullyObs", "false").lower() == "true"]
    hidden = [s for s in states if s not in observed]
    if len(observed) > 1 or len(hidden) != 1 or len(obs_vars) != 1 or len(act_vars) != 1:
        raise ModelFileError(
            "only POMDPX files with at most one fully observed and exactly one hidden state "
            "variable, one observation and one action variable are supported",
            p,
        )
    sizes: dict[str, int] = {}
    names: dict[str, list[str]] = {}

    def declare(key: str, vals: list[str]) -> None:
        sizes[key], names[key] = len(vals), vals

    xs = _values(observed[0], p) if observed else ["s"]
    ys = _values(hidden[0], p)
    zs, acts = _values(obs_vars[0], p), _values(act_vars[0], p)
    xp, xc = (observed[0].attrib["vnamePrev"], observed[0].attrib["vnameCurr"]) if observed else ("_x0", "_x1")
    yp, yc = hidden[0].attrib["vnamePrev"], hidden[0].attrib["vnameCurr"]
    zv, av = obs_vars[0].attrib["vname"], act_vars[0].attrib["vname"]
    for key, vals in ((xp, xs), (xc, xs), (yp, ys), (yc, ys), (zv, zs), (av, acts)):
        declare(key, vals)
    nx, ny, na = len(xs), len(ys), len(acts)
    init_x, init_y = np.full(nx, 1.0 / nx), np.full(ny, 1.0 / ny)
    tx = np.broadcast_to(np.eye(nx), (na, nx, nx)).copy()
    ty = np.broadcast_to(np.eye(ny), (na, nx, ny, ny)).copy()
    obs = np.full((na, nx, ny, len(zs)), 1.0 / len(zs))
    reward = np.zeros((na, nx, ny))
    try:
        for cp in root.findall("InitialStateBelief/CondProb"):
            dims, arr = _table(cp, cp.findtext("Var", "").strip(), sizes, names, p)
            if dims == [xp]:
                init_x = arr
            elif dims == [yp]:
                init_y = arr
            else:
                raise ModelFileError(f"unsupported initial belief table over {dims}", p)
        for cp in root.findall("StateTransitionFunction/CondProb"):
            v = cp.findtext("Var", "").strip()
            dims, arr = _table(cp, v, sizes, names, p)
            if v == xc:
                tx = _canonical(dims, arr, [av, xp, xc], sizes).copy()
            elif v == yc:
                ty = _canonical(dims, arr, [av, xp, yp, yc], sizes).copy()
            else:
                raise ModelFileError(f"transition of unknown variable {v!r}", p)
        for cp in root.findall("ObsFunction/CondProb"):
            dims, arr = _table(cp, zv, sizes, names, p)
            obs = _canonical(dims, arr, [av, xc, yc, zv], sizes).copy()
        rvars = [r.attrib.get("vname") for r in var.findall("RewardVar")]
        for fn in root.findall("RewardFunction/Func"):
            rv = fn.findtext("Var", "").strip()
            sizes[rv], names[rv] = 1, [rv]
            fn_parents = (fn.findtext("Parent") or "").split()
            elem = ET.Element("Func")
            _sub(elem, "Var", rv)
            _sub(elem, "Parent", " ".join(fn_parents))
            param = fn.find("Parameter")
            if param is not None:  # without one, _table says what is missing
                elem.append(param)
            for entry in elem.iter("Entry"):  # the reward variable itself takes no instance value
                inst = entry.find("Instance")
                if inst is not None:  # without one, _table says the instance is short
                    inst.text = (inst.text or "") + " *"
            dims, arr = _table(elem, rv, sizes, names, p, value_tag="ValueTable")
            if rv not in rvars:
                raise ModelFileError(f"reward function of undeclared variable {rv!r}", p)
            reward += _canonical(dims[:-1], arr[..., 0], [av, xp, yp], sizes)
    except ValueError as exc:
        raise ModelFileError(f"a table depends on a variable this reader does not allow there ({exc})", p) from exc
    return _to_momdp(p, discount, xs, ys, zs, acts, init_x, init_y, tx, ty, obs, reward)


def _to_momdp(
    p: str,
    discount: float,
    xs: list[str],
    ys: list[str],
    zs: list[str],
    acts: list[str],
    init_x: FloatArray,
    init_y: FloatArray,
    tx: FloatArray,
    ty: FloatArray,
    obs: FloatArray,
    reward: FloatArray,
) -> Momdp:
    nx, na = len(xs), len(acts)
    if not np.allclose(tx.sum(axis=2), 1.0, atol=1e-6) or np.any(tx.max(axis=2) < 1.0 - 1e-9):
        raise ModelFileError("the fully observed variable must move deterministically (one 1.0 per row)", p)
    nxt = tx.argmax(axis=2).T  # (X, A)
    absorbing = [x for x in range(nx) if np.all(nxt[x] == x) and np.allclose(reward[:, x, :], 0.0)]
    if len(absorbing) == nx:
        absorbing = []
    keep = [x for x in range(nx) if x not in absorbing]
    remap = {x: i for i, x in enumerate(keep)}
    next_x = np.array([[remap.get(int(nxt[x, a]), TERMINAL) for a in range(na)] for x in keep], dtype=np.int64)
    observation = np.full((na, len(ys), len(zs)), 1.0 / len(zs))
    transition = np.empty((na, len(ys), len(ys)))
    for a in range(na):
        succ = sorted({int(nxt[x, a]) for x in keep} - set(absorbing))
        if succ:
            o = obs[a, succ[0]]
            if any(not np.allclose(obs[a, s], o) for s in succ[1:]):
                raise ModelFileError(
                    f"the observation of action {acts[a]!r} depends on where it leads; "
                    "this solver needs one observation model per action",
                    p,
                )
            observation[a] = o
        t = ty[a, keep[0]]
        if any(not np.allclose(ty[a, x], t) for x in keep[1:]):
            raise ModelFileError(f"the hidden transition of action {acts[a]!r} depends on the observed state", p)
        transition[a] = t
    r = np.transpose(reward, (1, 0, 2))[keep]
    ix = init_x[keep]
    if ix.sum() <= 0:
        raise ModelFileError("the initial belief puts no mass on a non-terminal observed state", p)
    try:
        return Momdp(
            r,
            np.ones((len(keep), na), bool),
            next_x,
            observation,
            transition,
            discount,
            ix / ix.sum(),
            init_y,
            tuple(xs[i] for i in keep),
            tuple(ys),
            tuple(acts),
            tuple(zs),
            1.0,
        )
    except Exception as exc:  # ConfigError from the model's own checks
        raise ModelFileError(f"inconsistent model: {exc}", p) from exc

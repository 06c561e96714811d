"""Reading POMDPX files, factored ones included, into the :class:`Momdp`.

The state variables marked ``fullyObs="true"`` together make the observed state x (their joint
value, the first declared variable slowest), the others the hidden state y; the observation
variables together make z (same order). A file without a fully observed variable has one
observed state ``s``; a file without an observation variable has one observation ``none``.
Conditional tables multiply (a dynamic Bayesian network over one step); several reward
variables add up.

What the MOMDP needs, and is checked here: each fully observed variable's next value is a
function of the action and the fully observed variables (one 1.0 per row, no hidden parent);
the hidden variables' initial belief is independent of the observed ones. Where the hidden
transition or the observation of an action depends on the observed state, the action is split
into one MOMDP action per group of observed states that share them (``check_1@<x>``; the name
before ``@`` is the file's action), each available only there. An observed value that every
action leaves unchanged at reward 0 is absorbing and becomes the solver's terminal state.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from nvp.errors import ModelFileError
from nvp.typing import FloatArray, IntArray
from planning.formats.pomdpx_tables import Table, check_distribution, parse_table
from planning.model.pomdp import TERMINAL, Momdp

MAX_DENSE = 20_000_000  # entries of the dense (A, X, Y, Y) table this reader builds
_NEEDS_X = (
    "the MOMDP needs a fully observed variable's next value to depend only on the action and the "
    "fully observed variables before the step"
)
_NEEDS_Y = (
    "a hidden variable's next value may depend on the action, the state variables before the step "
    "and the fully observed ones after it, not on another hidden variable after it"
)
_NEEDS_Z = (
    "an observation may depend on the action, the fully observed variables and the hidden variables "
    "after the step, not on another observation or a hidden variable before the step"
)
_NEEDS_R = "a reward may depend on the action and the state variables, not on an observation"


@dataclass(frozen=True)
class _StateVar:
    prev: str
    curr: str
    values: list[str]
    observed: bool


def _values(elem: ET.Element, path: str) -> list[str]:
    enum = elem.find("ValueEnum")
    if enum is not None and enum.text and enum.text.split():
        return enum.text.split()
    num = elem.find("NumValues")
    if num is not None and num.text and num.text.strip().isdigit() and int(num.text) > 0:
        return [f"s{i}" for i in range(int(num.text))]
    raise ModelFileError(f"variable {elem.attrib} needs a <ValueEnum> or a positive <NumValues>", path)


def _joint_names(per_var: list[list[str]], single: str) -> tuple[str, ...]:
    if not per_var:
        return (single,)
    if len(per_var) == 1:
        return tuple(per_var[0])
    grids = np.meshgrid(*[np.arange(len(v)) for v in per_var], indexing="ij")
    flat = [g.ravel() for g in grids]
    return tuple(",".join(v[int(f[i])] for v, f in zip(per_var, flat)) for i in range(flat[0].size))


class _Model:
    """The file's variables and the gathering of tables into (A, X, …) arrays."""

    def __init__(self, root: ET.Element, path: str) -> None:
        self.path = path
        var = root.find("Variable")
        if var is None:
            raise ModelFileError("missing <Variable>", path)
        self.svars: list[_StateVar] = []
        for s in var.findall("StateVar"):
            if "vnamePrev" not in s.attrib or "vnameCurr" not in s.attrib:
                raise ModelFileError(f"<StateVar {s.attrib}> needs vnamePrev and vnameCurr", path)
            obs = s.attrib.get("fullyObs", "false").lower() == "true"
            self.svars.append(_StateVar(s.attrib["vnamePrev"], s.attrib["vnameCurr"], _values(s, path), obs))
        if not self.svars:
            raise ModelFileError("<Variable> declares no <StateVar>", path)
        acts = var.findall("ActionVar")
        if len(acts) != 1 or "vname" not in acts[0].attrib:
            raise ModelFileError(
                "need exactly one <ActionVar vname=...> (several action variables are not supported)", path
            )
        self.av = acts[0].attrib["vname"]
        self.acts = _values(acts[0], path)
        self.ovars: list[tuple[str, list[str]]] = []
        for o in var.findall("ObsVar"):
            if "vname" not in o.attrib:
                raise ModelFileError("<ObsVar> needs vname", path)
            self.ovars.append((o.attrib["vname"], _values(o, path)))
        self.rvars = [r.attrib.get("vname", "") for r in var.findall("RewardVar")]
        self.names: dict[str, list[str]] = {self.av: self.acts}
        for sv in self.svars:
            self.names[sv.prev] = self.names[sv.curr] = sv.values
        for name, vals in self.ovars:
            self.names[name] = vals
        if len(self.names) != 1 + 2 * len(self.svars) + len(self.ovars):
            raise ModelFileError("variable names must be distinct", path)
        self.xvars = [s for s in self.svars if s.observed]
        self.yvars = [s for s in self.svars if not s.observed]
        self.xprev, self.xcurr = [s.prev for s in self.xvars], [s.curr for s in self.xvars]
        self.yprev, self.ycurr = [s.prev for s in self.yvars], [s.curr for s in self.yvars]
        self.xshape = tuple(len(s.values) for s in self.xvars)
        self.yshape = tuple(len(s.values) for s in self.yvars)
        self.nx, self.ny, self.na = int(np.prod(self.xshape)), int(np.prod(self.yshape)), len(self.acts)
        ravel = np.unravel_index(np.arange(self.nx), self.xshape) if self.xvars else ()
        self.x_vals: list[IntArray] = [np.asarray(v, np.int64) for v in ravel]
        self.xc_vals: list[IntArray] = []  # per observed variable, (A, X) its next value

    def gather(self, table: Table, rest: list[str], allowed: set[str], section: str, needs: str) -> FloatArray:
        """The table as an (A, X, *rest) array: observed parents read at x (prev) and at x' (curr).

        Axes the table does not depend on keep size 1 (broadcast them).

        Raises:
            ModelFileError: The table has a parent outside ``allowed``; ``needs`` says what is allowed.
        """
        for d in table.dims:
            if d not in allowed:
                raise ModelFileError(f"{section}: the table of {table.what} depends on {d}; {needs}", self.path)
        xcurr = [(k, d) for k, d in enumerate(self.xcurr) if d not in rest]
        want = [self.av] + self.xprev + [d for _, d in xcurr] + rest
        perm = [table.dims.index(d) for d in want if d in table.dims]
        g = np.transpose(table.values, perm).reshape([len(self.names[d]) if d in table.dims else 1 for d in want])
        zero = np.zeros((1, 1), np.int64)
        idx: list[IntArray] = [np.arange(self.na)[:, None] if self.av in table.dims else zero]
        idx += [self.x_vals[k][None, :] if d in table.dims else zero for k, d in enumerate(self.xprev)]
        idx += [self.xc_vals[k] if d in table.dims else zero for k, d in xcurr]
        out: FloatArray = g[tuple(idx)]
        return out  # (A or 1, X or 1, *rest or 1)


def _tables(root: ET.Element, m: _Model, section: str, tag: str = "CondProb") -> list[Table]:
    sec = root.find(section)
    if sec is None and section == "StateTransitionFunction":
        raise ModelFileError(
            f"missing <{section}>: it needs one <CondProb> per state variable, whose <Var> names one hidden or "
            f"fully observed variable ({' '.join(s.curr for s in m.svars)})",
            m.path,
        )
    if sec is None:
        raise ModelFileError(f"missing <{section}>", m.path)
    if tag == "Func":
        for rv in sec.findall("Func"):
            name = (rv.findtext("Var") or "").strip()
            if name not in m.rvars:
                raise ModelFileError(f"{section}: reward function of undeclared variable {name!r}", m.path)
        return [parse_table(f, section, m.names, m.path, "ValueTable", own_is_value=True) for f in sec.findall("Func")]
    tables = [parse_table(cp, section, m.names, m.path) for cp in sec.findall("CondProb")]
    for t in tables:
        check_distribution(t, section, m.names, m.path)
    return tables


def _by_var(tables: list[Table], wanted: list[str], section: str, path: str) -> dict[str, Table]:
    out: dict[str, Table] = {}
    for t in tables:
        own = t.dims[len(t.dims) - t.n_own :]
        if len(own) != 1 or own[0] not in wanted:
            raise ModelFileError(f"{section}: a table of {t.what!r}; expected one of {' '.join(wanted)}", path)
        if own[0] in out:
            raise ModelFileError(f"{section}: two tables of {own[0]}", path)
        out[own[0]] = t
    for w in wanted:
        if w not in out:
            raise ModelFileError(f"{section}: no table of {w}", path)
    return out


class _Factors:
    """A product of conditional tables, each an (A|1, X|1, *axes|1) array; ``axes`` of the joint split
    into ``rows`` (what it is conditioned on besides a and x) and the rest (its values)."""

    def __init__(self, parts: list[FloatArray], axes: tuple[int, ...], n_rows: int) -> None:
        self.parts, self.axes = parts, axes
        self.rows = int(np.prod(axes[:n_rows]))
        self.cols = int(np.prod(axes[n_rows:]))

    def at(self, a: int, x: int) -> list[FloatArray]:
        """The factors' slices at (a, x): equal slices give equal joints."""
        return [p[min(a, p.shape[0] - 1), min(x, p.shape[1] - 1)] for p in self.parts]

    def joint(self, a: int, x: int) -> FloatArray:
        """(rows, cols) joint table at (a, x)."""
        out: FloatArray = np.ones((1,) * len(self.axes))
        for p in self.at(a, x):
            out = out * p
        return np.broadcast_to(out, self.axes).reshape(self.rows, self.cols)

    def joint_a(self, a: int, nx: int) -> FloatArray:
        """(X, rows, cols) joint tables of action a."""
        out: FloatArray = np.ones((1, 1) + (1,) * len(self.axes))
        for p in self.parts:
            out = out * p[min(a, p.shape[0] - 1)][None]
        return np.broadcast_to(out, (1, nx) + self.axes).reshape(nx, self.rows, self.cols)


def _key(parts: list[FloatArray]) -> tuple[tuple[tuple[int, ...], bytes], ...]:
    """A hashable signature of factor slices (equal to 12 decimals ⇒ equal key)."""
    return tuple((p.shape, (np.round(p, 12) + 0.0).tobytes()) for p in parts)


@dataclass(frozen=True)
class FileIndex:
    """Where the MOMDP's states and actions come from in the file.

    Attributes:
        x_index: (X,) int64 the file's joint observed value of each MOMDP observed state (the fully
            observed variables in declaration order, the first slowest; absorbing values left out).
        x_shape: Number of values of each fully observed variable (``()`` without one).
        action_index: (A,) int64 the file's action (index into ``actions``) of each MOMDP action.
        actions: The file's action names.
    """

    x_index: IntArray
    x_shape: tuple[int, ...]
    action_index: IntArray
    actions: tuple[str, ...]


def read_factored(root: ET.Element, path: str, discount: float) -> tuple[Momdp, FileIndex]:
    """The MOMDP of a parsed POMDPX document (see the module doc) and where its parts come from."""
    m = _Model(root, path)
    na, nx, ny = m.na, m.nx, m.ny
    trans = _by_var(
        _tables(root, m, "StateTransitionFunction"), [s.curr for s in m.svars], "StateTransitionFunction", path
    )
    # Observed successor x' = f(a, x).
    nxt_vals = []
    for sv in m.xvars:
        p = m.gather(trans[sv.curr], [sv.curr], {m.av, *m.xprev, sv.curr}, "StateTransitionFunction", _NEEDS_X)
        if np.any(p.max(axis=2) < 1.0 - 1e-9):
            a, x = (int(i) for i in np.argwhere(p.max(axis=2) < 1.0 - 1e-9)[0])
            state = ", ".join(f"{q}={v.values[int(m.x_vals[j][x])]}" for j, (q, v) in enumerate(zip(m.xprev, m.xvars)))
            raise ModelFileError(
                f"StateTransitionFunction: fully observed variable {sv.curr} does not move deterministically "
                f"under {m.av}={m.acts[a]}, {state}; the MOMDP needs each fully observed variable's next value "
                "to be one value (probability 1) given the action and the fully observed variables",
                path,
            )
        nxt_vals.append(np.asarray(p.argmax(axis=2), np.int64))
    m.xc_vals = nxt_vals
    nxt = np.ravel_multi_index(tuple(nxt_vals), m.xshape) if m.xvars else np.zeros((na, nx), np.int64)
    # Hidden transition T(y' | a, x, y), one factor per hidden variable.
    hid = set(m.yprev) | {m.av, *m.xprev, *m.xcurr}
    parts = []
    for k, sv in enumerate(m.yvars):
        g = m.gather(trans[sv.curr], m.yprev + [sv.curr], hid | {sv.curr}, "StateTransitionFunction", _NEEDS_Y)
        shape = g.shape[: 2 + len(m.yvars)] + tuple(len(v.values) if j == k else 1 for j, v in enumerate(m.yvars))
        parts.append(g.reshape(shape))
    ty = _Factors(parts, m.yshape * 2, len(m.yvars))
    # Observation O(z | a, x, y'), observed parents read at x and x', one factor per observation variable.
    if m.ovars:
        obs_t = _by_var(_tables(root, m, "ObsFunction"), [o for o, _ in m.ovars], "ObsFunction", path)
        parts = []
        allowed = {m.av, *m.xprev, *m.xcurr, *m.ycurr}
        for k, (o, vals) in enumerate(m.ovars):
            g = m.gather(obs_t[o], m.ycurr + [o], allowed | {o}, "ObsFunction", _NEEDS_Z)
            shape = g.shape[: 2 + len(m.yvars)] + tuple(len(vals) if j == k else 1 for j in range(len(m.ovars)))
            parts.append(g.reshape(shape))
        obs = _Factors(parts, m.yshape + tuple(len(v) for _, v in m.ovars), len(m.yvars))
        z_names = _joint_names([v for _, v in m.ovars], "none")
    else:
        obs, z_names = (
            _Factors([np.ones((1, 1) + (1,) * len(m.yvars) + (1,))], m.yshape + (1,), len(m.yvars)),
            ("none",),
        )
    # Rewards R[a, x, y] = Σ_y' T(y' | a, x, y) r(a, x, x', y, y').
    reward = np.zeros((na, nx, ny))
    allowed = {m.av, *m.xprev, *m.xcurr, *m.yprev, *m.ycurr}
    for t in _tables(root, m, "RewardFunction", "Func"):
        g = m.gather(t, m.yprev + m.ycurr, allowed, "RewardFunction", _NEEDS_R)
        if any(d in t.dims for d in m.ycurr):
            if nx * ny * ny > MAX_DENSE:
                raise ModelFileError(
                    f"RewardFunction: the reward {t.what} depends on hidden variables after the step; with "
                    f"{nx} observed × {ny}² hidden states that is too large for this reader",
                    path,
                )
            for a in range(na):
                r_next = np.broadcast_to(g[min(a, g.shape[0] - 1)], (nx,) + m.yshape * 2).reshape(nx, ny, ny)
                reward[a] += (ty.joint_a(a, nx) * r_next).sum(axis=2)
        else:
            r_now = g[(Ellipsis,) + (0,) * len(m.ycurr)]
            reward += np.broadcast_to(r_now, (na, nx) + m.yshape).reshape(na, nx, ny)
    init_x, init_y = _initial(root, m)
    return _to_momdp(m, discount, nxt, ty, obs, reward, init_x, init_y, z_names)


def _initial(root: ET.Element, m: _Model) -> tuple[FloatArray, FloatArray]:
    """(X,) and (Y,) initial distributions; the joint must be their product."""
    sec = root.find("InitialStateBelief")
    if sec is None:
        raise ModelFileError("missing <InitialStateBelief>", m.path)
    prev = m.xprev + m.yprev
    rename = {s.curr: s.prev for s in m.svars}
    joint: FloatArray = np.ones((1,) * len(prev))
    only_x: FloatArray = np.ones((1,) * len(m.xprev))  # the product of the tables over observed variables only
    only_y: FloatArray = np.ones((1,) * len(m.yprev))
    mixed = False
    seen: list[str] = []
    for cp in sec.findall("CondProb"):
        for tag in ("Var", "Parent"):
            e = cp.find(tag)
            if e is not None and e.text:
                e.text = " ".join(rename.get(t, t) for t in e.text.split())
        t = parse_table(cp, "InitialStateBelief", m.names, m.path)
        check_distribution(t, "InitialStateBelief", m.names, m.path)
        for d in t.dims:
            if d not in prev:
                raise ModelFileError(f"InitialStateBelief: the table of {t.what} depends on {d}", m.path)
        own = list(t.dims[len(t.dims) - t.n_own :])
        if any(d in seen for d in own):
            raise ModelFileError(f"InitialStateBelief: two tables of {' '.join(own)}", m.path)
        seen += own
        perm = [t.dims.index(d) for d in prev if d in t.dims]
        factor = np.transpose(t.values, perm).reshape([len(m.names[d]) if d in t.dims else 1 for d in prev])
        joint = joint * factor
        if set(t.dims) <= set(m.xprev):
            only_x = only_x * factor[(Ellipsis,) + (0,) * len(m.yprev)]
        elif set(t.dims) <= set(m.yprev):
            only_y = only_y * factor[(0,) * len(m.xprev)]
        else:
            mixed = True
    for d in prev:
        if d not in seen:
            raise ModelFileError(f"InitialStateBelief: no table of {d}", m.path)
    if not mixed:  # x and y independent by construction: no sums, the tables as written
        return np.broadcast_to(only_x, m.xshape).ravel(), np.broadcast_to(only_y, m.yshape).ravel()
    joint = np.broadcast_to(joint, m.xshape + m.yshape).reshape(m.nx, m.ny)
    px, py = joint.sum(axis=1), joint.sum(axis=0)
    if not np.allclose(joint, np.outer(px, py), atol=1e-9):
        raise ModelFileError(
            "InitialStateBelief: the hidden variables' initial belief depends on the fully observed ones; "
            "the MOMDP needs them independent (one belief over y for every initial x)",
            m.path,
        )
    return px, py


def _to_momdp(
    m: _Model,
    discount: float,
    nxt: IntArray,
    ty: _Factors,
    obs: _Factors,
    reward: FloatArray,
    init_x: FloatArray,
    init_y: FloatArray,
    z_names: tuple[str, ...],
) -> tuple[Momdp, FileIndex]:
    na, nx, ny, nz = m.na, m.nx, m.ny, obs.cols
    x_names = _joint_names([v.values for v in m.xvars], "s")
    absorbing = {x for x in range(nx) if np.all(nxt[:, x] == x) and np.allclose(reward[:, x, :], 0.0)}
    if len(absorbing) == nx:
        absorbing = set()
    keep = [x for x in range(nx) if x not in absorbing]
    remap = {x: i for i, x in enumerate(keep)}
    # One MOMDP action per file action and group of observed states with the same T and O slices.
    cols: list[tuple[int, list[int], FloatArray, FloatArray, str]] = []  # (file action, members, T, O, name)
    for a in range(na):
        by_key: dict[tuple[tuple[tuple[int, ...], bytes], ...], list[int]] = {}
        ends = []
        for x in keep:
            if int(nxt[a, x]) in absorbing:
                ends.append(x)
            else:
                by_key.setdefault(_key(ty.at(a, x) + obs.at(a, x)), []).append(x)
        groups = list(by_key.values())  # in the order of their first observed state
        if (len(cols) + len(groups)) * ny * ny > MAX_DENSE:
            raise ModelFileError(
                f"action {m.acts[a]!r} needs {len(groups)} MOMDP actions (its hidden transition or observation "
                f"depends on the observed state); with {ny} hidden states that is too large for this reader",
                m.path,
            )
        for g, members in enumerate(groups if groups else [[]]):
            if g == 0:
                members.extend(ends)
            members.sort()
            if len(groups) <= 1:
                name = m.acts[a]
            else:
                first = x_names[members[0]]
                name = f"{m.acts[a]}@{first}" + (f"+{len(members) - 1}" if len(members) > 1 else "")
            if groups:
                at = next(x for x in members if int(nxt[a, x]) not in absorbing)
                t, o = ty.joint(a, at), obs.joint(a, at)
            else:
                t, o = np.eye(ny), np.full((ny, nz), 1.0 / nz)
            cols.append((a, members, t, o, name))
    n_cols = len(cols)
    avail = np.zeros((len(keep), n_cols), bool)
    next_x = np.full((len(keep), n_cols), TERMINAL, np.int64)
    r = np.zeros((len(keep), n_cols, ny))
    for c, (a, members, _, _, _) in enumerate(cols):
        for x in members:
            i = remap[x]
            avail[i, c] = True
            next_x[i, c] = remap.get(int(nxt[a, x]), TERMINAL)
            r[i, c] = reward[a, x]
    ix = init_x[keep]
    if ix.sum() <= 0:
        raise ModelFileError("the initial belief puts no mass on a non-terminal observed state", m.path)
    index = FileIndex(np.array(keep, np.int64), m.xshape, np.array([c[0] for c in cols], np.int64), tuple(m.acts))
    try:
        momdp = Momdp(
            r,
            avail,
            next_x,
            np.array([c[3] for c in cols]),
            np.array([c[2] for c in cols]),
            discount,
            ix / ix.sum(),
            init_y,
            tuple(x_names[i] for i in keep),
            _joint_names([v.values for v in m.yvars], "s"),
            tuple(c[4] for c in cols),
            z_names,
            1.0,
        )
    except Exception as exc:  # ConfigError from the model's own checks
        raise ModelFileError(f"inconsistent model: {exc}", m.path) from exc
    return momdp, index

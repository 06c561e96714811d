"""POMDPX tables: ``<CondProb>`` and ``<Func>`` elements of type TBL read into dense arrays.

An entry's ``<Instance>`` names one value per variable of the table (parents first, then the
table's own variables); ``*`` repeats the entry's numbers over every value of that variable,
``-`` lays the numbers out over it (several ``-`` in row-major order). ``identity`` (two ``-``
of equal size) and ``uniform`` are APPL's keywords. Later entries overwrite earlier ones.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from nvp.errors import ModelFileError
from nvp.typing import FloatArray

PROB_TOL = 1e-6


@dataclass(frozen=True)
class Table:
    """One parsed table.

    Attributes:
        what: The table's own variables as written (for messages), e.g. ``"rock_1"``.
        dims: Variable names of the axes: parents, then the table's own variables.
        n_own: How many trailing axes are the table's own variables.
        values: Dense array, one axis per name in ``dims``.
    """

    what: str
    dims: tuple[str, ...]
    n_own: int
    values: FloatArray


def value_index(token: str, names: list[str], what: str, path: str, where: str = "") -> int:
    """The index of a value named ``token`` (or ``s<i>``, or ``<i>``) of variable ``what``."""
    if token in names:
        return names.index(token)
    if token.startswith("s") and token[1:].isdigit() and int(token[1:]) < len(names):
        return int(token[1:])
    if token.isdigit() and int(token) < len(names):
        return int(token)
    raise ModelFileError(f"{where}unknown value {token!r} of variable {what}; known: {' '.join(names[:12])}", path)


def parse_table(
    elem: ET.Element,
    section: str,
    names: dict[str, list[str]],
    path: str,
    value_tag: str = "ProbTable",
    own_is_value: bool = False,
) -> Table:
    """A ``<CondProb>`` (or, with ``own_is_value``, a reward ``<Func>``) as a dense :class:`Table`.

    Args:
        elem: The element with ``<Var>``, ``<Parent>`` and ``<Parameter type="TBL">``.
        section: The section it sits in, for messages.
        names: Value names of every variable the table may mention.
        path: The file, for messages.
        value_tag: ``ProbTable`` or ``ValueTable``.
        own_is_value: The ``<Var>`` is a reward variable that takes no instance value.
    """
    own = (elem.findtext("Var") or "").split()
    if not own:
        raise ModelFileError(f"{section}: a table without <Var>", path)
    what = " ".join(own)
    parents = (elem.findtext("Parent") or "").split()
    parents = [] if parents == ["null"] else parents
    dims = parents if own_is_value else parents + own
    for d in dims:
        if d not in names:
            raise ModelFileError(f"{section}: unknown variable {d!r} in the table of {what}", path)
    if len(set(dims)) != len(dims):
        raise ModelFileError(f"{section}: the table of {what} names a variable twice", path)
    shape = tuple(len(names[d]) for d in dims)
    arr = np.zeros(shape)
    param = elem.find("Parameter")
    if param is None or param.attrib.get("type", "TBL") != "TBL":
        raise ModelFileError(f'{section}, table of {what}: only <Parameter type="TBL"> is supported', path)
    for entry in param.findall("Entry"):
        inst = (entry.findtext("Instance") or "").split()
        text = (entry.findtext(value_tag) or "").split()
        if len(inst) != len(dims):
            raise ModelFileError(
                f"{section}, table of {what}: instance {' '.join(inst)!r} needs {len(dims)} values ({' '.join(dims)})",
                path,
            )
        index: list[int | slice] = []
        free: list[int] = []
        for k, (tok, d) in enumerate(zip(inst, dims)):
            if tok == "*":
                index.append(slice(None))
            elif tok == "-":
                index.append(slice(None))
                free.append(k)
            else:
                index.append(value_index(tok, names[d], d, path, f"{section}, table of {what}: "))
        target_shape = tuple(shape[k] for k in free)
        if text == ["identity"]:
            if len(free) != 2 or target_shape[0] != target_shape[1]:
                raise ModelFileError(f"{section}, table of {what}: 'identity' needs two '-' of equal size", path)
            block: FloatArray | float = np.eye(target_shape[0])
        elif text == ["uniform"]:
            n_own = int(np.prod(shape[len(dims) - len(own) :])) if not own_is_value else 1
            block = np.full(target_shape, 1.0 / max(n_own, 1))
        else:
            try:
                nums = np.array([float(t) for t in text])
            except ValueError:
                raise ModelFileError(
                    f"{section}, table of {what}: non-numeric entry in {' '.join(text[:6])!r}", path
                ) from None
            if nums.size == 1 and not free:
                block = float(nums[0])
            elif nums.size != int(np.prod(target_shape)):
                raise ModelFileError(
                    f"{section}, table of {what}: instance {' '.join(inst)!r} needs "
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
    if not np.all(np.isfinite(arr)):
        raise ModelFileError(f"{section}, table of {what}: numbers must be finite", path)
    return Table(what, tuple(dims), 0 if own_is_value else len(own), arr)


def check_distribution(table: Table, section: str, names: dict[str, list[str]], path: str) -> None:
    """Raises unless the table is ≥ 0 and sums to 1 over its own variables for every parent value."""
    arr = table.values
    if np.any(arr < -1e-12):
        raise ModelFileError(f"{section}: P({table.what} | ...) has a negative probability", path)
    n_par = len(table.dims) - table.n_own
    sums = arr.reshape(arr.shape[:n_par] + (-1,)).sum(axis=-1)
    bad = np.abs(sums - 1.0) > PROB_TOL
    if np.any(bad):
        at = tuple(int(i) for i in np.argwhere(bad)[0])
        given = ", ".join(f"{d}={names[d][i]}" for d, i in zip(table.dims[:n_par], at))
        cond = f" | {given}" if given else ""
        raise ModelFileError(
            f"{section}: P({table.what}{cond}) sums to {float(sums[at]):.6g}, not 1 (probabilities over "
            f"{table.what} must sum to one for every value of its parents)",
            path,
        )

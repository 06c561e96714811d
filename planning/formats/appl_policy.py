"""APPL's ``.policy`` XML (the alpha vectors SARSOP's ``pomdpsol`` writes), read and written.

A policy file holds, for every observed value of the file (``obsValue``; 0 for a flat POMDP),
alpha vectors over the hidden states, each with the file action that realises it::

    <?xml version="1.0" encoding="ISO-8859-1"?>
    <Policy version="0.1" type="value" model="NAME" ...>
    <AlphaVector vectorLength="Y" numObsValue="X" numVectors="N">
    <Vector action="a" obsValue="x">α(y₀) α(y₁) … </Vector>
    <SparseVector action="a" obsValue="x"><Entry>i α(yᵢ)</Entry>…</SparseVector>
    </AlphaVector> </Policy>

V(x, b) = max over the vectors α of value x of α·b, and the policy acts with the maximiser's
action (docs/planning.md, APPL policy files). This module speaks the file's indices; the
mapping to a :class:`Momdp`'s observed states and actions is :class:`PolicyIndex`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from nvp.errors import ModelFileError
from nvp.io import atomic_write_text
from nvp.typing import FloatArray, IntArray
from planning.formats.pomdpx_factored import FileIndex
from planning.model.pomdp import Momdp


@dataclass(frozen=True)
class ApplPolicy:
    """The content of an APPL policy file, in the file's indices.

    Attributes:
        vectors: (N, Y) float64 alpha vectors over the hidden states.
        actions: (N,) int64 the file's action of each vector.
        obs_values: (N,) int64 the file's observed value (``obsValue``) of each vector.
        num_obs_value: Number of observed values of the model (1 for a flat POMDP).
        model: The model name the file was written for (informative; APPL does not check it).
    """

    vectors: FloatArray
    actions: IntArray
    obs_values: IntArray
    num_obs_value: int
    model: str = ""

    @property
    def vector_length(self) -> int:
        return int(self.vectors.shape[1])


@dataclass(frozen=True)
class PolicyIndex:
    """Where a MOMDP's observed states and actions are in the model file.

    Attributes:
        x_index: (X,) int64 the file's observed value of each MOMDP observed state.
        num_obs_value: Number of the file's observed values (absorbing ones included).
        action_index: (A,) int64 the file's action of each MOMDP action.
        n_file_actions: Number of the file's actions.
    """

    x_index: IntArray
    num_obs_value: int
    action_index: IntArray
    n_file_actions: int

    @staticmethod
    def identity(model: Momdp) -> PolicyIndex:
        """The MOMDP's own indices (a Cassandra file: one observed value, the file's actions)."""
        return PolicyIndex(np.arange(model.n_x), model.n_x, np.arange(model.n_a), model.n_a)

    @staticmethod
    def from_file_index(index: FileIndex) -> PolicyIndex:
        """The indices of a POMDPX file (:func:`planning.formats.pomdpx.read_pomdpx_indexed`)."""
        n_obs = int(np.prod(index.x_shape)) if index.x_shape else 1
        return PolicyIndex(
            np.asarray(index.x_index, np.int64), n_obs, np.asarray(index.action_index, np.int64), len(index.actions)
        )


def policy_text(policy: ApplPolicy) -> str:
    """The policy as APPL's XML (dense ``<Vector>`` entries, values written exactly as repr)."""
    head = (
        '<?xml version="1.0" encoding="ISO-8859-1"?>\n'
        f'<Policy version="0.1" type="value" model="{_attr(policy.model)}" '
        'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="policyx.xsd">\n'
        f'<AlphaVector vectorLength="{policy.vector_length}" numObsValue="{policy.num_obs_value}" '
        f'numVectors="{len(policy.vectors)}">\n'
    )
    rows = [
        f'<Vector action="{int(a)}" obsValue="{int(x)}">' + "".join(f"{float(v)!r} " for v in vec) + "</Vector>\n"
        for vec, a, x in zip(policy.vectors, policy.actions, policy.obs_values)
    ]
    return head + "".join(rows) + "</AlphaVector> </Policy>\n"


def write_appl_policy(policy: ApplPolicy, path: str | Path) -> Path:
    """Writes :func:`policy_text` to ``path`` atomically and returns the path."""
    out = Path(path)
    atomic_write_text(out, policy_text(policy))
    return out


def _attr(text: str) -> str:
    return text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")


def _int_attr(elem: ET.Element, name: str, what: str, path: str) -> int:
    raw = elem.get(name)
    try:
        return int(raw or "")
    except ValueError:
        raise ModelFileError(f"{what} needs an integer attribute {name} (got {raw!r})", path) from None


def _numbers(text: str | None, what: str, path: str) -> FloatArray:
    try:
        return np.array([float(t) for t in (text or "").split()], dtype=float)
    except ValueError:
        raise ModelFileError(f"{what}: not a list of numbers", path) from None


def read_appl_policy(path: str | Path) -> ApplPolicy:
    """Reads an APPL policy file (dense ``<Vector>`` and sparse ``<SparseVector>`` entries).

    Raises:
        ModelFileError: Not such a file, or its vectors disagree with its header (one line).
    """
    p = str(path)
    try:
        root = ET.parse(p).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelFileError(f"cannot parse the policy file: {exc}", p) from exc
    if root.tag != "Policy":
        raise ModelFileError(f"expected a <Policy> root element, found <{root.tag}>", p)
    if root.get("type", "value") != "value":
        raise ModelFileError(f'only policies of type "value" are supported, not {root.get("type")!r}', p)
    av = root.find("AlphaVector")
    if av is None:
        raise ModelFileError("no <AlphaVector> element", p)
    ny = _int_attr(av, "vectorLength", "<AlphaVector>", p)
    n_obs = _int_attr(av, "numObsValue", "<AlphaVector>", p) if av.get("numObsValue") is not None else 1
    if ny < 1 or n_obs < 1:
        raise ModelFileError(f"vectorLength ({ny}) and numObsValue ({n_obs}) must be >= 1", p)
    vectors, actions, xs = [], [], []
    for k, elem in enumerate(av):
        what = f"vector {k + 1} (<{elem.tag}>)"
        if elem.tag not in ("Vector", "SparseVector"):
            raise ModelFileError(f"{what}: expected <Vector> or <SparseVector>", p)
        a = _int_attr(elem, "action", what, p)
        x = _int_attr(elem, "obsValue", what, p)
        if a < 0 or not 0 <= x < n_obs:
            raise ModelFileError(f"{what}: action {a} or obsValue {x} out of range (numObsValue {n_obs})", p)
        if elem.tag == "Vector":
            vec = _numbers(elem.text, what, p)
            if len(vec) != ny:
                raise ModelFileError(f"{what} has {len(vec)} entries, vectorLength is {ny}", p)
        else:
            vec = np.zeros(ny)
            for entry in elem.findall("Entry"):
                pair = _numbers(entry.text, what, p)
                if len(pair) != 2 or not pair[0].is_integer() or not 0 <= pair[0] < ny:
                    raise ModelFileError(f"{what}: an <Entry> must be 'index value' with index < {ny}", p)
                vec[int(pair[0])] = pair[1]
        if not np.all(np.isfinite(vec)):
            raise ModelFileError(f"{what} has a non-finite entry", p)
        vectors.append(vec)
        actions.append(a)
        xs.append(x)
    declared = av.get("numVectors")
    if declared is not None and _int_attr(av, "numVectors", "<AlphaVector>", p) != len(vectors):
        raise ModelFileError(f"numVectors is {declared} but the file holds {len(vectors)} vectors", p)
    if not vectors:
        raise ModelFileError("the policy holds no vectors", p)
    return ApplPolicy(
        np.array(vectors, dtype=float),
        np.array(actions, dtype=np.int64),
        np.array(xs, dtype=np.int64),
        n_obs,
        root.get("model", ""),
    )


def to_file_terms(
    model: Momdp,
    index: PolicyIndex,
    vectors: npt.ArrayLike,
    xs: npt.ArrayLike,
    actions: npt.ArrayLike,
    name: str = "",
) -> ApplPolicy:
    """A policy's full vectors in the MOMDP's indices, as an :class:`ApplPolicy` in the file's.

    Args:
        model: The MOMDP. index: where its observed states and actions are in the file.
        vectors: (N, Y) alpha vectors; xs, actions: (N,) their MOMDP observed state and action.
        name: The model file's name, for the ``model`` attribute.

    Observed values of the file that are not MOMDP states (absorbing ones: every action keeps
    them at reward 0, so their value is 0) get one zero vector with action 0, so that every
    observed value has a vector, as APPL's evaluator expects.
    """
    vec = np.asarray(vectors, dtype=float).reshape(-1, model.n_y)
    xs_f = index.x_index[np.asarray(xs, np.int64)]
    act_f = index.action_index[np.asarray(actions, np.int64)]
    rest = np.setdiff1d(np.arange(index.num_obs_value), index.x_index)
    vec = np.vstack([vec, np.zeros((len(rest), model.n_y))])
    xs_f = np.concatenate([xs_f, rest])
    act_f = np.concatenate([act_f, np.zeros(len(rest), np.int64)])
    order = np.argsort(xs_f, kind="stable")  # APPL writes the vectors observed value by observed value
    return ApplPolicy(vec[order], act_f[order], xs_f[order], index.num_obs_value, name)


def to_momdp_terms(
    policy: ApplPolicy, model: Momdp, index: PolicyIndex, path: str | Path | None = None
) -> tuple[FloatArray, IntArray, IntArray]:
    """The policy's vectors in the MOMDP's indices: (N, Y) vectors, (N,) observed states, (N,) actions.

    Vectors at observed values that are not MOMDP states (absorbing ones) are left out.

    Raises:
        ModelFileError: The policy is for another model: vector length, number of observed
            values, an action out of range or unavailable where the vector is, or an observed
            state without a vector (one line naming the file and what does not match).
    """
    p = None if path is None else str(path)
    if policy.vector_length != model.n_y:
        raise ModelFileError(
            f"the policy's vectors have {policy.vector_length} entries but the model has {model.n_y} hidden "
            "states; the policy is for another model",
            p,
        )
    if policy.num_obs_value != index.num_obs_value:
        raise ModelFileError(
            f"the policy has {policy.num_obs_value} observed values but the model has {index.num_obs_value}; "
            "the policy is for another model",
            p,
        )
    bad = np.flatnonzero(policy.actions >= index.n_file_actions)
    if len(bad):
        raise ModelFileError(
            f"vector {bad[0] + 1} has action {policy.actions[bad[0]]} but the model has {index.n_file_actions} "
            "actions; the policy is for another model",
            p,
        )
    x_of_value = np.full(index.num_obs_value, -1, np.int64)
    x_of_value[index.x_index] = np.arange(model.n_x)
    # MOMDP action of (observed state, file action): split actions are each available on their group only.
    a_of = np.full((model.n_x, index.n_file_actions), -1, np.int64)
    for a in range(model.n_a - 1, -1, -1):
        rows = np.flatnonzero(model.available[:, a])
        a_of[rows, index.action_index[a]] = a
    vectors, xs, acts = [], [], []
    for k, (vec, fx, fa) in enumerate(zip(policy.vectors, policy.obs_values, policy.actions)):
        x = int(x_of_value[fx])
        if x < 0:
            continue
        a = int(a_of[x, fa])
        if a < 0:
            raise ModelFileError(
                f"vector {k + 1}: action {fa} is not available at observed value {fx}; the policy is for another model",
                p,
            )
        vectors.append(vec)
        xs.append(x)
        acts.append(a)
    missing = np.setdiff1d(np.arange(model.n_x), np.array(xs, np.int64))
    if len(missing):
        raise ModelFileError(
            f"no vector for observed value {index.x_index[missing[0]]}; the policy is for another model", p
        )
    return np.array(vectors, dtype=float), np.array(xs, np.int64), np.array(acts, np.int64)

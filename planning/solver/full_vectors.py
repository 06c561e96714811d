"""An :class:`AlphaPolicy` as full alpha vectors per observed state, and back.

The solver keeps continuation vectors c ∈ Γ_{k(x,a)} and adds the reward R[x, a] when it acts;
policy files of other solvers (APPL's ``.policy``) hold full vectors α over the hidden states,
each tied to an observed state x and an action a, with V(x, b) = max_α α·b. The full vectors of
a policy are α = R[x, a] + c for every available a and every c of its key, and α = R[x, a] for a
terminal a. Read back, each (x, a) gets a key of its own, so μ(x, b) = the action of the best α
at x, exactly the policy the vectors describe.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from nvp.typing import FloatArray, IntArray
from planning.model.pomdp import Momdp
from planning.solver.alpha_policy import AlphaPolicy


def full_vectors(policy: AlphaPolicy) -> tuple[FloatArray, IntArray, IntArray]:
    """The policy's full vectors: (N, Y) α, (N,) observed state x and (N,) action a of each.

    V_L(x, b) = max over the α of x of α·b equals :meth:`AlphaPolicy.value` (up to rounding).
    """
    nx, na, ny = policy.reward.shape
    order = np.argsort(policy.keys, kind="stable")
    keys = policy.keys[order]
    vecs, xs, acts = [], [], []
    for x in range(nx):
        for a in np.flatnonzero(policy.available[x]):
            k = int(policy.key_of[x, a])
            if k < 0:
                cont = np.zeros((1, ny))
            else:
                lo, hi = np.searchsorted(keys, [k, k + 1])
                cont = policy.vectors[order[lo:hi]]
            vecs.append(policy.reward[x, a][None, :] + cont)
            xs.append(np.full(len(cont), x, np.int64))
            acts.append(np.full(len(cont), a, np.int64))
    if not vecs:
        return np.zeros((0, ny)), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.vstack(vecs), np.concatenate(xs), np.concatenate(acts)


def policy_from_full_vectors(
    model: Momdp,
    vectors: npt.ArrayLike,
    xs: npt.ArrayLike,
    actions: npt.ArrayLike,
    meta: dict[str, Any] | None = None,
) -> AlphaPolicy:
    """The :class:`AlphaPolicy` acting on full vectors α (N, Y) with observed states xs and actions (N,).

    Every (x, a) is its own key x·A + a and the policy's reward is zero, so
    Q(x, b, a) = max over the α of (x, a) of α·b (−inf where there is none) and μ(x, b) is the
    action of the best α at x.
    """
    nx, na, ny = model.reward.shape
    xs_i = np.asarray(xs, np.int64)
    acts = np.asarray(actions, np.int64)
    return AlphaPolicy(
        np.asarray(vectors, dtype=float).reshape(-1, ny),
        xs_i * na + acts,
        np.zeros((nx, na, ny)),
        np.asarray(model.available, bool),
        np.arange(nx * na, dtype=np.int64).reshape(nx, na),
        float(model.discount),
        tuple(model.a_names),
        tuple(model.y_names),
        meta or {},
    )

"""NVP with predicted occlusions: the solved ψ = ψ∅ policy, corrected by one Bayesian backup for
the occlusion state the robot predicts at each candidate viewpoint (issue 16).

The paper solves its POMDP once, off-line, with h_z(x, c, r, ψ∅) at every step ("the future
sequence of viewpoints is planned with the assumption that there are no occlusions"). On a
cluttered table the perceived scene predicts ψ̂(x') for every candidate viewpoint
(``perception.occlusion_prediction``), and a re-solve of the MOMDP per object and per change
of ψ̂ does not fit the ≤ 1 s a step may take (the default problem's solve runs for 60 s and
still has a 6.7 % gap, docs/benchmarks.md). So the solved policy is *adapted*. With the one-step
backup of the solved lower bound V_L under an observation model h,

    B_h(x', p) = γ Σ_z P_h(z | p, x') · V_L(x', T_h(p, x', z)),   P_h(z | p, x') = Σ_y p(y) h_z(x', y),

the value of moving to x' is the solved policy's Q-value less what the predicted occlusion takes
from the next measurement:

    Q(x, p, x') = Q_L(x, p, x') − [B_{h(ψ∅)}(x', p) − B_{h(ψ̂(x'))}(x', p)]
    Q(x, p, d)  = −λ J_D(d, ·)·p

The paper's own planning assumption still holds for the steps after the next one (ψ_s = ψ∅ for
s > t + 1, inside V_L and Q_L), and the next one is planned with the occlusion the robot can see
coming. Where ψ̂ = ψ∅ the correction is 0, so with nothing predicted occluded the policy *is* the
solved policy. A viewpoint whose predicted model is the same for every hypothesis (ψ̂ = full:
nothing measurable) carries no information: it is removed from the moves offered (here and in
V_L), so the policy never pays to go there. ψ̂ is set before every step
(:meth:`OcclusionAwareNvpPolicy.set_occlusion`), so the plan follows the scene as perceived:
re-planning when ψ̂ changes costs two backups per partially occluded candidate, no re-solve.

Cost per step: 2 × |Z| posteriors × the N alpha vectors per partially occluded candidate
(milliseconds; the prediction itself dominates, docs/planning.md gives the measured times).
Without ψ̂ (None) the policy is the solved policy (:class:`~planning.policies.nvp.NvpPolicy`,
"restrict").
"""

from __future__ import annotations

from collections.abc import Callable, Collection

import numpy as np

from nvp.errors import InputError
from planning.model.pomdp import ActiveDetectionPomdp
from planning.policies.base import Action, allowed_viewpoints, checked_belief, choose
from planning.solver.alpha_policy import AlphaPolicy

ObservationModelOf = Callable[[int], np.ndarray]
"""ψ ↦ (X, M, Z) h_z(x, c, r, ψ) on the problem's viewpoints and hypotheses."""


class OcclusionAwareNvpPolicy:
    """μ(x, p; ψ̂): one backup with the predicted observation model over the solved lower bound.

    Args:
        problem: the problem the alpha vectors were solved for (ψ = ψ∅).
        policy: its :class:`AlphaPolicy`.
        model_of: ψ ↦ (X, M, Z) observation model for occlusion state ψ (cached by the caller).

    Attributes:
        psi: (X,) int the predicted occlusion state of every viewpoint (None: not set).
        last_q: (X + M,) the Q-values of the last step (−inf: not allowed), for reports and tests.
    """

    name = "nvp-occlusion"

    def __init__(self, problem: ActiveDetectionPomdp, policy: AlphaPolicy, model_of: ObservationModelOf) -> None:
        nx, m = problem.n_viewpoints, problem.n_hypotheses
        if policy.reward.shape[1:] != (nx + m, m) or policy.reward.shape[0] < nx:
            raise InputError(f"the policy was solved for {policy.reward.shape[1]} actions, not this problem's {nx + m}")
        self.problem, self.policy, self.model_of = problem, policy, model_of
        self.psi: np.ndarray | None = None
        self.last_q: np.ndarray | None = None
        # Alpha vectors grouped by key, so max_{c ∈ Γ_k} c·b is one matmul and one reduceat.
        order = np.argsort(policy.keys, kind="stable")
        self._vectors = np.ascontiguousarray(policy.vectors[order].T)  # (Y, N)
        keys = policy.keys[order]
        self._starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]]) if len(keys) else np.zeros(0, np.int64)
        n_keys = int(policy.key_of.max()) + 1 if policy.key_of.size else 0
        self._column = np.full(max(n_keys, 1), -1, dtype=np.int64)  # key → column of the reduced scores
        if len(keys):
            self._column[keys[self._starts]] = np.arange(len(self._starts))

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def set_occlusion(self, psi: np.ndarray | None) -> None:
        """ψ̂(x) for every viewpoint (None: plan as the solved policy, ψ = ψ∅ everywhere)."""
        if psi is None:
            self.psi = None
            return
        p = np.asarray(psi, dtype=np.int64)
        if p.shape != (self.problem.n_viewpoints,):
            raise InputError(f"predicted occlusion states must be ({self.problem.n_viewpoints},), got {p.shape}")
        self.psi = p

    def predicted_model(self) -> np.ndarray:
        """(X, M, Z) h_z(x, c, r, ψ̂(x)): each viewpoint's row from the model of its predicted state."""
        assert self.psi is not None
        out = np.empty(self.problem.h.shape)
        for s in np.unique(self.psi):
            rows = self.psi == s
            out[rows] = self.model_of(int(s))[rows]
        return out

    def values(self, x: int, beliefs: np.ndarray, allowed: np.ndarray) -> np.ndarray:
        """V_L(x, b) for many beliefs: (K,) from (K, Y), the max over the ``allowed`` (A,) actions."""
        pol = self.policy
        q = beliefs @ pol.reward[x].T  # (K, A)
        k = pol.key_of[x]
        cont = np.zeros_like(q)
        has_key = k >= 0
        if len(self._starts):
            best = np.maximum.reduceat(beliefs @ self._vectors, self._starts, axis=1)  # (K, keys with vectors)
            col = self._column[np.maximum(k, 0)]
            with_vectors = has_key & (col >= 0)
            cont[:, with_vectors] = best[:, col[with_vectors]]
            cont[:, has_key & (col < 0)] = -np.inf
        else:
            cont[:, has_key] = -np.inf
        ok = pol.available[x] & allowed
        return np.where(ok[None, :], q + cont, -np.inf).max(axis=1)

    def backup(self, x: int, belief: np.ndarray, h: np.ndarray, allowed: np.ndarray) -> float:
        """B_h(x, p) = γ Σ_z P_h(z | p, x) V_L(x, T_h(p, x, z)) for one viewpoint's model ``h`` (M, Z)."""
        joint = belief[:, None] * h  # (M, Z)
        pz = joint.sum(axis=0)
        post = (joint / pz).T  # (Z, M)
        return self.policy.discount * float(pz @ self.values(x, post, allowed))

    def act(self, x: int, belief: np.ndarray, visited: Collection[int], mask: np.ndarray | None) -> Action:
        nx, pol = self.problem.n_viewpoints, self.policy
        p = checked_belief(self.problem, belief)
        allowed_x = allowed_viewpoints(self.problem, mask) & self.problem.mask
        psi = self.psi
        if psi is not None:
            h = self.predicted_model()  # (X, M, Z)
            allowed_x = allowed_x & (np.ptp(h, axis=1).max(axis=1) > 1e-12)  # same row for every hypothesis: no info
        allowed = np.concatenate([allowed_x, np.ones(self.problem.n_hypotheses, dtype=bool)])
        q = pol.q_values(int(x), p, allowed)
        if psi is not None:
            h0 = self.problem.h
            differs = np.any(h != h0, axis=(1, 2))  # ψ̂(x') ≠ ψ∅ (or a model that says otherwise)
            for xn in np.flatnonzero(allowed_x & differs):
                loss = self.backup(int(xn), p, h0[xn], allowed) - self.backup(int(xn), p, h[xn], allowed)
                q[xn] -= loss
        self.last_q = q
        return choose(q, nx)

"""The observation models h_z(x, c, r, ψ) of every occlusion state, on the planning viewpoints and
hypotheses, for the occlusion-aware and joint planners (``planning.policies.occlusion_aware``,
``planning.policies.joint``).

ψ∅ is the stack's own problem's h; ψ = full is uniform (no information, as the nominal model
stores it); a partial state is mapped by the paper's four steps
(:meth:`perception.observation_model.ObservationModel.planning_model`), all of them built when the
first occlusion-aware policy of a process is made (:meth:`OcclusionModels.prepare`, outside any
planning step) and kept for the process (≈ 0.3 s per state on the default model; 14 such states).
"""

from __future__ import annotations

import time

import numpy as np

from perception.occlusion import FULL, N_STATES, NONE
from planning.episode.detection_stack import DetectionStack
from planning.policies.joint import JointNvpPolicy
from planning.policies.occlusion_aware import OcclusionAwareNvpPolicy


class OcclusionModels:
    """ψ ↦ (X, M, Z) h_z(x, c, r, ψ) for one detection stack, computed once per state.

    Attributes:
        build_s: seconds spent mapping each partial state (for reports).
    """

    def __init__(self, stack: DetectionStack) -> None:
        self.stack = stack
        self._h: dict[int, np.ndarray] = {NONE: np.asarray(stack.problem.h)}
        self.build_s: dict[int, float] = {}

    def __call__(self, psi: int) -> np.ndarray:
        psi = int(psi)
        if psi not in self._h:
            t0 = time.perf_counter()
            if psi == FULL:
                h = np.full(self.stack.problem.h.shape, 1.0 / self.stack.problem.n_observations)
            else:
                stack = self.stack
                h = stack.observation_model.planning_model(stack.directions, stack.hypothesis_tuples, psi)
            h.setflags(write=False)
            self._h[psi] = h
            self.build_s[psi] = time.perf_counter() - t0
        return self._h[psi]

    def prepare(self) -> None:
        """Builds the model of every occlusion state now (a one-off cost per process, ≈ 0.3 s per
        partial state on the default model), so that no planning step pays for the first time it
        meets a state."""
        for psi in range(N_STATES):
            self(psi)


_MODELS: dict[int, tuple[DetectionStack, OcclusionModels]] = {}


def occlusion_models(stack: DetectionStack) -> OcclusionModels:
    """The (process-wide) :class:`OcclusionModels` of ``stack`` (the stack is kept with them, so
    its id is not reused while they are)."""
    key = id(stack)
    if key not in _MODELS or _MODELS[key][0] is not stack:
        _MODELS[key] = (stack, OcclusionModels(stack))
    return _MODELS[key][1]


def prepared_models(stack: DetectionStack) -> OcclusionModels:
    """The stack's :class:`OcclusionModels` with every state built (the first call per process builds
    them; policies are made between planning steps, so the steps never do)."""
    models = occlusion_models(stack)
    models.prepare()
    return models


def occlusion_policy(stack: DetectionStack) -> OcclusionAwareNvpPolicy:
    """A fresh occlusion-aware NVP policy on the stack's solved policy and its occlusion models."""
    return OcclusionAwareNvpPolicy(stack.problem, stack.ensure_solved(), prepared_models(stack))


def joint_policy(stack: DetectionStack) -> JointNvpPolicy:
    """A fresh joint policy (the occlusion-aware one, its moves scored for the other objects in view too)."""
    return JointNvpPolicy(stack.problem, stack.ensure_solved(), prepared_models(stack))

"""The observation models h_z(x, c, r, ψ) of every occlusion state, on the planning viewpoints and
hypotheses, for the occlusion-aware and joint planners (``planning.policies.occlusion_aware``,
``planning.policies.joint``).

ψ∅ is the stack's own problem's h; ψ = full is uniform (no information, as the nominal model
stores it); a partial state is mapped by the paper's four steps
(:meth:`perception.observation_model.ObservationModel.planning_model`), all 14 of them built when the
first occlusion-aware policy of a process is made (:meth:`OcclusionModels.prepare`, outside any
planning step) and kept for the process.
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
        """Builds the model of every occlusion state now (a one-off cost per process: 9.4 s of CPU for
        the 14 partial states of the default model, measured once by a one-off script at a load of
        about 3), so that no planning step pays for the first time it meets a state."""
        for psi in range(N_STATES):
            self(psi)


_MODELS: dict[int, tuple[DetectionStack, OcclusionModels]] = {}


def occlusion_models(stack: DetectionStack) -> OcclusionModels:
    """The (process-wide) :class:`OcclusionModels` of ``stack``, every state built by the first call
    (policies are made between planning steps, so no step builds one); the stack is kept with them,
    so its id is not reused while they are."""
    key = id(stack)
    if key not in _MODELS or _MODELS[key][0] is not stack:
        models = OcclusionModels(stack)
        models.prepare()
        _MODELS[key] = (stack, models)
    return _MODELS[key][1]


def occlusion_policy(stack: DetectionStack) -> OcclusionAwareNvpPolicy:
    """A fresh occlusion-aware NVP policy on the stack's solved policy and its occlusion models."""
    return OcclusionAwareNvpPolicy(stack.problem, stack.ensure_solved(), occlusion_models(stack))


def joint_policy(stack: DetectionStack) -> JointNvpPolicy:
    """A fresh joint policy (the occlusion-aware one, its moves scored for the other objects in view too)."""
    return JointNvpPolicy(stack.problem, stack.ensure_solved(), occlusion_models(stack))

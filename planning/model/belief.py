"""The Bayes filter p_{t+1} = T(p_t, x_{t+1}, z_{t+1}, ψ_{t+1}) (paper: "Active Hypothesis Testing").

    p_{t+1}(c, r) = h_z(x, c, r, ψ) p_t(c, r) / Σ_{c', r'} h_z(x, c', r', ψ) p_t(c', r')

The core entry point is :func:`update`, which takes the likelihood vector over the M
hypotheses directly (the episode loop reads it from the perception layer's model for
the observed occlusion state ψ). :func:`update_with_model` indexes an observation-model
array for you.

Numerical safety: the likelihood is scaled by its maximum before the product (the
posterior does not change, underflow cannot zero it), and the result is renormalised.

**Zero-likelihood observations.** If every hypothesis the belief supports gives a (near)
zero likelihood — the product p·h sums to less than ``ZERO_MASS`` relative to the largest
likelihood, or the likelihood is all zero / not finite — the observation carries no usable
evidence for this belief (a model failure, or a "no observation" result). The belief is then
returned **unchanged** (never all zeros, never NaN) and :func:`update_checked` reports
``informative=False`` so the caller can log it. Models built by this project have no zero
entries, so this only happens with foreign or corrupt models.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from nvp.errors import InputError
from nvp.typing import FloatArray

ZERO_MASS = 1e-300


def normalize(p: npt.ArrayLike) -> FloatArray:
    """A copy of p (M,) scaled to sum 1; uniform if it sums to 0. Raises on negative or NaN entries."""
    p = np.asarray(p, dtype=float)
    if p.ndim != 1 or p.size == 0 or not np.all(np.isfinite(p)) or np.any(p < 0):
        raise InputError(f"a belief must be a non-empty 1-D array of finite numbers >= 0, got {p!r}")
    s = p.sum()
    return p / s if s > 0 else np.full(p.size, 1.0 / p.size)


def update_checked(p: npt.ArrayLike, likelihood: npt.ArrayLike) -> tuple[FloatArray, bool]:
    """Bayes update with a report of whether the observation was usable.

    Args:
        p: (M,) float64 prior belief over hypotheses (sums to 1).
        likelihood: (M,) float64 h_z(x, c, r, ψ) for every hypothesis.

    Returns:
        (posterior (M,) float64, informative). ``informative`` is False when the observation
        had (near) zero likelihood under every supported hypothesis; the posterior is then p.
    """
    p = np.asarray(p, dtype=float)
    lik = np.asarray(likelihood, dtype=float)
    if lik.shape != p.shape:
        raise InputError(f"likelihood has shape {lik.shape} but the belief has {p.shape}")
    if np.any(lik < 0):
        raise InputError("likelihoods must be >= 0")
    peak = lik.max() if np.all(np.isfinite(lik)) else np.nan
    if not np.isfinite(peak) or peak <= 0:
        return p.copy(), False
    w = p * (lik / peak)
    s = w.sum()
    if not np.isfinite(s) or s <= ZERO_MASS:
        return p.copy(), False
    return w / s, True


def update(p: npt.ArrayLike, likelihood: npt.ArrayLike) -> FloatArray:
    """T(p, x, z, ψ) from the likelihood vector: (M,) posterior. See the module doc for zero likelihoods."""
    return update_checked(p, likelihood)[0]


def update_with_model(p: npt.ArrayLike, h: npt.ArrayLike, x: int, z: int, psi: int | None = None) -> FloatArray:
    """T(p, x, z, ψ) with an observation-model array.

    Args:
        p: (M,) belief.
        h: (X, M, Z) planning model h_z(x, c, r, ψ∅), or (X, M, Z, Ψ) with occlusion states.
        x: Viewpoint index; z: observation index; psi: occlusion index (needed for a 4-D h).
    """
    h = np.asarray(h)
    if h.ndim == 3:
        lik = h[x, :, z]
    elif h.ndim == 4:
        if psi is None:
            raise InputError("a 4-D observation model (X, M, Z, Ψ) needs the occlusion state psi")
        lik = h[x, :, z, psi]
    else:
        raise InputError(f"observation model must be (X, M, Z) or (X, M, Z, Ψ), got shape {h.shape}")
    return update(p, lik)


def posterior(prior: npt.ArrayLike, h: npt.ArrayLike, xs: npt.ArrayLike, zs: npt.ArrayLike) -> FloatArray:
    """The belief after a sequence of observations, in log space: (M,) float64.

    Args:
        prior: (M,) p_0.
        h: (X, M, Z) observation model.
        xs, zs: (T,) int viewpoints and observations.
    """
    prior = normalize(prior)
    with np.errstate(divide="ignore"):
        logp = np.log(prior) + np.log(np.asarray(h)[np.asarray(xs, int), :, np.asarray(zs, int)]).sum(axis=0)
    if not np.any(np.isfinite(logp)):
        return prior
    logp -= logp[np.isfinite(logp)].max()
    w: FloatArray = np.exp(logp)
    post: FloatArray = w / w.sum()
    return post


def entropy_bits(p: npt.ArrayLike) -> float:
    """Shannon entropy of a belief in bits."""
    p = np.asarray(p, dtype=float)
    nz = p[p > 0]
    return float(-(nz * np.log2(nz)).sum())

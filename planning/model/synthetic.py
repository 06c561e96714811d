"""A seeded synthetic observation model h[x, hypothesis, z] with the structure of the real one.

It stands in for the perception layer's model (same shape and observation index) so the
planner can be developed and tested without rendering. Observation index as the paper's:
templates g = 0 … G−1 of object of interest i give z = i·G + g; the other |D| − |I| models
give z = G·|I| + j, so |Z| = G·|I| + |D| − |I| (57 for G = 48, |D| = 10, |I| = 1).

Structure, for an object of interest with orientation R seen from viewpoint direction d
(world frame, from the centroid): the view in the object frame is v = Rᵀd, and

* with probability p_class(v) the detector names the right object, and then a template
  near v (von Mises–Fisher on the template directions, concentration κ), near the mirrored
  view (the object is roughly left/right symmetric), or — from views that hide the handle
  (behind the object, low elevation) — any template at v's elevation: the yaw ambiguity of
  a body of revolution;
* otherwise a clutter model, with a seeded confusion profile (one "look-alike" model gets
  most of it).

p_class varies over the fine viewsphere with a seeded smooth noise field in the object frame,
so rotating the object and the viewpoint together leaves h unchanged, as in the real model.
The dummy hypothesis H(c∅) mixes the clutter models, each seen from a random yaw: its own
observation most of the time, other clutter sometimes, and interest templates (a false
positive, spread over azimuths at the view's elevation) with a small probability.
Every entry is smoothed (ε added, renormalised): no zeros.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from nvp.errors import ConfigError
from nvp.sphere import fine_directions, template_directions
from nvp.typing import FloatArray
from planning.model.hypotheses import HypothesisConfig, HypothesisSet
from planning.model.viewsphere import planning_viewpoints


@dataclass(frozen=True)
class SyntheticModelConfig:
    """Knobs of the synthetic detector (defaults give roughly the paper's static accuracy).

    Attributes:
        n_templates: G, template viewpoints per object (paper: 48).
        n_database: |D|, models in the database (objects of interest included).
        p_class_good, p_class_bad: P(right object) from the most / least informative views.
        concentration: κ of the template distribution around the true relative view.
        mirror: Weight of the mirrored view.
        ambiguity_max: Weight of the azimuth-free part from views hiding the handle.
        elevation_sigma: Spread (rad) of the azimuth-free part in elevation.
        noise: Std of the seeded logit noise on p_class over the fine viewsphere.
        clutter_self: Mean P(a clutter model is recognised as itself).
        false_positive: Mean P(a clutter model matches an interest template).
        smoothing: ε added to every entry before renormalising.
        seed: Seed of every random choice.
    """

    n_templates: int = 48
    n_database: int = 10
    p_class_good: float = 0.8
    p_class_bad: float = 0.45
    concentration: float = 12.0
    mirror: float = 0.15
    ambiguity_max: float = 0.7
    elevation_sigma: float = 0.25
    noise: float = 0.35
    clutter_self: float = 0.7
    false_positive: float = 0.12
    smoothing: float = 1e-4
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n_templates < 1 or self.n_database < 2:
            raise ConfigError("need at least one template and two database models")
        for name in ("p_class_good", "p_class_bad", "mirror", "ambiguity_max", "clutter_self", "false_positive"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be a probability, got {getattr(self, name)}")


def n_observations(n_templates: int, n_database: int, n_interest: int) -> int:
    """|Z| = G·|I| + |D| − |I|."""
    return n_templates * n_interest + n_database - n_interest


def _softmax_rows(logits: FloatArray) -> FloatArray:
    e: FloatArray = np.exp(logits - logits.max(axis=-1, keepdims=True))
    p: FloatArray = e / e.sum(axis=-1, keepdims=True)
    return p


def _elevation(u: FloatArray) -> FloatArray:
    el: FloatArray = np.arcsin(np.clip(u[..., 2], -1.0, 1.0))
    return el


def synthetic_observation_model(
    viewpoints: npt.ArrayLike | None = None,
    hypotheses: HypothesisSet | None = None,
    config: SyntheticModelConfig = SyntheticModelConfig(),
) -> FloatArray:
    """A synthetic h_z(x, c, r, ψ∅): (X, M, Z) float64, rows sum to 1, no zeros.

    Args:
        viewpoints: (X, 3) unit directions (default: the 42 planning viewpoints).
        hypotheses: The hypotheses (default: one object of interest, 6 yaws, + null).
        config: Detector knobs and seed.
    """
    d = planning_viewpoints() if viewpoints is None else np.asarray(viewpoints, dtype=float)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    hyps = HypothesisSet.from_config(HypothesisConfig()) if hypotheses is None else hypotheses
    interest = list(hyps.interest)
    n_i, G, nD = len(interest), config.n_templates, config.n_database
    if n_i >= nD:
        raise ConfigError(f"the database ({nD} models) must hold more models than the {n_i} objects of interest")
    n_c = nD - n_i  # clutter models
    nz = n_observations(G, nD, n_i)
    rng = np.random.default_rng(config.seed)
    tmpl = template_directions(G)
    tmpl_elev = _elevation(tmpl)
    fine = fine_directions()
    field = rng.normal(0.0, config.noise, size=(n_i, len(fine)))
    # Clutter confusion: each interest class has a look-alike clutter model.
    lookalike = rng.integers(0, n_c, size=n_i)
    clutter_to_clutter = rng.dirichlet(np.full(n_c, 0.5), size=n_c)
    self_p = np.clip(rng.normal(config.clutter_self, 0.08, size=n_c), 0.3, 0.95)
    fp = np.clip(rng.normal(config.false_positive, 0.04, size=n_c), 0.0, 0.4)
    fp = np.minimum(fp, 0.98 - self_p)

    def azimuth_free(u: FloatArray) -> FloatArray:
        w: FloatArray = np.exp(-0.5 * ((tmpl_elev[None, :] - _elevation(u)[:, None]) / config.elevation_sigma) ** 2)
        p: FloatArray = w / w.sum(axis=1, keepdims=True)
        return p

    h = np.zeros((len(d), len(hyps), nz))
    for m_idx, hyp in enumerate(hyps):
        if hyp.cls is None:  # H(c∅), filled below
            continue
        ci = interest.index(hyp.cls)
        v = d @ hyp.rotation  # rows: Rᵀ d, the view direction in the object frame
        az = np.arctan2(v[:, 1], v[:, 0])
        hidden = ((1.0 - np.cos(az)) / 2.0) ** 2 * (1.0 - v[:, 2] ** 2)  # handle behind the body
        vm = v * np.array([1.0, -1.0, 1.0])
        near = _softmax_rows(config.concentration * (v @ tmpl.T))
        mirr = _softmax_rows(config.concentration * (vm @ tmpl.T))
        amb = config.ambiguity_max * hidden
        mir = config.mirror * (1.0 - amb)
        templates = (1.0 - amb - mir)[:, None] * near + mir[:, None] * mirr + amb[:, None] * azimuth_free(v)
        base = config.p_class_bad + (config.p_class_good - config.p_class_bad) * (1.0 - hidden)
        logit = np.log(base / (1.0 - base)) + field[ci, np.argmax(v @ fine.T, axis=1)]
        pc = 1.0 / (1.0 + np.exp(-logit))
        h[:, m_idx, ci * G : (ci + 1) * G] = pc[:, None] * templates
        rest = 1.0 - pc
        other = np.full(n_c, 0.3 / n_c)
        other[lookalike[ci]] += 0.7
        h[:, m_idx, G * n_i :] = rest[:, None] * (0.85 * other)[None, :]
        for cj in range(n_i):  # confusion with the other objects of interest
            if cj != ci:
                h[:, m_idx, cj * G : (cj + 1) * G] += (0.15 * rest / max(n_i - 1, 1))[:, None] * azimuth_free(v)
        if n_i == 1:
            h[:, m_idx, G * n_i :] += (0.15 * rest)[:, None] * other[None, :]
    # H(c∅): mixture over the clutter models with random yaw (only the elevation matters).
    null = np.zeros((len(d), nz))
    af = azimuth_free(d)
    for j in range(n_c):
        row = np.zeros((len(d), nz))
        row[:, G * n_i + j] = self_p[j]
        conf = clutter_to_clutter[j].copy()
        conf[j] = 0.0
        conf = conf / conf.sum() if conf.sum() > 0 else conf
        row[:, G * n_i :] += ((1.0 - self_p[j] - fp[j]) * conf)[None, :]
        for ci in range(n_i):
            row[:, ci * G : (ci + 1) * G] += (fp[j] / n_i) * af
        null += row / n_c
    h[:, hyps.null_index, :] = null
    h = np.clip(h, 0.0, None) + config.smoothing
    normalised: FloatArray = h / h.sum(axis=2, keepdims=True)
    return normalised

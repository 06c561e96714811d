"""planning.model.synthetic: the seeded stand-in for the perception layer's observation model."""

import numpy as np
import pytest

from nvp.errors import ConfigError
from nvp.sphere import template_directions
from planning.model.hypotheses import HypothesisConfig, HypothesisSet
from planning.model.synthetic import SyntheticModelConfig, n_observations, synthetic_observation_model
from planning.model.viewsphere import planning_viewpoints

G = 48


@pytest.fixture(scope="module")
def hyps() -> HypothesisSet:
    return HypothesisSet.from_config(HypothesisConfig())


@pytest.fixture(scope="module")
def h(hyps: HypothesisSet) -> np.ndarray:
    return synthetic_observation_model(planning_viewpoints(), hyps)


def test_shape_and_distributions(h: np.ndarray) -> None:
    assert n_observations(48, 10, 1) == 57 and n_observations(10, 6, 2) == 24
    assert h.shape == (42, 7, 57)
    np.testing.assert_allclose(h.sum(axis=2), 1.0, atol=1e-12)
    assert h.min() > 0.0  # smoothed: no zeros


def test_seeded(hyps: HypothesisSet, h: np.ndarray) -> None:
    np.testing.assert_array_equal(synthetic_observation_model(planning_viewpoints(), hyps), h)
    other = synthetic_observation_model(planning_viewpoints(), hyps, SyntheticModelConfig(seed=1))
    assert np.abs(other - h).max() > 1e-3
    np.testing.assert_array_equal(synthetic_observation_model(), h)  # the defaults are these


def test_turning_object_and_viewpoint_together_changes_nothing(hyps: HypothesisSet, h: np.ndarray) -> None:
    d = planning_viewpoints()
    for k in range(1, 6):
        R = hyps[k].rotation
        turned = synthetic_observation_model(d @ R, hyps)  # viewpoints Rᵀd: the object frame of hypothesis k
        np.testing.assert_allclose(turned[:, 0], h[:, k], atol=1e-12)
        np.testing.assert_allclose(turned[:, hyps.null_index], h[:, hyps.null_index], atol=1e-12)


def test_the_detector_names_the_right_object_and_view(hyps: HypothesisSet, h: np.ndarray) -> None:
    cfg = SyntheticModelConfig()
    right = h[:, :6, :G].sum(axis=2)  # P(an interest template) under interest hypotheses
    assert right.mean() > 0.5 and right.min() > 0.3 and right.max() < 0.95
    assert h[:, 6, :G].sum(axis=1).mean() < 2 * cfg.false_positive  # the null hypothesis: a false positive
    # From views that show the handle, the likeliest template is the relative view (or its mirror).
    d, tmpl = planning_viewpoints(), template_directions(G)
    seen = 0
    for x in range(len(d)):
        for k in range(6):
            v = d[x] @ hyps[k].rotation
            if v[0] / np.hypot(v[0], v[1]) > 0.5:
                seen += 1
                best = tmpl[np.argmax(h[x, k, :G])]
                angle = min(np.arccos(np.clip(best @ v, -1, 1)), np.arccos(np.clip(best @ (v * [1, -1, 1]), -1, 1)))
                assert np.degrees(angle) < 35.0
    assert seen > 40


def test_two_objects_of_interest() -> None:
    hyps = HypothesisSet.from_config(HypothesisConfig(interest=("a", "b"), n_yaw=2))
    cfg = SyntheticModelConfig(n_templates=12, n_database=5)
    h = synthetic_observation_model(planning_viewpoints(10), hyps, cfg)
    assert h.shape == (10, 5, n_observations(12, 5, 2))
    # object a's templates come first, then b's, then the clutter models
    assert h[:, :2, :12].sum(axis=2).mean() > h[:, :2, 12:24].sum(axis=2).mean()
    assert h[:, 2:4, 12:24].sum(axis=2).mean() > h[:, 2:4, :12].sum(axis=2).mean()


@pytest.mark.parametrize(
    "kw", [{"n_templates": 0}, {"n_database": 1}, {"p_class_good": 1.2}, {"mirror": -0.1}, {"false_positive": 2.0}]
)
def test_bad_config(kw: dict) -> None:
    with pytest.raises(ConfigError):
        SyntheticModelConfig(**kw)


def test_the_database_must_hold_clutter() -> None:
    hyps = HypothesisSet.from_config(HypothesisConfig(interest=("a", "b")))
    with pytest.raises(ConfigError, match="more models than"):
        synthetic_observation_model(planning_viewpoints(), hyps, SyntheticModelConfig(n_database=2))

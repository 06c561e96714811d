import numpy as np
import pytest

from nvp.errors import ConfigError
from planning.model.hypotheses import (
    DecisionCostConfig,
    Hypothesis,
    HypothesisConfig,
    HypothesisSet,
    best_decision,
    decision_cost_matrix,
    orientation_set,
    weighted_decision_cost,
)


def test_default_set_is_the_papers_six_yaws_plus_null_last():
    hs = HypothesisSet.from_config()
    assert len(hs) == 7 and hs.null_index == 6 and hs[6].is_null
    np.testing.assert_allclose([np.degrees(h.yaw) for h in hs.hypotheses[:6]], [0, 60, 120, 180, 240, 300])
    assert hs.labels[0] == "handlebottle@yaw0" and hs.labels[-1] == "null"
    assert hs.index("handlebottle", 2) == 2 and hs.index(None) == 6


def test_yaw_roll_set_has_24_orientations_plus_null():
    hs = HypothesisSet.from_config(HypothesisConfig(interest=("watercan",), n_yaw=6, n_roll=4))
    assert len(hs) == 25
    assert hs[1].roll == pytest.approx(np.pi / 2) and hs[4].yaw == pytest.approx(np.pi / 3)
    R = hs.rotations()
    assert R.shape == (25, 3, 3)
    np.testing.assert_allclose(R[-1], np.eye(3))


def test_paper_costs_zero_when_right_75_otherwise():
    jd = decision_cost_matrix(HypothesisSet.from_config())
    np.testing.assert_allclose(np.diag(jd), 0.0)
    off = jd[~np.eye(7, dtype=bool)]
    np.testing.assert_allclose(off, 75.0)


def test_cases_of_jd_and_lambda():
    # Two classes of interest without orientation cost: the paper's chairs/tables example.
    hs = HypothesisSet.from_orientations(["chair", "table"], [[(0, 0, 0)], [(0, 0, 0)]])
    cfg = DecisionCostConfig(k_orientation=0.0, k_false_positive=3.0, k_false_negative=7.0, lam=2.0)
    jd = decision_cost_matrix(hs, cfg)  # rows = decision (chair, table, null), cols = truth
    expected = np.array([[0, 7, 3], [7, 0, 3], [7, 7, 0]], dtype=float)
    np.testing.assert_allclose(jd, expected)
    np.testing.assert_allclose(weighted_decision_cost(hs, cfg), 2.0 * expected)


def test_orientation_cost_by_angle():
    hs = HypothesisSet.from_config(HypothesisConfig(n_yaw=4))
    jd = decision_cost_matrix(hs, DecisionCostConfig(k_orientation=90.0, orientation_cost="angle"))
    assert jd[0, 1] == pytest.approx(45.0)  # 90° apart → K·(π/2)/π
    assert jd[0, 2] == pytest.approx(90.0)
    assert jd[0, 4] == 75.0  # false negative unchanged


def test_best_decision_minimises_expected_cost():
    hs = HypothesisSet.from_config()
    cost = weighted_decision_cost(hs)
    p = np.array([0.1, 0.5, 0.1, 0.1, 0.1, 0.05, 0.05])
    d, c = best_decision(p, cost)
    assert d == 1 and c == pytest.approx(75 * 0.5)


@pytest.mark.parametrize("kw", [{"lam": -1.0}, {"k_false_positive": float("nan")}, {"orientation_cost": "huh"}])
def test_bad_cost_config(kw):
    with pytest.raises(ConfigError):
        DecisionCostConfig(**kw)


def test_bad_sets():
    with pytest.raises(ConfigError):
        orientation_set(0)
    with pytest.raises(ConfigError):
        HypothesisSet((Hypothesis(None), Hypothesis("a", 0)))
    with pytest.raises(ConfigError):
        HypothesisSet.from_config(HypothesisConfig(interest=("a", "a")))

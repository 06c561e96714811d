"""planning.model.problem: the default active-detection problem (the paper's simulation set-up)."""

import numpy as np
import pytest

from nvp.errors import InputError
from nvp.sphere import great_circle_distances
from planning.model.hypotheses import DecisionCostConfig, HypothesisConfig, HypothesisSet
from planning.model.motion_graph import MotionGraphConfig
from planning.model.problem import ProblemConfig, default_problem
from planning.model.synthetic import SyntheticModelConfig, synthetic_observation_model
from planning.model.viewsphere import planning_viewpoints


@pytest.fixture(scope="module")
def problem():
    return default_problem()


def test_the_papers_set_up(problem) -> None:
    assert problem.h.shape == (42, 7, 57) and problem.discount == 0.99
    assert problem.labels[-1] == "null" and problem.labels[0] == "handlebottle@yaw0"
    assert problem.source == "synthetic(seed=0)"
    np.testing.assert_allclose(problem.prior, np.full(7, 1 / 7), rtol=1e-12)
    np.testing.assert_allclose(problem.start, np.full(42, 1 / 42), rtol=1e-12)
    assert problem.mask.all()
    # g = g₀ + great-circle distance between viewpoints, staying g₀ + 2
    g = problem.move_cost
    d = great_circle_distances(planning_viewpoints())
    off = ~np.eye(42, dtype=bool)
    np.testing.assert_allclose(g[off], (1.0 + d)[off], atol=1e-9)
    np.testing.assert_array_equal(np.diag(g), np.full(42, 3.0))
    np.testing.assert_allclose(problem.movement[off], d[off], atol=1e-9)
    # a wrong decision costs 75, a right one nothing
    np.testing.assert_array_equal(problem.decision_cost, 75.0 * (1 - np.eye(7)))
    hyps = HypothesisSet.from_config(HypothesisConfig())
    np.testing.assert_array_equal(problem.h, synthetic_observation_model(planning_viewpoints(), hyps))


def test_configuration_reaches_the_problem() -> None:
    cfg = ProblemConfig(
        n_viewpoints=12,
        hypotheses=HypothesisConfig(n_yaw=4),
        costs=DecisionCostConfig(lam=2.0),
        motion=MotionGraphConfig(g0=0.5, stay_extra=1.0),
        discount=0.9,
        synthetic=SyntheticModelConfig(seed=3),
    )
    p = default_problem(config=cfg)
    assert p.h.shape == (12, 5, 57) and p.discount == 0.9 and p.g0 == 0.5
    assert p.source == "synthetic(seed=3)"
    np.testing.assert_array_equal(p.decision_cost, 150.0 * (1 - np.eye(5)))
    np.testing.assert_array_equal(np.diag(p.move_cost), np.full(12, 1.5))


def test_a_perception_model_mask_start_and_prior(problem) -> None:
    h = problem.h[:, :, ::-1].copy()  # any valid (42, 7, Z) model
    mask = np.arange(42) < 20
    p = default_problem(h, mask=mask, start=3, prior=np.array([2.0, 1, 1, 1, 1, 1, 1]))
    assert p.source == "perception"
    np.testing.assert_array_equal(p.h, h)
    np.testing.assert_array_equal(p.mask, mask)
    assert p.start[3] == 1.0 and p.start.sum() == 1.0
    assert p.prior[0] == pytest.approx(0.25)


def test_a_model_of_the_wrong_size_is_refused(problem) -> None:
    with pytest.raises(InputError, match=r"must be \(42, 7, Z\)"):
        default_problem(problem.h[:40])
    with pytest.raises(InputError, match=r"must be \(42, 7, Z\)"):
        default_problem(problem.h[:, :6])

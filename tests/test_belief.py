import numpy as np
import pytest

from nvp.errors import InputError
from planning.model.belief import entropy_bits, normalize, posterior, update, update_checked, update_with_model


def test_bayes_rule():
    p = np.array([0.2, 0.3, 0.5])
    lik = np.array([0.5, 0.1, 0.2])
    expected = p * lik / (p * lik).sum()
    np.testing.assert_allclose(update(p, lik), expected)


def test_tiny_likelihoods_do_not_underflow():
    p = np.array([0.5, 0.5])
    out = update(p, np.array([1e-320, 3e-320]))
    np.testing.assert_allclose(out, [0.25, 0.75], rtol=1e-6)


def test_zero_likelihood_everywhere_leaves_the_belief_unchanged():
    p = np.array([0.7, 0.3, 0.0])
    out, informative = update_checked(p, np.array([0.0, 0.0, 1.0]))  # only an impossible hypothesis explains it
    assert not informative
    np.testing.assert_allclose(out, p)
    out, informative = update_checked(p, np.zeros(3))
    assert not informative and np.all(np.isfinite(out)) and out.sum() == pytest.approx(1.0)
    out, informative = update_checked(p, np.array([np.nan, 1.0, 1.0]))
    assert not informative


def test_model_entry_points_and_log_space_posterior():
    rng = np.random.default_rng(0)
    h = rng.dirichlet(np.ones(5), size=(4, 3))  # (X=4, M=3, Z=5)
    p0 = np.array([0.2, 0.3, 0.5])
    xs, zs = [0, 2, 3, 2], [1, 4, 0, 0]
    p = p0
    for x, z in zip(xs, zs):
        p = update_with_model(p, h, x, z)
    np.testing.assert_allclose(posterior(p0, h, xs, zs), p)
    h4 = np.stack([h, h[:, ::-1]], axis=3)  # with an occlusion axis
    np.testing.assert_allclose(update_with_model(p0, h4, 1, 2, psi=0), update_with_model(p0, h, 1, 2))
    with pytest.raises(InputError):
        update_with_model(p0, h4, 1, 2)


def test_bad_input():
    with pytest.raises(InputError):
        update(np.array([0.5, 0.5]), np.array([1.0, 1.0, 1.0]))
    with pytest.raises(InputError):
        update(np.array([0.5, 0.5]), np.array([-1.0, 1.0]))
    with pytest.raises(InputError):
        normalize(np.array([0.5, np.nan]))
    np.testing.assert_allclose(normalize(np.zeros(4)), 0.25)


def test_entropy():
    assert entropy_bits(np.full(8, 1 / 8)) == pytest.approx(3.0)
    assert entropy_bits(np.array([1.0, 0.0])) == 0.0

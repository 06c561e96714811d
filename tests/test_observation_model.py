import warnings

import matplotlib.image as mpimg
import numpy as np
import pytest

from nvp.errors import InputError
from nvp.geometry import rotation_from_euler
from nvp.sphere import planning_directions
from perception.observation_model import ObservationModel
from perception.observation_space import decode_observation, n_observations, observation_index
from perception.occlusion import BOTTOM, FULL, LEFT, NONE, TOP
from perception.pipeline import load_or_train
from perception.reports import plot_observation_model


def test_z_index_follows_the_paper_formula():
    G, D, I = 48, 12, 2
    assert n_observations(G, D, I) == G * I + D - I == 106
    seen = set()
    for l in range(1, D + 1):  # the paper's 1-based formula
        for g in range(1, G + 1):
            z_paper = (l - 1) * G + g if l <= I else G * I + (l - I)
            z = observation_index(l - 1, g - 1, G, I)
            assert z == z_paper - 1
            seen.add(z)
            m, v = decode_observation(z, G, I)
            assert m == l - 1 and v == (g - 1 if l <= I else None)
    assert seen == set(range(106))


def test_nominal_model_rows_sum_to_one_without_zeros(tiny_trained):
    db, cfg, tree, model, _ = tiny_trained
    V, D = cfg.observation.n_fine_views, len(db.names)
    assert model.nominal.shape == (V, D, 16, n_observations(tree.n_views, D, 1))
    np.testing.assert_allclose(model.nominal.sum(axis=-1), 1.0)
    assert model.nominal.min() > 0
    np.testing.assert_allclose(model.nominal[:, :, FULL], 1.0 / model.n_observations)
    # every crop (15 states × renders_per_view per (v, c)) is filed once, under the state the detector
    # measures on it, unless it is measured fully occluded; most uncropped renders measure ψ∅
    filed = model.counts[:, :, :FULL].sum(axis=(-1, -2))
    assert np.all(filed <= FULL * cfg.observation.renders_per_view) and filed.min() > 0
    assert model.counts[:, :, NONE].sum() >= 0.5 * V * D * cfg.observation.renders_per_view


def test_nominal_model_prefers_the_right_model(tiny_trained):
    db, cfg, tree, model, _ = tiny_trained
    G = tree.n_views
    for m in range(len(db.names)):
        c = model.counts[:, m, NONE].sum(axis=0)  # (|Z| + 1,) over all fine viewpoints
        per_model = [c[k * G : (k + 1) * G].sum() if k < 1 else c[G + k - 1] for k in range(len(db.names))]
        assert int(np.argmax(per_model)) == m
        # smoothing: an observation never seen keeps a small, non-zero probability
        h = model.nominal[:, m, NONE]
        assert h.min() == pytest.approx(
            cfg.observation.smoothing / (cfg.observation.renders_per_view + cfg.observation.smoothing * h.shape[1])
        )


def _hyps():
    return [("handlebottle", rotation_from_euler(a)) for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)] + [
        (None, np.eye(3))
    ]


@pytest.mark.parametrize("psi", [NONE, LEFT, LEFT | TOP, FULL])
def test_planning_model_rows_sum_to_one_without_zeros(tiny_trained, psi):
    model = tiny_trained[3]
    h = model.planning_model(planning_directions(), _hyps(), psi=psi)
    assert h.shape == (42, 7, model.n_observations)
    np.testing.assert_allclose(h.sum(axis=-1), 1.0)
    assert h.min() > 0


def test_rotating_the_object_equals_rotating_the_viewpoint(tiny_trained):
    model = tiny_trained[3]
    rng = np.random.default_rng(0)
    x = planning_directions()
    for _ in range(3):
        R = rotation_from_euler(*rng.uniform(-np.pi, np.pi, 3))
        a = model.planning_model(x, [("handlebottle", R)])[:, 0]
        b = model.planning_model(x @ R, [("handlebottle", np.eye(3))])[:, 0]  # rows: Rᵀx
        np.testing.assert_allclose(a, b)
    # A yaw keeps image-up (world z): then even occluded rows agree.
    Rz = rotation_from_euler(1.1)
    for psi in (LEFT, TOP):
        a = model.planning_model(x @ Rz.T, [("mug", Rz)], psi=psi)
        b = model.planning_model(x, [("mug", np.eye(3))], psi=psi)
        np.testing.assert_allclose(a, b)


def test_occlusion_lines_rotate_with_the_camera_roll(tiny_trained):
    model = tiny_trained[3]
    x = np.array([1.0, 0.0, 0.0])
    m = model.model_names.index("cerealbox")
    assert model.mapped_state(x, m, np.eye(3), LEFT)[1] == LEFT
    # Rolling the object 90° about the viewing axis turns the x-image's left side into
    # the nominal image's top or bottom.
    roll = rotation_from_euler(0.0, 0.0, np.pi / 2)
    v0, _ = model.mapped_state(x, m, np.eye(3), NONE)
    v1, psi_o = model.mapped_state(x, m, roll, LEFT)
    assert v1 == v0 and psi_o in (TOP, BOTTOM)


def test_vectorised_rows_equal_the_four_step_mapping(tiny_trained):
    model = tiny_trained[3]
    x = planning_directions()
    R = rotation_from_euler(0.3, 0.2, -0.4)
    h = model.planning_model(x, [("mug", R)], psi=NONE)[:, 0]
    m = model.model_names.index("mug")
    np.testing.assert_allclose(h, [model._row(xi, m, R, NONE) for xi in x])


def test_null_hypothesis_is_the_clutter_mixture(tiny_trained):
    db, _cfg, _t, model, _ = tiny_trained
    x = planning_directions()[:5]
    null = model.planning_model(x, [(None, np.eye(3))])[:, 0]
    yaws = [rotation_from_euler(2 * np.pi * k / model.config.n_null_yaws) for k in range(model.config.n_null_yaws)]
    parts = [model.planning_model(x, [(c, R)])[:, 0] for c in db.clutter for R in yaws]
    np.testing.assert_allclose(null, np.mean(parts, axis=0))


def test_likelihood_for_the_bayes_update(tiny_trained):
    model = tiny_trained[3]
    hyps = _hyps()
    x = planning_directions()[10]
    h = model.planning_model(x[None], hyps, psi=LEFT)[0]
    for z in (0, 5, model.n_observations - 1):
        np.testing.assert_allclose(model.likelihood(x, z, LEFT, hyps), h[:, z])
    np.testing.assert_allclose(model.likelihood(x, None, FULL, hyps), 1.0 / model.n_observations)
    with pytest.raises(InputError):
        model.likelihood(x, model.n_observations, NONE, hyps)
    with pytest.raises(InputError, match="known objects"):
        model.planning_model(x[None], [("teapot", np.eye(3))])


def test_cache_is_reused_and_a_corrupt_file_rebuilt(tiny_trained, tiny_cache):
    db, cfg, tree, model, info = tiny_trained
    _t, again, info2 = load_or_train(db, cfg, progress=False, workers=1, with_info=True)
    assert info2.tree_cached and info2.model_cached
    np.testing.assert_allclose(again.nominal, model.nominal)
    with open(info.model_path, "r+b") as f:
        f.truncate(64)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        _t, rebuilt, info3 = load_or_train(db, cfg, progress=False, workers=1, with_info=True)
    assert not info3.model_cached and any("rebuilding" in str(x.message) for x in w)
    np.testing.assert_allclose(rebuilt.nominal, model.nominal)  # same seed, same model
    assert ObservationModel.load(info.model_path).key == model.key


def test_observation_model_figure(tiny_trained, tmp_path):
    model = tiny_trained[3]
    labels = ["0°", "60°", "120°", "180°", "240°", "300°", "c∅"]
    path = plot_observation_model(model, planning_directions(), _hyps(), labels, tmp_path / "h.png")
    assert path.stat().st_size > 1000
    img = mpimg.imread(path)  # a PNG matplotlib can read back: (H, W, RGBA) floats in [0, 1]
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    h, w = img.shape[:2]
    assert 300 <= h <= 1500 and w >= 2 * h  # seven panels side by side
    rgb = img[:, :, :3]
    # Measured on the tiny model: about half the pixels are not background (the heat maps,
    # mostly black = improbable) and about 5 % are coloured (probable observations, the
    # colour bar, the cyan separators). Empty panels (NaN data) leave 6 % ink and 1 % colour.
    assert np.any(rgb < 0.9, axis=2).mean() > 0.25
    assert (rgb.max(axis=2) - rgb.min(axis=2) > 0.2).mean() > 0.03

import numpy as np
import pytest

from nvp.errors import CacheError
from perception.vptree import VPTree, VPTreeConfig


def _data(rng, n_models=4, n_views=6, per=40, noise=0.3):
    """Features: each model has its own 5 'parts' (cluster centres); views mix them differently."""
    centres = rng.uniform(0, 10, size=(n_models, 5, 33))
    X, fe, em, ev = [], [], [], []
    for m in range(n_models):
        for g in range(n_views):
            mix = rng.dirichlet(np.ones(5))
            parts = rng.choice(5, size=per, p=mix)
            X.append(centres[m, parts] + rng.normal(0, noise, size=(per, 33)))
            fe.append(np.full(per, len(em)))
            em.append(m)
            ev.append(g)
    return centres, np.vstack(X), np.concatenate(fe), np.array(em), np.array(ev)


@pytest.fixture(scope="module", params=[0, 4], ids=["paper-branching", "k4"])
def trained(request):
    rng = np.random.default_rng(0)
    centres, X, fe, em, ev = _data(rng)
    cfg = VPTreeConfig(branching=request.param, levels=3, min_split=8)
    tree = VPTree.train(X, fe, em, ev, cfg, rng=1, model_names=list("abcd"), n_views=6, key="k1")
    return tree, centres, X, fe, em, ev


def test_paper_variant_splits_root_by_the_number_of_models(trained):
    tree = trained[0]
    assert tree.n_entries == 24
    if tree.config.branching == 0:
        assert np.count_nonzero(tree.children[0] >= 0) == 4


def test_template_query_matches_itself_with_score_zero(trained):
    tree, _c, X, fe, em, ev = trained
    for e in (0, 7, 23):
        m, g, s = tree.top(X[fe == e])
        assert (m, g) == (em[e], ev[e]) and s == pytest.approx(0.0, abs=1e-9)


def test_fresh_features_name_the_right_model(trained):
    tree, centres, *_ = trained
    rng = np.random.default_rng(5)
    correct = 0
    for m in range(4):
        for _ in range(5):
            q = centres[m, rng.integers(0, 5, size=30)] + rng.normal(0, 0.3, size=(30, 33))
            correct += tree.top(q)[0] == m
    assert correct >= 19


def test_inverted_file_scores_equal_the_dense_l1_formula(trained):
    tree, _c, X, fe, em, ev = trained
    rng = np.random.default_rng(2)
    q = X[rng.choice(len(X), 25, replace=False)]
    s = tree.entry_scores(q)
    # dense reference: s(q, d) = || d/|d|_1 - q/|q|_1 ||_1 with q_i = n_i w_i, d_i = m_i w_i
    n_nodes = tree.n_nodes

    def vec(F):
        p = tree.paths(F).ravel()
        c = np.bincount(p[p >= 0], minlength=n_nodes) * tree.weights
        return c / c.sum()

    qv = vec(q)
    ref = np.array([np.abs(vec(X[fe == e]) - qv).sum() for e in range(tree.n_entries)])
    np.testing.assert_allclose(s, ref, atol=1e-9)
    assert np.all((s >= 0) & (s <= 2 + 1e-12))


def test_weights_are_idf(trained):
    tree, _c, X, fe, *_ = trained
    paths = tree.paths(X)
    node = paths[0, 0]
    eta = len(np.unique(fe[np.any(paths == node, axis=1)]))
    assert tree.weights[node] == pytest.approx(np.log(tree.n_entries / eta))


def test_ranking_is_per_template_and_sorted(trained):
    tree, _c, X, fe, *_ = trained
    r = tree.query(X[fe == 3])
    assert len(r.model) == 24 and np.all(np.diff(r.score) >= 0)
    assert len(set(zip(r.model.tolist(), r.view.tolist()))) == 24
    assert tree.query(np.zeros((0, 33))) is None


def test_save_load_roundtrip_and_bad_files(trained, tmp_path):
    tree, _c, X, *_ = trained
    path = tmp_path / "tree.npz"
    tree.save(path)
    again = VPTree.load(path, expected_key="k1")
    np.testing.assert_allclose(again.entry_scores(X[:30]), tree.entry_scores(X[:30]))
    assert again.model_names == tuple("abcd") and again.config == tree.config
    with pytest.raises(CacheError, match="configuration"):
        VPTree.load(path, expected_key="other")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CacheError):
        VPTree.load(path)
    with pytest.raises(CacheError):
        VPTree.load(tmp_path / "missing.npz")

"""The viewpoint-pose tree (VP-Tree): a vocabulary tree over FPFH features of view templates.

Paper, "Training the VP-Tree": the features of every template P_{g,l} (model l seen from
template viewpoint g) are quantised hierarchically by k-means into visual words. Two
variants are supported (``VPTreeConfig.branching``):

* ``branching = 0`` — the paper's text: every node splits into |D| cells whose initial
  centres are one feature of each model present in the node (filled up with random
  features when fewer models are present), refined by Lloyd iterations;
* ``branching = k > 0`` — the authors' code: k-means++ with k children (k = 16, 5 levels).

Scoring: node weights w_i = ln(|T| / η_i) (η_i = number of template entries with a feature
path through node i); q_i = n_i w_i, d_i = m_i w_i; score
s(q, d) = ‖d/‖d‖₁ − q/‖q‖₁‖₁ ∈ [0, 2], lowest best. Queries go through an inverted file
(node → entries) using the identity ‖a − b‖₁ = 2 + Σ_{i: a_i b_i ≠ 0}(|a_i − b_i| − a_i − b_i)
for L1-normalised a, b, so a query touches only the templates sharing a node with it.

Several entries may share one (model, view) template: e.g. a clean and a noisy render of
the same viewpoint. Rankings report templates (l, g) with the best score of their entries.

Interface::

    tree = VPTree.train(descriptors, entry_of_feature, entry_model, entry_view, config, rng,
                        model_names=db.names)
    r = tree.query(features.descriptors)   # Ranking or None (no usable features)
    r.model[0], r.view[0], r.score[0]      # top match
    tree.save(path); VPTree.load(path, expected_key=key)   # npz, versioned; CacheError if unusable
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numba import njit
from scipy.cluster.vq import kmeans2, vq
from scipy.sparse import csc_matrix

from nvp.errors import CacheError, ConfigError
from nvp.io import load_npz, save_npz_atomic

FORMAT_VERSION = 1


@dataclass(frozen=True)
class VPTreeConfig:
    """Vocabulary-tree parameters.

    Attributes:
        branching: 0 = |D| children per node with one initial centre per model (paper's text);
            k > 0 = k children, k-means++ initialisation (authors' code: 16).
        levels: Depth of the tree below the root (authors' code: 5).
        kmeans_iterations: Lloyd iterations per node.
        max_fit_samples: At most this many features of a node are used to fit its k-means
            (all of them are then assigned); bounds the training time.
        min_split: A node with fewer features is a leaf.
    """

    branching: int = 16
    levels: int = 5
    kmeans_iterations: int = 15
    max_fit_samples: int = 20000
    min_split: int = 32

    def __post_init__(self) -> None:
        if self.branching < 0 or self.branching == 1:
            raise ConfigError(f"VPTreeConfig.branching must be 0 (= |D|) or ≥ 2, got {self.branching}")
        if self.levels < 1:
            raise ConfigError(f"VPTreeConfig.levels must be ≥ 1, got {self.levels}")


@dataclass(frozen=True)
class Ranking:
    """Templates ranked by score (best first).

    Attributes:
        model: (R,) int64 model index l − 1 in D.
        view: (R,) int64 template viewpoint index g − 1.
        score: (R,) float64 s(q, d) ∈ [0, 2], ascending.
    """

    model: np.ndarray
    view: np.ndarray
    score: np.ndarray


class VPTree:
    """A trained VP-Tree (see the module docstring)."""

    def __init__(
        self,
        centers: np.ndarray,
        children: np.ndarray,
        weights: np.ndarray,
        desc: csc_matrix,
        entry_model: np.ndarray,
        entry_view: np.ndarray,
        model_names: Sequence[str],
        n_views: int,
        config: VPTreeConfig,
        key: str = "",
    ):
        self.centers = centers  # (N_nodes, 33) float32; row 0 = root (unused centre)
        self.children = children  # (N_nodes, K) int32 child node ids, -1 = none
        self.weights = weights  # (N_nodes,) float64 w_i
        self.desc = desc  # (E, N_nodes) CSC, L1-normalised d of every entry
        self.entry_model = entry_model  # (E,) int64
        self.entry_view = entry_view  # (E,) int64
        self.model_names = tuple(model_names)
        self.n_views = int(n_views)
        self.config = config
        self.key = key
        self._center_sq: np.ndarray | None = None
        self._inverted: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------ training
    @staticmethod
    def train(
        descriptors: np.ndarray,
        entry_of_feature: np.ndarray,
        entry_model: np.ndarray,
        entry_view: np.ndarray,
        config: VPTreeConfig | None = None,
        rng: np.random.Generator | int | None = 0,
        model_names: Sequence[str] | None = None,
        n_views: int | None = None,
        key: str = "",
    ) -> VPTree:
        """Builds the tree from the features of every template entry.

        Args:
            descriptors: (F, 33) features of all entries stacked.
            entry_of_feature: (F,) int entry index of each feature.
            entry_model: (E,) model index l − 1 of each entry.
            entry_view: (E,) viewpoint index g − 1 of each entry.
            config: Tree parameters.
            rng: Seed or generator (initial centres, subsampling).
            model_names: Names of the models (for reports).
            n_views: G, the number of template viewpoints.
            key: The cache key (configuration hash) stored with the tree.
        """
        cfg = config or VPTreeConfig()
        rng = np.random.default_rng(rng)
        X = np.ascontiguousarray(descriptors, dtype=np.float32)
        fe = np.asarray(entry_of_feature, dtype=np.int64)
        entry_model = np.asarray(entry_model, dtype=np.int64)
        entry_view = np.asarray(entry_view, dtype=np.int64)
        if len(X) == 0:
            raise ConfigError("VP-Tree training got no features (are the templates empty?)")
        n_models = int(entry_model.max()) + 1
        k = cfg.branching or n_models
        feat_model = entry_model[fe]
        centers = [np.zeros(X.shape[1], np.float32)]
        children: list[list[int]] = [[]]
        node_of = np.zeros(len(X), np.int64)  # current node of each feature
        frontier = [0]
        for _level in range(cfg.levels):
            nxt = []
            order = np.argsort(node_of, kind="stable")
            srt = node_of[order]
            groups = {n: order[np.searchsorted(srt, n) : np.searchsorted(srt, n, "right")] for n in frontier}
            for n in frontier:
                idx = groups[n]
                if len(idx) < max(cfg.min_split, k):
                    continue
                fit = idx if len(idx) <= cfg.max_fit_samples else rng.choice(idx, cfg.max_fit_samples, replace=False)
                init = _initial_centres(X[fit], feat_model[fit], k, cfg.branching == 0, rng)
                if init is None:
                    continue
                with warnings.catch_warnings():  # an empty cluster keeps its centre; unused ones are dropped
                    warnings.filterwarnings("ignore", message="One of the clusters is empty")
                    cent, _ = kmeans2(
                        X[fit].astype(np.float64),
                        init.astype(np.float64),
                        iter=cfg.kmeans_iterations,
                        minit="matrix",
                        missing="warn",
                        seed=rng,
                    )
                label, _ = vq(X[idx].astype(np.float64), cent)
                used = np.unique(label)
                if len(used) < 2:
                    continue
                for c in used:
                    child = len(centers)
                    centers.append(cent[c].astype(np.float32))
                    children.append([])
                    children[n].append(child)
                    node_of[idx[label == c]] = child
                    nxt.append(child)
            if not nxt:
                break
            frontier = nxt
        width = max(1, max(len(c) for c in children))
        ch = np.full((len(centers), width), -1, np.int32)
        for n, c in enumerate(children):
            ch[n, : len(c)] = c
        tree = VPTree(
            np.vstack(centers),
            ch,
            np.zeros(len(centers)),
            csc_matrix((len(entry_model), len(centers))),
            entry_model,
            entry_view,
            model_names or [str(i) for i in range(n_models)],
            n_views or int(entry_view.max()) + 1,
            cfg,
            key,
        )
        # Template descriptors: m_i = features of the entry through node i.
        paths = tree.paths(X)
        rows = np.repeat(fe, paths.shape[1])
        cols = paths.ravel()
        ok = cols >= 0
        m = csc_matrix((np.ones(ok.sum()), (rows[ok], cols[ok])), shape=(len(entry_model), len(centers)))
        m.sum_duplicates()
        eta = np.diff(m.indptr).astype(float)  # entries with ≥ 1 feature through node i
        n_entries = len(entry_model)
        tree.weights = np.where(eta > 0, np.log(n_entries / np.maximum(eta, 1.0)), 0.0)
        d = m.multiply(tree.weights[None, :]).tocsr()
        norms = np.asarray(abs(d).sum(axis=1)).ravel()
        d = csc_matrix(d.multiply(1.0 / np.where(norms > 0, norms, 1.0)[:, None]))
        d.eliminate_zeros()
        d.sort_indices()
        tree.desc = d
        return tree

    # ------------------------------------------------------------------ querying
    def paths(self, descriptors: np.ndarray, batch: int = 8192) -> np.ndarray:
        """(F, levels) node ids visited by each feature below the root (-1 past a leaf)."""
        X = np.asarray(descriptors, dtype=np.float32)
        if len(X) > batch:  # bounds the (F, K, 33) distance array
            return np.vstack([self.paths(X[s : s + batch], batch) for s in range(0, len(X), batch)])
        out = np.full((len(X), self.config.levels), -1, np.int64)
        if self._center_sq is None:
            self._center_sq = np.einsum("ij,ij->i", self.centers, self.centers)
        a = np.arange(len(X))
        cur = np.zeros(len(X), np.int64)
        for level in range(self.config.levels):
            ch = self.children[cur]  # (A, K) children of each live feature
            live = ch[:, 0] >= 0
            if not live.all():
                a, cur, ch = a[live], cur[live], ch[live]
            if len(a) == 0:
                break
            safe = np.maximum(ch, 0)
            # ‖c − x‖² − ‖x‖² = ‖c‖² − 2 c·x  (the ‖x‖² term does not change the argmin)
            d = self._center_sq[safe] - 2.0 * np.einsum("akd,ad->ak", self.centers[safe], X[a])
            d[ch < 0] = np.inf
            cur = ch[np.arange(len(a)), np.argmin(d, axis=1)]
            out[a, level] = cur
        return out

    def query_descriptor(self, descriptors: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The query's L1-normalised weighted node vector q as (nodes, values), or None if empty."""
        if len(descriptors) == 0:
            return None
        p = self.paths(descriptors).ravel()
        p = p[p >= 0]
        if len(p) == 0:
            return None
        counts = np.bincount(p, minlength=self.n_nodes)
        nodes = np.flatnonzero(counts)
        q = counts[nodes] * self.weights[nodes]
        total = q.sum()
        if total <= 0.0:
            return None
        keep = q > 0
        return nodes[keep], q[keep] / total

    def entry_scores(self, descriptors: np.ndarray) -> np.ndarray | None:
        """(E,) scores s(q, d) of every template entry via the inverted file; None if no query."""
        qd = self.query_descriptor(descriptors)
        if qd is None:
            return None
        nodes, q = qd
        ip = self.desc.indptr
        starts, ends = ip[nodes], ip[nodes + 1]
        lens = ends - starts
        if lens.sum() == 0:
            return np.full(self.desc.shape[0], 2.0)
        pos = np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(lens.sum())
        rows = self.desc.indices[pos]
        dv = self.desc.data[pos]
        qv = np.repeat(q, lens)
        contrib = np.abs(qv - dv) - qv - dv
        return 2.0 + np.bincount(rows, weights=contrib, minlength=self.desc.shape[0])

    def top_of_subsets(self, paths: np.ndarray, subsets: Sequence[np.ndarray]) -> list[tuple[int, int, float] | None]:
        """:meth:`top` of several queries made of subsets of one set of features, in one compiled pass.

        The observation model's training classifies every occlusion crop of a render: the crops'
        features are subsets of one feature set, so their tree paths are computed once and all
        crops are scored together (the same sums, in the same order, as :meth:`entry_scores`).

        Args:
            paths: (F, levels) the features' :meth:`paths`.
            subsets: Per query, the (k,) int indices of its features (rows of ``paths``).
        """
        sizes = np.array([len(x) for x in subsets], np.int64)
        ptr = np.zeros(len(subsets) + 1, np.int64)
        np.cumsum(sizes, out=ptr[1:])
        members = np.concatenate([np.asarray(x, np.int64) for x in subsets]) if len(subsets) else np.zeros(0, np.int64)
        if self._inverted is None:
            self._inverted = (
                self.weights.astype(np.float64),
                self.desc.indptr.astype(np.int64),
                self.desc.indices.astype(np.int64),
                self.desc.data.astype(np.float64),
            )
        best, score = _top_of_subsets(
            np.ascontiguousarray(paths, np.int64), ptr, members, *self._inverted, self.desc.shape[0]
        )
        return [
            None if b < 0 else (int(self.entry_model[b]), int(self.entry_view[b]), float(sc))
            for b, sc in zip(best, score)
        ]

    def query(self, descriptors: np.ndarray, top: int | None = None) -> Ranking | None:
        """Templates (l, g) ranked by their best entry's score; None when the query has no features.

        Args:
            descriptors: (K, 33) query features.
            top: Keep only the best ``top`` templates.
        """
        s = self.entry_scores(descriptors)
        if s is None:
            return None
        tmpl = self.entry_model * self.n_views + self.entry_view
        order = np.argsort(s, kind="stable")
        _, first = np.unique(tmpl[order], return_index=True)
        best = order[first]
        best = best[np.argsort(s[best], kind="stable")]
        if top is not None:
            best = best[:top]
        return Ranking(self.entry_model[best], self.entry_view[best], s[best])

    def top(self, descriptors: np.ndarray) -> tuple[int, int, float] | None:
        """(model index, view index, score) of the best template, or None."""
        s = self.entry_scores(descriptors)
        if s is None:
            return None
        e = int(np.argmin(s))
        return int(self.entry_model[e]), int(self.entry_view[e]), float(s[e])

    # ------------------------------------------------------------------ persistence
    @property
    def n_entries(self) -> int:
        return int(self.desc.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(len(self.centers))

    def save(self, path: str | Path) -> None:
        """Writes the tree as a versioned npz (atomic, no pickle)."""
        save_npz_atomic(
            path,
            format_version=np.array(FORMAT_VERSION),
            key=np.array(self.key),
            config=np.array(json.dumps(asdict(self.config))),
            centers=self.centers,
            children=self.children,
            weights=self.weights,
            desc_data=self.desc.data,
            desc_indices=self.desc.indices,
            desc_indptr=self.desc.indptr,
            desc_shape=np.array(self.desc.shape),
            entry_model=self.entry_model,
            entry_view=self.entry_view,
            model_names=np.array(self.model_names),
            n_views=np.array(self.n_views),
        )

    @staticmethod
    def load(path: str | Path, expected_key: str | None = None) -> VPTree:
        """Reads a saved tree.

        Raises:
            CacheError: Missing/corrupt file, another format version or another key.
        """
        a = load_npz(path)
        try:
            if int(a["format_version"]) != FORMAT_VERSION:
                raise CacheError(f"{path}: VP-Tree format {int(a['format_version'])}, expected {FORMAT_VERSION}")
            key = str(a["key"])
            if expected_key is not None and key != expected_key:
                raise CacheError(f"{path}: VP-Tree built for configuration {key}, expected {expected_key}")
            desc = csc_matrix((a["desc_data"], a["desc_indices"], a["desc_indptr"]), shape=tuple(a["desc_shape"]))
            return VPTree(
                a["centers"],
                a["children"],
                a["weights"],
                desc,
                a["entry_model"],
                a["entry_view"],
                [str(n) for n in a["model_names"]],
                int(a["n_views"]),
                VPTreeConfig(**json.loads(str(a["config"]))),
                key,
            )
        except CacheError:
            raise
        except Exception as exc:
            raise CacheError(f"{path}: not a valid VP-Tree file ({exc})") from exc


def _initial_centres(
    X: np.ndarray, models: np.ndarray, k: int, per_model: bool, rng: np.random.Generator
) -> np.ndarray | None:
    """k initial centres: one random feature per model present (paper) or k-means++ (k > 0)."""
    if len(X) < k:
        return None
    if per_model:
        present = np.unique(models)
        picks = [rng.choice(np.flatnonzero(models == m)) for m in rng.permutation(present)[:k]]
        if len(picks) < k:
            rest = np.setdiff1d(np.arange(len(X)), picks)
            picks += list(rng.choice(rest, k - len(picks), replace=False))
        return X[np.array(picks)]
    # k-means++ seeding.
    first = rng.integers(len(X))
    cent = [X[first]]
    d2 = ((X - X[first]) ** 2).sum(axis=1).astype(np.float64)
    for _ in range(1, k):
        total = d2.sum()
        if total <= 0:
            return None
        c = rng.choice(len(X), p=d2 / total)
        cent.append(X[c])
        d2 = np.minimum(d2, ((X - X[c]) ** 2).sum(axis=1))
    return np.vstack(cent)


@njit(cache=True)
def _top_of_subsets(paths, ptr, members, weights, indptr, indices, data, n_entries):  # type: ignore[no-untyped-def]
    """Best entry and its score per subset of features (−1 when the subset gives no query)."""
    n_q = len(ptr) - 1
    best = np.full(n_q, -1, np.int64)
    best_score = np.full(n_q, 2.0)
    count = np.zeros(len(weights), np.int64)
    scores = np.zeros(n_entries)
    for j in range(n_q):
        touched = []
        for a in range(ptr[j], ptr[j + 1]):
            f = members[a]
            for level in range(paths.shape[1]):
                nd = paths[f, level]
                if nd < 0:
                    break
                if count[nd] == 0:
                    touched.append(nd)
                count[nd] += 1
        if len(touched) == 0:
            continue
        nodes = np.sort(np.array(touched))
        total = 0.0
        for nd in nodes:
            total += count[nd] * weights[nd]
        if total > 0.0:
            scores[:] = 0.0
            for nd in nodes:
                q = count[nd] * weights[nd]
                if q <= 0.0:
                    continue
                q /= total
                for pos in range(indptr[nd], indptr[nd + 1]):
                    d = data[pos]
                    scores[indices[pos]] += abs(q - d) - q - d
            e_best = 0
            for e in range(n_entries):
                if scores[e] < scores[e_best]:
                    e_best = e
            best[j] = e_best
            best_score[j] = 2.0 + scores[e_best]
        for nd in nodes:
            count[nd] = 0
    return best, best_score

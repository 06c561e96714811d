"""The solver's policy μ(x, b) from lower-bound alpha vectors, saved as npz (no pickle).

V_L(x, b) = max over available actions a of  R[x, a]·b + max_{c ∈ Γ_{k(x,a)}} c·b,

where Γ_k are the continuation vectors of key k = (a, next_x[x, a]) and terminal actions
(decisions) contribute R[x, a]·b alone. μ(x, b) is the maximising action. Restricting the
maximisation to an ``allowed`` subset of actions gives the policy over a masked action set
(every vector is still the value of a real plan, so the values stay achievable lower
bounds as long as the plans' later moves stay allowed; see docs/planning.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from nvp.errors import CacheError, ModelFileError
from nvp.io import load_npz, save_npz_atomic
from nvp.typing import BoolArray, FloatArray, IntArray
from planning.model.pomdp import Momdp

FORMAT_VERSION = 1


@dataclass(frozen=True)
class AlphaPolicy:
    """Lower-bound vectors with what is needed to act on them.

    Attributes:
        vectors: (N, Y) float64 continuation vectors; keys: (N,) int64 their keys.
        reward: (X, A, Y) float64 R (reward convention). available: (X, A) bool.
        key_of: (X, A) int64 key of each non-terminal action (−1 for terminal ones).
        discount: γ. a_names, y_names: action and hidden-state names.
        meta: free JSON-able metadata (bounds, solver settings, problem source).
    """

    vectors: FloatArray
    keys: IntArray
    reward: FloatArray
    available: BoolArray
    key_of: IntArray
    discount: float
    a_names: tuple[str, ...] = ()
    y_names: tuple[str, ...] = ()
    meta: dict[str, Any] | None = None

    @staticmethod
    def from_model(
        model: Momdp, vectors: npt.ArrayLike, keys: npt.ArrayLike, meta: dict[str, Any] | None = None
    ) -> AlphaPolicy:
        return AlphaPolicy(
            np.asarray(vectors, float),
            np.asarray(keys, np.int64),
            np.asarray(model.reward),
            np.asarray(model.available),
            np.asarray(model.key_of),
            float(model.discount),
            tuple(model.a_names),
            tuple(model.y_names),
            meta or {},
        )

    @property
    def n_vectors(self) -> int:
        return len(self.vectors)

    def q_values(self, x: int, belief: npt.ArrayLike, allowed: npt.ArrayLike | None = None) -> FloatArray:
        """Q_L(x, b, a) for every action: (A,) float64, −inf for unavailable or disallowed ones."""
        b = np.asarray(belief, dtype=float)
        q = self.reward[x] @ b
        scores = self.vectors @ b
        n_keys = int(self.key_of.max()) + 1 if self.key_of.size else 0
        best = np.full(max(n_keys, 0), -np.inf)
        if len(scores):
            np.maximum.at(best, self.keys, scores)
        k = self.key_of[x]
        q = q + np.where(k >= 0, best[np.maximum(k, 0)] if n_keys else 0.0, 0.0)
        ok = self.available[x].copy()
        if allowed is not None:
            ok &= np.asarray(allowed, dtype=bool)
        return np.where(ok, q, -np.inf)

    def action(self, x: int, belief: npt.ArrayLike, allowed: npt.ArrayLike | None = None) -> int:
        """μ(x, b): the action maximising the lower bound (among ``allowed`` ones if given)."""
        q = self.q_values(x, belief, allowed)
        if not np.isfinite(q).any():
            raise ValueError(f"no allowed action in observed state {x}")
        return int(np.argmax(q))

    def value(self, x: int, belief: npt.ArrayLike, allowed: npt.ArrayLike | None = None) -> float:
        """V_L(x, b) (reward convention)."""
        return float(self.q_values(x, belief, allowed).max())

    # -- files ----------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Writes the policy to an ``.npz`` (arrays + a JSON header), atomically."""
        header = {
            "format": "nvp-alpha-policy",
            "version": FORMAT_VERSION,
            "discount": self.discount,
            "a_names": list(self.a_names),
            "y_names": list(self.y_names),
            "meta": self.meta or {},
        }
        save_npz_atomic(
            path,
            vectors=self.vectors,
            keys=self.keys,
            reward=self.reward,
            available=self.available,
            key_of=self.key_of,
            header=np.array(json.dumps(header)),
        )

    @staticmethod
    def load(path: str | Path) -> AlphaPolicy:
        """Reads a policy written by :meth:`save`.

        Raises:
            ModelFileError: The file is not such a policy (or is corrupt).
        """
        try:
            data = load_npz(path)
        except CacheError as exc:
            raise ModelFileError(f"cannot read the policy: {exc}", str(path)) from exc
        try:
            header = json.loads(str(data["header"]))
            if header.get("format") != "nvp-alpha-policy" or header.get("version") != FORMAT_VERSION:
                raise ValueError(f"unknown format {header.get('format')} v{header.get('version')}")
            pol = AlphaPolicy(
                data["vectors"],
                data["keys"],
                data["reward"],
                data["available"].astype(bool),
                data["key_of"],
                float(header["discount"]),
                tuple(header["a_names"]),
                tuple(header["y_names"]),
                header.get("meta", {}),
            )
        except (KeyError, ValueError, json.JSONDecodeError) as exc:
            raise ModelFileError(f"not an nvp policy file ({exc}); re-run the solver to write one", str(path)) from exc
        nx, na, ny = pol.reward.shape
        if (
            pol.vectors.ndim != 2
            or pol.vectors.shape[1] != ny
            or pol.key_of.shape != (nx, na)
            or len(pol.keys) != len(pol.vectors)
        ):
            raise ModelFileError("policy arrays have inconsistent shapes; re-run the solver", str(path))
        return pol

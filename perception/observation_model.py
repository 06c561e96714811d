"""The observation model of the VP-Tree detector (paper, section "Observation Model").

Observations z ∈ Z are the detector's top templates (:mod:`perception.observation_space`
holds the index arithmetic and |Z|); this module holds the model over them and how it is
stored. It is built from renders by :func:`perception.nominal_model.build_observation_model`
and cached by :func:`perception.pipeline.load_or_train`.

Nominal model h°(z | v, c, ψ) on the fine viewpoints V° (128, whole sphere, radius 0.5 m) for
every c ∈ D and every ψ ∈ Ψ: each (v, c) is rendered ``renders_per_view`` times with fresh
noise (σ = ``noise_sigma``); every render is cropped to each partial occlusion state ψ
(:func:`perception.occlusion.occlude`) and classified, and the top matches are counted.
Smoothing (no zero probabilities): h° = (counts + α) / (n + α·|Z|) with α = ``smoothing``
(a symmetric Dirichlet prior); crops that leave too little to classify are not counted (at
run time such a cloud is a "no observation"), and ψ = full is uniform (it carries no
information, so a Bayes update with it changes nothing).

Planning model h_z(x, c, r, ψ) by the paper's four steps, for planning viewpoints x (unit
directions object → sensor, world frame) and hypotheses (c, r) with r a (3, 3) rotation
(world from model): (1) the sensor direction in the model frame w = rᵀx; (2) the nearest
v ∈ V°; (3) the occlusion lines of ψ, drawn in the x-camera's image (look-at, image up =
world z), are rotated into the v-camera's frame, the stored clean cloud of (v, c) is cropped
there and its occlusion state ψ° measured; (4) h_z(x, c, r, ψ) = h°_z(v, c, ψ°). The null
hypothesis c∅ (``None``) is the mixture over the models D ∖ I and ``n_null_yaws`` yaws
about the world z axis (objects rest upright on the table).

Interface::

    model.n_observations, model.occlusion_states, model.nominal   # (V°, |D|, |Ψ|, |Z|)
    h = model.planning_model(directions, hypotheses, psi=0)       # (X, M, |Z|), rows sum to 1
    lik = model.likelihood(direction, z, psi, hypotheses)         # (M,), for the Bayes update
    model.save(path); ObservationModel.load(path, expected_key)   # versioned npz, no pickle
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from nvp.defaults import WORKING_RADIUS
from nvp.errors import CacheError, ConfigError, InputError
from nvp.geometry import look_at_rotation, rotation_from_euler
from nvp.io import load_npz, save_npz_atomic
from perception.occlusion import (
    FULL,
    N_STATES,
    NONE,
    STATE_NAMES,
    OcclusionConfig,
    occlusion_mask,
    occlusion_state,
)

FORMAT_VERSION = 1
Hypothesis = tuple[str | None, np.ndarray]


@dataclass(frozen=True)
class ObservationModelConfig:
    """Parameters of the nominal observation model.

    Attributes:
        n_fine_views: |V°| (paper: 128).
        renders_per_view: Noisy renders per (v, c) (paper: 20 scores per (v, c, ψ)).
        radius: Radius of the fine viewsphere, metres. The paper used 1 m, where its camera
            was; the PR2 arm here holds the camera at ρ = 0.5 m (``planning.motion.camera_motion``),
            and a model built at 1 m but used at 0.5 m is over-confident (docs/results.md:
            NVP's Table I cost 17.5 → 9.3 on the same episodes when built at 0.5 m).
        noise_sigma: σ of the renders, metres.
        smoothing: α, the Dirichlet pseudo-count added to every observation.
        n_null_yaws: Yaws of the clutter mixture of the null hypothesis.
        max_stored_points: Points kept per (v, c) clean cloud for the occlusion mapping.
        occlusion: ε, E and the crop of the occlusion states.
        crop_features: ``"shared"``: every crop of a render is classified from one feature
            computation on the whole render (:mod:`perception.crop_detection`, about 10× faster);
            ``"per-crop"``: each crop runs the detector on its own (the original build).
        file_under: ``"measured"``: a crop's count goes to the occlusion state the detector
            measures on it (what run-time updates look up); ``"intended"``: to the state it was
            cropped to (the original build).
    """

    n_fine_views: int = 128
    renders_per_view: int = 20
    radius: float = WORKING_RADIUS
    noise_sigma: float = 0.002
    smoothing: float = 0.1
    n_null_yaws: int = 12
    max_stored_points: int = 512
    occlusion: OcclusionConfig = field(default_factory=OcclusionConfig)
    crop_features: str = "shared"
    file_under: str = "measured"

    def __post_init__(self) -> None:
        if self.crop_features not in ("shared", "per-crop"):
            raise ConfigError(f"crop_features must be 'shared' or 'per-crop', got {self.crop_features!r}")
        if self.file_under not in ("measured", "intended"):
            raise ConfigError(f"file_under must be 'measured' or 'intended', got {self.file_under!r}")


def smooth_counts(counts: np.ndarray, alpha: float) -> np.ndarray:
    """h = (c + α) / (n + α·|Z|) over the |Z| observation slots of counts (..., |Z| + 1) (the last slot,
    no observation, is left out): the symmetric Dirichlet smoothing of h°."""
    c = counts[..., :-1].astype(float)
    return (c + float(alpha)) / (c.sum(axis=-1, keepdims=True) + float(alpha) * c.shape[-1])


class ObservationModel:
    """h°(z | v, c, ψ) and the planning model h_z(x, c, r, ψ) derived from it."""

    def __init__(
        self,
        nominal: np.ndarray,
        counts: np.ndarray,
        clouds: np.ndarray,
        fine: np.ndarray,
        model_names: Sequence[str],
        n_interest: int,
        n_views: int,
        config: ObservationModelConfig,
        key: str = "",
        radii: np.ndarray | None = None,
    ):
        self.nominal = nominal  # (V°, |D|, |Ψ|, |Z|) float64
        self.counts = counts  # (V°, |D|, |Ψ|, |Z| + 1) int32, last = no observation
        self.clouds = clouds  # (V°, |D|, P, 3) float32 clean cloud points (NaN padded)
        self.fine = fine  # (V°, 3) fine directions, model frame
        self.model_names = tuple(model_names)
        self.n_interest = int(n_interest)
        self.n_views = int(n_views)
        self.config = config
        self.key = key
        # each model's fine viewsphere radius: config.radius, or more for a model too large to fit the view
        self.radii = np.full(len(self.model_names), config.radius) if radii is None else np.asarray(radii, float)
        self._fine_rot = np.stack([look_at_rotation(d, np.zeros(3)) for d in fine])

    @property
    def n_observations(self) -> int:
        return int(self.nominal.shape[-1])

    @property
    def occlusion_states(self) -> tuple[str, ...]:
        return STATE_NAMES

    @staticmethod
    def from_counts(
        counts: np.ndarray,
        clouds: np.ndarray,
        fine: np.ndarray,
        model_names: Sequence[str],
        n_interest: int,
        n_views: int,
        config: ObservationModelConfig,
        key: str = "",
        radii: np.ndarray | None = None,
    ) -> ObservationModel:
        """Smooths the histogram counts (see the module docstring) into h°."""
        h = smooth_counts(counts, config.smoothing)
        h[:, :, FULL, :] = 1.0 / h.shape[-1]
        return ObservationModel(h, counts, clouds, fine, model_names, n_interest, n_views, config, key, radii)

    # ------------------------------------------------------------------ the planning model
    def _model_index(self, name: str) -> int:
        try:
            return self.model_names.index(name)
        except ValueError:
            raise InputError(
                f"unknown object '{name}' in a hypothesis; known objects: {list(self.model_names)}"
            ) from None

    def mapped_state(self, x: np.ndarray, m: int, R: np.ndarray, psi: int) -> tuple[int, int]:
        """Steps 1–3 of the mapping: (nearest fine viewpoint v, occlusion state ψ° in v's image).

        Args:
            x: (3,) unit direction object → sensor, world frame.
            m: Model index of c in D.
            R: (3, 3) orientation r of the model (world ← model).
            psi: ψ in the x-camera's image (look-at, image up = world z).
        """
        w = R.T @ x
        v = int(np.argmax(self.fine @ w))
        if psi == NONE or psi == FULL:
            return v, psi
        # The x-camera expressed in the model frame, relative to the nominal v-camera;
        # crop the stored clean v-cloud by ψ's lines drawn in the x-image, measure ψ° in v's.
        rho = float(self.radii[m])
        R_o = R.T @ look_at_rotation(x, np.zeros(3))  # x-camera axes in the model frame
        pts = self.clouds[v, m]
        pts = pts[np.isfinite(pts[:, 0])].astype(float)
        p_obj = rho * self.fine[v] + pts @ self._fine_rot[v].T  # v-camera → model frame
        in_x = (p_obj - rho * w) @ R_o  # model frame → x-camera
        kept = pts[occlusion_mask(in_x, psi, self.config.occlusion)]
        return v, (occlusion_state(kept, self.config.occlusion) if len(kept) else FULL)

    def _row(self, x: np.ndarray, m: int, R: np.ndarray, psi: int) -> np.ndarray:
        """h_z(x, c_m, R, ψ) = h°_z(v, c_m, ψ°): (|Z|,)."""
        v, psi_o = self.mapped_state(x, m, R, psi)
        return self.nominal[v, m, psi_o]

    def planning_model(self, directions: np.ndarray, hypotheses: Sequence[Hypothesis], psi: int = 0) -> np.ndarray:
        """h_z(x, c, r, ψ) as an array h[x, m, z].

        Args:
            directions: (X, 3) unit directions object centroid → sensor, world frame.
            hypotheses: M pairs (model name or None for c∅, (3, 3) rotation world ← model).
            psi: Occlusion state ψ of the planned measurement (0 = none, the planning default).

        Returns:
            (X, M, |Z|) float64, every row sums to 1 and has no zeros.
        """
        X = np.asarray(directions, dtype=float).reshape(-1, 3)
        X = X / np.linalg.norm(X, axis=1, keepdims=True)
        if not 0 <= int(psi) < N_STATES:
            raise InputError(f"occlusion state {psi} out of range [0, {N_STATES - 1}]")
        out = np.empty((len(X), len(hypotheses), self.n_observations))
        clutter = range(self.n_interest, len(self.model_names))
        yaws = [rotation_from_euler(2 * np.pi * k / self.config.n_null_yaws) for k in range(self.config.n_null_yaws)]
        for j, (name, R) in enumerate(hypotheses):
            R = np.asarray(R, dtype=float)
            if R.shape != (3, 3):
                raise InputError(f"hypothesis {j}: the orientation must be a (3, 3) rotation matrix")
            if psi in (NONE, FULL):  # vectorised: no occlusion lines to carry over
                pairs = (
                    [(m, R @ Ry) for m in clutter for Ry in yaws] if name is None else [(self._model_index(name), R)]
                )
                rows = np.zeros((len(X), self.n_observations))
                for m, Rm in pairs:
                    v = np.argmax((X @ Rm) @ self.fine.T, axis=1)  # rows: nearest v to Rᵀx
                    rows += self.nominal[v, m, psi]
                out[:, j] = rows / len(pairs)
            elif name is None:
                for i, x in enumerate(X):
                    out[i, j] = np.mean([self._row(x, m, R @ Ry, psi) for m in clutter for Ry in yaws], axis=0)
            else:
                m = self._model_index(name)
                for i, x in enumerate(X):
                    out[i, j] = self._row(x, m, R, psi)
        return out

    def likelihood(
        self, direction: np.ndarray, z: int | None, psi: int, hypotheses: Sequence[Hypothesis]
    ) -> np.ndarray:
        """P(z | x, H(c, r), ψ) for every hypothesis: (M,) float64 (for the Bayes update).

        ``z = None`` (no observation, ψ = full) gives a constant vector: no information.
        """
        if z is None or psi == FULL:
            return np.full(len(hypotheses), 1.0 / self.n_observations)
        if not 0 <= int(z) < self.n_observations:
            raise InputError(f"observation {z} out of range [0, {self.n_observations - 1}]")
        return self.planning_model(np.asarray(direction, float)[None], hypotheses, psi)[0, :, int(z)]

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> None:
        """Writes the model as a versioned npz (atomic, no pickle)."""
        save_npz_atomic(
            path,
            format_version=np.array(FORMAT_VERSION),
            key=np.array(self.key),
            config=np.array(json.dumps(asdict(self.config))),
            counts=self.counts,
            clouds=self.clouds,
            fine=self.fine,
            model_names=np.array(self.model_names),
            n_interest=np.array(self.n_interest),
            n_views=np.array(self.n_views),
            radii=self.radii,
        )

    @staticmethod
    def load(path: str | Path, expected_key: str | None = None) -> ObservationModel:
        """Reads a saved model; CacheError if it is missing, corrupt, of another version or key."""
        a = load_npz(path)
        try:
            if int(a["format_version"]) != FORMAT_VERSION:
                raise CacheError(
                    f"{path}: observation model format {int(a['format_version'])}, expected {FORMAT_VERSION}"
                )
            key = str(a["key"])
            if expected_key is not None and key != expected_key:
                raise CacheError(f"{path}: observation model built for {key}, expected {expected_key}")
            raw = json.loads(str(a["config"]))
            raw["occlusion"] = OcclusionConfig(**raw["occlusion"])
            raw.setdefault("crop_features", "per-crop")  # files from before the two options were built so
            raw.setdefault("file_under", "intended")
            return ObservationModel.from_counts(
                a["counts"],
                a["clouds"],
                a["fine"],
                [str(n) for n in a["model_names"]],
                int(a["n_interest"]),
                int(a["n_views"]),
                ObservationModelConfig(**raw),
                key,
                a["radii"] if "radii" in a else None,  # files from before per-model radii: config.radius
            )
        except CacheError:
            raise
        except Exception as exc:
            raise CacheError(f"{path}: not a valid observation-model file ({exc})") from exc

"""The measurement pipeline of an episode: a segmented object's points → (z, ψ).

Given the world points of one segmented object and the camera pose, the detector

1. drops NaN/inf points;
2. turns the sensor *virtually* towards the object (the paper turns the real sensor towards
   each visible object's centroid, because the observation model was trained facing the
   centroid): the points are expressed in a look-at frame at the camera's position aimed at
   ``centroid`` (default: the points' centroid), image up = world z — the same convention
   as the planning model's x-cameras;
3. measures the occlusion state ψ there (:mod:`perception.occlusion`);
4. extracts FPFH features and asks the VP-Tree for the top template P_{g,l};
5. returns z = the paper's observation index of that template.

"No observation": an empty cloud, NaN-only points, a cloud too small for features, a fully
occluded state, or a query whose features all fall in zero-weight nodes give
``Observation(z=None, psi=FULL, ...)``. Its likelihood is uniform, so the Bayes update
ignores it. The detector never raises on bad clouds (only on a malformed camera pose).

Interface::

    det = Detector(tree, db)                       # or Detector(tree, n_interest=k) without a database
    obs = det.observe(points_world, camera_pose)   # Observation(z, psi, model, template_view, score, n_points)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nvp.errors import InputError
from nvp.geometry import look_at_rotation
from perception.features import FeatureConfig, clean_points, extract_features, voxel_downsample
from perception.objects import ObjectDatabase
from perception.observation_space import observation_index
from perception.occlusion import FULL, OcclusionConfig, occlusion_state
from perception.vptree import VPTree


@dataclass(frozen=True)
class Observation:
    """One detector measurement.

    Attributes:
        z: Observation index in [0, |Z|), or None for "no observation".
        psi: Occlusion state ψ (FULL = 15 with no observation).
        model: Name of the top template's model, or None.
        template_view: Template viewpoint index g − 1 of the top match, or None.
        score: VP-Tree score s(q, d) of the top match (2.0 when there is none).
        n_points: Finite input points.
    """

    z: int | None
    psi: int
    model: str | None
    template_view: int | None
    score: float
    n_points: int

    @property
    def is_empty(self) -> bool:
        return self.z is None


class Detector:
    """The VP-Tree detector with occlusion states (see the module docstring).

    Args:
        tree: The trained VP-Tree.
        db: The object database it was trained on (checked); None: the tree's model names,
            with ``n_interest`` objects of interest first.
        features: FPFH configuration (as in training).
        occlusion: ε, E and the crop of the occlusion states.
        n_interest: |I| when ``db`` is None.
    """

    def __init__(
        self,
        tree: VPTree,
        db: ObjectDatabase | None = None,
        features: FeatureConfig | None = None,
        occlusion: OcclusionConfig | None = None,
        n_interest: int | None = None,
    ) -> None:
        self.tree = tree
        self.names = tuple(db.names) if db is not None else tuple(tree.model_names)
        if db is not None and tuple(db.names) != tuple(tree.model_names):
            raise InputError(
                "the VP-Tree was trained on another object database "
                f"({list(tree.model_names)}), not {list(db.names)}; retrain with `nvp train`"
            )
        self.n_interest = len(db.interest) if db is not None else int(n_interest or 0)
        self.features = features or FeatureConfig()
        self.occlusion = occlusion or OcclusionConfig()

    def _none(self, n: int) -> Observation:
        return Observation(None, FULL, None, None, 2.0, n)

    def camera_frame_points(
        self, points_world: np.ndarray, camera_pose: np.ndarray, centroid: np.ndarray | None = None
    ) -> np.ndarray:
        """(N, 3) finite points in the virtual look-at frame aimed at the centroid."""
        T = np.asarray(camera_pose, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError("camera_pose must be a finite (4, 4) transform")
        p = clean_points(points_world)
        if len(p) == 0:
            return p
        eye = T[:3, 3]
        target = p.mean(axis=0) if centroid is None else np.asarray(centroid, dtype=float)
        if not np.all(np.isfinite(target)) or np.linalg.norm(target - eye) < 1e-6:
            R = T[:3, :3]
        else:
            R = look_at_rotation(eye, target)
        return (p - eye) @ R

    def observe(
        self, points_world: np.ndarray, camera_pose: np.ndarray, centroid: np.ndarray | None = None
    ) -> Observation:
        """One measurement (z, ψ) of a segmented object.

        Args:
            points_world: (N, 3) the object's points in the world frame (NaN rows allowed).
            camera_pose: (4, 4) world pose of the camera's optical frame.
            centroid: (3,) the object's estimated centroid to face (default: the points' mean).

        Returns:
            The :class:`Observation` (``z=None`` for no observation).
        """
        pc = self.camera_frame_points(points_world, camera_pose, centroid)
        return self.observe_camera_points(pc)

    def _gridded(self, points_cam: np.ndarray) -> tuple[np.ndarray, int]:
        pc = clean_points(points_cam)
        n = len(pc)
        if n and self.occlusion.voxel_size == self.features.voxel_size:
            pc = voxel_downsample(pc, self.features.voxel_size)  # one grid serves both (same counts)
        return pc, n

    def measure_state(self, points_cam: np.ndarray) -> int:
        """The occlusion state ψ the detector measures on points in a sensor frame facing the object."""
        pc, n = self._gridded(points_cam)
        return occlusion_state(pc, self.occlusion) if n else FULL

    def observe_camera_points(self, points_cam: np.ndarray) -> Observation:
        """Like :meth:`observe` for points already in a sensor frame facing the object."""
        pc, n = self._gridded(points_cam)
        if n == 0:
            return self._none(0)
        psi = occlusion_state(pc, self.occlusion)
        if psi == FULL:
            return self._none(n)
        f = extract_features(pc, self.features)
        top = self.tree.top(f.descriptors) if len(f) else None
        if top is None:
            return self._none(n)
        m, g, s = top
        z = observation_index(m, g, self.tree.n_views, self.n_interest)
        return Observation(z, psi, self.names[m], g, s, n)

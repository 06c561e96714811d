"""A simulated depth camera (Asus Xtion-like) that ray-casts meshes with Open3D.

Interface used by the other layers::

    cam = DepthCamera(CameraConfig())                   # 58° × 45° FOV, 160 × 120 pixels
    cloud = cam.render(scene, db, camera_pose, rng)     # scene: nvp.scene.Scene, pose (4, 4)
    cloud.points_cam      # (N, 3) float64, camera optical frame (z forward, x right, y down)
    cloud.points_world    # (N, 3) float64, world frame
    cloud.object_index    # (N,) int64: i = scene.objects[i], -1 = the table (or nothing)
    cloud.pixels          # (N, 2) int32 (column u, row v) of each point

Noise: each measured range is the true range plus N(0, σ²) along the pixel's ray (the paper's
noise model, σ = ``noise_sigma``). Points whose true depth z lies outside [near, far] are
dropped; the default near clip (5 cm) allows viewing radii down to 0.25 m. Only the first
surface along a ray is seen (occlusions are physical). The ray-casting scene of a
``Scene`` is built once and cached (a few scenes are kept), so repeated renders of the same
scene from different poses cost only the ray cast.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from nvp.errors import ConfigError, InputError
from nvp.scene import Scene
from perception.objects import ObjectDatabase
from perception.shapes import box


@dataclass(frozen=True)
class CameraConfig:
    """Intrinsics and noise of the simulated depth camera.

    Attributes:
        width, height: Image size in pixels (default 160 × 120, chosen for speed: at 1 m a
            pixel spans 6.3 mm, which is the feature voxel size anyway).
        fov_x_deg, fov_y_deg: Horizontal and vertical field of view (Asus Xtion: 58° × 45°).
        near, far: Depth clipping planes, metres.
        noise_sigma: σ of the Gaussian range noise along each ray, metres.
    """

    width: int = 160
    height: int = 120
    fov_x_deg: float = 58.0
    fov_y_deg: float = 45.0
    near: float = 0.05
    far: float = 3.5
    noise_sigma: float = 0.002

    def __post_init__(self) -> None:
        if self.width < 2 or self.height < 2:
            raise ConfigError(f"camera resolution must be at least 2 x 2, got {self.width} x {self.height}")
        if not (0 < self.fov_x_deg < 180 and 0 < self.fov_y_deg < 180):
            raise ConfigError(
                f"camera field of view must be in (0, 180) degrees, got {self.fov_x_deg} x {self.fov_y_deg}"
            )
        if not 0 < self.near < self.far:
            raise ConfigError(f"need 0 < near < far, got near={self.near}, far={self.far}")
        if not (np.isfinite(self.noise_sigma) and self.noise_sigma >= 0):
            raise ConfigError(f"noise_sigma must be finite and ≥ 0, got {self.noise_sigma}")

    @property
    def fx(self) -> float:
        return (self.width / 2.0) / np.tan(np.radians(self.fov_x_deg) / 2.0)

    @property
    def fy(self) -> float:
        return (self.height / 2.0) / np.tan(np.radians(self.fov_y_deg) / 2.0)

    def intrinsic_matrix(self) -> np.ndarray:
        """(3, 3) pinhole matrix K (principal point at the image centre)."""
        return np.array([[self.fx, 0.0, self.width / 2.0], [0.0, self.fy, self.height / 2.0], [0.0, 0.0, 1.0]])

    def ray_directions(self) -> np.ndarray:
        """(H·W, 3) float64 unit ray directions in the optical frame, row-major over pixels."""
        u = (np.arange(self.width) + 0.5 - self.width / 2.0) / self.fx
        v = (np.arange(self.height) + 0.5 - self.height / 2.0) / self.fy
        uu, vv = np.meshgrid(u, v)
        d = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)
        return d / np.linalg.norm(d, axis=1, keepdims=True)


@dataclass(frozen=True)
class Cloud:
    """A rendered depth image as a point cloud.

    Attributes:
        points_cam: (N, 3) float64 points in the camera optical frame.
        points_world: (N, 3) float64 the same points in the world frame.
        object_index: (N,) int64 ground-truth label: index into the rendered objects, -1 = table.
        pixels: (N, 2) int32 (u, v) pixel of each point.
        camera_pose: (4, 4) float64 world pose of the optical frame.
    """

    points_cam: np.ndarray
    points_world: np.ndarray
    object_index: np.ndarray
    pixels: np.ndarray
    camera_pose: np.ndarray

    def __len__(self) -> int:
        return len(self.points_cam)

    def select(self, mask: np.ndarray) -> Cloud:
        """The sub-cloud of the points where ``mask`` (N,) bool is true."""
        return Cloud(
            self.points_cam[mask], self.points_world[mask], self.object_index[mask], self.pixels[mask], self.camera_pose
        )


def _check_pose(camera_pose: np.ndarray) -> np.ndarray:
    T = np.asarray(camera_pose, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError("camera_pose must be a finite (4, 4) transform")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
        raise InputError("camera_pose rotation is not orthonormal")
    return T


class MeshRenderer:
    """Ray-casts a fixed set of posed meshes (one Open3D RaycastingScene)."""

    def __init__(self, meshes: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, int]]) -> None:
        """Args:
        meshes: [(vertices (V, 3), triangles (T, 3), pose (4, 4), label), ...].
        """
        import open3d as o3d  # heavy (seconds to import): only once something is rendered

        self._o3d = o3d
        self._cpu = o3d.core.Device("CPU:0")
        self._refs = list(meshes)  # keeps the arrays alive: caches key renderers by their id()
        self.db_ref: object = None  # keeps a database alive while a cache key holds its id()
        self.scene = o3d.t.geometry.RaycastingScene()
        labels = {}
        for v, t, pose, label in meshes:
            vw = np.asarray(v, float) @ np.asarray(pose)[:3, :3].T + np.asarray(pose)[:3, 3]
            gid = self.scene.add_triangles(
                o3d.core.Tensor(vw.astype(np.float32), o3d.core.float32, self._cpu),
                o3d.core.Tensor(np.asarray(t, dtype=np.uint32), o3d.core.uint32, self._cpu),
            )
            labels[int(gid)] = int(label)
        size = max(labels) + 2 if labels else 1
        self._label_of = np.full(size, -1, dtype=np.int64)  # last slot: INVALID_ID → -1
        for gid, label in labels.items():
            self._label_of[gid] = label
        self._invalid = int(o3d.t.geometry.RaycastingScene.INVALID_ID)

    def hits(self, config: CameraConfig, dirs_cam: np.ndarray, camera_pose: np.ndarray) -> RayHits:
        """The rays of one image that hit a surface within [near, far] (the noise-free part of a render)."""
        T = camera_pose
        R, p = T[:3, :3], T[:3, 3]
        dirs_world = dirs_cam @ R.T
        rays = np.empty((len(dirs_cam), 6), dtype=np.float32)
        rays[:, :3] = p
        rays[:, 3:] = dirs_world
        ans = self.scene.cast_rays(self._o3d.core.Tensor(rays, self._o3d.core.float32, self._cpu))
        t = ans["t_hit"].numpy().astype(np.float64)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        depth = t * dirs_cam[:, 2]
        hit = np.isfinite(t) & (depth >= config.near) & (depth <= config.far)
        idx = np.flatnonzero(hit)
        g = gid[idx]
        g = np.where((g == self._invalid) | (g >= len(self._label_of) - 1), len(self._label_of) - 1, g)
        pix = np.column_stack([idx % config.width, idx // config.width]).astype(np.int32)
        return RayHits(dirs_cam[idx], t[idx], self._label_of[g], pix, T)

    def cast(
        self,
        config: CameraConfig,
        dirs_cam: np.ndarray,
        camera_pose: np.ndarray,
        rng: np.random.Generator | None,
        noise_sigma: float,
    ) -> Cloud:
        return self.hits(config, dirs_cam, camera_pose).cloud(rng, noise_sigma)


@dataclass(frozen=True)
class RayHits:
    """The noise-free hits of one render; :meth:`cloud` adds range noise (one draw per hit).

    Rendering the same view many times with fresh noise (the observation model's training
    renders) casts the rays once and calls :meth:`cloud` per sample: the same clouds, in the
    same random stream, as casting every time.

    Attributes:
        dirs_cam: (N, 3) unit ray directions of the hit pixels, optical frame.
        ranges: (N,) true ranges along them, metres.
        object_index, pixels, camera_pose: As in :class:`Cloud`.
    """

    dirs_cam: np.ndarray
    ranges: np.ndarray
    object_index: np.ndarray
    pixels: np.ndarray
    camera_pose: np.ndarray

    def cloud(self, rng: np.random.Generator | None = None, noise_sigma: float = 0.0) -> Cloud:
        """The render with N(0, σ²) range noise along each ray (σ = 0: the clean render)."""
        r = self.ranges
        if noise_sigma > 0.0:
            rng = rng if rng is not None else np.random.default_rng()
            r = r + rng.normal(0.0, noise_sigma, size=r.shape)
            r = np.maximum(r, 1e-4)
        pc = self.dirs_cam * r[:, None]
        R, p = self.camera_pose[:3, :3], self.camera_pose[:3, 3]
        return Cloud(pc, pc @ R.T + p, self.object_index, self.pixels, self.camera_pose)


class DepthCamera:
    """The simulated depth camera. Thread-compatible (one instance per thread or process)."""

    def __init__(self, config: CameraConfig | None = None, cache_size: int = 4) -> None:
        self.config = config or CameraConfig()
        self._dirs = self.config.ray_directions()
        self._cache: OrderedDict[Hashable, MeshRenderer] = OrderedDict()
        self._cache_size = cache_size

    def _renderer(self, key: Hashable, build: Callable[[], MeshRenderer]) -> MeshRenderer:
        r = self._cache.get(key)
        if r is None:
            r = build()
            self._cache[key] = r
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return r

    def render(
        self,
        scene: Scene,
        db: ObjectDatabase,
        camera_pose: np.ndarray,
        rng: np.random.Generator | None = None,
        noise_sigma: float | None = None,
        include_table: bool = True,
    ) -> Cloud:
        """Renders a table-top scene from a camera pose.

        Args:
            scene: The table and the objects (names resolved in ``db``) at their world poses.
            db: The :class:`perception.objects.ObjectDatabase` holding the meshes.
            camera_pose: (4, 4) world pose of the optical frame (z forward, x right, y down).
            rng: Noise generator (a fresh default one when None).
            noise_sigma: Overrides the configuration's σ (metres) for this render.
            include_table: Render the table box (label -1).

        Returns:
            The :class:`Cloud`; ``object_index[i] = k`` means point i lies on ``scene.objects[k]``.
        """
        T = _check_pose(camera_pose)
        key = (
            "scene",
            id(db),
            include_table,
            scene.table,
            tuple((o.name, np.asarray(o.pose, float).tobytes()) for o in scene.objects),
        )

        def build() -> MeshRenderer:
            meshes = []
            if include_table:
                tb = scene.table
                v, t = box(
                    (tb.size_xy[0], tb.size_xy[1], tb.thickness),
                    (tb.center_xy[0], tb.center_xy[1], tb.height - tb.thickness / 2.0),
                )
                meshes.append((v, t, np.eye(4), -1))
            for k, o in enumerate(scene.objects):
                v, t = db.mesh(o.name)
                meshes.append((v, t, np.asarray(o.pose, float), k))
            renderer = MeshRenderer(meshes)
            renderer.db_ref = db  # the cache key uses id(db)
            return renderer

        sigma = self.config.noise_sigma if noise_sigma is None else float(noise_sigma)
        return self._renderer(key, build).cast(self.config, self._dirs, T, rng, sigma)

    def render_model(
        self,
        vertices: np.ndarray,
        triangles: np.ndarray,
        camera_pose: np.ndarray,
        rng: np.random.Generator | None = None,
        noise_sigma: float | None = None,
        model_pose: np.ndarray | None = None,
    ) -> Cloud:
        """Renders one mesh alone (templates and training renders); label 0 = the model.

        Args:
            vertices, triangles: (V, 3) and (T, 3) mesh in its model frame.
            camera_pose: (4, 4) pose of the optical frame in the frame the model is placed in.
            model_pose: (4, 4) pose of the model (identity by default).
        """
        sigma = self.config.noise_sigma if noise_sigma is None else float(noise_sigma)
        return self.model_hits(vertices, triangles, camera_pose, model_pose).cloud(rng, sigma)

    def model_hits(
        self,
        vertices: np.ndarray,
        triangles: np.ndarray,
        camera_pose: np.ndarray,
        model_pose: np.ndarray | None = None,
    ) -> RayHits:
        """The noise-free hits of :meth:`render_model` (``hits.cloud(rng, σ)`` is the same render)."""
        T = _check_pose(camera_pose)
        pose = np.eye(4) if model_pose is None else np.asarray(model_pose, float)
        key = ("model", id(vertices), id(triangles), pose.tobytes())
        return self._renderer(key, lambda: MeshRenderer([(vertices, triangles, pose, 0)])).hits(
            self.config, self._dirs, T
        )

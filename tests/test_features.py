import numpy as np
import open3d as o3d
import pytest

from nvp.geometry import look_at_transform
from perception.camera import CameraConfig, DepthCamera
from perception.features import FPFH_BINS, FeatureConfig, extract_features, uniform_keypoints, voxel_downsample
from perception.objects import ObjectDatabase


@pytest.fixture(scope="module")
def db():
    return ObjectDatabase.default()


def _render(db, name, radius, sigma=0.0, seed=0, direction=(0.9, 0.2, 0.4)):
    v, t = db.mesh(name)
    d = np.asarray(direction) / np.linalg.norm(direction)
    cam = DepthCamera(CameraConfig(noise_sigma=sigma))
    return cam.render_model(v, t, look_at_transform(radius * d, np.zeros(3)), np.random.default_rng(seed)).points_cam


def test_fpfh_features_of_a_render(db):
    f = extract_features(_render(db, "watercan", 1.0))
    assert f.descriptors.shape[1] == FPFH_BINS and len(f) >= 20
    assert f.descriptors.dtype == np.float32
    # Open3D's FPFH: three sub-histograms each summing to 200 (100 own + 100 neighbours).
    np.testing.assert_allclose(f.descriptors.reshape(-1, 3, 11).sum(axis=2), 200.0, rtol=1e-4)
    assert np.all(np.isfinite(f.descriptors))


def test_matches_open3d_on_the_same_keypoints(db):
    cfg = FeatureConfig(min_fpfh_neighbors=0, min_normal_neighbors=0)
    pts = _render(db, "mug", 0.6)
    f = extract_features(pts, cfg)
    p = voxel_downsample(pts, cfg.voxel_size)
    kp = uniform_keypoints(p, cfg.keypoint_radius)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(cfg.normal_radius))
    pcd.orient_normals_towards_camera_location(np.zeros(3))
    ref = np.asarray(
        o3d.pipelines.registration.compute_fpfh_feature(pcd, o3d.geometry.KDTreeSearchParamRadius(cfg.fpfh_radius)).data
    ).T[kp]
    np.testing.assert_allclose(f.descriptors, ref[ref.sum(axis=1) > 0], rtol=1e-4, atol=1e-3)


def test_bad_clouds_give_no_features_and_never_raise():
    cfg = FeatureConfig()
    for pts in (
        np.zeros((0, 3)),
        np.full((100, 3), np.nan),
        np.random.default_rng(0).normal(size=(5, 3)),
        np.zeros((10,)),
        np.ones((200, 3)),
    ):
        f = extract_features(pts, cfg)
        assert len(f) == 0 and f.descriptors.shape == (0, FPFH_BINS)


def test_nan_rows_are_ignored(db):
    pts = _render(db, "cerealbox", 0.8)
    with_nan = np.vstack([pts, np.full((50, 3), np.nan), [[np.inf, 0, 1]]])
    a, b = extract_features(pts), extract_features(with_nan)
    np.testing.assert_allclose(a.descriptors, b.descriptors)


def test_uniform_keypoints_one_per_cell():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 0.1, size=(5000, 3))
    kp = uniform_keypoints(p, 0.02)
    cells = np.floor(p[kp] / 0.02).astype(int)
    assert len(np.unique(cells, axis=0)) == len(kp) == 125


def test_downsampling_makes_density_independent_of_distance(db):
    # Without the voxel grid a 0.35 m view has many times the points of a 1 m view.
    near, far = _render(db, "pitcher", 0.35), _render(db, "pitcher", 1.0)
    assert len(near) > 4 * len(far)
    cfg = FeatureConfig()
    fn, ff = extract_features(near, cfg), extract_features(far, cfg)
    assert fn.n_points < 2.0 * ff.n_points
    # and the mean descriptor is closer to the same object's far view than to another object's
    other = extract_features(_render(db, "cerealbox", 1.0), cfg)

    def mean(f):
        return f.descriptors.mean(axis=0) / 600.0

    assert np.abs(mean(fn) - mean(ff)).sum() < np.abs(mean(fn) - mean(other)).sum()

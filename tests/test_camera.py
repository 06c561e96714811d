import numpy as np
import pytest

from nvp.errors import ConfigError, InputError
from nvp.geometry import look_at_transform
from nvp.scene import PlacedObject, Scene, Table, resting_pose
from perception.camera import CameraConfig, DepthCamera
from perception.objects import ObjectDatabase


@pytest.fixture(scope="module")
def db():
    return ObjectDatabase.default()


def _scene(db):
    t = Table()
    objs = (
        PlacedObject("mug", resting_pose(db.mesh("mug")[0], t, 0.6, -0.3)),
        PlacedObject("cerealbox", resting_pose(db.mesh("cerealbox")[0], t, 0.75, 0.0, yaw=0.4)),
    )
    return Scene(t, objs)


def test_intrinsics_match_the_field_of_view():
    c = CameraConfig()
    d = c.ray_directions()
    assert d.shape == (160 * 120, 3)
    ang_x = np.degrees(np.arctan2(d[:, 0], d[:, 2]))
    assert abs(ang_x.max() - 29.0) < 0.5 and abs(ang_x.min() + 29.0) < 0.5
    ang_y = np.degrees(np.arctan2(d[:, 1], d[:, 2]))
    assert abs(ang_y.max() - 22.5) < 0.5
    with pytest.raises(ConfigError):
        CameraConfig(near=2.0, far=1.0)


def test_scene_render_labels_and_frames(db):
    scene = _scene(db)
    cam = DepthCamera(CameraConfig(noise_sigma=0.0))
    pose = look_at_transform(np.array([0.1, -0.2, 1.3]), np.array([0.65, -0.15, 0.7]))
    cloud = cam.render(scene, db, pose, np.random.default_rng(0))
    labels = set(np.unique(cloud.object_index).tolist())
    assert labels == {-1, 0, 1}
    # camera and world frames agree
    np.testing.assert_allclose(cloud.points_cam @ pose[:3, :3].T + pose[:3, 3], cloud.points_world, atol=1e-9)
    # table points lie on the table top, mug points near the mug
    table = cloud.points_world[cloud.object_index == -1]
    assert np.mean(np.abs(table[:, 2] - 0.65) < 1e-6) > 0.95
    mug = cloud.points_world[cloud.object_index == 0]
    assert np.linalg.norm(mug[:, :2].mean(axis=0) - [0.6, -0.3]) < 0.05
    # pixels are inside the image and unique
    assert cloud.pixels[:, 0].max() < 160 and cloud.pixels[:, 1].max() < 120
    assert len(np.unique(cloud.pixels, axis=0)) == len(cloud)


def test_noise_is_along_the_ray_with_the_configured_sigma(db):
    v, t = db.mesh("cerealbox")
    pose = look_at_transform(np.array([0.8, 0.0, 0.1]), np.zeros(3))
    cam = DepthCamera(CameraConfig(noise_sigma=0.0))
    clean = cam.render_model(v, t, pose)
    noisy = cam.render_model(v, t, pose, np.random.default_rng(1), noise_sigma=0.01)
    assert np.array_equal(clean.pixels, noisy.pixels)
    r0, r1 = np.linalg.norm(clean.points_cam, axis=1), np.linalg.norm(noisy.points_cam, axis=1)
    assert 0.008 < np.std(r1 - r0) < 0.012
    # directions unchanged: the noise is along the ray
    u0 = clean.points_cam / r0[:, None]
    u1 = noisy.points_cam / r1[:, None]
    np.testing.assert_allclose(u0, u1, atol=1e-9)
    # same seed, same noise
    again = cam.render_model(v, t, pose, np.random.default_rng(1), noise_sigma=0.01)
    np.testing.assert_array_equal(again.points_cam, noisy.points_cam)


def test_short_radius_is_within_the_clip_planes_and_far_is_clipped(db):
    v, t = db.mesh("handlebottle")
    cam = DepthCamera(CameraConfig(noise_sigma=0.0))
    near = cam.render_model(v, t, look_at_transform(np.array([0.25, 0.0, 0.0]), np.zeros(3)))
    assert len(near) > 1000 and near.points_cam[:, 2].min() > 0.05
    far = DepthCamera(CameraConfig(noise_sigma=0.0, far=0.5)).render_model(
        v, t, look_at_transform(np.array([0.8, 0.0, 0.0]), np.zeros(3))
    )
    assert len(far) == 0


def test_occlusion_is_physical(db):
    t = Table()
    mug = PlacedObject("mug", resting_pose(db.mesh("mug")[0], t, 0.8, -0.3))
    box = PlacedObject("cerealbox", resting_pose(db.mesh("cerealbox")[0], t, 0.6, -0.3, yaw=np.pi / 2))
    pose = look_at_transform(np.array([0.2, -0.3, 0.75]), np.array([0.8, -0.3, 0.7]))
    cam = DepthCamera(CameraConfig(noise_sigma=0.0))
    alone = cam.render(Scene(t, (mug,)), db, pose)
    hidden = cam.render(Scene(t, (mug, box)), db, pose)
    assert np.sum(alone.object_index == 0) > 50
    assert np.sum(hidden.object_index == 0) < 0.2 * np.sum(alone.object_index == 0)


def test_bad_pose_is_an_input_error(db):
    cam = DepthCamera()
    with pytest.raises(InputError):
        cam.render(_scene(db), db, np.full((4, 4), np.nan))

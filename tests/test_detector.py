import numpy as np
import pytest

from nvp.errors import InputError
from nvp.geometry import look_at_transform
from nvp.scene import PlacedObject, Scene, Table, resting_pose
from nvp.sphere import fine_directions
from perception.camera import CameraConfig, DepthCamera
from perception.detector import Detector, Observation
from perception.objects import ObjectDatabase
from perception.observation_space import decode_observation
from perception.occlusion import FULL, LEFT, NONE, occlude
from perception.pipeline import PerceptionConfig
from perception.training import class_accuracy, classify_renders, train_vptree


@pytest.fixture(scope="module")
def detector(tiny_trained):
    db, cfg, tree, _model, _ = tiny_trained
    return Detector(tree, db, cfg.features, cfg.observation.occlusion), db


def test_bad_clouds_are_no_observation(detector):
    det, _ = detector
    pose = look_at_transform(np.array([1.0, 0.0, 1.0]), np.zeros(3))
    for pts in (
        np.zeros((0, 3)),
        np.full((50, 3), np.nan),
        np.zeros((5, 3)),
        np.ones((3,)),
        np.random.default_rng(0).normal(0, 0.001, (8, 3)),
    ):
        obs = det.observe(pts, pose)
        assert isinstance(obs, Observation) and obs.z is None and obs.psi == FULL and obs.is_empty
    with pytest.raises(InputError):
        det.observe(np.zeros((10, 3)), np.eye(3))


def test_the_tree_must_match_the_database(tiny_trained):
    _db, _cfg, tree, *_ = tiny_trained
    with pytest.raises(InputError, match="retrain"):
        Detector(tree, ObjectDatabase.default())


def test_observes_a_segmented_object_in_a_table_scene(detector):
    det, db = detector
    table = Table()
    scene = Scene(
        table,
        (
            PlacedObject("handlebottle", resting_pose(db.mesh("handlebottle")[0], table, 0.55, -0.3, yaw=0.5)),
            PlacedObject("cerealbox", resting_pose(db.mesh("cerealbox")[0], table, 0.75, 0.05, yaw=1.0)),
        ),
    )
    cam = DepthCamera(CameraConfig(noise_sigma=0.002))
    rng = np.random.default_rng(3)
    hits = 0
    views = 0
    for az in np.linspace(0, 2 * np.pi, 6, endpoint=False):
        target = scene.objects[0].position
        eye = target + 0.6 * np.array([np.cos(az) * 0.8, np.sin(az) * 0.8, 0.6])
        cloud = cam.render(scene, db, look_at_transform(eye, target), rng)
        pts = cloud.points_world[cloud.object_index == 0]  # ground-truth segmentation
        if len(pts) < 50:
            continue
        obs = det.observe(pts, cloud.camera_pose, centroid=target)
        views += 1
        assert obs.z is not None and obs.n_points == len(pts)
        m, g = decode_observation(obs.z, det.tree.n_views, det.n_interest)
        assert db.names[m] == obs.model and (g == obs.template_view if m < det.n_interest else g is None)
        hits += obs.model == "handlebottle"
    assert views >= 4 and hits >= views - 1


def test_occlusion_state_is_measured_in_the_frame_facing_the_object(detector):
    det, db = detector
    v, t = db.mesh("cerealbox")
    cam = DepthCamera(CameraConfig(noise_sigma=0.0))
    pose = look_at_transform(np.array([0.0, -0.7, 0.3]), np.zeros(3))
    cloud = cam.render_model(v, t, pose)
    assert det.observe(cloud.points_world, pose, centroid=np.zeros(3)).psi == NONE
    cropped = occlude(cloud.points_cam, LEFT)
    world = cropped @ pose[:3, :3].T + pose[:3, 3]
    assert det.observe(world, pose, centroid=np.zeros(3)).psi == LEFT
    # the camera need not point at the object: the detector turns towards the centroid
    off_axis = look_at_transform(pose[:3, 3], np.array([0.15, 0.0, 0.1]))
    assert det.observe(world, off_axis, centroid=np.zeros(3)).psi == LEFT


@pytest.mark.slow
def test_default_database_quality_bar_and_noise_direction(tmp_path, monkeypatch):
    """≥ 90 % class accuracy on clean renders from the fine (non-template) viewpoints."""
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path))
    db = ObjectDatabase.default(("handlebottle", "watercan"))
    cfg = PerceptionConfig()
    tree = train_vptree(db, cfg.templates, cfg.camera, cfg.features, cfg.vptree, seed=0, workers=0, progress=False)
    dirs = fine_directions()[::4]  # 32 of the 128 fine viewpoints, none a template viewpoint
    clean = class_accuracy(classify_renders(tree, db, cfg.camera, cfg.features, dirs, 1.0, 0.0, 1, progress=False))
    noisy = class_accuracy(classify_renders(tree, db, cfg.camera, cfg.features, dirs, 1.0, 0.02, 2, progress=False))
    assert clean >= 0.90
    assert noisy < clean - 0.1

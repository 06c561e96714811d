"""Shared crop classification (perception.crop_detection) against the detector crop by crop."""

import numpy as np

from nvp.sphere import fine_directions
from perception.camera import DepthCamera
from perception.crop_detection import crop_grid, detect_crops
from perception.detector import Detector
from perception.features import FeatureConfig, clean_points, extract_features, voxel_downsample
from perception.occlusion import FULL, N_STATES, OcclusionConfig, occlude
from perception.training import view_pose

STATES = list(range(N_STATES - 1))


def _renders(db, n=12, seed=0):
    cam = DepthCamera()
    rng = np.random.default_rng(seed)
    dirs = fine_directions(16)
    for k in range(n):
        name = db.names[k % len(db.names)]
        v, t = db.mesh(name)
        yield cam.model_hits(v, t, view_pose(dirs[(5 * k) % 16], 0.5)).cloud(rng, 0.002).points_cam


def test_ray_hits_give_the_same_renders_in_the_same_random_stream(tiny_trained):
    db = tiny_trained[0]
    v, t = db.mesh(db.names[0])
    cam = DepthCamera()
    pose = view_pose(fine_directions(16)[3], 0.5)
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    hits = cam.model_hits(v, t, pose)
    for sigma in (0.0, 0.002, 0.01):
        np.testing.assert_array_equal(
            hits.cloud(a, sigma).points_cam, cam.render_model(v, t, pose, b, sigma).points_cam
        )


def test_top_of_subsets_equals_top_of_each_subset(tiny_trained):
    tree = tiny_trained[2]
    desc = extract_features(next(_renders(tiny_trained[0], 1)), FeatureConfig()).descriptors
    rng = np.random.default_rng(0)
    subsets = [np.arange(len(desc)), np.zeros(0, int)] + [
        np.sort(rng.choice(len(desc), k, replace=False)) for k in (1, 3, len(desc) // 2)
    ]
    got = tree.top_of_subsets(tree.paths(desc), subsets)
    for sub, g in zip(subsets, got):
        assert g == tree.top(desc[sub])


def test_each_crop_is_classified_as_the_detector_classifies_it_alone(tiny_trained):
    db, cfg, tree = tiny_trained[0], tiny_trained[1], tiny_trained[2]
    det = Detector(tree, db, cfg.features, cfg.observation.occlusion)
    occ: OcclusionConfig = cfg.observation.occlusion
    same = total = 0
    for pts in _renders(db, n=16):
        shared = detect_crops(pts, STATES, tree, cfg.features, occ, len(db.interest))
        for psi, (z, measured) in zip(STATES, shared):
            crop = occlude(pts, psi, occ)  # what the original build gave the detector
            assert measured == det.measure_state(crop)  # exactly the detector's ψ
            obs = det.observe_camera_points(crop)
            if measured == FULL:
                assert z is None and obs.z is None
                continue
            total += 1
            same += z == obs.z
    # the features are the crop's own (its points, normals, keypoints, filters); they differ from
    # Open3D's only where a pair sits on a histogram-bin edge (float rounding), rarely the top match
    assert total > 100 and same / total > 0.95, (same, total)


def test_the_crop_grid_holds_each_crops_voxel_grid(tiny_trained):
    cfg = tiny_trained[1]
    occ: OcclusionConfig = cfg.observation.occlusion
    for pts in _renders(tiny_trained[0], n=4, seed=3):
        grid, member = crop_grid(pts, cfg.features.voxel_size, occ)
        keep = member.keeps(STATES)
        for psi, k in zip(STATES, keep):
            want = voxel_downsample(clean_points(occlude(pts, psi, occ)), cfg.features.voxel_size)
            got = grid[k]
            assert len(got) == len(want)
            np.testing.assert_array_equal(got[np.lexsort(got.T)], want[np.lexsort(want.T)])  # the same sums

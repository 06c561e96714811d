"""The compiled FPFH (perception.fpfh) against Open3D's on renders of the shipped models."""

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from nvp.sphere import fine_directions
from perception.camera import DepthCamera
from perception.features import FeatureConfig, estimate_normals, fpfh_at, uniform_keypoints, voxel_downsample
from perception.fpfh import NeighbourGraph, fpfh
from perception.fpfh import estimate_normals as graph_normals
from perception.objects import ObjectDatabase
from perception.training import view_pose

CFG = FeatureConfig()


def _render(name: str, view: int, seed: int) -> np.ndarray:
    db = ObjectDatabase.default()
    v, t = db.mesh(name)
    pts = (
        DepthCamera()
        .model_hits(v, t, view_pose(fine_directions(128)[view], 0.5))
        .cloud(np.random.default_rng(seed), 0.002)
    )
    return voxel_downsample(pts.points_cam, CFG.voxel_size)


@pytest.mark.parametrize("name,view", [("handlebottle", 3), ("cerealbox", 40), ("mug", 90), ("pitcher", 7)])
def test_fpfh_equals_open3d_given_the_same_normals(name, view):
    p = _render(name, view, 0)
    kp = uniform_keypoints(p, CFG.keypoint_radius)
    ref, _ = fpfh_at(p, kp, CFG)  # Open3D: normals + FPFH
    ours = fpfh(p, estimate_normals(p, CFG.normal_radius), NeighbourGraph.within(p, CFG.fpfh_radius), kp)
    np.testing.assert_allclose(ours.astype(np.float32), ref, atol=1e-4)


def test_graph_holds_every_pair_within_the_radius_once_each_way():
    p = _render("watercan", 11, 1)
    g = NeighbourGraph.within(p, CFG.fpfh_radius)
    pairs = cKDTree(p).query_pairs(CFG.fpfh_radius, output_type="ndarray")
    assert len(g.nbr) == 2 * len(pairs)
    for i in (0, len(p) // 2, len(p) - 1):
        nb = g.nbr[g.ptr[i] : g.ptr[i + 1]]
        assert i not in nb
        assert sorted(nb) == sorted(j for j in cKDTree(p).query_ball_point(p[i], CFG.fpfh_radius) if j != i)
        np.testing.assert_allclose(g.dist2[g.ptr[i] : g.ptr[i + 1]], ((p[nb] - p[i]) ** 2).sum(1))
    # counts: the point itself plus its kept neighbours within the (smaller) radius
    keep = np.ones((2, len(p)), bool)
    keep[1, p[:, 0] < 0] = False
    at = np.arange(0, len(p), 7)
    n = g.counts(at, keep, CFG.normal_radius)
    tree = cKDTree(p)
    for k, i in enumerate(at):
        nb = np.array(tree.query_ball_point(p[i], CFG.normal_radius))
        assert n[k, 0] == len(nb)
        assert n[k, 1] == 1 + np.count_nonzero(keep[1, nb[nb != i]])


def test_graph_normals_agree_with_open3d():
    p = _render("bowl", 20, 2)
    ours = graph_normals(p, NeighbourGraph.within(p, CFG.fpfh_radius), CFG.normal_radius)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(CFG.normal_radius))
    pcd.orient_normals_towards_camera_location(np.zeros(3))
    cos = np.einsum("ij,ij->i", ours, np.asarray(pcd.normals))
    assert cos.min() > 1.0 - 1e-9  # same direction and the same side (towards the camera)


def test_tiny_and_empty_clouds():
    p = np.array([[0.0, 0.0, 0.5], [0.01, 0.0, 0.5], [1.0, 1.0, 1.0]])
    g = NeighbourGraph.within(p, 0.063)
    f = fpfh(p, graph_normals(p, g, 0.04), g, np.array([0, 2]))
    assert f.shape == (2, 33) and np.all(f[1] == 0.0)  # the lone point has no neighbour
    np.testing.assert_allclose(f[0].reshape(3, 11).sum(1), 200.0)  # its SPFH and its neighbour's, 100 each
    g0 = NeighbourGraph.within(np.zeros((0, 3)), 0.063)
    assert len(g0.nbr) == 0 and fpfh(np.zeros((0, 3)), np.zeros((0, 3)), g0, np.zeros(0, int)).shape == (0, 33)

import numpy as np
import open3d as o3d
import pytest
from helpers_raycast import camera_looking_at, render
from scipy.spatial.transform import Rotation

from nvp.errors import ConfigError, PerceptionError
from nvp.geometry import make_transform, quaternion_distance, rotation_angle, rotation_from_euler
from perception.refine import RefineConfig, model_surface, orientation_error, refine_pose


def watering_can() -> o3d.geometry.TriangleMesh:
    """A non-symmetric model: a box body with a handle on one side and a tilted spout on the other."""
    body = o3d.geometry.TriangleMesh.create_box(0.08, 0.05, 0.12)
    body.translate([-0.04, -0.025, -0.06])
    handle = o3d.geometry.TriangleMesh.create_box(0.02, 0.02, 0.07)
    handle.translate([0.04, -0.01, -0.02])
    spout = o3d.geometry.TriangleMesh.create_cylinder(0.012, 0.06, 12)
    spout.rotate(o3d.geometry.get_rotation_matrix_from_xyz([0, np.pi / 3, 0]), center=[0, 0, 0])
    spout.translate([-0.06, 0, 0.03])
    mesh = body + handle + spout
    mesh.translate(-mesh.get_center())
    return mesh


MESH = watering_can()
SURFACE = model_surface(MESH, 4000, rng=0)
R_TRUE = rotation_from_euler(0.7, 0.1, 0.0)
T_TRUE = make_transform(R_TRUE, np.array([0.60, -0.30, 0.72]))


def partial_view(eye, sigma=0.0, seed=0) -> np.ndarray:
    """World points of the model at T_TRUE seen from one camera position (one side only)."""
    world = o3d.geometry.TriangleMesh(MESH).transform(T_TRUE)
    pts = render([world], camera_looking_at(eye, T_TRUE[:3, 3]), sigma=sigma, rng=np.random.default_rng(seed))
    return pts[np.isfinite(pts[:, 0])]


def perturbation(deg: float, metres: float, seed: int):
    rng = np.random.default_rng(seed)
    axis, offset = rng.normal(size=3), rng.normal(size=3)
    dR = Rotation.from_rotvec(np.radians(deg) * axis / np.linalg.norm(axis)).as_matrix()
    return R_TRUE @ dR, T_TRUE[:3, 3] + metres * offset / np.linalg.norm(offset)


def errors(result):
    return (
        np.degrees(orientation_error(result.pose[:3, :3], R_TRUE)),
        np.linalg.norm(result.pose[:3, 3] - T_TRUE[:3, 3]),
    )


@pytest.mark.parametrize("eye, seed", [([0.30, -0.50, 1.00], 1), ([0.90, -0.30, 1.10], 2)])
def test_icp_recovers_a_10deg_2cm_perturbation_from_a_partial_view(eye, seed):
    cloud = partial_view(eye)
    R0, t0 = perturbation(10.0, 0.02, seed)
    assert np.degrees(orientation_error(R0, R_TRUE)) == pytest.approx(10.0, abs=1e-6)
    result = refine_pose(cloud, SURFACE, R0, t0)
    deg, m = errors(result)
    assert result.converged and result.fitness > 0.9
    assert deg < 2.0 and m < 0.005


def test_icp_from_the_cluster_centroid_handles_the_partial_surface_offset():
    cloud = partial_view([0.90, -0.10, 0.80], sigma=0.003)  # a low side view: one face seen
    R0, _ = perturbation(10.0, 0.0, 3)
    # The partial surface's centroid is centimetres from the model's centroid ...
    assert np.linalg.norm(cloud.mean(axis=0) - T_TRUE[:3, 3]) > 0.05
    # ... yet starting from the hypothesis rotation at the cluster, ICP finds the pose.
    result = refine_pose(cloud, SURFACE, R0)
    deg, m = errors(result)
    assert result.converged and deg < 2.0 and m < 0.005
    again = refine_pose(cloud, SURFACE, R0)
    np.testing.assert_allclose(again.pose, result.pose, atol=1e-9)  # repeatable (Open3D sums in parallel)


def test_quaternion_metric():
    q = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_quat()
    assert quaternion_distance(q, q) == pytest.approx(0.0, abs=1e-6)
    assert quaternion_distance(q, -q) == pytest.approx(0.0, abs=1e-6)
    R = Rotation.from_quat(q).as_matrix()
    assert orientation_error(R, R) == pytest.approx(0.0, abs=1e-6)
    for axis in np.eye(3):
        R90 = Rotation.from_rotvec(np.pi / 2 * axis).as_matrix()
        assert orientation_error(np.eye(3), R90) == pytest.approx(np.pi / 2)
        assert orientation_error(R, R @ R90) == pytest.approx(np.pi / 2)
    rng = np.random.default_rng(0)
    for _ in range(5):  # d(q1, q2) is the geodesic angle between the rotations
        A, B = Rotation.random(2, random_state=rng.integers(1 << 31)).as_matrix()
        assert orientation_error(A, B) == pytest.approx(rotation_angle(A, B), abs=1e-6)
        assert orientation_error(A, B) == pytest.approx(orientation_error(B, A), abs=1e-9)


def test_bad_input_is_a_clear_error_or_a_non_converged_result():
    cloud = partial_view([0.30, -0.50, 1.00])
    R0, t0 = perturbation(10.0, 0.02, 1)
    with_nans = np.concatenate([cloud, np.full((50, 3), np.nan), np.full((5, 3), np.inf)])
    assert refine_pose(with_nans, SURFACE, R0, t0).converged
    few = refine_pose(cloud[:5], SURFACE, R0, t0)
    assert not few.converged and few.fitness == 0.0 and "finite points" in few.reason
    np.testing.assert_allclose(few.pose[:3, 3], t0)
    empty = refine_pose(np.zeros((0, 3)), SURFACE, R0, t0)
    assert not empty.converged
    with pytest.raises(PerceptionError, match="nothing to refine"):
        refine_pose(np.full((10, 3), np.nan), SURFACE, R0)
    with pytest.raises(PerceptionError, match="rotation"):
        refine_pose(cloud, SURFACE, 2 * np.eye(3), t0)
    with pytest.raises(PerceptionError, match=r"\(N, 3\)"):
        refine_pose(cloud[:, :2], SURFACE, R0, t0)
    with pytest.raises(PerceptionError, match="finite"):
        refine_pose(cloud, SURFACE, R0, [np.nan, 0, 0])
    with pytest.raises(PerceptionError, match="no triangles"):
        model_surface((np.zeros((3, 3)), np.zeros((0, 3), dtype=int)))
    with pytest.raises(ConfigError):
        RefineConfig(voxel_sizes=(0.01,), max_iterations=(10, 10))
    # A cloud that is not the model at all: still a result, judged by its fitness.
    far = refine_pose(np.random.default_rng(0).uniform(-1, 1, (500, 3)), SURFACE, R0)
    assert not far.converged and np.all(np.isfinite(far.pose))

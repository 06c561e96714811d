import numpy as np
import pytest
from helpers_raycast import box_on_table, camera_looking_at, cylinder_on_table, render, table_mesh

from nvp.errors import ConfigError, PerceptionError
from nvp.scene import Table
from perception.segmentation import Cluster, OccupancyGridConfig, SegmentationConfig, TableOccupancyGrid, segment

TABLE = Table()
# Two boxes whose centres are 10 cm apart (a 4 cm gap), and a cylinder further away.
A_XY, B_XY, C_XY = (0.60, -0.30), (0.60, -0.20), (0.85, 0.10)
MESHES = [
    table_mesh(TABLE),
    box_on_table((0.06, 0.06, 0.12), *A_XY),
    box_on_table((0.06, 0.06, 0.10), *B_XY),
    cylinder_on_table(0.04, 0.15, *C_XY),
]
TARGET = [0.65, -0.20, 0.70]
VIEW_1 = camera_looking_at([0.25, -0.35, 1.10], TARGET)  # from the robot's side
VIEW_2 = camera_looking_at([1.15, -0.35, 1.05], [0.72, -0.10, 0.70])  # from the far side


@pytest.fixture(scope="module")
def clouds():
    return render(MESHES, VIEW_1), render(MESHES, VIEW_2)


def _nearest(xy_list, centroid):
    return int(np.argmin([np.hypot(*(np.asarray(xy) - centroid[:2])) for xy in xy_list]))


def test_separates_two_objects_10cm_apart_and_removes_the_table(clouds):
    clusters = segment(clouds[0], TABLE)
    near = [c for c in clusters if np.hypot(*(c.centroid[:2] - np.array([0.6, -0.25]))) < 0.15]
    assert len(near) == 2
    assert {_nearest([A_XY, B_XY], c.centroid) for c in near} == {0, 1}
    for c in clusters:
        assert c.points_world[:, 2].min() > TABLE.height + SegmentationConfig().table_tolerance
        # Every point of a cluster lies on one object (within its footprint).
        k = _nearest([A_XY, B_XY, C_XY], c.centroid)
        half = 0.04 if k == 2 else 0.03
        assert np.all(np.abs(c.points_world[:, :2] - np.asarray([A_XY, B_XY, C_XY][k])) <= half + 1e-3)
        np.testing.assert_allclose(clouds[0][c.indices], c.points_world)
        assert np.all(c.bbox_min <= c.centroid) and np.all(c.centroid <= c.bbox_max)


def test_reassociates_objects_across_views(clouds):
    grid = TableOccupancyGrid(TABLE)
    truth = [A_XY, B_XY, C_XY]
    c1 = segment(clouds[0], TABLE)
    ids1 = grid.associate(c1)
    assert len(set(ids1)) == len(ids1) == 3
    by_object_1 = {_nearest(truth, c.centroid): i for c, i in zip(c1, ids1)}
    c2 = segment(clouds[1], TABLE)
    ids2 = grid.associate(c2)
    by_object_2 = {_nearest(truth, c.centroid): i for c, i in zip(c2, ids2)}
    assert set(by_object_2) == {0, 1, 2}
    assert by_object_2 == by_object_1
    assert grid.object_ids() == [0, 1, 2]
    for k, oid in by_object_1.items():
        # Accumulated centroids lie on the right object; both sides were seen.
        assert np.hypot(*(grid.object_centroid(oid)[:2] - np.asarray(truth[k]))) < 0.02
        cells = grid.object_cells(oid)
        assert np.all(grid.owner[cells[:, 0], cells[:, 1]] >= 0)


def test_new_object_gets_a_new_id_and_points_stay_bounded(clouds):
    grid = TableOccupancyGrid(TABLE)
    grid.associate(segment(render(MESHES[:2], VIEW_1), TABLE))  # only box A exists
    assert grid.object_ids() == [0]
    n_a = len(grid.object_points(0))
    for _ in range(3):  # the same view again and again: voxel-thinned, no growth
        ids = grid.associate(segment(clouds[0], TABLE))
    assert len(grid.object_ids()) == 3 and ids.count(0) == 1
    assert len(grid.object_points(0)) <= n_a + 5
    with pytest.raises(PerceptionError, match="known ids"):
        grid.object_points(7)


def test_association_nearest_object_wins_and_overlap_fallback():
    grid = TableOccupancyGrid(TABLE, OccupancyGridConfig(association_radius=0.03))

    def patch(x, y, half=0.02):
        g = np.stack(np.meshgrid(np.linspace(-half, half, 9), np.linspace(-half, half, 9)), -1).reshape(-1, 2)
        pts = np.column_stack([g + [x, y], np.full(len(g), 0.7)])
        return Cluster.from_points(pts, np.arange(len(pts)))

    assert grid.associate([patch(0.5, -0.3), patch(0.6, -0.3)]) == [0, 1]
    assert grid.associate([patch(0.565, -0.3, 0.005)]) == [1]  # nearer to object 1's cells
    assert grid.associate([patch(0.45, -0.3, 0.005)]) == [0]
    assert grid.associate([patch(0.8, 0.2)]) == [2]  # far from both: new
    # An open cup seen from above occupies a ring of cells: a new view's centroid is 5 cm
    # from every occupied cell, but its cells lie on the ring, so it joins the same object.
    ang = np.linspace(0, 2 * np.pi, 200, endpoint=False)

    def ring(phase, r=0.05):
        pts = np.column_stack([0.6 + r * np.cos(ang + phase), 0.3 + r * np.sin(ang + phase), np.full(200, 0.7)])
        return Cluster.from_points(pts, np.arange(200))

    assert grid.associate([ring(0.0)]) == [3]
    assert grid.associate([ring(0.01)]) == [3]
    assert grid.associate([ring(0.0, r=0.01)]) == [4]  # a small thing inside the cup is another object


def test_bad_clouds_give_no_clusters_or_a_clear_error(clouds):
    assert segment(np.zeros((0, 3)), TABLE) == []
    assert segment(np.full((500, 3), np.nan), TABLE) == []
    noisy = clouds[0].copy()
    noisy[::3] = np.inf
    noisy[1::3] = np.nan
    assert 1 <= len(segment(noisy, TABLE)) <= 3
    assert segment(render(MESHES[:1], VIEW_1), TABLE) == []  # bare table
    organised = segment(clouds[0].reshape(120, 160, 3), TABLE)
    assert [c.size for c in organised] == [c.size for c in segment(clouds[0], TABLE)]
    with pytest.raises(PerceptionError, match="shape"):
        segment(np.zeros((10, 2)), TABLE)
    with pytest.raises(PerceptionError):
        segment([["a", "b", "c"]], TABLE)
    with pytest.raises(ConfigError):
        SegmentationConfig(cluster_tolerance=-1)
    with pytest.raises(ConfigError):
        SegmentationConfig(voxel_size=0.02)
    with pytest.raises(ConfigError):
        SegmentationConfig(plane_method="hough")


def test_ransac_removes_a_table_higher_than_its_nominal_height():
    real = Table(height=0.67)
    meshes = [
        table_mesh(real),
        box_on_table((0.06, 0.06, 0.12), *A_XY, table=real),
        box_on_table((0.06, 0.06, 0.10), *B_XY, table=real),
    ]
    cloud = render(meshes, VIEW_1)
    nominal = Table()  # 2 cm too low: the prior alone leaves the table top as one big cluster
    prior = segment(cloud, nominal, SegmentationConfig(plane_method="prior"))
    assert max(c.size for c in prior) > 5000
    ransac = segment(cloud, nominal, SegmentationConfig(plane_method="ransac"))
    assert len(ransac) == 2 and max(c.size for c in ransac) < 2000
    # A close view filled by a wide, flat box top: RANSAC must not take it for the table.
    wide = [table_mesh(TABLE), box_on_table((0.30, 0.30, 0.03), 0.75, -0.10)]
    close = render(wide, camera_looking_at([0.72, -0.10, 0.85], [0.75, -0.10, 0.65]))
    assert np.isfinite(close).all()  # nothing but the box top in view
    assert [c.size for c in segment(close, TABLE, SegmentationConfig(plane_method="ransac"))] == [len(close)]


def test_kdtree_and_dbscan_give_the_same_partition(clouds):
    a = segment(clouds[1], TABLE, SegmentationConfig(cluster_method="kdtree"))
    b = segment(clouds[1], TABLE, SegmentationConfig(cluster_method="dbscan"))
    assert [sorted(c.indices.tolist()) for c in a] == [sorted(c.indices.tolist()) for c in b]


def test_explored_fraction_rises_with_views_until_the_table_is_explored():
    grid = TableOccupancyGrid(TABLE)
    assert grid.explored_fraction() == 0.0
    first = grid.unexplored_target()
    np.testing.assert_allclose(first, [*TABLE.center_xy, TABLE.height], atol=0.01)
    # Looking up at the ceiling sees nothing of the table.
    assert grid.mark_seen(camera_looking_at([0.5, 0, 1.0], [0.5, 0, 2.0]), 58, 45, 3.0) == 0
    fractions = [0.0]
    x0, y0 = TABLE.center_xy
    for dx, dy in ((-0.17, -0.4), (-0.17, 0.0), (-0.17, 0.4), (0.17, -0.4), (0.17, 0.0), (0.17, 0.4)):
        target = np.array([x0 + dx, y0 + dy, TABLE.height])
        grid.mark_seen(camera_looking_at(target + [-0.05, 0, 0.6], target), 58.0, 45.0, 3.0)
        fractions.append(grid.explored_fraction())
        t = grid.unexplored_target()
        if t is not None:
            i, j = np.floor((t[:2] - grid.origin) / grid.config.cell_size).astype(int)
            assert not grid.explored[i, j]
    assert all(b > a for a, b in zip(fractions, fractions[1:]))
    assert grid.is_explored() and grid.explored_fraction() > 0.95
    # A far clip shorter than the distance to the table sees nothing new.
    g2 = TableOccupancyGrid(TABLE)
    assert g2.mark_seen(camera_looking_at([0.75, -0.1, 1.3], [0.75, -0.1, 0.65]), 58, 45, far=0.5) == 0
    with pytest.raises(PerceptionError):
        g2.mark_seen(np.eye(3), 58, 45, 3.0)

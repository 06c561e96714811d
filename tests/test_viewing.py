"""The viewing-radius rule (perception.viewing) and the run-time views that use it."""

from types import SimpleNamespace

import numpy as np
import pytest

from nvp.defaults import WORKING_RADIUS
from nvp.errors import InputError
from nvp.geometry import look_at_transform
from nvp.scene import Table
from perception.camera import CameraConfig, DepthCamera
from perception.objects import ObjectDatabase
from perception.shapes import box
from perception.viewing import (
    FIT_MARGIN,
    bounding_radius,
    fit_distance,
    model_bounding_radius,
    viewing_radii,
    viewing_radius,
)
from planning.episode.episode import Episode, EpisodeConfig
from planning.episode.evaluation import ObjectEvaluation
from planning.episode.single_object import KnownObject
from planning.episode.table import TableObservations
from planning.motion.rig import RigMove

CAMERA = CameraConfig()


def test_small_objects_keep_the_base_radius_and_the_rule_is_monotone_in_size():
    sizes = np.linspace(0.0, 1.5, 61)
    radii = [viewing_radius(r, CAMERA) for r in sizes]
    assert all(b >= a for a, b in zip(radii, radii[1:]))
    assert radii[0] == WORKING_RADIUS and viewing_radius(0.05, CAMERA) == WORKING_RADIUS
    assert radii[-1] > radii[0]
    # Above the base, the radius grows in proportion to the size.
    assert viewing_radius(1.0, CAMERA) == pytest.approx(2 * viewing_radius(0.5, CAMERA))
    assert viewing_radius(0.05, CAMERA, base=0.3) == 0.3


def test_a_1_4_m_object_needs_more_than_1_m():
    v, t = box((1.4, 0.2, 0.2))
    db = ObjectDatabase.from_meshes({"broom": (v, t), "mug": box((0.1, 0.1, 0.1))}, ["broom"])
    r = model_bounding_radius(db, "broom")
    assert r == pytest.approx(np.sqrt(0.7**2 + 0.1**2 + 0.1**2))
    radii = viewing_radii(db, CAMERA)
    assert list(radii) == ["broom", "mug"]
    assert radii["broom"] > 1.0 and radii["mug"] == WORKING_RADIUS


def test_the_narrower_field_of_view_counts():
    wide_x = CameraConfig(fov_x_deg=58.0, fov_y_deg=45.0)
    wide_y = CameraConfig(fov_x_deg=45.0, fov_y_deg=58.0)
    square = CameraConfig(fov_x_deg=58.0, fov_y_deg=58.0)
    assert fit_distance(0.3, wide_x) == pytest.approx(0.3 / np.sin(np.radians(22.5)))
    assert fit_distance(0.3, wide_y) == pytest.approx(fit_distance(0.3, wide_x))
    assert fit_distance(0.3, square) < fit_distance(0.3, wide_x)


def test_an_object_at_its_viewing_radius_stays_inside_the_image():
    """Rendered: the 1.4 m box touches the image border at 0.5 m and fits with room at its radius."""
    v, t = box((1.4, 0.2, 0.2))
    cam = DepthCamera(CameraConfig(noise_sigma=0.0))
    rho = viewing_radius(bounding_radius(v, np.zeros(3)), CAMERA)
    for d in ([0.0, -1.0, 0.3], [0.3, 0.2, 1.0], [1.0, 0.0, 0.0]):
        d = np.asarray(d) / np.linalg.norm(d)
        near = cam.render_model(v, t, look_at_transform(WORKING_RADIUS * d, np.zeros(3)))
        far = cam.render_model(v, t, look_at_transform(rho * d, np.zeros(3)))
        u, w = far.pixels[:, 0], far.pixels[:, 1]
        assert u.min() > 0 and w.min() > 0 and u.max() < CAMERA.width - 1 and w.max() < CAMERA.height - 1
        if d[0] != 1.0:  # seen end-on the box is small; from the side it overflows the view at 0.5 m
            nu, nw = near.pixels[:, 0], near.pixels[:, 1]
            assert nu.min() == 0 or nu.max() == CAMERA.width - 1 or nw.min() == 0 or nw.max() == CAMERA.height - 1


def test_the_default_database_keeps_the_base_radius():
    db = ObjectDatabase.default(("handlebottle", "watercan"))
    assert set(viewing_radii(db, CAMERA).values()) == {WORKING_RADIUS}
    # The watering can is the largest: it would need more than 0.5 m with a 20 % margin.
    assert viewing_radius(model_bounding_radius(db, "watercan"), CAMERA, margin=1.2) > WORKING_RADIUS
    assert FIT_MARGIN >= 1.1


@pytest.mark.parametrize(
    "call",
    [
        lambda: viewing_radius(float("nan"), CAMERA),
        lambda: viewing_radius(-0.1, CAMERA),
        lambda: viewing_radius(0.1, CAMERA, base=0.0),
        lambda: viewing_radius(0.1, CAMERA, margin=0.9),
    ],
)
def test_bad_numbers_are_one_clear_error(call):
    with pytest.raises(InputError, match="radius|margin"):
        call()


def test_bounding_radius_of_points():
    pts = np.array([[0.0, 0, 0], [0.3, 0, 0], [np.nan, 0, 0]])
    assert bounding_radius(pts) == pytest.approx(0.15)
    assert bounding_radius(pts, np.zeros(3)) == pytest.approx(0.3)
    assert bounding_radius(np.zeros((0, 3))) == 0.0


# ------------------------------------------------------------------------- run-time radius choice


def _stack(db: ObjectDatabase) -> SimpleNamespace:
    """What the observation sources read of a detection stack for the view radius."""
    return SimpleNamespace(db=db, config=SimpleNamespace(perception=SimpleNamespace(camera=CAMERA)))


class _Grid:
    """An occupancy grid holding one object's points."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = points

    def object_points(self, oid: int) -> np.ndarray:
        return self.points

    def object_centroid(self, oid: int) -> np.ndarray:
        return self.points.mean(axis=0)


def test_table_objects_are_viewed_from_the_radius_their_observed_extent_needs():
    source = TableObservations(SimpleNamespace(), _stack(ObjectDatabase.default()), Table(), EpisodeConfig())
    rng = np.random.default_rng(0)
    small = rng.uniform(-0.05, 0.05, (200, 3)) + [0.5, -0.3, 0.8]
    source.grid = _Grid(small)  # type: ignore[assignment]
    assert source.view_radius(0, 0.5) == 0.5
    assert source.view_radius(0, 0.6) == 0.6  # never below the preferred ρ
    long = np.column_stack([np.linspace(-0.6, 0.6, 300), np.zeros(300), np.zeros(300)]) + [0.5, -0.3, 0.8]
    source.grid = _Grid(long)  # type: ignore[assignment]
    assert source.view_radius(0, 0.5) == pytest.approx(viewing_radius(0.6, CAMERA)) and source.view_radius(0, 0.5) > 1


def test_the_single_object_protocol_views_the_known_object_from_its_radius():
    db = ObjectDatabase.from_meshes({"broom": box((1.4, 0.2, 0.2)), "mug": box((0.1, 0.1, 0.1))}, ["broom"])
    stack = _stack(db)
    center = np.array([0.5, -0.3, 0.8])
    assert KnownObject(SimpleNamespace(), stack, None, center, model="mug").view_radius(0, 0.5) == 0.5
    broom = KnownObject(SimpleNamespace(), stack, None, center, model="broom").view_radius(0, 0.5)
    assert broom == pytest.approx(viewing_radii(db, CAMERA)["broom"]) and broom > 1.0
    assert KnownObject(SimpleNamespace(), stack, None, center).view_radius(0, 0.5) == 0.5  # model unknown


class _Rig:
    """Records the moves asked of it; every move succeeds at the radius asked."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float | None]] = []
        self.camera_pose = np.eye(4)

    def move_to_viewpoint(self, center, direction, rho, min_rho=None):
        self.calls.append((rho, min_rho))
        return RigMove(True, np.eye(4), rho, radii_tried=(rho,))

    def configuration(self):
        return None


class _Source:
    def __init__(self, radius: float) -> None:
        self.radius = radius

    def centroid(self, oid):
        return np.zeros(3)

    def view_radius(self, oid, rho):
        return max(rho, self.radius)


@pytest.mark.parametrize("object_radius, asked, floor", [(0.2, 0.5, None), (1.3, 1.3, 1.3)])
def test_the_episode_moves_at_the_object_radius_with_it_as_the_arm_lower_end(object_radius, asked, floor):
    rig = _Rig()
    dirs = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    ep = Episode(
        _Source(object_radius),  # type: ignore[arg-type]
        SimpleNamespace(),  # type: ignore[arg-type]
        lambda: None,  # type: ignore[arg-type,return-value]
        np.random.default_rng(0),
        np.ones((2, 2)),
        rig=rig,  # type: ignore[arg-type]
        directions=dirs,
        rho=0.5,
    )
    ev = ObjectEvaluation(0, np.ones(2) / 2, None, viewpoint=0)
    assert ep.move(ev, 1)
    assert rig.calls == [(asked, floor)]
    (rec,) = ep.steps
    assert rec["rho"] == asked
    assert ("view_radius" in rec) == (floor is not None)  # default-sized objects: records unchanged

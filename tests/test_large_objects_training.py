"""A model too large for the view is trained from its viewing radius (templates, h°, the planning map)."""

import numpy as np

from perception.camera import CameraConfig, DepthCamera
from perception.nominal_model import model_radii
from perception.objects import ObjectDatabase
from perception.observation_model import ObservationModel, ObservationModelConfig
from perception.pipeline import PerceptionConfig, _larger_template_radii
from perception.shapes import box
from perception.training import TemplateConfig, template_tasks, view_pose
from perception.viewing import viewing_radius


def _db() -> ObjectDatabase:
    return ObjectDatabase.from_meshes(
        {"cup": box((0.08, 0.08, 0.1)), "broom": box((0.1, 0.1, 1.4)), "tray": box((0.5, 0.35, 0.04))}, ["cup"]
    )


def test_templates_and_the_nominal_model_use_each_models_viewing_radius():
    db, cam = _db(), CameraConfig()
    tasks, _ = template_tasks(db, TemplateConfig(), seed=0, camera=cam)
    by_model = {db.names[t.model]: t.radius for t in tasks}
    assert by_model["cup"] == by_model["tray"] == 1.0  # the template radius, 1 m
    assert by_model["broom"] > 1.5  # a 1.4 m broom fits the 45° view only from further away
    radii = dict(zip(db.names, model_radii(db, cam, ObservationModelConfig())))
    assert radii["cup"] == 0.5 and radii["broom"] == by_model["broom"]
    assert radii["tray"] == viewing_radius(np.linalg.norm([0.25, 0.175, 0.02]), cam) > 0.5
    # and from there the whole broom is in the image: no ray at the image border hits it
    v, t = db.mesh("broom")
    cloud = DepthCamera(cam).render_model(v, t, view_pose(np.array([1.0, 0.0, 0.0]), radii["broom"]))
    u, w = cloud.pixels[:, 0], cloud.pixels[:, 1]
    assert len(cloud) and u.min() > 0 and w.min() > 0 and u.max() < cam.width - 1 and w.max() < cam.height - 1


def test_per_model_radii_are_saved_and_files_without_them_get_the_config_radius(tmp_path):
    cfg = ObservationModelConfig(n_fine_views=8, renders_per_view=1)
    fine = np.eye(3)[[0, 1, 2, 0, 1, 2, 0, 1]] * np.array([1, 1, 1, -1, -1, -1, 1, 1])[:, None]
    counts = np.ones((8, 3, 16, 6), np.int32)
    clouds = np.full((8, 3, cfg.max_stored_points, 3), np.nan, np.float32)
    radii = np.array([0.5, 1.7, 0.9])
    model = ObservationModel.from_counts(counts, clouds, fine, ("cup", "broom", "tray"), 1, 3, cfg, "k", radii)
    model.save(tmp_path / "m.npz")
    again = ObservationModel.load(tmp_path / "m.npz", "k")
    np.testing.assert_array_equal(again.radii, radii)
    old = ObservationModel(model.nominal, counts, clouds, fine, model.model_names, 1, 3, cfg)
    np.testing.assert_array_equal(old.radii, 0.5)  # without radii (older files): config.radius for all


def test_the_tree_key_names_models_rendered_from_further_only_when_there_are_any():
    cfg = PerceptionConfig()
    larger = _larger_template_radii(_db(), cfg)
    assert [n for n, _ in larger] == ["broom"] and larger[0][1] > 1.5
    assert _larger_template_radii(ObjectDatabase.default(("handlebottle",)), cfg) == []

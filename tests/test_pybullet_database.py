"""The second database (bench/pybullet_database.py): written as a user would have it, loaded unchanged."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from bench.pybullet_database import (
    INTEREST,
    Source,
    main,
    place,
    pybullet_root,
    urdf_visual,
    write_database,
)
from nvp.errors import InputError
from perception.objects import ObjectDatabase


def test_twelve_models_at_their_real_sizes_load_through_the_folder_loader(tmp_path, capsys):
    folder = tmp_path / "pb12"
    assert main([str(folder), "--models", "12"]) == 0
    out = capsys.readouterr().out
    assert "left out teddy_large.urdf" in out and "interest: bunny,mug" in out
    db = ObjectDatabase.from_directory(folder, ",".join(INTEREST))
    assert len(db.names) == 12 and db.interest == ("bunny", "mug")
    assert set(db.names) == {
        "bunny", "duck", "teddy", "mug", "soccerball", "lego", "jenga", "domino", "tray", "cube", "sphere",
        "random000",
    }  # fmt: skip
    size = {n: db.extent(n) for n in db.names}
    # the URDFs' scales (the bunny and the football: their documented overrides)
    assert 0.19 < size["bunny"].max() < 0.2 and 0.08 < size["duck"].max() < 0.085
    assert 0.12 < size["mug"].max() < 0.125 and 0.21 < size["soccerball"].max() < 0.23
    assert 0.6 < size["tray"].max() < 0.62 and abs(size["cube"].max() - 0.05) < 1e-6
    # jenga: a unit cube the URDF scales unevenly, written in metres
    assert np.allclose(np.sort(size["jenga"]), [0.03, 0.05, 0.15], atol=1e-6)
    # lego: the URDF turns its y-up brick z-up (rpy 90° about x): its 2.3 cm side is its height
    assert abs(size["lego"][2] - 0.0232) < 1e-3 and size["lego"][:2].min() > 0.03
    manifest = tomllib.loads((folder / "objects.toml").read_text())["models"]
    assert manifest["jenga"]["scale"] == 1.0 and manifest["teddy"]["file"] == "teddy2_VHACD_CHs.obj"
    assert manifest["random000"]["scale"] == 0.015
    assert (folder / "jenga.obj").read_text().startswith("# from pybullet_data/jenga/jenga.obj, not rotated, in metres")


def test_the_same_folder_every_time_and_no_overwriting(tmp_path):
    a = write_database(tmp_path / "a", 13, log=lambda _: None)
    b = write_database(tmp_path / "b", 13, log=lambda _: None)
    assert a == b and a[-1].name == "random001"
    for f in sorted((tmp_path / "a").iterdir()):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes()
    with pytest.raises(InputError, match="not empty"):
        write_database(tmp_path / "a", 12)


def test_a_candidate_not_tabletop_sized_is_refused_with_its_size(tmp_path):
    mesh, scale, rpy = urdf_visual(pybullet_root() / "cube.urdf")  # a 1 m cube
    with pytest.raises(InputError, match=r"1 m across at scale 1: not table-top sized"):
        place(Source("bigcube", mesh, scale, rpy, "cube.urdf"), tmp_path)
    assert not any(tmp_path.iterdir())

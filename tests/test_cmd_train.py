import json
import shutil

from launch_scripts.cli import main
from perception.objects import DATA_DIR


def test_nvp_train_tiny_json(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path / "cache"))
    objects = tmp_path / "objects"
    objects.mkdir()
    for name in ("handlebottle", "mug", "cerealbox"):
        shutil.copy(DATA_DIR / f"{name}.ply", objects)
    args = ["train", "--tiny", "--objects", str(objects), "--interest", "handlebottle", "--workers", "1"]
    code = main(args + ["--eval-views", "16", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("templates", "novel_view_accuracy", "novel_view_accuracy_noisy", "accuracy_by_query_radius", "train_s"):
        assert key in out
    assert out["templates"] == 3 * 12
    assert out["database"]["models"][0] == "handlebottle"
    assert set(out["accuracy_by_query_radius"]) == {"0.3", "0.4", "0.5", "0.6", "0.8", "1"}
    # The quick models tell the three objects apart on clean novel views (fine viewpoints,
    # none a template one) well above chance (1/3). Measured (seed 0, 3 × 16 queries): 0.85
    # clean, 0.73 at σ = 0.5 cm, ≥ 0.85 at every query radius, worst object (mug) 0.69.
    assert out["queries"] == 3 * 16
    assert out["novel_view_accuracy"] >= 0.7
    assert out["novel_view_accuracy_noisy"] >= 0.5
    assert min(out["accuracy_by_query_radius"].values()) >= 0.65
    assert min(out["per_model_accuracy"].values()) >= 0.5
    assert out["n_observations"] == 12 * 1 + 3 - 1
    # second run: both artefacts come from the cache
    assert main(args + ["--no-eval", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["cached"] == {"vptree": True, "observation_model": True}


def test_nvp_train_bad_input_is_one_line_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path))
    assert main(["train", "--tiny", "--interest", "teapot"]) == 2
    assert "known models" in capsys.readouterr().err
    assert main(["train", "--objects", str(tmp_path)]) == 2
    assert "--interest" in capsys.readouterr().err
    assert main(["train", "--objects", str(tmp_path / "missing"), "--interest", "a"]) == 2
    assert "does not exist" in capsys.readouterr().err

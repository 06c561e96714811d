import importlib.util
import json
import shutil

import numpy as np
import pytest

from launch_scripts.cli import main
from perception import nominal_model, training
from perception.objects import DATA_DIR

RENDER_FEATURES = training.render_features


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


def _interrupt_after(n_calls, counter):
    """A stand-in for the template worker that counts its calls and presses Ctrl-C on call ``n_calls + 1``."""
    real = RENDER_FEATURES

    def worker(setup, task):
        if len(counter) == n_calls:
            raise KeyboardInterrupt
        counter.append(task.seed)
        return real(setup, task)

    return worker


def test_an_interrupted_nvp_train_resumes_where_it_stopped(tmp_path, monkeypatch, capsys):
    args = ["train", "--tiny", "--interest", "handlebottle", "--workers", "1", "--vptree-only", "--no-eval", "--json"]
    cache = tmp_path / "cache"
    monkeypatch.setenv("NVP_CACHE_DIR", str(cache))
    first: list[int] = []
    monkeypatch.setattr(training, "render_features", _interrupt_after(5, first))
    assert main(args) == 130
    assert "interrupted" in capsys.readouterr().err
    (partial,) = (cache / "perception").glob("partial-*")
    assert len(list(partial.glob("task-*.pkl"))) == 5  # every finished render task is kept
    assert not list((cache / "perception").glob("vptree-*.npz"))
    second: list[int] = []
    monkeypatch.setattr(training, "render_features", _interrupt_after(10**6, second))
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    n_tasks = 12 * 2  # 12 models, 12 template views in chunks of 8, one σ
    assert len(second) == n_tasks - 5 and not set(first) & set(second)  # only the missing tasks ran
    assert not partial.exists()  # deleted once the tree is saved
    # The resumed tree is the tree of an uninterrupted training.
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path / "fresh"))
    assert main(args) == 0
    fresh = json.loads(capsys.readouterr().out)
    a, b = np.load(out["artefacts"]["vptree"]), np.load(fresh["artefacts"]["vptree"])
    assert a.files == b.files
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_nvp_train_backend_options_are_checked(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path))
    assert main(["train", "--tiny", "--ray-address", "auto"]) == 2
    assert capsys.readouterr().err.strip() == "nvp train: error: --ray-address needs --backend ray"
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    assert main(["train", "--tiny", "--backend", "ray"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs Ray: pip install 'nvp[ray]'" in err[0]


def test_an_interrupted_observation_model_build_resumes_where_it_stopped(tmp_path, monkeypatch, capsys):
    real = nominal_model.count_observations
    calls: list[int] = []

    def worker(setup, task):
        if stop_after is not None and len(calls) == stop_after:
            raise KeyboardInterrupt
        calls.append(task.seed)
        return real(setup, task)

    monkeypatch.setattr(nominal_model, "count_observations", worker)
    objects = tmp_path / "objects"
    objects.mkdir()
    for name in ("handlebottle", "mug", "cerealbox"):
        shutil.copy(DATA_DIR / f"{name}.ply", objects)
    args = ["train", "--tiny", "--objects", str(objects), "--interest", "handlebottle", "--workers", "1"]
    args += ["--no-eval", "--json"]
    cache = tmp_path / "cache"
    monkeypatch.setenv("NVP_CACHE_DIR", str(cache))
    stop_after: int | None = 5
    assert main(args) == 130
    capsys.readouterr()
    (partial,) = (cache / "perception").glob("partial-*")  # the tree's folder went when the tree was saved
    assert len(list(partial.glob("task-*.pkl"))) == 5 and len(list((cache / "perception").glob("vptree-*"))) == 1
    stop_after, first = None, set(calls)
    calls.clear()
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cached"] == {"vptree": True, "observation_model": False}
    assert len(calls) == 3 * 4 - 5 and not first & set(calls)  # 3 models × 16 fine views in tasks of 4
    assert not partial.exists()
    monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path / "fresh"))
    assert main(args) == 0
    fresh = json.loads(capsys.readouterr().out)
    a, b = np.load(out["artefacts"]["observation_model"]), np.load(fresh["artefacts"]["observation_model"])
    assert a.files == b.files
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.ray
@pytest.mark.slow
def test_nvp_train_on_ray_gives_the_tree_of_the_process_backend(tmp_path, monkeypatch, capsys):
    pytest.importorskip("ray")
    trees = []
    for backend in ("process", "ray"):
        monkeypatch.setenv("NVP_CACHE_DIR", str(tmp_path / backend))
        args = ["train", "--tiny", "--interest", "handlebottle", "--workers", "2", "--backend", backend]
        assert main(args + ["--vptree-only", "--no-eval", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["backend"] == backend
        trees.append(np.load(out["artefacts"]["vptree"]))
    a, b = trees
    assert a.files == b.files
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)

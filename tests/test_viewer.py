"""The episode viewer (``nvp view``): the recording (``view.npz``), its timeline, bad input, and
the page in a real browser (Debian's chromium driven by Playwright, headless: no download)."""

import json
import socket

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from nvp.scene import PlacedObject, Scene, Table, resting_pose

MODELS = ("handlebottle", "mug", "cerealbox")


@pytest.fixture(scope="module")
def run_dir(small_objects, tmp_path_factory):
    """A recorded --quick run (the CLI) of a two-object scene: the object of interest and a mug."""
    from launch_scripts.cli import main
    from planning.episode.detection_stack import open_database

    objects = small_objects(*MODELS)
    db = open_database(str(objects), "handlebottle")
    table = Table()
    scene = Scene(
        table,
        (
            PlacedObject("handlebottle", resting_pose(db.mesh("handlebottle")[0], table, 0.55, -0.30, 2.1)),
            PlacedObject("mug", resting_pose(db.mesh("mug")[0], table, 0.60, 0.05, 0.0)),
        ),
        "two",
    )
    d = tmp_path_factory.mktemp("viewer")
    (d / "two.json").write_text(json.dumps(scene.to_json()))
    out = d / "run"
    args = ["episode", "--quick", "--objects", str(objects), "--interest", "handlebottle"]
    assert main([*args, "--scene", str(d / "two.json"), "--out", str(out), "--seed", "3"]) == 0
    return out


def test_view_npz_records_every_step_small_and_without_pickle(run_dir):
    from planning.episode.recording import MAX_CLOUD_POINTS, VIEW_FORMAT, load_view

    z = np.load(run_dir / "view.npz", allow_pickle=False)  # no object arrays
    assert int(z["format"]) == VIEW_FORMAT
    assert (run_dir / "view.npz").stat().st_size < 20e6
    rec = load_view(run_dir)
    doc = json.loads((run_dir / "episode.json").read_text())
    steps = doc["steps"]
    assert len(rec.step_capture) == len(steps) == len(rec.step_q) == len(rec.step_camera)
    for k, s in enumerate(steps):
        np.testing.assert_allclose(rec.step_q[k], s["q"], atol=1e-5)
        np.testing.assert_allclose(rec.step_camera[k], s["camera_pose"], atol=1e-5)
    assert rec.clouds and all(0 < len(c) <= MAX_CLOUD_POINTS for c in rec.clouds)
    # Captures only accumulate, and every measurement follows a capture taken from its camera pose.
    assert np.all(np.diff(rec.step_capture) >= 0) and 0 <= rec.step_capture.max() < len(rec.clouds)
    for k, s in enumerate(steps):
        if s["kind"].startswith("measure"):
            np.testing.assert_allclose(rec.capture_pose[rec.step_capture[k]], s["camera_pose"], atol=1e-5)
    # The clouds are in the world frame: on or above the table top, within its extent (plus noise).
    t = rec.scene.table
    pts = np.concatenate(rec.clouds)
    assert np.quantile(pts[:, 2], 0.02) > t.height - 0.03
    assert [o.name for o in rec.scene.objects] == ["handlebottle", "mug"]
    assert rec.robot == doc["robot"] and rec.robot["profile"] == "pr2"


def test_a_long_cluttered_run_stays_under_20_mb(tmp_path):
    """The worst case for the file's size: many full captures of incompressible (random) points."""
    from planning.episode.recording import MAX_CLOUD_POINTS, MAX_RUN_POINTS, CaptureRecorder, load_view, write_view

    rng = np.random.default_rng(0)
    rec = CaptureRecorder()
    n = 2 * MAX_RUN_POINTS // MAX_CLOUD_POINTS
    rec.clouds = [rng.uniform(0, 2, (MAX_CLOUD_POINTS, 3)).astype(np.float16) for _ in range(n)]
    rec.capture_poses = [np.eye(4)] * n
    rec.step_capture = list(range(n))
    steps = [{"t": k, "kind": "explore", "camera_pose": np.eye(4).tolist(), "q": [0.0] * 7} for k in range(n)]
    (tmp_path / "episode.json").write_text(json.dumps({"steps": steps}))
    write_view(tmp_path / "view.npz", {"steps": steps}, Scene(Table(), ()), rec, (58.0, 45.0), 1.0)
    assert (tmp_path / "view.npz").stat().st_size < 20e6
    view = load_view(tmp_path)
    assert len(view.clouds) == n and MAX_RUN_POINTS * 0.9 < sum(len(c) for c in view.clouds) <= MAX_RUN_POINTS
    assert np.isfinite(view.step_q).all() and view.robot is None


def test_timeline_follows_the_step_records(run_dir):
    from planning.episode.recording import load_view
    from planning.episode.timeline import INTEREST, NOT_INTEREST, Timeline

    rec = load_view(run_dir)
    tl = Timeline(rec)
    steps = rec.steps
    assert len(tl) == len(steps)
    for k, s in enumerate(steps):
        st = tl[k]
        if s["kind"].startswith("measure"):
            assert st.step_object == s["object"] and st.step_z == s["z"] and st.step_psi == s["psi"]
        if s["kind"] == "measure":  # the object under evaluation, measured: the panel shows it
            assert st.focus == s["object"] and st.z == s["z"] and st.psi == s["psi"]
            np.testing.assert_allclose(st.belief, s["belief"])
            assert st.visited[-1] == s["viewpoint"] and st.measurements == s["measurements"]
        if s["kind"] in ("move", "unreachable", "decide"):
            assert st.focus == s["object"]
    last = tl[len(tl) - 1]
    objs = {o["id"]: o for o in rec.episode["objects"]}
    for oid, o in objs.items():
        assert last.states[oid] == (INTEREST if o["interest"] else NOT_INTEREST)
    assert last.total_cost == pytest.approx(rec.episode["totals"]["total_cost"])


def _one_line_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("nvp view: error:"), err
    return err[0]


def test_bad_input_is_one_line_and_exit_2(run_dir, tmp_path, capsys):
    import shutil

    from launch_scripts.cli import main

    assert main(["view", str(tmp_path / "nothing")]) == 2
    assert "not a folder" in _one_line_error(capsys)
    assert main(["view", str(tmp_path)]) == 2
    assert "not a run" in _one_line_error(capsys)
    bench = tmp_path / "benchmark-tabletop"
    bench.mkdir()
    (bench / "results.jsonl").write_text("{}\n")
    assert main(["view", str(bench)]) == 2
    assert "benchmark" in _one_line_error(capsys)
    assert main(["view", str(bench), "--episode", "00-00"]) == 2  # no config.json
    assert "not a benchmark" in _one_line_error(capsys)
    (bench / "config.json").write_text(json.dumps({"study": "tabletop-planners"}))
    assert main(["view", str(bench), "--episode", "00-00"]) == 2
    assert "cannot be viewed" in _one_line_error(capsys)
    (bench / "config.json").write_text(json.dumps({"study": "simulation"}))
    assert main(["view", str(bench), "--episode", "00-00"]) == 2  # a tabletop key in a simulation folder
    line = _one_line_error(capsys)
    assert "no such episode" in line and "SSS-RR-METHOD" in line
    old = tmp_path / "old"
    old.mkdir()
    shutil.copy(run_dir / "episode.json", old / "episode.json")
    assert main(["view", str(old)]) == 2
    assert "older format" in _one_line_error(capsys)
    future = tmp_path / "future"
    shutil.copytree(run_dir, future)
    arrays = dict(np.load(future / "view.npz", allow_pickle=False))
    arrays["format"] = np.array(99)
    np.savez_compressed(future / "view.npz", **arrays)
    assert main(["view", str(future)]) == 2
    assert "format 99" in _one_line_error(capsys)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert main(["view", str(run_dir), "--port", str(port)]) == 2
        line = _one_line_error(capsys)
        assert f"port {port}" in line and "in use" in line
        assert main(["episode", "--quick", "--view", "--port", str(port)]) == 2  # before any training
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"port {port}" in err[0] and err[0].startswith("nvp episode: error:")
    assert main(["view", str(run_dir), "--port", "0", "--screenshot", str(tmp_path / "x.jpg")]) == 2
    assert ".png" in _one_line_error(capsys)


def test_screenshot_without_a_browser_is_one_line(run_dir, tmp_path, capsys, monkeypatch):
    from launch_scripts.cli import main

    monkeypatch.setenv("NVP_CHROMIUM", str(tmp_path / "no-chromium"))
    assert main(["view", str(run_dir), "--port", "0", "--screenshot", str(tmp_path / "x.png")]) == 2
    captured = capsys.readouterr()
    assert "http://127.0.0.1:" in captured.out  # the page is served without a browser
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("nvp view: error:") and "chromium" in err[0]
    assert not (tmp_path / "x.png").exists()


def _browser_or_fail():
    from nvp.errors import MissingDependencyError
    from planning.episode.viewer import chromium_path

    try:
        return chromium_path()
    except MissingDependencyError as exc:
        pytest.fail(f"the viewer's browser tests need chromium: {exc}")


def _belief_lines(text):
    """The probabilities the panel's belief bars show, in order."""
    out = []
    for ln in text.splitlines():
        parts = ln.split()
        if len(parts) >= 3 and set(parts[0]) <= set("█·") and parts[1].replace(".", "").isdigit():
            out.append(parts[1])
    return out


def _projector(server, size=(1280, 800)):
    """World points (N, 3) → pixels (N, 2) of the page's initial view (its camera: position,
    look-at, vertical field of view, z up; the canvas fills the viewport)."""
    cam = server.initial_camera
    P, L, fov = np.asarray(cam.position), np.asarray(cam.look_at), float(cam.fov)
    f = (L - P) / np.linalg.norm(L - P)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    focal = (size[1] / 2) / np.tan(fov / 2)

    def project(X):
        d = np.atleast_2d(X) - P
        z = d @ f
        return np.stack([size[0] / 2 + focal * (d @ r) / z, size[1] / 2 - focal * (d @ u) / z], axis=1)

    return project


def _near(mask, pixel, radius=15):
    """Whether ``mask`` (H, W) has changed pixels within ``radius`` of ``pixel`` (x, y)."""
    x, y = (int(round(v)) for v in pixel)
    return bool(mask[max(0, y - radius) : y + radius, max(0, x - radius) : x + radius].any())


def _changed(a, b, tol=40):
    """(H, W) bool: pixels that differ between two screenshots."""
    return np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > tol


@pytest.mark.slow
def test_the_page_in_a_real_browser(run_dir, tmp_path):
    """The page of the recorded run in headless chromium: a scene is drawn, the arm and the cloud
    are where toggling them changes pixels, and moving the slider (keyboard, as a user would)
    changes the panel's belief and the arm's pose."""
    _browser_or_fail()
    from planning.episode.recording import load_view
    from planning.episode.viewer import Browser, start_server, stop_server

    rec = load_view(run_dir)
    first = next(k for k, s in enumerate(rec.steps) if s["kind"] == "measure")  # i measured: the panel shows it
    server, view, url = start_server(rec, port=0)  # any free port: 8080 may be taken on the machine
    try:
        view.slider.value = first
        with Browser(url) as b:
            b.hide_notifications()
            page = b.page
            shot = b.wait_drawn()
            canvas = shot[:, :860]  # the 3D view (the panel floats at the right)
            assert np.mean(np.abs(canvas.astype(int) - 255).sum(axis=2) > 30) > 0.08, "the canvas is blank"
            text0 = page.inner_text("body")
            assert f"step {first + 1} of {len(rec.steps)}" in text0 and "belief:" in text0

            def toggled(index):
                box = page.get_by_role("checkbox").nth(index)
                box.click()
                off = b.wait_drawn()
                box.click()
                on = b.wait_drawn()
                return _changed(on[:, :860], off[:, :860])

            arm0 = toggled(0)
            cloud0 = toggled(1)
            assert arm0.mean() > 0.03, f"the arm covers {arm0.mean():.3f} of the view"
            assert cloud0.mean() > 0.002, f"the cloud covers {cloud0.mean():.4f} of the view"
            # where they must be: the cloud's pixels where its points project, the arm at the
            # wrist camera's projected position
            project = _projector(server)
            uv = project(rec.clouds[rec.step_capture[first]])
            lo, hi = uv.min(axis=0) - 10, uv.max(axis=0) + 10
            ys, xs = np.nonzero(cloud0)
            inside = (xs >= lo[0]) & (xs <= hi[0]) & (ys >= lo[1]) & (ys <= hi[1])
            # Toggling the cloud also changes some pixels away from it (0.80 inside its box on one
            # recorded run, more on others: the episode depends on the quick policy's timed solve),
            # so most changes must lie in its box and nearly every point must be drawn where it projects.
            assert inside.mean() > 0.6, f"{inside.mean():.2f} of the cloud's pixels where its points project"
            px = np.round(uv).astype(int)
            seen = (px[:, 0] >= 0) & (px[:, 0] < 860) & (px[:, 1] >= 0) & (px[:, 1] < cloud0.shape[0])
            near = binary_dilation(cloud0, iterations=3)
            drawn = near[px[seen, 1], px[seen, 0]].mean()
            assert drawn > 0.8, f"only {drawn:.2f} of the cloud's points have a changed pixel within 3 px"
            assert _near(arm0, project(rec.step_camera[first][:3, 3])[0]), "no arm at the wrist camera"

            n = len(rec.steps)
            slider = page.get_by_role("slider").first
            slider.focus()
            page.keyboard.press("End")
            page.get_by_text(f"step {n} of {n}").wait_for(timeout=10_000)
            assert int(view.slider.value) == n - 1
            arm1 = toggled(0)
            assert _near(arm1, project(rec.step_camera[n - 1][:3, 3])[0]), "no arm at the wrist camera"
            overlap = (arm0 & arm1).sum() / max(1, (arm0 | arm1).sum())
            assert overlap < 0.9, f"the arm did not move between the steps (overlap {overlap:.2f})"
            # back to the last measurement: another belief in the panel
            last = max(k for k, s in enumerate(rec.steps) if s["kind"] == "measure")
            slider.focus()
            for _ in range(n - 1 - last):
                page.keyboard.press("ArrowLeft")
            page.get_by_text(f"step {last + 1} of {n}").wait_for(timeout=10_000)
            text1 = page.inner_text("body")
            assert _belief_lines(text0) and _belief_lines(text1) != _belief_lines(text0)
            assert _belief_lines(text1) == [f"{p:.3f}" for p in rec.steps[last]["belief"]]
            page.screenshot(path=str(tmp_path / "viewer.png"))
    finally:
        stop_server(server, view)


@pytest.mark.slow
def test_nvp_view_screenshot_writes_a_png(run_dir, tmp_path, capsys):
    _browser_or_fail()
    from PIL import Image

    from launch_scripts.cli import main

    out = tmp_path / "view.png"
    assert main(["view", str(run_dir), "--port", "0", "--step", "-1", "--screenshot", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "http://127.0.0.1:" in printed and str(out) in printed
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] > 400 and np.mean(np.abs(img.astype(int) - 255).sum(axis=2) > 30) > 0.08


def test_live_page_follows_the_episode_as_it_runs(run_dir):
    """``nvp episode --view``'s page, fed a recorded run's steps one by one as the episode would."""
    from planning.episode.recording import CaptureRecorder, load_view
    from planning.episode.viewer import LiveEpisode, database_of

    rec = load_view(run_dir)
    ep = rec.episode
    recorder = CaptureRecorder()
    live = LiveEpisode(
        rec.scene,
        database_of(rec),
        ep["hypotheses"],
        np.array(ep["viewpoints"]),
        ep["robot"],
        {"free_camera": False, "rho": 0.5},
        recorder,
        rec.fov_deg,
        rec.g0,
        port=0,
    )
    try:
        view = live.view
        assert view.panel.content == "this run has no steps"
        n = len(rec.steps)
        for k, step in enumerate(rec.steps[: n // 2]):
            while len(recorder.clouds) <= rec.step_capture[k]:  # the captures made before this step
                recorder.clouds.append(rec.clouds[len(recorder.clouds)].astype(np.float16))
                recorder.capture_poses.append(rec.capture_pose[len(recorder.capture_poses)])
            recorder.step_capture.append(int(rec.step_capture[k]))
            live.step(step)
            assert len(view.timeline) == k + 1 and int(view.slider.value) == k  # it follows the last step
            assert view.panel.content.startswith(f"**step {k + 1} of {k + 1}**")
        # the objects seen so far are matched to the truth from their estimated centroids, as at the end
        final = _truth_of(rec)
        assert view.timeline.truth_of and all(final[oid] == j for oid, j in view.timeline.truth_of.items())
        view.slider.value = 0  # looking back: new steps do not move the slider
        recorder.step_capture.append(int(rec.step_capture[n // 2]))
        live.step(rec.steps[n // 2])
        assert int(view.slider.value) == 0 and f"of {n // 2 + 1}**" in view.panel.content
        recorder.clouds = [c.astype(np.float16) for c in rec.clouds]
        recorder.capture_poses = list(rec.capture_pose)
        recorder.step_capture = [int(c) for c in rec.step_capture]
        live.finish(ep)  # the whole episode: every step, decisions matched to the truth
        assert len(view.timeline) == n and view.timeline.truth_of == final
        view.slider.value = n - 1
        assert view.panel.content.startswith(f"**step {n} of {n}**")
    finally:
        live.stop()


def _truth_of(rec):
    from planning.episode.timeline import Timeline

    return Timeline(rec).truth_of


@pytest.mark.slow
def test_a_benchmark_episode_is_replayed_for_the_viewer(small_objects, tmp_path, capsys):
    """``nvp view BENCH --episode KEY``: the episode run again from the study's configuration and
    seed is the one the benchmark recorded (its costs object by object), kept for a second look."""
    from launch_scripts.cli import main
    from nvp.io import read_jsonl
    from planning.episode.recording import load_view
    from planning.studies.replay import replay_episode

    bench = tmp_path / "benchmark-tabletop"
    objects = small_objects(*MODELS)
    args = ["benchmark", "tabletop", "--quick", "--setups", "1", "--reps", "1", "--workers", "1"]
    assert main([*args, "--objects", str(objects), "--interest", "handlebottle", "--out", str(bench)]) == 0
    capsys.readouterr()
    replay = replay_episode(bench, "00-00")
    assert not replay.reused and replay.matches, replay.describe()
    rec = load_view(replay.run_dir)
    assert rec.steps and rec.episode["meta"]["episode"] == "00-00"
    recorded = read_jsonl(bench / "results.jsonl")[0]
    assert [o["total_cost"] for o in rec.episode["objects"]] == pytest.approx(
        [o["total_cost"] for o in recorded["objects"]]
    )
    assert replay_episode(bench, "00-00").reused
    assert main(["view", str(bench), "--episode", "03-01"]) == 2
    line = _one_line_error(capsys)
    assert "no such episode" in line and "00-00" in line


@pytest.mark.slow
def test_a_single_object_study_episode_is_replayed_without_an_arm(small_objects, tmp_path, capsys):
    """``nvp view BENCH --episode KEY`` for Table I's study (``nvp benchmark simulation``, a free
    camera): the replay measures, moves and decides as the benchmark recorded, and its page draws
    the camera, the viewsphere and the path with no arm."""
    from launch_scripts.cli import main
    from nvp.io import read_jsonl
    from planning.episode.recording import load_view
    from planning.episode.timeline import INTEREST, NOT_INTEREST, Timeline
    from planning.episode.viewer import start_server, stop_server
    from planning.studies.replay import replay_episode

    bench = tmp_path / "benchmark-simulation"
    objects = small_objects(*MODELS)
    args = ["benchmark", "simulation", "--quick", "--scenes", "1", "--reps", "1", "--methods", "nvp", "--workers", "1"]
    args += ["--planner", "both"]  # the occlusion planner's lines too: replayed with their planner
    assert main([*args, "--objects", str(objects), "--interest", "handlebottle", "--out", str(bench)]) == 0
    capsys.readouterr()
    lines = read_jsonl(bench / "results.jsonl")
    occluded = [r for r in lines if r.get("planner") == "occlusion"]
    assert occluded and all(r["key"].startswith("occlusion-") for r in occluded)
    other = max(occluded, key=lambda r: (r["measurements"], r["key"]))
    again = replay_episode(bench, other["key"])
    assert again.matches and again.recorded["measurements"] == other["measurements"], again.describe()
    lines = [r for r in lines if r.get("planner", "sequential") == "sequential"]
    line = max(lines, key=lambda r: (r["measurements"], r["key"]))  # the longest episode: the most to compare
    replay = replay_episode(bench, line["key"])
    assert not replay.reused and replay.matches, replay.describe()
    rec = load_view(replay.run_dir)
    steps = rec.steps
    measures = [s for s in steps if s["kind"] == "measure"]
    assert len(measures) == line["measurements"] >= 2
    assert [s["kind"] for s in steps].count("decide") == 1 and steps[-1]["kind"] == "decide"
    assert rec.episode["meta"]["free_camera"] and not np.isfinite(rec.step_q).any()  # no arm
    centre = rec.scene.objects[0].position
    for s in measures:  # the camera at ρ from the object's known centre, its optical axis on it
        cam = np.asarray(s["camera_pose"])
        np.testing.assert_allclose(cam[:3, 3] + s["rho"] * cam[:3, 2], centre, atol=0.02)
    tl = Timeline(rec)
    last = tl[len(tl) - 1]
    assert last.total_cost == pytest.approx(line["total_cost"]) and last.measurements == line["measurements"]
    assert last.states[0] == (NOT_INTEREST if rec.episode["objects"][0]["decision"] == "null" else INTEREST)
    assert list(last.visited) == [s["viewpoint"] for s in measures] and tl.truth_of == {0: 0}
    server, view, _ = start_server(rec, port=0)
    try:
        assert view.arm is None and not view.show_arm.visible
        view.slider.value = len(tl) - 2  # the last measurement: the object under evaluation, its path
        assert "being evaluated" in view.panel.content and "belief:" in view.panel.content
    finally:
        stop_server(server, view)
    assert replay_episode(bench, line["key"]).reused
    assert main(["view", str(bench), "--episode", "00-00"]) == 2
    err = _one_line_error(capsys)
    assert "no such episode" in err and line["key"] in err

"""The episode viewer: a recorded run (``episode.json`` + ``view.npz``) as a 3D web page (viser).

The page shows, at the step the timeline slider selects: the table and the objects (their true
pose faint; decided of interest also solid at the estimated pose; colours as the paper's Fig. 7:
yellow under evaluation, green of interest, red not, grey undecided or unseen), the arm at the
step's configuration (the visual meshes of the run's profile), the camera frustum and the step's
latest cloud, the viewsphere of the object under evaluation with its viewpoints coloured visited
(blue) / unreachable (red) / untried (grey) and the path so far, and a panel with the belief over
the hypotheses as bars, the observation (z, ψ) and the costs so far. Play / pause steps through.
An object no true object explains (every object of a real arm's episode, which has no truth) is
drawn as the planner perceives it: its accumulated points (a live page) or a marker at its
centroid, in its state's colour.

:func:`screenshot` renders the page in a headless chromium (Playwright, the system browser).
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import socket
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from nvp.errors import InputError, MissingDependencyError
from nvp.geometry import matrix_to_quaternion
from nvp.scene import Scene
from perception.objects import ObjectDatabase
from planning.episode.detection_stack import open_database
from planning.episode.recording import CaptureRecorder, ViewRecord, live_record
from planning.episode.report import robot_from_record
from planning.episode.timeline import EVALUATING, INTEREST, NOT_INTEREST, UNDECIDED, UNSEEN, StepState, Timeline
from planning.episode.view_robot import RobotMeshes

DEFAULT_PORT = 8080
HOST = "127.0.0.1"
STATE_COLORS = {
    EVALUATING: (235, 200, 20),
    INTEREST: (40, 170, 40),
    NOT_INTEREST: (210, 40, 40),
    UNDECIDED: (150, 150, 150),
    UNSEEN: (150, 150, 150),
}
VISITED, UNREACHABLE, UNTRIED = (30, 90, 230), (220, 30, 30), (185, 185, 185)
TABLE_COLOR = (160, 115, 75)
CLOUD_COLOR = (0, 150, 200)
FAINT = 0.35
TRACK_MARKER_RADIUS = 0.03  # m: an object without truth and without points drawn is a sphere this size
BAR_WIDTH = 20
PLAY_PERIOD_S = 0.6
SCREENSHOT_TIMEOUT_S = 120.0
CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser")


def _viser() -> Any:
    try:
        import viser  # optional: the viewer extra
    except ImportError:
        raise MissingDependencyError("the viewer needs viser: pip install 'nvp[viewer]'") from None
    return viser


def _wxyz(R: np.ndarray) -> np.ndarray:
    """(4,) the quaternion (w, x, y, z) of a rotation matrix (3, 3) (viser's order)."""
    x, y, z, w = matrix_to_quaternion(np.asarray(R, dtype=float))
    return np.array([w, x, y, z])


def check_port(port: int, host: str = HOST) -> int:
    """``port`` if it is free on ``host`` (0: a free one, chosen now); InputError when in use."""
    if not 0 <= port <= 65535:
        raise InputError(f"--port must be in [0, 65535], got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            raise InputError(
                f"port {port} on {host} is in use: choose another with --port (0: any free port)"
            ) from None
        return int(s.getsockname()[1])


def database_of(record: ViewRecord) -> ObjectDatabase:
    """The object database the run used (its meshes are drawn by name)."""
    meta = record.episode.get("meta", {})
    source = meta.get("database", "default")
    interest = tuple(meta.get("interest", ())) or None
    if source in (None, "default"):
        return open_database(None, interest)
    if not Path(source).is_dir():
        raise InputError(f"{record.run_dir}: the run's object database {source} is gone: its meshes are needed")
    return open_database(source, interest, str(meta.get("units", "m")))


class EpisodeView:
    """The page of one recorded run on a viser server.

    Args:
        server: the viser server.
        record: the run.
        db: its object database.

    Attributes:
        timeline: the state after every step.
        slider: the timeline slider (its value is the step shown).
        panel: the markdown panel (belief bars, z, ψ, costs).
    """

    def __init__(self, server: Any, record: ViewRecord, db: ObjectDatabase) -> None:
        self.server, self.record, self.db = server, record, db
        self.timeline = Timeline(record)
        self.labels = self.timeline.labels
        n = max(1, len(self.timeline))
        self.playing = False
        self._lock = threading.Lock()
        self._closed = threading.Event()
        free_camera = bool(record.episode.get("meta", {}).get("free_camera")) or (
            len(record.step_q) > 0 and not np.isfinite(record.step_q).any()
        )
        self.arm = None if free_camera or record.step_q.shape[1] == 0 else RobotMeshes(robot_from_record(record.robot))
        scene = server.scene
        scene.set_up_direction("+z")
        self._static_scene()
        gui = server.gui
        gui.configure_theme(control_width="large")
        self.slider = gui.add_slider("step", min=0, max=max(n - 1, 1), step=1, initial_value=0)
        self.play = gui.add_button("play / pause")
        self.show_arm = gui.add_checkbox("arm", initial_value=True, visible=self.arm is not None)
        self.show_cloud = gui.add_checkbox("cloud", initial_value=True)
        self.show_sphere = gui.add_checkbox("viewsphere", initial_value=True)
        self.panel = gui.add_markdown("")
        self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        self.play.on_click(lambda _: self.toggle_play())
        self.show_arm.on_update(lambda _: self._visibility())
        self.show_cloud.on_update(lambda _: self._visibility())
        self.show_sphere.on_update(lambda _: self._visibility())
        self._arm_handles: list[Any] = []
        self._track_nodes: dict[str, Any] = {}
        if self.arm is not None:
            for m in self.arm.meshes:
                self._arm_handles.append(
                    scene.add_mesh_simple(f"/arm/{m.name}", m.vertices, m.faces, color=m.color, cast_shadow=False)
                )
        self._frame_camera()
        self.show(0)
        threading.Thread(target=self._play_loop, daemon=True).start()

    # -- the scene --------------------------------------------------------------------------
    def _static_scene(self) -> None:
        t = self.record.scene.table
        self.server.scene.add_box(
            "/table",
            color=TABLE_COLOR,
            dimensions=(t.size_xy[0], t.size_xy[1], t.thickness),
            position=(t.center_xy[0], t.center_xy[1], t.height - t.thickness / 2),
        )

    def _frame_camera(self) -> None:
        """The page's initial view: from the far side of the table (facing the arm), looking at its centre."""
        t = self.record.scene.table
        c = np.array([t.center_xy[0], t.center_xy[1], t.height])
        cam = self.server.initial_camera
        cam.look_at = tuple(c)
        cam.position = tuple(c + np.array([0.85, -1.15, 0.8]))
        cam.up = (0.0, 0.0, 1.0)

    def _visibility(self) -> None:
        for h in self._arm_handles:
            h.visible = bool(self.show_arm.value)
        self.show(int(self.slider.value))

    def _objects(self, st: StepState) -> None:
        scene = self.server.scene
        for j, obj in enumerate(self.record.scene.objects):
            state = self.timeline.object_state(st, j)
            v, f = self.db.mesh(obj.name)
            pose = np.asarray(obj.pose, dtype=float)
            solid = state in (NOT_INTEREST, EVALUATING)
            scene.add_mesh_simple(
                f"/objects/truth_{j}",
                np.asarray(v, dtype=np.float32),
                np.asarray(f, dtype=np.int32),
                color=STATE_COLORS[state],
                opacity=None if solid else FAINT,
                wxyz=_wxyz(pose[:3, :3]),
                position=pose[:3, 3],
            )
        for oid, pose in st.decided_pose.items():
            cls = st.decisions.get(oid, "").split("@")[0]
            if cls not in self.db.names:
                continue
            v, f = self.db.mesh(cls)
            scene.add_mesh_simple(
                f"/objects/estimate_{oid}",
                np.asarray(v, dtype=np.float32),
                np.asarray(f, dtype=np.int32),
                color=STATE_COLORS[INTEREST],
                wxyz=_wxyz(pose[:3, :3]),
                position=pose[:3, 3],
            )

    def _tracks(self, st: StepState, k: int) -> None:
        """The objects no true object explains, as the planner perceives them at step ``k``: the
        points accumulated by the latest capture (a live page), else a sphere at the centroid."""
        scene, rec, tl = self.server.scene, self.record, self.timeline
        c = int(rec.step_capture[k]) if len(rec.step_capture) > k else -1
        clouds = rec.tracks[c] if 0 <= c < len(rec.tracks) else {}
        drawn: set[str] = set()
        for oid, state in st.states.items():
            if oid in tl.truth_of:
                continue
            color = STATE_COLORS[state]
            pts = clouds.get(oid)
            if pts is not None and len(pts):
                name = f"/tracks/points_{oid}"
                self._track_nodes[name] = scene.add_point_cloud(
                    name, np.asarray(pts, dtype=np.float32), color, point_size=0.008, point_shape="circle"
                )
            elif oid in tl.centroid:
                name = f"/tracks/marker_{oid}"
                self._track_nodes[name] = scene.add_icosphere(
                    name, radius=TRACK_MARKER_RADIUS, color=color, subdivisions=2, position=tl.centroid[oid]
                )
            else:
                continue
            drawn.add(name)
        for name, handle in list(self._track_nodes.items()):
            if name not in drawn:
                handle.remove()
                del self._track_nodes[name]

    def _sensor(self, k: int) -> None:
        scene, rec = self.server.scene, self.record
        pose = rec.step_camera[k]
        fx, fy = rec.fov_deg
        scene.add_camera_frustum(
            "/camera",
            fov=np.radians(fy),
            aspect=float(np.tan(np.radians(fx) / 2) / np.tan(np.radians(fy) / 2)),
            scale=0.12,
            thickness=0.004,
            color=(20, 20, 20),
            wxyz=_wxyz(pose[:3, :3]),
            position=pose[:3, 3],
        )
        c = int(rec.step_capture[k])
        pts = rec.clouds[c] if c >= 0 else np.zeros((0, 3), np.float32)
        if self.show_cloud.value and len(pts):
            scene.add_point_cloud("/cloud", pts, CLOUD_COLOR, point_size=0.006, point_shape="circle")
        else:
            scene.add_point_cloud("/cloud", np.zeros((1, 3), np.float32), CLOUD_COLOR, point_size=0.0, visible=False)
        if self.arm is not None and np.isfinite(rec.step_q[k]).all():
            for h, T in zip(self._arm_handles, self.arm.poses(rec.step_q[k])):
                h.wxyz = _wxyz(T[:3, :3])
                h.position = T[:3, 3]

    def _viewsphere(self, st: StepState) -> None:
        scene, tl = self.server.scene, self.timeline
        oid = st.focus
        if oid is None or oid not in tl.centroid or not len(tl.viewpoints) or not self.show_sphere.value:
            scene.add_point_cloud("/sphere/viewpoints", np.zeros((1, 3)), UNTRIED, point_size=0.0, visible=False)
            scene.add_line_segments("/sphere/path", np.zeros((1, 2, 3)), VISITED, visible=False)
            return
        rho = st.radius or float(self.record.episode.get("meta", {}).get("rho", 0.5))
        pts = tl.centroid[oid] + rho * tl.viewpoints
        colors = np.tile(np.array(UNTRIED, dtype=np.uint8), (len(pts), 1))
        colors[list(st.unreachable)] = UNREACHABLE
        colors[list(st.visited)] = VISITED
        scene.add_point_cloud("/sphere/viewpoints", pts, colors, point_size=0.018, point_shape="circle")
        path = pts[list(st.visited)]
        if len(path) >= 2:
            segs = np.stack([path[:-1], path[1:]], axis=1)
            scene.add_line_segments("/sphere/path", segs, VISITED, thickness=0.006)
        else:
            scene.add_line_segments("/sphere/path", np.zeros((1, 2, 3)), VISITED, visible=False)

    def panel_text(self, st: StepState) -> str:
        """The panel's markdown for a step: the step, the object under evaluation, z and ψ, the
        costs so far and the belief bars."""
        n = len(self.timeline)
        head = f"**step {st.k + 1} of {n}** (t {self.record.steps[st.k].get('t', '?')}): {st.kind}"
        if st.step_object is not None:
            head += f" of object {st.step_object}"
            if st.step_z is not None and st.step_object != st.focus:
                head += f" (z {st.step_z}, ψ {st.step_psi})"
        lines = [head]
        if self.record.episode.get("meta", {}).get("truth") is False:
            lines.append("no ground truth (a real arm): objects as the planner perceives them, costs without λ·J_D")
        if st.focus is None:
            decided = sum(v in (INTEREST, NOT_INTEREST) for v in st.states.values())
            lines.append(f"no object under evaluation; {decided} of {len(st.states)} objects seen decided")
            lines.append(f"cost so far: all objects {st.total_cost:.2f}")
        else:
            state = st.decision or "being evaluated"
            lines.append(f"**object {st.focus}**: {state}, {st.measurements} measurements")
            z = "-" if st.z is None else str(st.z)
            psi = "-" if st.psi is None else str(st.psi)
            rho = "-" if st.radius is None else f"{st.radius:.2f} m"
            lines.append(f"z {z}, ψ {psi}, ρ {rho}")
            lines.append(f"cost so far: object {st.focus_cost:.2f}, all objects {st.total_cost:.2f}")
            lines.append(
                f"viewpoints: {len(set(st.visited))} visited, {len(set(st.unreachable))} unreachable, "
                f"{len(self.timeline.viewpoints) - len(set(st.visited) | set(st.unreachable))} untried"
            )
            if st.belief is None:
                lines.append("belief: the prior (not measured yet)")
            else:
                lines.append("belief:")
                for label, p in zip(self.labels, st.belief):
                    full = int(round(float(p) * BAR_WIDTH))
                    lines.append(f"`{'█' * full}{'·' * (BAR_WIDTH - full)}` {p:.3f} {label}")
        return "  \n".join(lines)

    def show(self, k: int) -> None:
        """Draws the episode after step ``k``."""
        if not len(self.timeline):
            self.panel.content = "this run has no steps"
            return
        k = int(np.clip(k, 0, len(self.timeline) - 1))
        with self._lock:
            st = self.timeline[k]
            self._objects(st)
            self._tracks(st, k)
            self._sensor(k)
            self._viewsphere(st)
            self.panel.content = self.panel_text(st)

    def update(self, record: ViewRecord) -> None:
        """Shows a newer ``record`` of the same episode (a live one): the slider grows and, when
        it was at the last step, follows the new last step."""
        with self._lock:
            follow = int(self.slider.value) >= len(self.timeline) - 1
            self.record = record
            self.timeline = Timeline(record)
            n = len(self.timeline)
            self.slider.max = max(n - 1, 1)
        if follow and int(self.slider.value) != n - 1:
            self.slider.value = n - 1  # on_update draws it
        else:
            self.show(int(self.slider.value))

    # -- play / pause -----------------------------------------------------------------------
    def toggle_play(self) -> None:
        self.playing = not self.playing
        if self.playing and int(self.slider.value) >= len(self.timeline) - 1:
            self.slider.value = 0

    def close(self) -> None:
        """Ends the play loop (the server is stopped by :func:`stop_server`)."""
        self._closed.set()

    def _play_loop(self) -> None:
        while not self._closed.wait(PLAY_PERIOD_S):
            if not self.playing:
                continue
            k = int(self.slider.value)
            if k >= len(self.timeline) - 1:
                self.playing = False
                continue
            self.slider.value = k + 1  # on_update draws it


def start_server(
    record: ViewRecord, port: int = DEFAULT_PORT, host: str = HOST, db: ObjectDatabase | None = None
) -> tuple[Any, EpisodeView, str]:
    """Serves the page of ``record`` on ``host:port`` (checked free first; 0: any free port);
    returns (the server, the page, its URL). ``db``: the run's object database (default: the
    one its meta names)."""
    viser = _viser()
    port = check_port(port, host)
    db = db or database_of(record)
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner of its own; the caller prints the URL
        server = viser.ViserServer(host=host, port=port, verbose=False)
    try:
        view = EpisodeView(server, record, db)
    except BaseException:
        stop_server(server)
        raise
    return server, view, f"http://{host}:{server.get_port()}/"


class LiveEpisode:
    """The page of an episode as it runs (``nvp episode --view``): every step record grows the
    timeline, and the page follows the last step unless the slider was moved back.

    Args:
        scene: the true scene.
        db: the object database.
        labels: the hypotheses' labels.
        viewpoints: (X, 3) the planning viewpoints.
        robot: the run's robot record (:func:`planning.episode.report.robot_record`).
        meta: the run's meta (``free_camera``, ``rho``).
        recorder: the episode's capture recorder (its clouds are shown).
        fov_deg: the camera's field of view, degrees.
        g0: the cost of one measurement.
        port: the port on localhost (0: any free one).

    Attributes:
        url: the page's address.
        view: the page.
    """

    def __init__(
        self,
        scene: Scene,
        db: ObjectDatabase,
        labels: list[str],
        viewpoints: np.ndarray,
        robot: dict[str, Any],
        meta: dict[str, Any],
        recorder: CaptureRecorder,
        fov_deg: tuple[float, float],
        g0: float,
        port: int = DEFAULT_PORT,
    ) -> None:
        self.scene, self.recorder, self.fov_deg, self.g0 = scene, recorder, fov_deg, g0
        self.doc: dict[str, Any] = {
            "meta": meta,
            "hypotheses": list(labels),
            "viewpoints": np.asarray(viewpoints, dtype=float).round(6).tolist(),
            "robot": robot,
            "steps": [],
        }
        self.server, self.view, self.url = start_server(self._record(), port, db=db)

    def _record(self) -> ViewRecord:
        return live_record(self.doc, self.recorder, self.scene, self.fov_deg, self.g0)

    def step(self, rec: dict[str, Any]) -> None:
        """A step record just made (after the recorder's :meth:`~CaptureRecorder.on_step`)."""
        self.doc["steps"].append(rec)
        self.view.update(self._record())

    def finish(self, episode: dict[str, Any]) -> None:
        """The whole episode (``episode.json``'s content: decisions and truth matched)."""
        self.doc = {**self.doc, **episode}
        self.view.update(self._record())

    def stop(self) -> None:
        stop_server(self.server, self.view)


def stop_server(server: Any, view: EpisodeView | None = None) -> None:
    """Stops a viser server (quietly) and the play loop of its page ``view``."""
    if view is not None:
        view.close()
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


# -------------------------------------------------------------------------------- a browser
def chromium_path() -> str:
    """The system chromium (``NVP_CHROMIUM`` overrides); MissingDependencyError without one."""
    env = os.environ.get("NVP_CHROMIUM")
    if env:
        if not Path(env).is_file():
            raise MissingDependencyError(f"NVP_CHROMIUM={env} is not a file: point it at a chromium binary")
        return env
    for c in CHROMIUM_CANDIDATES:
        if Path(c).is_file():
            return c
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    raise MissingDependencyError(
        "no chromium found (needed for --screenshot and the viewer's tests): sudo apt-get install -y chromium, "
        "or set NVP_CHROMIUM to a chromium binary"
    )


class Browser:
    """A headless chromium page on a URL (Playwright driving the system browser, no download).

    Use as a context manager; :attr:`page` is the Playwright page.
    """

    def __init__(self, url: str, size: tuple[int, int] = (1280, 800), timeout_s: float = 40.0) -> None:
        self.url, self.size, self.timeout_s = url, size, timeout_s

    def __enter__(self) -> Browser:
        try:
            from playwright.sync_api import sync_playwright  # optional: the viewer extra
        except ImportError:
            raise MissingDependencyError("--screenshot needs playwright: pip install 'nvp[viewer]'") from None
        exe = chromium_path()
        self._pw = sync_playwright().start()
        try:
            self.browser = self._pw.chromium.launch(
                executable_path=exe,
                headless=True,
                args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"],
            )
            self.page = self.browser.new_page(viewport={"width": self.size[0], "height": self.size[1]})
            self.page.goto(self.url, timeout=self.timeout_s * 1000)
            self.page.wait_for_selector("canvas", timeout=self.timeout_s * 1000)
            self.page.get_by_text("step", exact=False).first.wait_for(timeout=self.timeout_s * 1000)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if getattr(self, "browser", None) is not None:
            self.browser.close()
        self._pw.stop()

    def pixels(self) -> np.ndarray:
        """(H, W, 3) uint8 a screenshot of the page now."""
        from PIL import Image  # heavy: only to read a screenshot

        # a software-rendered frame can take long on a loaded machine: more than Playwright's 30 s default
        shot = self.page.screenshot(timeout=SCREENSHOT_TIMEOUT_S * 1000)
        return np.asarray(Image.open(io.BytesIO(shot)).convert("RGB"))

    def wait_drawn(self, min_fraction: float = 0.02, settle_s: float = 0.5) -> np.ndarray:
        """Waits until the canvas shows a scene (more than ``min_fraction`` of the pixels not the
        background) that stopped changing; returns that screenshot (H, W, 3)."""
        deadline = time.monotonic() + self.timeout_s
        last: np.ndarray | None = None
        while True:
            time.sleep(settle_s)
            img = self.pixels()
            drawn = float(np.mean(np.abs(img.astype(int) - 255).sum(axis=2) > 30))
            if last is not None and drawn >= min_fraction and np.mean(np.abs(img.astype(int) - last) > 8) < 0.002:
                return img
            if time.monotonic() > deadline:
                raise TimeoutError(f"the page at {self.url} drew nothing stable within {self.timeout_s:.0f} s")
            last = img

    def hide_notifications(self) -> None:
        """Hides viser's notifications (e.g. 'software WebGL rendering detected') from the page."""
        self.page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")


def screenshot(url: str, path: Path, size: tuple[int, int] = (1280, 800)) -> np.ndarray:
    """Renders the page at ``url`` in a headless chromium and writes a PNG; returns the pixels."""
    from PIL import Image  # heavy: only to write the screenshot

    with Browser(url, size) as b:
        b.hide_notifications()
        img = b.wait_drawn()
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img).save(path)
    return img

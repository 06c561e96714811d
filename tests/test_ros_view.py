"""``nvp ros2 planner --view``: the planner's own picture of an episode over ROS 2 on a live page.

The simulated-PR2 process and the planner process on loopback (a fresh ROS_DOMAIN_ID), a
one-object scene, small models (``--quick``); the page's served state is read as a browser
would receive it (viser's websocket: zstd-compressed msgpack messages)."""

import asyncio
import re
import signal
import socket
import urllib.request

import pytest

pytest.importorskip("rclpy")

from helpers_ros import fresh_domain_id, read_json, ros_env, start, wait_until  # noqa: E402

from robot.profile import load_profile  # noqa: E402

READY_Q = load_profile("pr2").ready_q
STEP = re.compile(r"\*\*step (\d+) of (\d+)\*\*")

pytestmark = pytest.mark.ros


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def served_state(port: int, quiet_s: float = 2.0) -> list[dict]:
    """Every message the page's server sends a new client (the scene and the panel as they are
    now), decoded as viser's client decodes them."""
    import msgspec
    import viser
    import websockets
    import zstandard

    async def read() -> list[dict]:
        out: list[dict] = []
        url = f"ws://127.0.0.1:{port}"
        async with websockets.connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
            while True:
                try:
                    raw = await asyncio.wait_for(ws.recv(), quiet_s)
                except TimeoutError:
                    return out
                size, packed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
                inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + packed], max_output_size=size)
                out += msgspec.msgpack.decode(inner)["messages"]

    return asyncio.run(read())


def _panel(messages: list[dict]) -> str:
    """The panel's latest markdown (the one text that holds "**step K of N**")."""
    texts = []
    for m in messages:
        props = m.get("props") or m.get("updates") or {}
        text = props.get("_markdown") if isinstance(props, dict) else None
        if isinstance(text, str) and STEP.search(text):
            texts.append(text)
    assert texts, "the page has no step panel"
    return texts[-1]


def _one_line_exit_2(capsys, code: int, prog: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"{prog}: error:"), err
    return err[0]


def test_view_bad_input_is_one_line_and_exit_2(capsys):
    from launch_scripts import ros_demo, ros_planner

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}  # the planner installs its own
    try:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            s.listen(1)
            port = s.getsockname()[1]
            for prog, module in (("ros_planner", ros_planner), ("ros_demo", ros_demo)):
                line = _one_line_exit_2(capsys, module.main(["--view", "--port", str(port)]), prog)
                assert f"port {port}" in line and "in use" in line
        code = ros_planner.main(["--runner", "probe", "--view"])
        assert "--runner probe" in _one_line_exit_2(capsys, code, "ros_planner")
        code = ros_planner.main(["--view", "--port", "70000"])
        assert "--port" in _one_line_exit_2(capsys, code, "ros_planner")
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)


@pytest.mark.slow
def test_the_planner_page_follows_its_episode_over_ros(small_objects, tmp_path, procs):
    """sim + planner --view: the page is served while the episode runs and grows with its steps;
    at the end it shows the planner's picture (the arm, the perceived object's points, its decided
    pose, no truth) and the decision the planner published; Ctrl-C closes it with status 0."""
    objects = small_objects("handlebottle", "mug", "cerealbox")
    from planning.episode.detection_stack import database_and_config, load_detection_stack

    db, cfg = database_and_config(str(objects), "handlebottle", quick=True)
    load_detection_stack(db, cfg, progress=False, workers=1).ensure_solved()  # trained before the clock starts

    env = ros_env(fresh_domain_id())
    port = _free_port()
    procs.append(
        start(["-m", "launch_scripts.ros_sim_arm", "--initial-q=" + ",".join(map(str, READY_Q))], env, tmp_path / "s")
    )
    result = tmp_path / "result.json"
    args = ["--quick", "--objects", str(objects), "--interest", "handlebottle", "--result-json", str(result)]
    planner = start(["-m", "launch_scripts.ros_planner", *args, "--view", "--port", str(port)], env, tmp_path / "p")
    procs.append(planner)
    log = tmp_path / "p"
    assert wait_until(lambda: f"at http://127.0.0.1:{port}/" in log.read_text() or planner.poll() is not None, 240)
    assert planner.poll() is None, log.read_text()[-3000:]
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:  # the page itself is served
        assert page.status == 200 and b"<html" in page.read().lower()
    # While the episode runs, the panel follows its last step (K of K); it grows.
    seen: list[int] = []
    while read_json(result) is None and planner.poll() is None:
        k, n = map(int, STEP.search(_panel(served_state(port, 1.0))).groups())
        assert k == n
        seen.append(n)
    assert planner.poll() is None, log.read_text()[-3000:]
    res = read_json(result)
    assert res["status"] == "finished" and res["executed"], res
    msgs = served_state(port)
    panel = _panel(msgs)
    k, n = map(int, STEP.search(panel).groups())
    assert k == n >= 5 and all(m <= n for m in seen), (seen, panel)
    assert "no ground truth" in panel
    names = {m.get("name") for m in msgs}
    assert sum(str(x).startswith("/arm/") for x in names) > 10, "no arm on the page"
    assert "/tracks/points_0" in names, "the perceived object's points are not drawn"
    assert res["decisions"][0]["decision"].startswith("handlebottle") and "/objects/estimate_0" in names
    assert not any(str(x).startswith("/objects/truth_") for x in names), "a real arm's page draws no truth"
    assert "the page stays" in log.read_text()
    planner.send_signal(signal.SIGINT)  # the leader only: what Ctrl-C in its terminal does
    assert planner.wait(timeout=20) == 0, log.read_text()[-2000:]

"""The web viewer (``qpik serve``, ``qpik.viewer``): the control session, the server's bad
input, its rate with slow or several browsers, and a real browser dragging the TCP.

The session tests need neither viser nor a browser. The server tests skip without viser
(``pip install 'qpik[viewer]'``); the browser test also skips without Playwright or a
system Chromium (``.ci/run`` installs Debian's ``chromium``).
"""

from __future__ import annotations

import math
import shutil
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mink
import numpy as np
import pytest

from qpik import cli
from qpik._errors import InvalidInput, SpecError
from qpik.experiment.experiment import Experiment
from qpik.experiment.specfile import load_spec
from qpik.viewer import ControlSession, ViewerServer, serve
from viewer_clients import connect_browser

SPEC = "panda_circle"
TOLERANCE = 0.002
"""The spec's acceptance bound on the TCP position error [m] (``max_error.tcp.position``)."""


def _wait(predicate: Any, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return bool(predicate())


@pytest.fixture
def session() -> Iterator[ControlSession]:
    spec = load_spec(SPEC)
    s = ControlSession(lambda: Experiment(spec), autostart=False)
    s.start_thread()
    yield s
    s.close()


def _viser() -> Any:
    return pytest.importorskip("viser", reason="the viewer needs viser: pip install 'qpik[viewer]'")


@pytest.fixture
def server() -> Iterator[ViewerServer]:
    _viser()
    v = serve(SPEC, port=0, block=False, quiet=True)
    yield v
    v.stop()


# ----------------------------------------------------------------------------------------
# The control session (no viser needed)
# ----------------------------------------------------------------------------------------


def test_pause_step_reset(session: ControlSession) -> None:
    time.sleep(0.1)
    assert session.snapshot.seq == 0  # started paused
    session.step()
    assert _wait(lambda: session.snapshot.seq == 1)
    assert session.snapshot.backend == "daqp"  # the spec's, which made the command
    session.start()
    assert _wait(lambda: session.snapshot.seq > 20)
    session.pause()
    assert _wait(lambda: not session.snapshot.running)
    seq = session.snapshot.seq
    time.sleep(0.1)
    assert session.snapshot.seq == seq
    session.reset()
    assert _wait(lambda: session.snapshot.generation == 1)
    assert session.snapshot.seq == 0
    assert session.snapshot.t == 0.0


def test_drag_holds_the_target_and_resume_puts_it_back(session: ControlSession) -> None:
    (tcp,) = session.draggables
    assert tcp.name == "tcp"
    assert tcp.kind == "pose"
    session.start()
    assert _wait(lambda: session.snapshot.seq > 10)
    p0, q0 = session.snapshot.targets[0]
    goal = p0 + np.array([0.0, 0.0, 0.05])
    assert session.drag(0, goal, q0)
    assert _wait(lambda: session.snapshot.held[0])
    task = session.exp.tasks[0]
    np.testing.assert_allclose(task.transform_target_to_world.translation(), goal, atol=1e-12)
    time.sleep(1.0)  # the circle goes on for the others; this target stays where it was put
    snap = session.snapshot
    np.testing.assert_allclose(snap.targets[0][0], goal, atol=1e-12)
    assert snap.errors[0] < TOLERANCE
    session.release(0)
    assert _wait(lambda: not session.snapshot.held[0])
    b = session.exp.bindings[0]
    assert b.trajectory is not None
    expected = b.trajectory.at(session.snapshot.t).translation()
    np.testing.assert_allclose(session.snapshot.targets[0][0], expected, atol=0.01)


@pytest.mark.parametrize(
    ("position", "wxyz"),
    [
        ([math.nan, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0]),
        ([0.3, math.inf, 0.5], [1.0, 0.0, 0.0, 0.0]),
        ([0.3, 0.0, 0.5], [math.nan, 0.0, 0.0, 0.0]),
        ([0.3, 0.0, 0.5], [0.0, 0.0, 0.0, 0.0]),
        ([0.3, 0.0], [1.0, 0.0, 0.0, 0.0]),
    ],
)
def test_a_non_finite_target_is_ignored_with_a_warning(
    session: ControlSession, position: list[float], wxyz: list[float]
) -> None:
    task = session.exp.tasks[0]
    before = task.transform_target_to_world.copy()
    assert not session.drag(0, position, wxyz)
    session.step()
    assert _wait(lambda: session.snapshot.seq == 1)
    snap = session.snapshot
    assert "tcp: ignored" in snap.warning
    assert not snap.held[0]
    np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz, before.wxyz_xyz)


def test_sliders_go_through_the_validating_setters(session: ControlSession) -> None:
    labels = [t.label for t in session.tunables]
    assert labels == [
        "tcp position_cost",
        "tcp orientation_cost",
        "tcp gain",
        "posture cost",
        "posture gain",
    ]
    task: Any = session.exp.tasks[0]
    session.set_value(0, 2.5)
    session.set_value(2, 0.5)
    session.set_value(1, -1.0)  # refused: the cost is kept
    session.step()
    assert _wait(lambda: session.snapshot.seq == 1)
    np.testing.assert_array_equal(task.cost[:3], 2.5)
    np.testing.assert_array_equal(task.cost[3:], 0.5)
    assert task.gain == 0.5
    assert "tcp orientation_cost: value refused" in session.snapshot.warning


def test_snapshots_are_published_not_queued(session: ControlSession) -> None:
    """Nobody reads: the loop ticks on, keeping only the latest snapshot (the rate it keeps
    is measured by benchmarks/bench_viewer.py, not asserted here)."""
    session.start()
    first = session.snapshot
    assert _wait(lambda: session.snapshot.seq >= 100, 30.0)
    latest = session.snapshot
    assert latest is not first
    assert latest.seq >= 100
    assert session.stats()["rate"] > 0


@pytest.mark.parametrize(
    ("spec", "mode", "polygon"),
    [("panda_circle", "physics", False), ("humanoid_squat", "kinematic", True)],
)
def test_snapshots_carry_the_scene_the_contacts_and_the_support_polygon(
    spec: str, mode: str, polygon: bool
) -> None:
    loaded = load_spec(spec)
    s = ControlSession(lambda: Experiment(loaded, mode=mode), autostart=False)
    s.start_thread()
    try:
        for _ in range(3):
            s.step()
        assert _wait(lambda: s.snapshot.seq == 3)
    finally:
        s.close()
    snap = s.snapshot
    model, _ = s.exp.plant.render_data()
    assert snap.seq == 3
    assert snap.xpos.shape == (model.nbody, 3)
    assert snap.xquat.shape == (model.nbody, 4)
    assert snap.contacts.ndim == 2
    assert snap.contacts.shape[1] == 3
    assert np.all(np.isfinite(snap.errors))
    if polygon:  # the humanoid stands on both feet: two contact frames, a 2-D hull
        assert len(snap.contacts) == 2
        assert len(snap.polygon) >= 4
        assert snap.polygon.shape[1] == 2
        kinds = {d.name: d.kind for d in s.draggables}
        assert kinds["com"] == "point"
    else:
        assert len(snap.polygon) == 0


MJCF_GEOMS = """
<mujoco>
  <asset>
    <mesh name="tetra" vertex="0 0 0  0.2 0 0  0 0.2 0  0 0 0.2"/>
  </asset>
  <worldbody>
    <geom type="plane" size="0 0 0.1"/>
    <body>
      <geom type="box" size="0.1 0.2 0.3"/>
      <geom type="sphere" size="0.1"/>
      <geom type="capsule" size="0.05 0.2"/>
      <geom type="cylinder" size="0.05 0.2"/>
      <geom type="ellipsoid" size="0.1 0.2 0.3"/>
      <geom type="mesh" mesh="tetra"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_every_geom_type_becomes_a_mesh_of_its_size() -> None:
    pytest.importorskip("trimesh", reason="the viewer's primitives need trimesh (qpik[viewer])")
    import mujoco

    from qpik.viewer._scene import geom_mesh

    model = mujoco.MjModel.from_xml_string(MJCF_GEOMS)
    assert geom_mesh(model, 0) is None  # a plane is a tile, not a mesh
    half = {
        1: (0.1, 0.2, 0.3),  # box
        2: (0.1, 0.1, 0.1),  # sphere
        3: (0.05, 0.05, 0.25),  # capsule: radius, radius, half length + radius
        4: (0.05, 0.05, 0.2),  # cylinder
        5: (0.1, 0.2, 0.3),  # ellipsoid
    }
    for g, extent in half.items():
        mesh = geom_mesh(model, g)
        assert mesh is not None
        v, f = mesh
        assert f.shape[1] == 3
        assert f.max() < len(v)
        np.testing.assert_allclose(v.max(axis=0), extent, rtol=0.05, err_msg=str(g))
        np.testing.assert_allclose(v.min(axis=0), -np.asarray(extent), rtol=0.05)
    mesh = geom_mesh(model, 6)
    assert mesh is not None
    v, f = mesh
    assert v.shape == (4, 3)  # the model's own vertices and faces, as compiled
    assert f.shape == (4, 3)


# ----------------------------------------------------------------------------------------
# The server (viser)
# ----------------------------------------------------------------------------------------


def test_a_port_in_use_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    _viser()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(InvalidInput, match=f"port {port} on 127.0.0.1 is not available"):
            serve(SPEC, port=port, block=False, quiet=True)
        assert cli.main(["serve", SPEC, "--port", str(port)]) == 2
    _, err = capsys.readouterr()
    assert f"qpik serve: error: port {port} on 127.0.0.1 is not available" in err
    assert "--port" in err
    assert len(err.strip().splitlines()) == 1


def test_a_failing_spec_gives_the_same_error_as_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    text = (Path(__file__).parents[1] / "tasks" / f"{SPEC}.toml").read_text()
    bad.write_text(text.replace("position_cost = 1.0", "postion_cost = 1.0"))
    assert cli.main(["run", str(bad), "--out", str(tmp_path / "run")]) == 2
    _, run_err = capsys.readouterr()
    assert cli.main(["serve", str(bad), "--port", "0"]) == 2
    _, serve_err = capsys.readouterr()
    assert "did you mean 'position_cost'" in run_err
    assert serve_err.replace("qpik serve:", "qpik run:") == run_err
    assert len(serve_err.strip().splitlines()) == 1
    kinematic_only = tmp_path / "kinematic_only.toml"
    kinematic_only.write_text(
        text.replace('modes = ["kinematic", "physics"]', 'modes = ["kinematic"]')
    )
    with pytest.raises(SpecError, match=r"run\.modes"):  # a mode the spec does not allow
        serve(kinematic_only, mode="physics", port=0, block=False, quiet=True)


def test_the_server_binds_to_loopback_unless_asked(capsys: pytest.CaptureFixture[str]) -> None:
    _viser()
    v = serve(SPEC, port=0, block=False)
    try:
        out, _ = capsys.readouterr()
        assert v.url.startswith("http://127.0.0.1:")
        assert "not only on loopback" not in out
    finally:
        v.stop()
    v = serve(SPEC, port=0, host="0.0.0.0", block=False)
    try:
        out, _ = capsys.readouterr()
        assert "qpik serve: listening on 0.0.0.0, not only on loopback" in out
    finally:
        v.stop()


def test_a_browser_input_that_is_not_finite_warns_in_the_panel(server: ViewerServer) -> None:
    task = server.session.exp.tasks[0]
    server.session.pause()
    assert _wait(lambda: not server.session.snapshot.running)
    before = task.transform_target_to_world.copy()
    server.on_drag(0, np.array([np.nan, 0.0, 0.4]), np.array([1.0, 0.0, 0.0, 0.0]))
    assert _wait(lambda: "non-finite" in server.panels.warning.content)
    time.sleep(0.1)  # the control thread has had time to apply a (wrongly) queued target
    np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz, before.wxyz_xyz)
    assert not server.session.snapshot.held[0]


def test_the_control_rate_is_kept_when_the_viewer_is_slow() -> None:
    """A viewer frame that takes 0.2 s drops the snapshots in between; ticks stay on time."""
    _viser()
    v = ViewerServer(
        Experiment(load_spec(SPEC)),
        host="127.0.0.1",
        port=0,
        fps=30.0,
        autostart=True,
        frame_delay=0.2,
    )
    try:
        time.sleep(2.0)
        state = v.state()
    finally:
        v.stop()
    ticks = state["snapshot"].seq
    # The slow viewer does not throttle the control loop to its frames (the rate itself:
    # benchmarks/bench_viewer.py).
    assert ticks >= 10 * max(state["frames"], 1)
    assert state["frames"] <= 12  # about 2 s / 0.2 s
    # Every tick up to the last frame's was drawn or dropped (but the few before the first).
    assert state["dropped"] >= state["drawn_seq"] - state["frames"] - 5
    assert state["drawn_seq"] <= ticks
    assert state["viewer_time_mean"] >= 0.2


def test_two_clients_see_the_same_state_and_one_leaving_changes_nothing(
    server: ViewerServer,
) -> None:
    _viser()
    a, b = connect_browser(server.port), connect_browser(server.port)
    try:
        assert _wait(lambda: server.state()["clients"] == 2)

        def received(ws: Any, seconds: float) -> int:
            n = 0
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                try:
                    ws.recv(timeout=0.1)
                    n += 1
                except TimeoutError:
                    pass
            return n

        def rates(ws: Any) -> tuple[float, float, int]:
            """Ticks and frames per second over 1 s while ``ws`` reads, and its messages."""
            seq, frames, start = server.session.snapshot.seq, server.frames, time.monotonic()
            n = received(ws, 1.0)
            dt = time.monotonic() - start
            return (server.session.snapshot.seq - seq) / dt, (server.frames - frames) / dt, n

        assert received(a, 0.5) > 0
        # Both browsers are sent the one shared scene and panel.
        ticks, frames, n = rates(b)
        assert n > 0
        assert server.state()["clients"] == 2
        a.close()
        assert _wait(lambda: server.state()["clients"] == 1)
        ticks_after, frames_after, n_after = rates(b)
        assert n_after > 10  # the other browser is still sent every frame
        # Nothing slowed down (bounds loose enough for a shared machine).
        assert ticks_after >= 0.7 * ticks
        assert frames_after >= 0.7 * frames
    finally:
        a.close()
        b.close()


def _browser(port: int) -> Any:
    """A stand-in browser (``viewer_clients.connect_browser``)."""
    _viser()
    return connect_browser(port)


def _send(ws: Any, message: Any) -> None:
    import msgspec

    ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))


def _drag_message(server: ViewerServer, position: np.ndarray) -> Any:
    from viser import _messages

    name = server.session.draggables[0].name
    return _messages.TransformControlsUpdateMessage(
        name=f"/targets/{name}", wxyz=(0.0, 1.0, 0.0, 0.0), position=tuple(position)
    )


def test_off_loopback_a_browser_without_the_token_can_watch_but_not_steer(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Bound beyond loopback, the server makes a control token and prints it; a browser
    that has not entered it moves no target and presses no button (the panel says why);
    after it enters the token, its drag holds the target."""
    _viser()
    from viser import _messages

    v = serve(SPEC, port=0, host="0.0.0.0", block=False)
    try:
        out, _ = capsys.readouterr()
        token = out.split("control token ")[1].split()[0]
        assert v.access.token == token
        assert len(token) >= 20
        a = _browser(v.port)
        b = _browser(v.port)
        try:
            assert _wait(lambda: v.state()["clients"] == 2)
            target = v.session.exp.tasks[0]
            before = target.transform_target_to_world.translation().copy()
            goal = before + np.array([0.0, 0.0, 0.05])
            _send(a, _drag_message(v, goal))
            assert _wait(lambda: "only watch" in v.panels.warning.content)
            time.sleep(0.3)
            assert not v.session.snapshot.held[0]
            # A wrong token grants nothing.
            _send(a, _messages.GuiUpdateMessage(v.panels.token._impl.uuid, {"value": "nope"}))
            assert _wait(lambda: "wrong control token" in v.panels.warning.content)
            _send(a, _drag_message(v, goal))
            time.sleep(0.3)
            assert not v.session.snapshot.held[0]
            # The token grants control to that browser only.
            _send(a, _messages.GuiUpdateMessage(v.panels.token._impl.uuid, {"value": token}))
            assert _wait(lambda: v.access.allows(next(iter(v.access._granted), None)))
            _send(a, _drag_message(v, goal))
            assert _wait(lambda: v.session.snapshot.held[0])
            np.testing.assert_allclose(
                target.transform_target_to_world.translation(), goal, atol=1e-9
            )
            assert len(v.access._granted) == 1  # b still watches only
        finally:
            a.close()
            b.close()
    finally:
        v.stop()


def test_a_read_only_server_refuses_every_change() -> None:
    _viser()
    v = serve(SPEC, port=0, block=False, quiet=True, read_only=True)
    try:
        a = _browser(v.port)
        try:
            assert _wait(lambda: v.state()["clients"] == 1)
            _send(a, _drag_message(v, np.array([0.4, 0.1, 0.5])))
            assert _wait(lambda: "read-only" in v.panels.warning.content)
            assert not v.session.snapshot.held[0]
        finally:
            a.close()
    finally:
        v.stop()


def test_a_loopback_server_lets_every_browser_steer(server: ViewerServer) -> None:
    assert server.access.open
    a = _browser(server.port)
    try:
        assert _wait(lambda: server.state()["clients"] == 1)
        goal = server.session.exp.tasks[0].transform_target_to_world.translation() + 0.02
        _send(a, _drag_message(server, goal))
        assert _wait(lambda: server.session.snapshot.held[0])
    finally:
        a.close()


# ----------------------------------------------------------------------------------------
# A real browser
# ----------------------------------------------------------------------------------------


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no system Chromium (apt-get install chromium)")


CHROMIUM_ARGS = [
    # WebGL on the CPU (SwiftShader), in the browser process: no GPU needed, and the
    # page's first frame comes seconds sooner than with a separate GPU process.
    "--use-gl=angle",
    "--use-angle=swiftshader-webgl",
    "--enable-unsafe-swiftshader",
    "--in-process-gpu",
    "--disable-gpu-vsync",
    "--no-sandbox",  # CI runs as root
]


def _geom_centres(model: Any, snap: Any) -> list[np.ndarray]:
    """World centres of the robot's drawn geoms (bodies other than the world's)."""
    import mujoco

    out = []
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b == 0 or int(model.geom_group[g]) >= 3:
            continue
        offset = np.zeros(3)
        mujoco.mju_rotVecQuat(offset, model.geom_pos[g], snap.xquat[b])
        out.append(snap.xpos[b] + offset)
    return out


def _project(camera: Any, point: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Pixel of a world ``point`` in a browser's camera (viser's: OpenCV axes)."""
    R = mink.SO3(np.asarray(camera.wxyz)).as_matrix()
    p = R.T @ (np.asarray(point) - np.asarray(camera.position))
    f = 0.5 * size[1] / math.tan(0.5 * camera.fov)
    return np.array([0.5 * size[0] + f * p[0] / p[2], 0.5 * size[1] + f * p[1] / p[2]])


@pytest.mark.slow
def test_a_browser_shows_the_robot_and_drags_the_tcp(tmp_path: Path) -> None:
    _viser()
    playwright = pytest.importorskip(
        "playwright.sync_api", reason="the browser test drives Chromium with Playwright"
    )
    chromium = _chromium()
    started = time.monotonic()
    v = serve(SPEC, port=0, block=False, quiet=True, fps=15.0)
    size = (900, 450)
    try:
        with playwright.sync_playwright() as pw:
            browser = pw.chromium.launch(
                executable_path=chromium,
                args=CHROMIUM_ARGS,
            )
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.goto(v.url, wait_until="commit")
            print(f"page requested at {time.monotonic() - started:.1f} s")
            assert _wait(lambda: len(v.server.get_clients()) == 1, 20.0)
            (client,) = v.server.get_clients().values()
            reported: list[np.ndarray] = []
            client.camera.on_update(lambda cam: reported.append(np.array(cam.position)))
            page.wait_for_selector("canvas", timeout=20000)
            print(f"canvas at {time.monotonic() - started:.1f} s")
            # Look at the TCP from 0.8 m, so the gizmo is large on the screen; the page
            # may still be setting up its own camera, so ask until it reports ours.
            p_tcp = v.session.snapshot.targets[0][0]
            eye = p_tcp + np.array([0.6, -0.6, 0.4])
            for _ in range(10):
                client.camera.look_at = p_tcp
                client.camera.position = eye
                if _wait(lambda: bool(reported) and np.allclose(reported[-1], eye, atol=1e-3), 2):
                    break
            assert np.allclose(reported[-1], eye, atol=1e-3), reported[-1:]
            print(f"camera at {time.monotonic() - started:.1f} s")

            # The panel's buttons drive the control loop: pause it, so the picture and
            # the state agree.
            page.get_by_role("button", name="Pause").click()
            assert _wait(lambda: not v.session.snapshot.running, 10.0)

            # The robot is drawn: where its geoms' centres project, the pixels change when
            # the robot is hidden (the Panda's links are light grey on a white background).
            import matplotlib.image

            def screenshot(name: str) -> np.ndarray:
                page.wait_for_timeout(500)  # the last change reaches the page
                page.screenshot(path=str(tmp_path / name))
                return np.asarray(matplotlib.image.imread(str(tmp_path / name)))[..., :3]

            img = screenshot("scene.png")
            for frame in v.scene.frames.values():
                frame.visible = False
            bare = screenshot("no_robot.png")
            for frame in v.scene.frames.values():
                frame.visible = True
            print(f"screenshots at {time.monotonic() - started:.1f} s")
            centres = _geom_centres(v.session.exp.plant.render_data()[0], v.session.snapshot)
            on_robot = []
            for point in centres:
                u, w = _project(client.camera, point, size).astype(int)
                if 3 <= u < size[0] - 3 and 3 <= w < size[1] - 3:
                    diff = img[w - 3 : w + 4, u - 3 : u + 4] - bare[w - 3 : w + 4, u - 3 : u + 4]
                    on_robot.append(float(np.abs(diff).max()) > 0.05)
            assert len(on_robot) >= 5, len(on_robot)
            assert np.mean(on_robot) >= 0.8, (on_robot, tmp_path)

            # Drag the gizmo's x arrow by 40 px: the target moves and is held there. (The
            # arrow is grabbed 10 cm out from the gizmo's centre, or a little nearer or
            # farther if a busy page missed the press.)
            p0, q0 = v.session.snapshot.targets[0]
            x_axis = mink.SO3(q0).as_matrix()[:, 0]
            c = _project(client.camera, p0, size)

            def moved() -> bool:
                return bool(np.linalg.norm(v.session.snapshot.targets[0][0] - p0) > 0.02)

            for reach in (0.1, 0.08, 0.12):
                grab = _project(client.camera, p0 + reach * x_axis, size)
                d = (grab - c) / np.linalg.norm(grab - c)
                page.mouse.move(*grab)
                page.mouse.down()
                for k in range(1, 6):
                    page.mouse.move(*(grab + 8 * k * d))
                    page.wait_for_timeout(50)
                page.mouse.up()
                if _wait(moved, 5.0):
                    break
            assert moved(), v.session.snapshot.targets[0][0] - p0
            assert v.session.snapshot.held[0]
            print(f"dragged at {time.monotonic() - started:.1f} s")
            moved = v.session.snapshot.targets[0][0]
            page.get_by_role("button", name="Start").click()
            assert _wait(lambda: v.session.snapshot.running, 10.0)
            # A second browser (its own context: another user) joins, sees the held
            # target, and the first one leaving changes nothing for it or for the loop.
            other = browser.new_context(viewport={"width": 640, "height": 360}).new_page()
            other.goto(v.url, wait_until="commit")
            assert _wait(lambda: len(v.server.get_clients()) == 2, 20.0)
            other.wait_for_selector("canvas", timeout=20000)
            assert v.session.snapshot.held[0]
            page.close()
            assert _wait(lambda: len(v.server.get_clients()) == 1, 10.0)
            seq = v.session.snapshot.seq
            time.sleep(0.5)
            assert v.session.snapshot.seq > seq  # still ticking
            assert v.session.snapshot.held[0]
            browser.close()
        # The end effector follows to within the spec's tolerance in the next second.
        time.sleep(1.0)
        v.session.pause()
        assert _wait(lambda: not v.session.snapshot.running)
        snap = v.session.snapshot
        np.testing.assert_allclose(snap.targets[0][0], moved, atol=1e-12)
        tcp = v.session.exp.controller.configuration.get_transform_frame_to_world("tcp", "site")
        assert np.linalg.norm(tcp.translation() - moved) < TOLERANCE
        assert snap.errors[0] < TOLERANCE
        state = v.state()
    finally:
        v.stop()
    print(
        f"browser test: {time.monotonic() - started:.1f} s; server: rate {state['rate']:.0f} / "
        f"{state['target_rate']:.0f} Hz, {int(state['late'])} late ticks, tick "
        f"{1e3 * state['tick_time_mean']:.2f} ms, viewer update "
        f"{1e3 * state['viewer_time_mean']:.2f} ms, {state['dropped']} snapshots dropped"
    )

"""``qpik serve --motion``: a retargeted motion played back in the browser. The player's
clock and frames without viser; the server with a stand-in browser (viser's protocol)
pressing Pause and scrubbing, the robot drawn checked against MuJoCo's kinematics of the
motion's frame; the command line's errors."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from walk_bvh import write_walk_bvh

import qpik
from qpik._errors import InvalidInput
from qpik.retarget import write_outputs
from qpik.viewer._playback import MotionPlayer, PlaybackServer, load_played_motion
from viewer_clients import connect_browser


class Clock:
    """A clock the test moves."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_the_player_steps_at_the_motion_rate_loops_pauses_and_seeks() -> None:
    clock = Clock()
    p = MotionPlayer(10, 5.0, clock=clock)
    assert p.frame == 0
    assert not p.playing
    p.play()
    clock.t += 0.39  # 1.95 frames at 5 Hz
    assert p.frame == 1
    clock.t += 0.01
    assert p.frame == 2
    clock.t += 2.0  # 10 frames on: wrapped round to frame 2 again
    assert p.frame == 2
    p.pause()
    clock.t += 5.0
    assert p.frame == 2
    p.step()
    assert p.frame == 3
    assert not p.playing
    p.seek(42)
    assert p.frame == 9
    p.step()
    assert p.frame == 0
    p.seek(-3)
    assert p.frame == 0
    p.play()
    clock.t += 0.2
    assert p.frame == 1
    with pytest.raises(InvalidInput):
        MotionPlayer(0, 5.0)


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("playback")
    bvh = write_walk_bvh(folder / "walk.bvh", frames=60, fps=30.0)
    result = qpik.retarget(bvh, "humanoid", "cmu_upleg")
    write_outputs(result, folder / "out")
    return folder / "out" / "motion.npz"


def _wait(predicate: Any, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return bool(predicate())


def _drawn_matches(server: PlaybackServer, frame: int) -> bool:
    """The scene's bodies sit where MuJoCo puts them at the motion's ``frame``."""
    model = qpik.load_robot("humanoid").model
    data = mujoco.MjData(model)
    data.qpos[:] = server.motion.qpos[frame]
    mujoco.mj_kinematics(model, data)
    for b in server.scene.bodies:
        name = server.model.body(b).name
        want = data.body(name).xpos
        if not np.allclose(server.scene.frames[b].position, want, atol=1e-6):
            return False
    return True


def _send(ws: Any, message: Any) -> None:
    import msgspec

    ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))


def test_the_server_plays_pauses_and_scrubs_the_motion(motion_file: Path) -> None:
    pytest.importorskip("viser", reason="the viewer needs viser: pip install 'qpik[viewer]'")
    from viser import _messages

    clock = Clock()
    motion = load_played_motion(motion_file)
    assert motion.qpos.shape[0] == 60
    assert motion.fps == pytest.approx(30.0, rel=1e-4)
    assert motion.stance.shape == (60, 2)
    assert motion.feet.shape == (60, 2, 3)
    v = PlaybackServer(motion, "humanoid", port=0, clock=clock)
    try:
        assert v.player.playing
        assert _wait(lambda: v.shown == 0)
        assert _drawn_matches(v, 0)
        clock.t += 0.5  # 15 frames at 30 Hz
        assert _wait(lambda: v.shown == 15)
        assert _drawn_matches(v, 15)
        assert v.slider.value == 15
        assert "frame 15 / 59" in v.status.content
        ws = connect_browser(v.port)
        try:
            assert _wait(lambda: len(v.server.get_clients()) == 1)
            _send(ws, _messages.GuiUpdateMessage(v.pause_button._impl.uuid, {"value": True}))
            assert _wait(lambda: not v.player.playing)
            clock.t += 1.0
            time.sleep(0.1)
            assert v.player.frame == 15
            assert v.shown == 15
            # scrubbing: the browser moves the slider, the robot goes to that frame
            _send(ws, _messages.GuiUpdateMessage(v.slider._impl.uuid, {"value": 42}))
            assert _wait(lambda: v.shown == 42)
            assert _drawn_matches(v, 42)
            assert not v.player.playing
            _send(ws, _messages.GuiUpdateMessage(v.step_button._impl.uuid, {"value": True}))
            assert _wait(lambda: v.shown == 43)
            _send(ws, _messages.GuiUpdateMessage(v.play_button._impl.uuid, {"value": True}))
            assert _wait(lambda: v.player.playing)
            clock.t += 1.0  # 30 frames on, wrapping past the end: (43 + 30) % 60
            assert _wait(lambda: v.shown == 13)
        finally:
            ws.close()
    finally:
        v.stop()


def test_a_read_only_playback_refuses_the_browser(motion_file: Path) -> None:
    pytest.importorskip("viser", reason="the viewer needs viser: pip install 'qpik[viewer]'")
    from viser import _messages

    clock = Clock()
    v = PlaybackServer(
        load_played_motion(motion_file),
        "humanoid",
        port=0,
        clock=clock,
        read_only=True,
        autostart=False,
    )
    try:
        ws = connect_browser(v.port)
        try:
            assert _wait(lambda: len(v.server.get_clients()) == 1)
            _send(ws, _messages.GuiUpdateMessage(v.play_button._impl.uuid, {"value": True}))
            assert _wait(lambda: "read-only" in v.warning)
            assert not v.player.playing
        finally:
            ws.close()
    finally:
        v.stop()


def test_a_motion_of_another_robot_is_a_clear_error(motion_file: Path, tmp_path: Path) -> None:
    with pytest.raises(InvalidInput, match="qpos columns but the robot"):
        PlaybackServer(load_played_motion(motion_file), "panda", port=0)
    bad = tmp_path / "bad.npz"
    np.savez(bad, qpos=np.full((3, 4), np.nan), fps=30.0)
    with pytest.raises(InvalidInput, match="frame 0 is not finite"):
        load_played_motion(bad)
    np.savez(bad, qpos=np.zeros((3, 4)), fps=-1.0)
    with pytest.raises(InvalidInput, match="fps"):
        load_played_motion(bad)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--motion", "MOTION"], "needs --robot"),
        ([], "needs a SPEC, or --motion"),
        (["--motion", "MOTION", "--robot", "panda"], "qpos columns"),
    ],
)
def test_cli_playback_errors_exit_2_with_one_line(
    motion_file: Path, args: list[str], words: str
) -> None:
    args = [str(motion_file) if a == "MOTION" else a for a in args]
    p = subprocess.run(
        [sys.executable, "-m", "qpik", "serve", *args, "--port", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, p.stderr
    assert words in lines[0], p.stderr

"""``qpik serve --motion motion.npz --robot NAME|MJCF``: a retargeted motion played back.

The robot steps through the motion's frames at its frame rate (``fps`` in the file),
looping; the page has Play / Pause / Step buttons and a frame slider that scrubs (a
browser moving it pauses the playback there). The stance feet are drawn as red points.
:class:`MotionPlayer` is the clock and frame bookkeeping (no viser, no thread: the tests
drive it with their own clock); :class:`PlaybackServer` serves it to browsers (one shared
scene, as ``qpik serve`` does for a spec, with the same control-token rules off loopback).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import mujoco
import numpy as np

from .._errors import InvalidInput, QpikError
from ._access import Access, new_token

__all__ = ["MotionPlayer", "PlaybackServer", "configure", "load_played_motion", "play", "run"]


@dataclass(frozen=True)
class PlayedMotion:
    """A ``motion.npz`` as the player reads it: ``qpos`` (T, nq), ``fps`` [Hz], the qpos
    column names (or None), ``stance`` (T, n_feet) and ``feet`` positions (T, n_feet, 3)
    [m] (empty when the file has none)."""

    qpos: np.ndarray
    fps: float
    qpos_names: list[str] | None
    stance: np.ndarray
    feet: np.ndarray
    source: str


def load_played_motion(path: str | Path) -> PlayedMotion:
    """Read a ``motion.npz`` written by ``qpik retarget``.

    Raises:
        InvalidInput: Not a readable npz, no ``qpos`` (T, nq) of finite values, a bad ``fps``.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as err:
        raise InvalidInput(f"{p}: cannot read the motion: {err}") from None
    qpos = data.get("qpos")
    if qpos is None or qpos.ndim != 2 or qpos.shape[0] < 1 or qpos.dtype.kind not in "fi":
        raise InvalidInput(f"{p}: 'qpos' must be a (T, nq) array of numbers (a qpik retarget file)")
    qpos = qpos.astype(float)
    if not np.isfinite(qpos).all():
        t = int(np.argwhere(~np.isfinite(qpos))[0, 0])
        raise InvalidInput(f"{p}: qpos of frame {t} is not finite")
    fps = data.get("fps")
    try:
        rate = float(np.asarray(fps).reshape(()))
    except (TypeError, ValueError):
        rate = float("nan")
    if not (np.isfinite(rate) and 0.0 < rate <= 10_000.0):
        raise InvalidInput(f"{p}: 'fps' must be a frame rate in (0, 10000] Hz, got {fps!r}")
    names = data.get("qpos_names")
    T = qpos.shape[0]
    stance = np.asarray(data.get("stance", np.zeros((T, 0), bool)), dtype=bool)
    feet = np.zeros((T, 0, 3))
    frames, achieved = data.get("frames"), data.get("achieved")
    foot_names = data.get("feet")
    if frames is not None and achieved is not None and foot_names is not None:
        idx = [list(frames).index(f) for f in foot_names if f in list(frames)]
        if len(idx) == stance.shape[1] and achieved.shape[:1] == (T,):
            feet = np.asarray(achieved[:, idx], dtype=float)
    if stance.shape != feet.shape[:2]:
        stance = np.zeros((T, 0), bool)
        feet = np.zeros((T, 0, 3))
    return PlayedMotion(
        qpos=qpos,
        fps=rate,
        qpos_names=None if names is None else [str(n) for n in names],
        stance=stance,
        feet=feet,
        source=str(p),
    )


class MotionPlayer:
    """Which frame a playback shows, from a clock.

    Args:
        frames: Number of frames T.
        fps: Frame rate [Hz].
        clock: Returns the time [s] (default ``time.monotonic``).

    While playing, the frame advances one per ``1 / fps`` seconds of the clock from where
    play started, and wraps from the last frame to the first; paused, it stays.
    """

    def __init__(
        self, frames: int, fps: float, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if frames < 1 or not fps > 0:
            raise InvalidInput(f"a playback needs frames >= 1 and fps > 0, got {frames}, {fps}")
        self.frames = int(frames)
        self.fps = float(fps)
        self._clock = clock
        self._lock = threading.Lock()
        self._origin = 0  # the frame shown when play started (or the frame held)
        self._t0 = clock()
        self.playing = False

    @property
    def frame(self) -> int:
        """The frame to show now."""
        with self._lock:
            if not self.playing:
                return self._origin
            elapsed = max(0.0, self._clock() - self._t0)
            return (self._origin + int(elapsed * self.fps + 1e-9)) % self.frames

    def play(self) -> None:
        """Start (or keep) playing from the frame shown."""
        frame = self.frame
        with self._lock:
            if not self.playing:
                self._origin, self._t0, self.playing = frame, self._clock(), True

    def pause(self) -> None:
        """Hold the frame shown."""
        frame = self.frame
        with self._lock:
            self._origin, self.playing = frame, False

    def seek(self, frame: int) -> None:
        """Show ``frame`` (clamped to the motion) and pause there."""
        with self._lock:
            self._origin = min(max(int(frame), 0), self.frames - 1)
            self.playing = False

    def step(self) -> None:
        """Pause, one frame on (wrapping)."""
        self.seek((self.frame + 1) % self.frames)


@dataclass
class _View:
    """What :class:`~._scene.Scene.update` reads of a snapshot."""

    xpos: np.ndarray
    xquat: np.ndarray
    contacts: np.ndarray
    polygon: np.ndarray
    targets: tuple[Any, ...] = ()
    held: tuple[bool, ...] = ()


class PlaybackServer:
    """A motion served to browsers: the robot, Play / Pause / Step, a frame slider.

    Args:
        motion: The motion (:func:`load_played_motion`).
        robot: A shipped robot name or an MJCF path (its scene, floor included, for a
            shipped robot).
        host, port: Where to listen (port 0: any free one).
        token, read_only: As for :func:`qpik.serve`.
        autostart: Start playing at once.
        fps: Viewer updates per second (at most; never more than the motion's).
        clock: The player's clock (tests).
    """

    def __init__(
        self,
        motion: PlayedMotion,
        robot: str | Path,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        token: str | None = None,
        read_only: bool = False,
        autostart: bool = True,
        fps: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        from ._scene import Scene
        from ._server import _frame_camera, _import_viser, check_port

        viser = _import_viser()
        self.motion = motion
        self.model, self._qmap = _render_model(robot, motion)
        self.data = mujoco.MjData(self.model)
        self.player = MotionPlayer(motion.qpos.shape[0], motion.fps, clock=clock)
        self.access = Access(token=token, read_only=read_only)
        check_port(host, port)
        self.server = viser.ViserServer(host=host, port=port, label="qpik", verbose=False)
        self.host, self.port = host, int(self.server.get_port())
        if port and self.port != port:
            self.server.stop()
            raise InvalidInput(f"port {port} on {host} is not available; choose another")
        self.server.on_client_disconnect(lambda client: self.access.forget(client.client_id))
        self.warning = ""
        try:
            _frame_camera(self.server, self.model)
            self.server.scene.configure_environment_map(hdri=None)
            self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
            self.server.scene.add_light_hemisphere("/light", intensity=1.5)
            if not any(self.model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE):
                self.server.scene.add_grid("/world/floor", width=6.0, height=6.0, cell_size=0.1)
            self.scene = Scene(self.server, self.model, (), lambda *a: None)
            self._build_gui()
        except BaseException:
            self.server.stop()
            raise
        self.shown = -1
        """The frame the scene shows."""
        self._period = 1.0 / min(fps, motion.fps)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="qpik-playback", daemon=True)
        if autostart:
            self.player.play()
        self._show(self.player.frame)
        self._thread.start()

    def _build_gui(self) -> None:
        gui = self.server.gui
        T = self.motion.qpos.shape[0]
        if not self.access.open:
            with gui.add_folder("Control"):
                self.token = gui.add_text(
                    "control token", initial_value="", disabled=self.access.read_only
                )
                self.token.on_update(self._on_token)
        with gui.add_folder("Motion"):
            self.play_button = gui.add_button("Play")
            self.pause_button = gui.add_button("Pause")
            self.step_button = gui.add_button("Step")
            self.slider = gui.add_slider(
                "frame", min=0, max=max(T - 1, 1), step=1, initial_value=0, disabled=T < 2
            )
        self.play_button.on_click(self._guarded(lambda e: self.player.play()))
        self.pause_button.on_click(self._guarded(lambda e: self.player.pause()))
        self.step_button.on_click(self._guarded(lambda e: self.player.step()))
        self.slider.on_update(self._on_slider)
        name = Path(self.motion.source).name
        self.status = gui.add_markdown(f"{name}: {T} frames at {self.motion.fps:g} Hz")
        self.warning_md = gui.add_markdown("")

    def _report(self, message: str) -> None:
        self.warning = message
        self.warning_md.content = f"⚠ {message}" if message else ""

    def _guarded(self, action: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(event: Any) -> None:
            if self.access.allows(getattr(event, "client_id", None)):
                action(event)
            else:
                self._report(self.access.refusal())

        return callback

    def _on_slider(self, event: Any) -> None:
        client = getattr(event, "client_id", None)
        if client is None:  # the server's own update (the playback moving it)
            return
        if not self.access.allows(client):
            self._report(self.access.refusal())
            self.slider.value = max(self.shown, 0)
            return
        self.player.seek(round(float(self.slider.value)))

    def _on_token(self, event: Any) -> None:
        text = str(self.token.value)
        if not text:
            return
        self._report("" if self.access.submit(event.client_id, text) else "wrong control token")
        self.token.value = ""

    def _show(self, frame: int) -> None:
        m = self.motion
        self.data.qpos[self._qmap] = m.qpos[frame]
        mujoco.mj_kinematics(self.model, self.data)
        contacts = m.feet[frame][m.stance[frame]] if m.feet.shape[1] else np.zeros((0, 3))
        view = _View(
            xpos=self.data.xpos,
            xquat=self.data.xquat,
            contacts=contacts,
            polygon=np.zeros((0, 2)),
        )
        with self.server.atomic():
            self.scene.update(cast(Any, view))  # what Scene.update reads of a Snapshot
            self.slider.value = frame
            self.status.content = (
                f"{Path(m.source).name}: frame {frame} / {m.qpos.shape[0] - 1}, "
                f"t = {frame / m.fps:.3f} s ({m.fps:g} Hz, "
                f"{'playing' if self.player.playing else 'paused'})"
            )
        self.shown = frame

    def _loop(self) -> None:
        while not self._stop.is_set():
            frame = self.player.frame
            if frame != self.shown:
                try:
                    self._show(frame)
                except Exception as err:  # a browser-side hiccup must not end the server
                    self._report(f"viewer update failed ({type(err).__name__}: {err})")
            self._stop.wait(self._period)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def stop(self) -> None:
        """Stop the playback thread and the server."""
        self._stop.set()
        self._thread.join(5.0)
        self.server.stop()

    def wait(self) -> None:
        """Block until interrupted (Ctrl-C), then stop."""
        try:
            while self._thread.is_alive():
                self._thread.join(0.5)
        finally:
            self.stop()


def _render_model(robot: str | Path, motion: PlayedMotion) -> tuple[mujoco.MjModel, np.ndarray]:
    """The model to draw (a shipped robot's scene, else the MJCF) and, for each qpos column
    of the motion, its index in that model's qpos."""
    from ..experiment.sim.plant import _qpos_map
    from ..model.robot import load_model
    from ..retarget._solve import qpos_names

    own = load_model(robot)
    if motion.qpos.shape[1] != own.nq:
        raise InvalidInput(
            f"{motion.source} has {motion.qpos.shape[1]} qpos columns but the robot "
            f"{str(robot)!r} has nq = {own.nq}: was it retargeted onto another robot?"
        )
    if motion.qpos_names is not None and motion.qpos_names != qpos_names(own):
        wrong = next(a for a, b in zip(motion.qpos_names, qpos_names(own), strict=True) if a != b)
        raise InvalidInput(
            f"{motion.source}: qpos column {wrong!r} is not the robot's "
            f"({str(robot)!r}): was it retargeted onto another robot?"
        )
    try:
        scene = load_model(robot, scene=True) if Path(str(robot)).suffix == "" else own
    except QpikError:  # a shipped robot without a scene: the robot alone
        scene = own
    return scene, _qpos_map(own, scene)


def play(
    motion: str | Path,
    robot: str | Path,
    *,
    port: int = 8080,
    host: str = "127.0.0.1",
    token: str | None = None,
    read_only: bool = False,
    autostart: bool = True,
    block: bool = True,
    quiet: bool = False,
) -> PlaybackServer:
    """Serve a retargeted motion (``motion.npz``) on ``robot`` to the browser.

    Args:
        motion: The ``motion.npz`` of ``qpik retarget``.
        robot: The robot it was retargeted onto (shipped name or MJCF).
        port, host, token, read_only: As for :func:`qpik.serve` (off loopback a random
            control token is made and printed unless one is given).
        autostart: Start playing (else paused at frame 0).
        block: Serve until Ctrl-C (else return the running server).
        quiet: Print nothing.

    Raises:
        InvalidInput: A bad motion file, a robot that does not match it, a busy port.
        ViewerUnavailable: viser is not installed.
    """
    from ._server import is_loopback

    played = load_played_motion(motion)
    if token is None and not read_only and not is_loopback(host):
        token = new_token()
    viewer = PlaybackServer(
        played, robot, host=host, port=port, token=token, read_only=read_only, autostart=autostart
    )
    if not quiet:
        T = played.qpos.shape[0]
        print(f"qpik serve: {played.source} ({T} frames at {played.fps:g} Hz) at {viewer.url}")
        if token is not None and not read_only:
            print(f"qpik serve: control token {token} (enter it in the page's Control panel)")
    if block:
        viewer.wait()
    return viewer


def configure(p: argparse.ArgumentParser) -> None:
    """``qpik serve``'s playback arguments."""
    p.add_argument(
        "--motion",
        metavar="NPZ",
        default=None,
        help="play a retargeted motion (qpik retarget's motion.npz) back instead of a spec",
    )
    p.add_argument(
        "--robot", metavar="NAME|MJCF", default=None, help="with --motion: the robot it moves"
    )


def run(args: argparse.Namespace) -> int:
    """``qpik serve --motion NPZ --robot NAME|MJCF``."""
    if args.motion is None:
        raise InvalidInput("qpik serve needs a SPEC, or --motion NPZ with --robot NAME|MJCF")
    if args.robot is None:
        raise InvalidInput("qpik serve --motion needs --robot NAME|MJCF (the robot it moves)")
    if args.spec is not None:
        raise InvalidInput("qpik serve: give a SPEC or --motion, not both")
    try:
        play(
            args.motion,
            args.robot,
            port=args.port,
            host=args.host,
            token=args.token,
            read_only=args.read_only,
            autostart=not args.paused,
        )
    except KeyboardInterrupt:
        print("qpik serve: stopped", file=sys.stderr)
    return 0

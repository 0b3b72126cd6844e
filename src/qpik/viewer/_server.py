"""``qpik serve``: a spec in the browser (viser), with targets to drag and live panels.

Three threads: the control thread (:class:`~._session.ControlSession`, the spec's rate),
the viewer thread here (``fps`` frames per second, reading only the latest snapshot:
snapshots in between are dropped, never queued), and viser's own server thread, whose
per-browser message buffers also keep only the newest value of each property, so a slow
browser gets fewer frames and never slows a tick.
"""

from __future__ import annotations

import ipaddress
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InvalidInput, QpikError
from ..experiment.experiment import Experiment
from ..experiment.specfile import Mode, Spec, load_spec, spec_error
from ._access import Access, new_token
from ._panels import Panels
from ._scene import Scene
from ._session import ControlSession

_SWITCH_INTERVAL = 1e-3
"""GIL switch interval [s] while a viewer runs (see ``ViewerServer.__init__``)."""


_DUTY_WAIT = 3.0
"""The viewer waits at least this many times its last frame's time before the next (so it
draws at most a quarter of the time)."""


def _shown_warning(warning: str) -> str:
    return f"⚠ {warning}" if warning else ""


def _frame_camera(server: Any, model: Any) -> None:
    """Point the browsers' first camera at the model (from its bounding statistics)."""
    center = np.asarray(model.stat.center, dtype=float)
    extent = float(model.stat.extent) or 1.0
    server.initial_camera.look_at = tuple(center)
    server.initial_camera.position = tuple(center + extent * np.array([1.1, -1.1, 0.7]))
    server.initial_camera.up = (0.0, 0.0, 1.0)


class ViewerUnavailable(QpikError, ImportError):
    """viser is not installed (``pip install 'qpik[viewer]'``)."""


def _import_viser() -> Any:
    try:
        import viser
    except ImportError as err:
        raise ViewerUnavailable(
            f"the viewer needs viser ({err}); install it with pip install 'qpik[viewer]'"
        ) from None
    return viser


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (or ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_port(host: str, port: int) -> None:
    """Raise :class:`InvalidInput` naming ``port`` when it cannot be bound on ``host``.

    viser itself would silently move to the next free port; a server the user cannot
    find is worse than an error.
    """
    if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
        raise InvalidInput(f"port must be an integer in 0..65535, got {port!r}")
    if port == 0:
        return
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as err:
        raise InvalidInput(f"host {host!r}: cannot resolve it ({err.strerror})") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server will
        try:
            s.bind(addr)
        except OSError as err:
            raise InvalidInput(
                f"port {port} on {host} is not available ({err.strerror or err}): another "
                f"server is using it; choose another with --port"
            ) from None


def prepare(
    spec: Spec | str | Path, *, mode: Mode | str | None = None, solver: str | None = None
) -> Experiment:
    """The experiment ``qpik serve`` would run, checked as ``qpik run`` checks it.

    Raises:
        SpecError: The same error ``qpik run`` gives for this spec.
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    exp = Experiment(spec, mode=mode, solver=solver)
    if exp.mode not in exp.spec.modes:
        raise spec_error(
            exp.spec,
            "run.modes",
            f"this spec does not support {exp.mode.value!r} mode "
            f"(supported: {', '.join(m.value for m in exp.spec.modes)})",
        )
    return exp


class ViewerServer:
    """A running viewer: the viser server, the control session and the viewer thread.

    Use :func:`serve` to make one. ``state()`` is what the server knows (tick and viewer
    timing, the last snapshot); ``stop()`` ends every thread.

    Args:
        exp: The experiment to serve (checked: see :func:`prepare`).
        host: Address to bind.
        port: TCP port (0: any free one).
        fps: Viewer frames per second.
        autostart: Start ticking at once (else paused).
        token: The control token a browser must enter before it may change anything, or
            None (every browser controls: for loopback).
        read_only: No browser may change anything.
        frame_delay: Extra time [s] each viewer frame takes (tests: a slow viewer).
    """

    def __init__(
        self,
        exp: Experiment,
        *,
        host: str,
        port: int,
        fps: float,
        autostart: bool,
        token: str | None = None,
        read_only: bool = False,
        frame_delay: float = 0.0,
    ) -> None:
        viser = _import_viser()
        check_port(host, port)
        self.access = Access(token=token, read_only=read_only)
        first: list[Experiment] = [exp]

        def make() -> Experiment:
            # The first experiment is the checked one; a reset builds a fresh one on the
            # same compiled robot.
            return first.pop() if first else Experiment(exp.spec, mode=exp.mode, robot=exp.robot)

        self.session = ControlSession(make, autostart=autostart)
        self.server = viser.ViserServer(host=host, port=port, label="qpik", verbose=False)
        self.host = host
        self.port = int(self.server.get_port())
        if port and self.port != port:
            self.server.stop()
            raise InvalidInput(f"port {port} on {host} is not available; choose another")
        self.server.on_client_disconnect(lambda client: self.access.forget(client.client_id))
        try:
            self._build_page(exp)
        except BaseException:
            self.server.stop()
            raise
        self._period = 1.0 / fps
        self._frame_delay = frame_delay
        self.frames = 0
        self.dropped = 0
        self.drawn_seq = -1
        self.viewer_time = 0.0
        self._viewer_times: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="qpik-viewer", daemon=True)
        # The viewer's threads (this one and viser's) hold the GIL in slices of the switch
        # interval (5 ms by default), longer than a 250 Hz control period: a control tick
        # due while they run would start late. A shorter slice bounds that delay.
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, _SWITCH_INTERVAL))
        self.session.start_thread()
        self._thread.start()

    def _build_page(self, exp: Experiment) -> None:
        """The scene, its lights and first camera, and the panels."""
        model, _ = exp.plant.render_data()
        _frame_camera(self.server, model)
        # No shadows and no environment map: the scene renders fast in a software WebGL
        # (a remote desktop, a headless browser), and the robot stays readable.
        self.server.scene.configure_environment_map(hdri=None)
        self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.server.scene.add_light_hemisphere("/light", intensity=1.5)
        self.scene = Scene(self.server, model, self.session.draggables, self.on_drag)
        self.panels = Panels(self.server, self.session, mode=exp.mode.value, access=self.access)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def on_drag(self, index: int, position: Any, wxyz: Any, event: Any = None) -> None:
        """What a browser's gizmo sends: hold draggable ``index``'s target at ``position``
        [m] and ``wxyz``; a non-finite one is ignored with a warning in the panel, and so
        is a browser that may not control (``event.client_id`` without the token)."""
        if event is not None and not self.access.allows(getattr(event, "client_id", None)):
            self.session.report(self.access.refusal())
            return
        self.session.drag(index, position, wxyz)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._draw()
            except Exception as err:  # a browser-side hiccup must not end the server
                self.session.report(f"viewer update failed ({type(err).__name__}: {err})")
                self._stop.wait(0.5)

    def _draw(self) -> None:
        last_seq = -1
        last_gen = -1
        last_plot = 0.0
        next_frame = time.perf_counter()
        while not self._stop.is_set():
            snap = self.session.snapshot
            fresh = snap.seq != last_seq or snap.generation != last_gen
            if fresh:
                start = time.perf_counter()
                if snap.generation == last_gen and snap.seq > last_seq + 1:
                    self.dropped += snap.seq - last_seq - 1
                plots = start - last_plot > 0.25
                with self.server.atomic():
                    self.scene.update(snap)
                    walk = getattr(self.session.exp, "walk", None)
                    if walk is not None:
                        self.scene.show_footprints(walk.footprints)
                    self.panels.update(
                        snap, viewer_time=self.viewer_time, dropped=self.dropped, plots=plots
                    )
                if plots:
                    last_plot = start
                if self._frame_delay:  # tests: a slow viewer
                    time.sleep(self._frame_delay)
                self.viewer_time = time.perf_counter() - start
                self._viewer_times.append(self.viewer_time)
                del self._viewer_times[:-500]
                self.frames += 1
                last_seq, last_gen = snap.seq, snap.generation
                self.drawn_seq = snap.seq
            elif self.panels.warning.content != _shown_warning(self.session.warning):
                self.panels.update(
                    snap, viewer_time=self.viewer_time, dropped=self.dropped, plots=False
                )
            # At most a quarter of the time drawing: a frame that took long (a big model, a
            # busy machine) pushes the next one back, so the control thread keeps the rest.
            now = time.perf_counter()
            next_frame = max(next_frame + self._period, now + _DUTY_WAIT * self.viewer_time)
            wait = next_frame - now
            if wait > 0:
                self._stop.wait(wait)
            else:
                next_frame = time.perf_counter()

    def state(self) -> dict[str, Any]:
        """What the server knows now: the control session's tick statistics (``tick_*``,
        ``period_*``, ``rate``), the viewer's (``viewer_time_mean``, ``viewer_time_max``
        [s], ``frames``, ``dropped`` snapshots, ``drawn_seq`` the tick of the last frame,
        ``clients``), and the latest snapshot."""
        snap = self.session.snapshot
        times = list(self._viewer_times)
        out: dict[str, Any] = dict(self.session.stats())
        out.update(
            frames=self.frames,
            dropped=self.dropped,
            drawn_seq=self.drawn_seq,
            viewer_time_mean=sum(times) / len(times) if times else 0.0,
            viewer_time_max=max(times) if times else 0.0,
            clients=len(self.server.get_clients()),
            snapshot=snap,
        )
        return out

    def stop(self) -> None:
        """Stop the viewer thread, the control thread and the server."""
        self._stop.set()
        self._thread.join(5.0)
        self.session.close()
        self.server.stop()
        sys.setswitchinterval(self._switch_interval)

    def wait(self) -> None:
        """Block until interrupted (Ctrl-C), then stop."""
        try:
            while self._thread.is_alive():
                self._thread.join(0.5)
        finally:
            self.stop()


def serve(
    spec: Spec | str | Path,
    *,
    port: int = 8080,
    host: str = "127.0.0.1",
    mode: Mode | str | None = None,
    solver: str | None = None,
    fps: float = 30.0,
    autostart: bool = True,
    block: bool = True,
    quiet: bool = False,
    token: str | None = None,
    read_only: bool = False,
) -> ViewerServer:
    """Serve a spec to the browser: the robot, draggable targets and live panels.

    Args:
        spec: A :class:`Spec`, a spec file, or the name of a shipped spec.
        port: TCP port (0: any free port; read it back from ``.port``).
        host: Address to bind; loopback by default. Any other address (``"0.0.0.0"``:
            every network interface) needs a control token: anyone who reaches the port
            can watch, only a browser that entered the token can change anything.
        mode: ``"kinematic"`` or ``"physics"``; default the spec's mode.
        solver: QP backend overriding the spec's.
        fps: Viewer frames per second (the control loop runs at the spec's rate).
        autostart: Start ticking at once (else paused until Start).
        block: Serve until Ctrl-C (else return the running server).
        quiet: Print nothing.
        token: The control token; default: none on loopback, a random one (printed)
            elsewhere. Given on loopback, it is required there too.
        read_only: Watching only: no browser may change anything.

    Returns:
        The :class:`ViewerServer` (when ``block`` is False, running).

    Raises:
        SpecError: The spec fails validation (as in ``qpik run``).
        InvalidInput: The port is not available, or the host cannot be resolved.
        ViewerUnavailable: viser is not installed.
    """
    exp = prepare(spec, mode=mode, solver=solver)  # the spec's errors first, as in qpik run
    _import_viser()
    if not fps > 0:
        raise InvalidInput(f"fps must be > 0, got {fps!r}")
    if token is not None and not (isinstance(token, str) and token.strip()):
        raise InvalidInput("token must be a non-empty string")
    if token is None and not read_only and not is_loopback(host):
        token = new_token()
    viewer = ViewerServer(
        exp,
        host=host,
        port=port,
        fps=fps,
        autostart=autostart,
        token=token,
        read_only=read_only,
    )
    if not quiet:
        print(f"qpik serve: {exp.spec.name} ({exp.mode.value}, {1 / exp.dt:g} Hz) at {viewer.url}")
        if read_only:
            print("qpik serve: read-only: browsers can watch, not change anything")
        elif token is not None:
            where = "" if is_loopback(host) else f"listening on {host}, not only on loopback; "
            print(
                f"qpik serve: {where}control token {token} (enter it in the page's Control "
                "panel; without it a browser can only watch)"
            )
    if block:
        viewer.wait()
    return viewer

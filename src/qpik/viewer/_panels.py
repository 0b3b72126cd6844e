"""The control panel: run buttons, the status, live plots of the task errors and the tick
time, and sliders for the task costs and gains (shared by every connected browser)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from ..experiment.specfile.schema import CHANNEL_UNITS
from ._access import Access
from ._session import ControlSession
from ._state import Snapshot

_HISTORY = 300
"""Points kept per plot (10 s at the default 30 frames per second)."""

_PALETTE = ("#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6")


class Panels:
    """The GUI of one viewer server.

    Args:
        server: The ``viser.ViserServer``.
        session: The control session the buttons and sliders drive.
        mode: The experiment's mode (shown).
        access: Who may press, slide and drag (:class:`~._access.Access`); a refused
            browser's input is undone and the panel says why.
    """

    def __init__(self, server: Any, session: ControlSession, *, mode: str, access: Access) -> None:
        gui = server.gui
        self._session = session
        self._access = access
        if not access.open:
            with gui.add_folder("Control"):
                self.token = gui.add_text(
                    "control token", initial_value="", disabled=access.read_only
                )
                self.token.on_update(self._on_token)
        self._mode = mode
        self._generation = 0
        self._shown: tuple[object, ...] = ()
        with gui.add_folder("Run"):
            self.start = gui.add_button("Start")
            self.pause = gui.add_button("Pause")
            self.step = gui.add_button("Step")
            self.reset = gui.add_button("Reset")
            self.resume = gui.add_button("Targets back on their trajectories")
        self.start.on_click(self._guarded(session.start))
        self.pause.on_click(self._guarded(session.pause))
        self.step.on_click(self._guarded(session.step))
        self.reset.on_click(self._guarded(session.reset))
        self.resume.on_click(self._guarded(lambda: session.release(None)))
        self.status = gui.add_markdown("starting...")
        self.warning = gui.add_markdown("")
        self._t: deque[float] = deque(maxlen=_HISTORY)
        self._err: deque[np.ndarray] = deque(maxlen=_HISTORY)
        self._tick: deque[float] = deque(maxlen=_HISTORY)
        self._view: deque[float] = deque(maxlen=_HISTORY)
        channels = session.channels
        with gui.add_folder("Task errors", visible=bool(channels)):
            self.errors_plot = gui.add_uplot(
                data=tuple(np.zeros(1) for _ in range(max(len(channels), 1) + 1)),
                series=(
                    {"label": "t [s]"},
                    *(
                        {
                            "label": f"{c} {_unit(c)}",
                            "stroke": _PALETTE[i % len(_PALETTE)],
                            "width": 1.5,
                        }
                        for i, c in enumerate(channels or ("none",))
                    ),
                ),
                scales={"x": {"time": False}},
                aspect=1.6,
            )
        with gui.add_folder("Timing"):
            self.time_plot = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    {"label": "t [s]"},
                    {"label": "tick [ms]", "stroke": "#4363d8", "width": 1.5},
                    {"label": "viewer update [ms]", "stroke": "#f58231", "width": 1.5},
                ),
                scales={"x": {"time": False}},
                aspect=1.6,
            )
        self.sliders: list[Any] = []
        with gui.add_folder("Costs and gains"):
            for i, tun in enumerate(session.tunables):
                slider = gui.add_slider(
                    tun.label,
                    min=0.0,
                    max=tun.maximum,
                    step=tun.maximum / 200.0,
                    initial_value=tun.value,
                )
                slider.on_update(_slider_callback(session, i, slider, access))
                self.sliders.append(slider)

    def _guarded(self, action: Callable[[], None]) -> Callable[[Any], None]:
        """A button's callback: ``action`` for a browser that may control."""

        def callback(event: Any) -> None:
            if self._access.allows(getattr(event, "client_id", None)):
                action()
            else:
                self._session.report(self._access.refusal())

        return callback

    def _on_token(self, event: Any) -> None:
        client = getattr(event, "client_id", None)
        text = str(self.token.value)
        if not text:
            return
        if self._access.submit(client, text):
            self._session.report("")
            if event.client is not None:
                event.client.add_notification(
                    "Control granted",
                    "this browser may now steer the robot",
                    auto_close_seconds=4.0,
                )
        else:
            self._session.report("wrong control token")
        self.token.value = ""  # never shown to the other browsers

    def update(self, snap: Snapshot, *, viewer_time: float, dropped: int, plots: bool) -> None:
        """Show ``snap``; ``viewer_time`` is the last scene update's wall time [s]."""
        if snap.generation != self._generation:
            self._generation = snap.generation
            self._t.clear()
            self._err.clear()
            self._tick.clear()
            self._view.clear()
            for slider, tun in zip(self.sliders, self._session.tunables, strict=False):
                slider.value = tun.value
        if not self._t or snap.t != self._t[-1]:
            self._t.append(snap.t)
            self._err.append(snap.errors)
            self._tick.append(1e3 * snap.tick_time)
            self._view.append(1e3 * viewer_time)
        key = (snap.status, snap.running, snap.last_fault, snap.generation, snap.backend)
        if plots or key != self._shown:
            self._shown = key
            self._show_status(snap, viewer_time=viewer_time, dropped=dropped)
        w = self._session.warning
        warning = f"⚠ {w}" if w else ""
        if self.warning.content != warning:
            self.warning.content = warning
        if plots and len(self._t) > 1:
            t = np.asarray(self._t)
            err = np.asarray(self._err)
            if err.shape[1]:
                self.errors_plot.data = (t, *(1e3 * err[:, k] for k in range(err.shape[1])))
            self.time_plot.data = (t, np.asarray(self._tick), np.asarray(self._view))

    def _show_status(self, snap: Snapshot, *, viewer_time: float, dropped: int) -> None:
        st = snap.stats
        state = "running" if snap.running else "paused"
        self.status.content = (
            f"**{snap.status.name}** ({state}, {self._mode}, backend `{snap.backend}`)  \n"
            f"t = {snap.t:.2f} s, tick {snap.seq}, rate {st.get('rate', 0.0):.0f} / "
            f"{st['target_rate']:.0f} Hz  \n"
            f"tick {1e3 * st.get('tick_time_mean', 0.0):.2f} ms mean, "
            f"viewer update {1e3 * viewer_time:.2f} ms, {dropped} snapshots dropped  \n"
            f"last fault: {snap.last_fault or 'none'}"
        )


def _unit(channel: str) -> str:
    """The plotted unit of an error channel (errors are plotted x 1000)."""
    unit = CHANNEL_UNITS.get(channel.rsplit(".", 1)[-1])
    return f"[m{unit}]" if unit else "[x 1e-3]"


def _slider_callback(session: ControlSession, index: int, slider: Any, access: Access) -> Any:
    def callback(event: Any) -> None:
        if not access.allows(getattr(event, "client_id", None)):
            slider.value = session.tunables[index].value  # undone, for every browser
            session.report(access.refusal())
            return
        session.set_value(index, float(slider.value))

    return callback

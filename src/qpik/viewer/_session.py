"""The viewer's control side: one :class:`~qpik.experiment.experiment.Experiment` ticked in its
own thread at the spec's rate, publishing an immutable :class:`Snapshot` after each tick.

Nothing here imports viser: the browser side (``_server.py``) only reads
:attr:`ControlSession.snapshot` (the latest one; older ones are dropped, never queued) and
sends requests (:meth:`ControlSession.drag`, :meth:`~ControlSession.pause`, ...), which the
control thread applies between two ticks, so a tick never waits for the viewer and the
experiment is only touched from one thread.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import mink
import numpy as np

from .._errors import QpikError
from .._status import Status
from ..experiment.experiment import Experiment, TickRecord
from ..experiment.specfile import Mode, TaskType
from ..ik.problem.contacts import Contact
from ..ik.problem.support import SupportPolygonLimit
from ._state import Draggable, Snapshot, Tunable, tunables

_POSE_TYPES = (TaskType.FRAME, TaskType.POSITION, TaskType.ORIENTATION)
_STATS_WINDOW = 500
"""Ticks over which the tick-time statistics are taken."""


def _finite(*arrays: Any) -> bool:
    try:
        return all(bool(np.all(np.isfinite(np.asarray(a, dtype=float)))) for a in arrays)
    except (TypeError, ValueError):
        return False


class ControlSession:
    """Ticks an experiment at its rate in a background thread, controlled from the viewer.

    Args:
        make: Builds a fresh experiment (at start and on :meth:`reset`).
        autostart: Start ticking as soon as the thread starts (else paused).
    """

    def __init__(self, make: Callable[[], Experiment], *, autostart: bool = True) -> None:
        self._make = make
        self.exp = make()
        self._requests: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._drags: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._drag_lock = threading.Lock()
        self._running = autostart
        self._steps = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._generation = 0
        self._warning = ""
        self._last_fault = ""
        self._tick_times: deque[float] = deque(maxlen=_STATS_WINDOW)
        self._periods: deque[float] = deque(maxlen=_STATS_WINDOW)
        self._last_start: float | None = None
        self._late = 0
        self._stats: dict[str, float] | None = None
        self._setup()
        self._snapshot = self._publish(None, 0.0)

    # -- what the viewer reads ---------------------------------------------------------

    @property
    def snapshot(self) -> Snapshot:
        """The latest snapshot (one reference read: never blocks the control thread)."""
        return self._snapshot

    @property
    def warning(self) -> str:
        """The last rejected browser input ("" if none), as soon as it is rejected."""
        return self._warning

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.exp.dt

    @property
    def backend(self) -> str:
        """The QP backend in use (the spec's or the override)."""
        return str(getattr(self.exp.spec.solver, "value", self.exp.spec.solver))

    def stats(self) -> dict[str, float]:
        """Tick statistics over the last ticks: ``tick_time_mean``, ``tick_time_max``,
        ``period_mean``, ``period_p99`` [s], ``rate`` [Hz] (achieved), ``late`` (ticks
        that started more than one period late)."""
        ticks = np.asarray(self._tick_times)
        periods = np.asarray(self._periods)
        out = {"late": float(self._late), "target_rate": 1.0 / self.dt}
        if len(ticks):
            out.update(tick_time_mean=float(ticks.mean()), tick_time_max=float(ticks.max()))
        if len(periods):
            out.update(
                period_mean=float(periods.mean()),
                period_p99=float(np.percentile(periods, 99)),
                rate=float(1.0 / periods.mean()),
            )
        return out

    # -- requests from the viewer (any thread) ----------------------------------------

    def start(self) -> None:
        """Tick at the spec's rate."""
        self._requests.put(lambda: self._set_running(True))

    def pause(self) -> None:
        """Stop ticking (the state is kept)."""
        self._requests.put(lambda: self._set_running(False))

    def step(self) -> None:
        """Run one tick while paused."""
        self._requests.put(self._add_step)

    def reset(self) -> None:
        """A fresh experiment from the spec: time 0, the spec's targets, costs and gains."""
        self._requests.put(self._reset)

    def drag(self, index: int, position: Any, wxyz: Any) -> bool:
        """Hold draggable ``index``'s target at ``position`` [m] (and ``wxyz`` for a pose):
        its trajectory pauses until :meth:`release`. Requests between two ticks coalesce
        (the last one wins).

        Returns:
            False, with a warning in the next snapshot, when the input is not finite or not
            of the right shape (the target is left unchanged).
        """
        if not 0 <= index < len(self.draggables):
            self._warn(f"drag: no draggable target {index}")
            return False
        d = self.draggables[index]
        try:
            p = np.array(position, dtype=float).reshape(3)
            q = np.array(wxyz, dtype=float).reshape(4)
        except (TypeError, ValueError):
            self._warn(f"{d.name}: ignored a target of the wrong shape")
            return False
        if not _finite(p, q) or (d.kind == "pose" and not np.linalg.norm(q) > 1e-9):
            self._warn(f"{d.name}: ignored a non-finite target {p.tolist()} {q.tolist()}")
            return False
        with self._drag_lock:
            self._drags[index] = (p, q / np.linalg.norm(q) if d.kind == "pose" else q)
        return True

    def release(self, index: int | None = None) -> None:
        """Put draggable ``index`` (None: every one) back on its trajectory."""
        self._requests.put(lambda: self._release(index))

    def set_value(self, index: int, value: float) -> None:
        """Set tunable ``index`` (a cost or gain) through its task's validating setter; a
        value the setter refuses becomes a warning and changes nothing."""
        self._requests.put(lambda: self._set_value(index, value))

    # -- the thread --------------------------------------------------------------------

    def start_thread(self) -> None:
        """Start the control thread (a daemon)."""
        self._thread = threading.Thread(target=self._loop, name="qpik-control", daemon=True)
        self._thread.start()

    def close(self, timeout: float = 5.0) -> None:
        """Stop the control thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def _loop(self) -> None:
        deadline = time.perf_counter()
        while not self._stop.is_set():
            self._apply_requests()
            if not (self._running or self._steps):
                self._last_start = None
                self._stop.wait(0.01)
                deadline = time.perf_counter()
                continue
            self._steps = max(0, self._steps - 1)
            self._tick()
            deadline += self.dt
            wait = deadline - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            elif wait < -self.dt:
                # More than a period behind: count it and start afresh (no burst of
                # catch-up ticks).
                self._late += 1
                deadline = time.perf_counter()

    def _tick(self) -> None:
        start = time.perf_counter()
        if self._last_start is not None:
            self._periods.append(start - self._last_start)
        self._last_start = start
        try:
            rec = self.exp.tick()
        except Exception as err:  # runtime faults are statuses: this is a bug; keep serving
            self._running = False
            self._steps = 0
            self._warn(f"tick failed ({type(err).__name__}: {err}); paused")
            return
        tick_time = time.perf_counter() - start
        self._tick_times.append(tick_time)
        self._snapshot = self._publish(rec, tick_time)

    # -- applied in the control thread -------------------------------------------------

    def _apply_requests(self) -> None:
        while True:
            try:
                request = self._requests.get_nowait()
            except queue.Empty:
                break
            try:
                request()
            except Exception as err:  # a request must not end the control thread
                self._warn(f"request failed ({type(err).__name__}: {err})")
        with self._drag_lock:
            drags, self._drags = self._drags, {}
        for index, (p, q) in drags.items():
            self._hold(index, p, q)
        if drags and not (self._running or self._steps):
            self._snapshot = self._publish(None, self._snapshot.tick_time)

    def _set_running(self, running: bool) -> None:
        self._running = running
        self._snapshot = self._publish(None, self._snapshot.tick_time)

    def _add_step(self) -> None:
        self._steps += 1

    def _hold(self, index: int, p: np.ndarray, wxyz: np.ndarray) -> None:
        d = self.draggables[index]
        binding = self.exp.bindings[d.index]
        value: Any = p
        if d.kind == "pose":
            value = mink.SE3.from_rotation_and_translation(mink.SO3(wxyz), p)
        try:
            binding.hold(value)
        except QpikError as err:  # the task's validating setter: the target is kept
            self._warn(f"{d.name}: target refused: {err}")

    def _release(self, index: int | None) -> None:
        chosen = range(len(self.draggables)) if index is None else [index]
        for i in chosen:
            self.exp.bindings[self.draggables[i].index].resume(self.exp.time)
        self._snapshot = self._publish(None, self._snapshot.tick_time)

    def _set_value(self, index: int, value: float) -> None:
        tun = self.tunables[index]
        task: Any = self.exp.bindings[tun.index].task
        try:
            if tun.attr == "gain":
                task.gain = value
            elif tun.attr == "cost":
                task.set_cost(value)
            else:
                getattr(task, f"set_{tun.attr}")(value)
        except (QpikError, ValueError, mink.MinkError) as err:
            self._warn(f"{tun.label}: value refused: {err}")

    def _reset(self) -> None:
        self.exp = self._make()
        self._generation += 1
        self._warning = self._last_fault = ""
        self._tick_times.clear()
        self._periods.clear()
        self._last_start = None
        self._late = 0
        self._stats = None
        with self._drag_lock:
            self._drags.clear()
        self._setup()
        self._snapshot = self._publish(None, 0.0)

    def report(self, message: str) -> None:
        """Show ``message`` as the panel's warning (from any thread)."""
        self._warn(message)

    def _warn(self, message: str) -> None:
        self._warning = message

    # -- what the experiment offers ----------------------------------------------------

    def _setup(self) -> None:
        exp = self.exp
        self.channels: tuple[str, ...] = tuple(exp.channels)
        drag: list[Draggable] = []
        tune: list[Tunable] = []
        for i, b in enumerate(exp.bindings):
            s = b.spec
            if s.type in _POSE_TYPES and b.trajectory is not None:
                drag.append(Draggable(i, s.name, "pose"))
            elif s.type is TaskType.COM and b.trajectory is not None:
                drag.append(Draggable(i, s.name, "point"))
            tune.extend(tunables(i, b))
        self.draggables: tuple[Draggable, ...] = tuple(drag)
        self.tunables: tuple[Tunable, ...] = tuple(tune)
        self._support = [
            lim for lim in exp.controller.limits if isinstance(lim, SupportPolygonLimit)
        ]
        self._contacts = [t for t in exp.tasks if isinstance(t, Contact)]

    def _publish(self, rec: TickRecord | None, tick_time: float) -> Snapshot:
        start = time.perf_counter()
        exp = self.exp
        model, data = exp.plant.render_data()
        if rec is not None and rec.result.status is not Status.OK:
            r = rec.result
            self._last_fault = f"t={rec.t:.3f} s {r.status.name}: {r.message}"
        targets = []
        held = []
        for d in self.draggables:
            b = exp.bindings[d.index]
            ref = b.reference
            if isinstance(ref, mink.SE3):
                targets.append((np.array(ref.translation()), np.array(ref.rotation().wxyz)))
            else:
                targets.append((np.array(ref, dtype=float), np.array([1.0, 0, 0, 0])))
            held.append(b.held)
        snap = Snapshot(
            seq=exp.tick_count,
            generation=self._generation,
            t=rec.t if rec is not None else self._snapshot_t(),
            xpos=np.array(data.xpos),
            xquat=np.array(data.xquat),
            contacts=self._contact_points(model, data),
            polygon=self._polygon(),
            errors=rec.errors.copy() if rec is not None else self._last_errors(),
            targets=tuple(targets),
            held=tuple(held),
            status=rec.result.status if rec is not None else self._last_status(),
            last_fault=self._last_fault,
            warning=self._warning,
            running=self._running,
            backend=(rec.result.backend if rec is not None else "") or self.backend,
            tick_time=tick_time,
            stats=self._stats_every(exp.tick_count),
            publish_time=time.perf_counter() - start,
        )
        return snap

    def _stats_every(self, seq: int) -> dict[str, float]:
        """:meth:`stats`, recomputed every 25 ticks (a percentile per tick would cost more
        than the rest of the snapshot)."""
        if self._stats is None or seq % 25 == 0:
            self._stats = self.stats()
        return self._stats

    def _snapshot_t(self) -> float:
        old = getattr(self, "_snapshot", None)
        return old.t if old is not None and old.generation == self._generation else 0.0

    def _last_errors(self) -> np.ndarray:
        old = getattr(self, "_snapshot", None)
        if old is not None and old.generation == self._generation:
            return old.errors
        return np.full(len(self.channels), math.nan)

    def _last_status(self) -> Status:
        old = getattr(self, "_snapshot", None)
        if old is not None and old.generation == self._generation:
            return old.status
        return Status.OK

    def _contact_points(self, model: Any, data: Any) -> np.ndarray:
        if self.exp.mode is Mode.PHYSICS:
            n = int(data.ncon)
            return np.array([data.contact[i].pos for i in range(n)]).reshape(n, 3)
        config = self.exp.controller.configuration
        pts = [
            config.get_transform_frame_to_world(c.frame_name, c.frame_type).translation()
            for c in self._contacts
            if c.active
        ]
        return np.array(pts, dtype=float).reshape(len(pts), 3)

    def _polygon(self) -> np.ndarray:
        if not self._support:
            return np.zeros((0, 2))
        return np.asarray(self._support[0].polygon(self.exp.controller.configuration))

"""What a controller remembers from tick to tick, and the record of one tick.

:class:`TickState` carries one tick's facts from stage to stage (its period, its clock,
the command, the status, the solve's time and iterations, the backend, the fallback's
outcome): one object per controller, rewritten by each tick. :class:`Ledger` keeps what
outlives a tick: consecutive failures and the latch, the stall count, overruns, the
status log, and strict mode's raise.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np

from ..._errors import InvalidInput, NotWithinLimits, StepFailed
from ..._status import Status
from .. import inputs
from .hierarchy import LevelOutcome
from .recovery import Recovered
from .stall import StallJudge

__all__ = ["Ledger", "TickClock", "TickState", "outcomes"]

_log = logging.getLogger("qpik")


class TickState:
    """One tick's facts, handed from stage to stage.

    Attributes:
        dt: The period integrated [s] (after clamping to ``max_dt``).
        t_start: ``time.perf_counter()`` at the tick's start [s].
        overrun: ``dt`` was clamped (or the tick outlasted the period).
        status: The status so far.
        v: The command (nv,) [rad/s or m/s], or None while there is none.
        v_norm2: ``|v|^2``, or -1 when not computed yet.
        solve_time: The solves' time [s].
        iterations: The solves' iterations.
        backend: The backend that produced ``v``.
        recovered: The graded fallback's outcome, when it ran.
    """

    __slots__ = (
        "backend",
        "dt",
        "iterations",
        "overrun",
        "recovered",
        "solve_time",
        "status",
        "t_start",
        "v",
        "v_norm2",
    )

    def __init__(self) -> None:
        self.start(0.0, 0.0, False)

    def start(self, dt: float, t_start: float, overrun: bool) -> None:
        """Begin a tick: its period, clock and overrun flag; nothing solved yet."""
        self.dt, self.t_start, self.overrun = dt, t_start, overrun
        self.status = Status.OK
        self.v: np.ndarray | None = None
        self.v_norm2 = -1.0
        self.solve_time, self.iterations, self.backend = 0.0, 0, ""
        self.recovered: Recovered | None = None

    def solved(
        self, v: np.ndarray, v_norm2: float, solve_time: float, iterations: int, backend: str
    ) -> None:
        """The command and what it cost."""
        self.v, self.v_norm2 = v, v_norm2
        self.solve_time, self.iterations, self.backend = solve_time, iterations, backend


class Ledger:
    """Failures, the latch, stalls, overruns and the status log across ticks.

    Args:
        latch_after: Consecutive failed ticks before the controller latches.
        stuck_ticks: Consecutive stalled ticks before the status becomes ``STUCK``.
        stuck_speed: Velocity norm [rad/s] below which the robot is not moving.
        stuck_error: Weighted task error norm above which the tasks are unmet.
        max_dt: The controller's largest period [s] (for the overrun message).
        period: The nominal period [s], or None: a longer tick is an overrun.
        strict: Raise instead of returning a non-OK status.
    """

    def __init__(
        self,
        *,
        latch_after: int,
        stuck_ticks: int,
        stuck_speed: float,
        stuck_error: float,
        max_dt: float,
        period: float | None,
        strict: bool,
    ) -> None:
        self.latch_after, self.stuck_ticks = latch_after, stuck_ticks
        self.stuck_v2, self.stuck_e2 = stuck_speed**2, stuck_error**2
        """``stuck_speed^2`` [(rad/s)^2], ``stuck_error^2``: a tick below the first and above
        the second may be a stall."""
        self.max_dt, self.period, self.strict = max_dt, period, strict
        self.fail_count = 0
        self.latched = False
        self.stuck_count = 0
        self.overruns = 0
        self.overrunning = False
        """The last tick overran (the log is edge-triggered)."""
        self.last_status: Status | None = None

    def reset(self) -> None:
        """Clear the latch and the counters (the overrun count stays)."""
        self.latched = False
        self.fail_count = 0
        self.stuck_count = 0
        self.last_status = None

    def moved(
        self, status: Status, v_norm2: float, r2_dt2: float, stall: StallJudge, qp: Any
    ) -> Status:
        """A tick that moved: stall detection (``|v|^2``, the tasks' squared weighted error
        times ``dt^2``, and ``stall``'s judgement of the assembly ``qp``: some task of the
        highest level beyond its tolerance); the failure count starts again. Returns the
        status (``STUCK`` after ``stuck_ticks`` stalled ticks)."""
        if v_norm2 < self.stuck_v2 and r2_dt2 > self.stuck_e2 and stall.unmet(qp):
            self.stuck_count += 1
            if self.stuck_count >= self.stuck_ticks and status is Status.OK:
                status = Status.STUCK
        else:
            self.stuck_count = 0
        self.fail_count = 0
        return status

    def failed(self, message: str) -> str:
        """A tick that held: count it (and latch); the message with the latch noted."""
        self.fail_count += 1
        if self.fail_count >= self.latch_after:
            self.latched = True
            message += f" (latched after {self.fail_count} consecutive failures)"
        return message

    def overran(self, overrun: bool, tick_time: float) -> bool:
        """Whether the tick overran (a clamped ``dt`` or a tick longer than the period);
        counted, and logged once when overruns start."""
        if self.period is not None and tick_time > self.period:
            overrun = True
        if overrun:
            self.overruns += 1
            if not self.overrunning:
                # Edge-triggered, like the status log: one record when overruns start.
                _log.warning(
                    "qpik tick overrun: dt clamped to max_dt = %g s or tick time %.3g ms "
                    "above the period",
                    self.max_dt,
                    tick_time * 1e3,
                )
                self.overrunning = True
        elif self.overrunning:
            self.overrunning = False
        return overrun

    def close(
        self,
        status: Status,
        message: str,
        result: Any,
        problem: Any,
        cause: BaseException | None,
        violation: Callable[[], str],
    ) -> None:
        """The status log (a record when the status changes) and strict mode's raise
        (``violation()`` names the joints out of range for a ``LIMIT_VIOLATION``)."""
        if status is not self.last_status:
            level = logging.DEBUG if status is Status.OK else logging.WARNING
            _log.log(level, "qpik status %s%s", status.name, f": {message}" if message else "")
            self.last_status = status
        if self.strict and status is not Status.OK:
            exc = NotWithinLimits if status is Status.LIMIT_VIOLATION else StepFailed
            detail = violation() if status is Status.LIMIT_VIOLATION else message
            text = f"tick returned {status.name}: {detail}"
            raise exc(text, result=result, problem=problem) from cause


class TickClock:
    """The period of a timestamped tick: the time since the previous timestamp.

    Args:
        period: The controller's nominal period [s] (the first timestamped tick's ``dt``
            when none is given), or None.
    """

    def __init__(self, period: float | None) -> None:
        self.period = period
        self._t_prev: float | None = None

    def dt(self, t: Any, dt: Any) -> Any:
        """``dt`` when given, else the time since the previous timestamp ``t`` [s].

        Raises:
            InvalidInput: ``t`` not finite or not after the previous one; no ``dt`` on the
                first timestamped tick without a period.
        """
        now = inputs.timestamp(t)
        prev = self._t_prev
        if prev is not None and not now > prev:
            raise InvalidInput(
                f"timestamps must increase: t = {now!r} s after t = {prev!r} s "
                "(use a monotonic clock such as time.monotonic())"
            )
        if dt is None:
            if prev is not None:
                dt = now - prev
            elif self.period is not None:
                dt = self.period
            else:
                raise InvalidInput(
                    "the first step(t=...) needs dt= (or a controller period=): there is no "
                    "previous timestamp"
                )
        self._t_prev = now
        return dt


def outcomes(
    message: str, recovered: Recovered | None, levels: LevelOutcome | None
) -> tuple[str, tuple[Any, ...], tuple[str, ...]]:
    """The tick's message, attempts and unmet constraints from the graded fallback's
    outcome and the strict levels' (None: that stage did not run, or the tick held)."""
    attempts: tuple[Any, ...] = ()
    unmet: tuple[str, ...] = ()
    if recovered is not None:
        attempts, unmet = recovered.attempts, recovered.unmet
        message = message or recovered.message
    if levels is not None:
        attempts = (*attempts, *levels.attempts)
        if levels.message:
            message = f"{message}; {levels.message}" if message else levels.message
    return message, attempts, unmet

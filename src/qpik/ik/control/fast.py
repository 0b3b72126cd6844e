"""The controller's fast tick: the usual tick with nothing but bookkeeping in Python.

When every task's input is one the native tick can read itself (the core frame tasks,
one CoM task, one posture task; box limits; no contacts, support polygon or bound from
the previous command: ``Assembler.bind_sources``), one native call (``Tick.run``) reads
the targets, costs, gains and dampings from the task objects, runs the whole tick
(Jacobians, assembly, solve, check, integration, next kinematics) and, when it commits,
writes the tick's record (the command, the new configuration and the telemetry block)
into one row of a preallocated block. Python then only judges the stall, builds the
:class:`~qpik.ik.control.result.StepResult` over that row (its arrays are views made on
first access) and keeps the status log. Any other outcome hands the tick to the
controller's general path with the assembled QP in place, exactly as after
``Assembler.step_native``; an input the native side does not take (a target left unset,
an array of another dtype) makes it gather in Python, which raises what it raises.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..._status import Status
from ..qp.assembler import Assembler
from ..qp.kernels import Outcome
from .binding import Binding
from .commit import Commit
from .ledger import Ledger, TickState
from .result import CommittedResult, StepResult
from .stall import StallJudge

__all__ = ["FastTick"]

_COMMITTED = Outcome.COMMITTED
_new = object.__new__
_Committed = CommittedResult
_perf_counter = time.perf_counter
_OK = Status.OK
_ROWS = 256
"""Records per block: a block is freed when no result of its ticks is referenced."""


class FastTick:
    """The one-call tick with the tasks' inputs read natively (see the module).

    Args:
        run: ``Tick.run`` bound to ``qp`` (``Assembler.bind_sources``).
        qp: The controller's assembly.
        ledger, stall, commit: The controller's ledger, stall judge and commit.
        damping, tol2, bound_tol: The controller's damping, check tolerances.
        backend: The primary backend's name.
        period: The controller's period [s] (a longer tick is an overrun), or None.
        strict: Non-OK statuses raise (the status log runs every tick).

    Attributes:
        pending: The native outcome of the last tick that did not commit (for the
            general path), or None.
        last: The last committed tick's result (its ``q`` is the restore point).
    """

    def __init__(
        self,
        run: Any,
        qp: Assembler,
        *,
        ledger: Ledger,
        stall: StallJudge,
        commit: Commit,
        damping: float,
        tol2: float,
        bound_tol: float,
        backend: str,
        period: float | None,
        strict: bool,
    ) -> None:
        self._run, self._qp = run, qp
        self._ledger, self._stall, self._commit = ledger, stall, commit
        self._damping, self._tol2, self._bound_tol = damping, tol2, bound_tol
        self._check_time = period is not None
        self._strict = strict
        self._always_close = self._check_time or strict  # every tick's result is closed
        errors = qp.error_spec()
        self._constant_errors = qp.error_spec() is errors  # the same slices each tick
        self._ctx = (backend, errors, qp.telemetry, commit.ranges, (qp.nv, commit.model.nq))
        if self._constant_errors:  # the native call builds the usual tick's result
            qp._tick.set_result(
                _Committed, self._ctx, _OK, qp, _perf_counter, ledger.stuck_v2, ledger.stuck_e2
            )
        self._width = qp.record_width
        self._records = np.empty((_ROWS, self._width))
        self._row = -1
        self.pending: tuple[Any, ...] | None = None
        self.last: StepResult | None = None

    @classmethod
    def build(
        cls,
        binding: Binding,
        ledger: Ledger,
        stall: StallJudge,
        commit: Commit,
        tols: tuple[float, float, float],
        backend: str,
    ) -> FastTick | None:
        """The fast tick of a controller's binding, or None when it has none (its
        ``fast_run`` is None, or a contact can switch: the assembly may be rebuilt).
        ``tols``: (damping, tol2, bound_tol)."""
        run = binding.fast_run
        if run is None or binding.switchable:
            return None
        damping, tol2, bound_tol = tols
        return cls(
            run,
            binding.qp,
            ledger=ledger,
            stall=stall,
            commit=commit,
            damping=damping,
            tol2=tol2,
            bound_tol=bound_tol,
            backend=backend,
            period=ledger.period,
            strict=ledger.strict,
        )

    def resume(self, tick: TickState) -> int:
        """After a tick whose native call did not commit (``pending``): the assembly's
        bookkeeping as after ``Assembler.step_native``, and the outcome's code for the
        controller's general path (the QP is in place)."""
        pending, self.pending = self.pending, None
        assert pending is not None
        code, iters, solve_time, _, _, _, mu, c_norm2, margin, relaxed = pending
        self._qp.finish_native(tick.dt, self._damping, mu, c_norm2, margin, relaxed)
        if code == Outcome.NONFINITE_STEP:
            tick.solve_time, tick.iterations = solve_time, iters
        return int(code)

    def step(self, dt: float, t_start: float, q_good: np.ndarray | None) -> StepResult | None:
        """One tick of period ``dt`` [s] begun at ``t_start`` (``time.perf_counter()``):
        its result when it committed, else None (``pending`` holds the native outcome,
        or None when the inputs must be gathered in Python). ``q_good``: the controller's
        restore point (None: ``last.q``), where a raise after the commit returns q."""
        row = self._row + 1
        if row == _ROWS:
            self._records = np.empty((_ROWS, self._width))
            row = 0
        self._row = row
        # The native side keeps the block last given: the same one again costs a compare.
        out = self._run(dt, self._damping, self._tol2, self._bound_tol, self._records, row, t_start)
        if type(out) is _Committed:  # built natively: committed, OK, not stalled
            qp = self._qp
            if qp.limit_violation or not qp.finite:  # after a tick that did not commit
                qp.finite, qp.limit_violation = True, False
            ledger = self._ledger
            if ledger.stuck_count or ledger.fail_count:  # what Ledger.moved does then
                ledger.stuck_count = ledger.fail_count = 0
            if self._always_close or ledger.overrunning or ledger.last_status is not _OK:
                self._close(out, q_good)
            self.last = out
            return out
        records = self._records
        if type(out) is not tuple:
            self.pending = None
            return None
        code, iters, solve_time, v_norm2, r2, active, mu, c_norm2, margin, _ = out
        if code is not _COMMITTED:
            self.pending = out
            return None
        qp = self._qp
        qp.c_norm2, qp.regularization, qp.position_margin = c_norm2, mu, margin
        if qp.limit_violation or not qp.finite:  # after a tick that did not commit
            qp.finite, qp.limit_violation = True, False
        ledger = self._ledger
        try:
            if v_norm2 < ledger.stuck_v2 and r2 * dt * dt > ledger.stuck_e2:  # a stall?
                status = ledger.moved(_OK, v_norm2, r2 * dt * dt, self._stall, qp)
            else:  # what Ledger.moved does then
                status = _OK
                if ledger.stuck_count or ledger.fail_count:
                    ledger.stuck_count = ledger.fail_count = 0
            result = _new(_Committed)
            result.status = status
            result.dt = dt
            result.solve_time = solve_time
            result.tick_time = _perf_counter() - t_start
            result.iterations = iters
            result._rec = records
            result._row = row
            result._n_active = active
            if self._constant_errors:
                result._ctx = self._ctx
            else:
                backend, _, telemetry, ranges, nvq = self._ctx
                result._ctx = (backend, qp.error_spec(), telemetry, ranges, nvq)
            result.overrun = False
        except BaseException:
            self._rollback(q_good)
            raise
        self._close(result, q_good)
        self.last = result
        return result

    def _close(self, result: CommittedResult, q_good: np.ndarray | None) -> None:
        """A committed result's overrun and status log (the controller's period, a
        previous tick that was not OK, strict mode); a raise rolls the commit back."""
        ledger = self._ledger
        try:
            if self._check_time or ledger.overrunning:
                result.overrun = ledger.overran(False, result.tick_time)
            if self._strict or result.status is not ledger.last_status:
                ledger.close(result.status, "", result, self._qp, None, lambda: "")
        except BaseException:
            self._rollback(q_good)
            raise

    def _rollback(self, q_good: np.ndarray | None) -> None:
        """After a raise past the commit: q back to the restore point ``q_good`` (None:
        the last result's q)."""
        last = self.last
        if q_good is None and last is not None:
            q_good = last.q
        if q_good is not None:
            self._commit.rollback(q_good)

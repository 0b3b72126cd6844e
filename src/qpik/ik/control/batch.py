"""``qpik.BatchController``: many controllers of one model, stepped by one call on a native
thread pool.

Each member is a whole :class:`~qpik.Controller` (its own configuration, tasks, targets,
ledger, fallback chain). ``batch.step(dt)`` runs every member's usual tick through the one
native call a controller's fast tick makes (``Tick.run``, src/native/tick.cpp), split at
the GIL (src/native/batch.cpp): the caller's thread reads each member's task inputs with
the GIL while the pool's threads already run the ticks of the members read before
(Jacobians, assembly, solve, check, integration, kinematics) without it.

What Python then does per member is the fast tick's bookkeeping, and only where it can
change anything. A member that committed, is not a stall candidate and whose last status
was OK (the steady state) keeps its result in the batch's arrays alone: its controller's
restore point, counters and assembly figures are brought up to date lazily, when that
controller is next touched (:meth:`BatchController.controller`, a tick that needs
Python). Every other member (a tick that did not commit, a NaN target, infeasible limits,
a possible stall, a status change, a latched or overrunning member) goes through its own
``Controller.step`` with the native outcome replayed: the general path, the graded
fallback and the ledger run exactly as for a separate controller. So each member's
velocity, configuration and status equal those of a separate controller stepped with the
same targets, bit for bit, whatever the number of workers.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import mujoco
import numpy as np

from ..._errors import InvalidInput
from ..._status import Status
from .. import inputs
from ..qp import kernels as _k
from ..qp.kernels import Outcome
from .batch_targets import set_task_targets
from .controller import Controller
from .result import StepResult

__all__ = ["BatchController", "BatchResult"]

_OUT_COLS = 11
"""TickBatch.run's numbers per member (Tick.run's tuple, then 1 where no Python is needed)."""
_MASKED = -2
_GATHER = -1


def _native() -> Any:
    import qpik._native as native

    return native


class BatchResult:
    """One batch tick: every member's outcome, as (N, ...) arrays.

    Attributes:
        status: Each member's :class:`~qpik.Status` (N).
        velocity: The commanded velocities (N, nv) [rad/s or m/s] (zero where a member
            held).
        q: The configurations after the tick (N, nq).
        moved: Whether each member's configuration advanced (N,).
        iterations: The QP iterations of each member's tick (N,).
        results: The full :class:`~qpik.StepResult` of the members whose tick went through
            their ``Controller.step`` this time (index -> result): every member whose
            status is not OK, and any other the batch handed to Python.
    """

    __slots__ = ("iterations", "moved", "q", "results", "status", "velocity")

    def __init__(
        self,
        status: list[Status],
        velocity: np.ndarray,
        q: np.ndarray,
        moved: np.ndarray,
        iterations: np.ndarray,
        results: dict[int, StepResult],
    ) -> None:
        self.status, self.velocity, self.q = status, velocity, q
        self.moved, self.iterations, self.results = moved, iterations, results

    def __len__(self) -> int:
        return len(self.status)

    @property
    def ok(self) -> np.ndarray:
        """Which members' status is OK (N,)."""
        return np.array([s is Status.OK for s in self.status])


class BatchController:
    """``n`` controllers of one model stepped together on a native thread pool.

    Args:
        model: The model every member controls (a ``qpik.Robot`` or ``mujoco.MjModel``).
        n: Members (>= 1).
        tasks: ``tasks(i)`` returns member ``i``'s tasks (fresh objects for each member:
            a task holds its target), as ``Controller(tasks=...)`` takes them.
        limits: ``limits(i)`` returns member ``i``'s limits; None: qpik's default set.
        q0: Initial configurations (n, nq) or one (nq,) for all; default the model's.
        workers: Threads stepping the batch (>= 1; default every core of the machine).
        **options: Every other keyword of :class:`~qpik.Controller` (the same for all).

    Every member's usual tick must run in one native call (``Controller.one_call``:
    solver ``"native"``, tasks and limits the native tick reads, no contacts, no
    acceleration limit) and ``strict`` must be off (a faulting member reports its status,
    the others go on). Use :meth:`from_controllers` to batch controllers built otherwise.

    Raises:
        InvalidInput: A bad ``n``, ``workers`` or ``q0``, or a member that cannot be
            batched (see above).
    """

    def __init__(
        self,
        model: Any,
        n: int,
        *,
        tasks: Callable[[int], Any],
        limits: Callable[[int], Any] | None = None,
        q0: Any = None,
        workers: int | None = None,
        **options: Any,
    ) -> None:
        count = inputs.count("n", n)
        if not callable(tasks) or (limits is not None and not callable(limits)):
            raise InvalidInput("tasks and limits must be callables of the member index")
        mj_model = getattr(model, "model", model)
        if not isinstance(mj_model, mujoco.MjModel):
            raise InvalidInput(f"model must be a qpik.Robot or mujoco.MjModel, got {model!r}")
        starts = _initial_configurations(q0, count, mj_model.nq)
        members = [
            Controller(
                model,
                tasks=tasks(i),
                limits=None if limits is None else limits(i),
                q0=None if starts is None else starts[i],
                **options,
            )
            for i in range(count)
        ]
        self._setup(members, workers)

    @classmethod
    def from_controllers(
        cls, controllers: Sequence[Controller], *, workers: int | None = None
    ) -> BatchController:
        """A batch of existing controllers of one model (the batch steps them from now
        on: step them only through it). See the class for what a member must be."""
        members = list(controllers)
        if not members or not all(isinstance(c, Controller) for c in members):
            raise InvalidInput("from_controllers needs a non-empty sequence of qpik.Controller")
        if len({id(c) for c in members}) != len(members):
            raise InvalidInput("a controller appears twice in the batch")
        batch = cls.__new__(cls)
        batch._setup(members, workers)
        return batch

    def _setup(self, members: list[Controller], workers: int | None) -> None:
        model = members[0].model
        for i, c in enumerate(members):
            why = _not_batchable(c, model)
            if why:
                raise InvalidInput(f"member {i} cannot be batched: {why}")
        self._members = members
        self.model = model
        self.n, self.nq, self.nv = len(members), model.nq, model.nv
        self.workers = workers  # the setter validates
        ticks = [c._fast._run.__self__ for c in members]  # type: ignore[union-attr]
        try:
            self._batch = _native().TickBatch(ticks)
        except ValueError as err:  # the members' record widths differ
            raise InvalidInput(
                f"the members must have the same kinds of tasks and limits: {err}"
            ) from err
        self._width = self._batch.record_width
        n = self.n
        ledgers = [c._ledger for c in members]
        self._stuck_v2 = np.array([g.stuck_v2 for g in ledgers])
        self._stuck_e2 = np.array([g.stuck_e2 for g in ledgers])
        self._max_dt = np.array([c.max_dt for c in members])
        self._damping, self._tol2, self._bound_tol = np.zeros(n), np.zeros(n), np.zeros(n)
        self._native_ok = np.zeros(n, dtype=np.int64)  # run natively this tick
        self._steady = np.zeros(n, dtype=np.int64)  # a commit needs no Python
        self._stale = np.zeros(n, dtype=np.int64)  # lazy commits since the last flush
        self._q_last = np.empty((n, self.nq))
        self._figures = np.empty((n, 3))  # (mu, |c|^2, position margin) of the last commit
        self._records = np.empty((n, self._width))
        self._out = np.empty((n, _OUT_COLS))
        self._batch.bind(
            self._native_ok, self._records, self._out, self._damping, self._tol2, self._bound_tol
        )
        self._batch.bind_lazy(
            self._steady,
            self._stuck_v2,
            self._stuck_e2,
            self._q_last,
            self._figures,
            self._stale,
            self.nv,
        )
        self._max_dt_min = float(self._max_dt.min())
        for i in range(n):
            self._refresh(i)

    # -- members ---------------------------------------------------------------------

    @property
    def workers(self) -> int:
        """Threads stepping the batch (>= 1; set None for every core)."""
        return self._workers

    @workers.setter
    def workers(self, value: int | None) -> None:
        self._workers = (
            _native().hardware_threads() if value is None else inputs.count("workers", value)
        )

    def controller(self, i: int) -> Controller:
        """Member ``i``'s controller, up to date (its restore point, counters and figures).
        Changes made to it (targets, ``sync``, ``reset``, settings) hold from the next
        ``step``; step it only through the batch."""
        if not (isinstance(i, (int, np.integer)) and -self.n <= i < self.n):
            raise InvalidInput(f"member index must be an int in [-{self.n}, {self.n}), got {i!r}")
        i = int(i) % self.n
        self._flush(i)
        self._steady[i] = False  # its settings may change: refreshed at its next tick
        return self._members[i]

    def __len__(self) -> int:
        return self.n

    def __iter__(self) -> Iterator[Controller]:
        return (self.controller(i) for i in range(self.n))

    @property
    def q(self) -> np.ndarray:
        """The members' current configurations (n, nq), a copy."""
        return np.stack([c._data.qpos for c in self._members])

    def set_targets(self, task: int, targets: Any) -> None:
        """Set task ``task`` (an index into each member's ``tasks``) of every member: a
        frame task's targets (n, 4, 4) homogeneous transforms, (n, 7) ``wxyz_xyz`` or n
        ``mink.SE3``; a CoM task's (n, 3) [m]; a posture task's (n, nq).

        Raises:
            InvalidInput: A bad task index, or targets of the wrong shape or not finite
                (checked for all members before any is set).
        """
        set_task_targets([c.tasks for c in self._members], task, targets, self.nq)

    def sync(self, q: Any) -> None:
        """Set every member's configuration (n, nq) (``Controller.sync`` each).

        Raises:
            InvalidInput: ``q`` not (n, nq); InvalidState as ``Controller.sync``.
        """
        starts = _initial_configurations(q, self.n, self.nq, name="q", one=False)
        assert starts is not None
        for i in range(self.n):
            self.controller(i).sync(starts[i])

    # -- the tick --------------------------------------------------------------------

    def step(self, dt: float) -> BatchResult:
        """One tick of every member with period ``dt`` [s] (clamped to each member's
        ``max_dt``, as ``Controller.step``).

        Returns:
            The :class:`BatchResult`.

        Raises:
            InvalidInput: ``dt`` not positive and finite; a member whose task target is
                malformed or unset raises as its ``Controller.step`` would (every other
                member has completed its tick then; the error names the member).
        """
        if not (type(dt) is float and inputs.MIN_PERIOD <= dt <= inputs.MAX_PERIOD):
            dt = inputs.period(dt)
        n, nv, nq = self.n, self.nv, self.nq
        records, out, mask = self._records, self._out, self._native_ok
        held = None
        if dt > self._max_dt_min:  # these members clamp dt: their Controller.step does
            over = dt > self._max_dt
            held = mask[over]
            mask[over] = 0
        try:
            n_eager = self._batch.run(dt, self._workers)  # and the lazy members' bookkeeping
        finally:
            if held is not None:
                mask[over] = held
        velocity = records[:, :nv].copy()
        q = records[:, nv : nv + nq].copy()
        status = [Status.OK] * n
        results: dict[int, StepResult] = {}
        iterations = out[:, 1].astype(np.int64)
        if not n_eager:
            return BatchResult(status, velocity, q, np.ones(n, dtype=bool), iterations, results)
        codes = out[:, 0]
        lazy = out[:, 10] != 0.0
        eager = np.flatnonzero(~lazy)
        # the members whose inputs the native side did not take last (they may raise)
        eager = np.concatenate([eager[codes[eager] != _GATHER], eager[codes[eager] == _GATHER]])
        for i in eager.tolist():
            try:
                res = self._python_tick(i, dt, codes[i], out[i], records[i])
            except Exception as err:
                err.add_note(f"in BatchController member {i}")
                raise
            results[i] = res
            velocity[i] = res.velocity
            q[i] = res.q
            status[i] = res.status
            lazy[i] = res.status.moves
        return BatchResult(status, velocity, q, lazy, iterations, results)

    def _python_tick(
        self, i: int, dt: float, code: float, row: np.ndarray, record: np.ndarray
    ) -> StepResult:
        """Member ``i``'s tick through its ``Controller.step``: the native outcome replayed
        into its fast tick (or, masked, the whole step), then its flags refreshed."""
        ctrl = self._members[i]
        self._flush(i)
        fast = ctrl._fast
        assert fast is not None
        if code == _MASKED:
            res = ctrl.step(dt=dt)
        else:
            run = fast._run
            fast._run = _replay(code, row, record)
            try:
                res = ctrl.step(dt=dt)
            finally:
                fast._run = run
        self._refresh(i)
        return res

    def _flush(self, i: int) -> None:
        """Member ``i``'s controller as its fast tick would have left it after the lazy
        commits (restore point, counters, the assembly's figures)."""
        if not self._stale[i]:
            return
        self._stale[i] = False
        ctrl = self._members[i]
        q = self._q_last[i].copy()
        q.flags.writeable = False
        ctrl._q_good = q
        ledger = ctrl._ledger
        ledger.stuck_count = ledger.fail_count = 0
        qp = ctrl._binding.qp
        mu, c_norm2, margin = self._figures[i].tolist()
        qp.c_norm2, qp.regularization, qp.position_margin = c_norm2, mu, margin

    def _refresh(self, i: int) -> None:
        """Member ``i``'s settings and whether its next commit needs Python."""
        ctrl = self._members[i]
        fast = ctrl._fast
        assert fast is not None
        ledger, qp = ctrl._ledger, fast._qp
        self._damping[i], self._tol2[i], self._bound_tol[i] = (
            fast._damping,
            fast._tol2,
            fast._bound_tol,
        )
        self._max_dt[i] = ctrl.max_dt
        self._max_dt_min = min(self._max_dt_min, ctrl.max_dt)
        self._native_ok[i] = not ledger.latched and ctrl._binding.qp is qp
        self._steady[i] = (
            ledger.last_status is Status.OK
            and not ledger.overrunning
            and not fast._check_time
            and not qp.limit_violation
            and qp.finite
            and fast.pending is None
        )


def _replay(code: float, row: np.ndarray, record: np.ndarray) -> Callable[..., Any]:
    """A stand-in for a member's ``Tick.run`` that returns the outcome the batch's native
    call already had (and writes its record into ``fast``'s block), so ``Controller.step``
    goes on from it as a tuple."""
    if code == _GATHER:
        return lambda *args: -1
    values = (
        Outcome(int(code)),
        int(row[1]),
        float(row[2]),
        float(row[3]),
        float(row[4]),
        int(row[5]),
        float(row[6]),
        float(row[7]),
        float(row[8]),
        int(row[9]),
    )

    def run(
        dt: float,
        damping: float,
        tol2: float,
        bound_tol: float,
        records: Any,
        at: int,
        t_start: float | None = None,
    ) -> Any:
        if code == 0:
            records[at] = record
        return values

    return run


def _not_batchable(c: Controller, model: mujoco.MjModel) -> str:
    if c.model is not model:
        return "its model is not the first member's (one model for the whole batch)"
    if c.strict:
        return "strict=True (a batch reports each member's status instead of raising)"
    if c._fast is None:
        return (
            "its usual tick does not run in one native call (Controller.one_call: solver "
            "'native', tasks and limits the native tick reads, no contacts)"
        )
    if getattr(c._fast._run, "__self__", None) is None:
        return "its fast tick is not a native Tick"
    _k.warm_up()
    return ""


def _initial_configurations(
    q: Any, n: int, nq: int, *, name: str = "q0", one: bool = True
) -> np.ndarray | None:
    if q is None:
        if one:
            return None
        raise InvalidInput(f"{name} must be an array ({n}, {nq})")
    arr = inputs.float_array(name, q, InvalidInput)
    if one and arr.shape == (nq,):
        return np.broadcast_to(arr, (n, nq))
    if arr.shape != (n, nq):
        want = f"({n}, {nq}) or ({nq},)" if one else f"({n}, {nq})"
        raise InvalidInput(f"{name} has shape {arr.shape}, expected {want}")
    return arr

"""The controller: one QP per tick from mink tasks and limits.

``Controller.step`` is a pipeline of named stages: validate -> assemble (the usual tick:
the whole tick in one native call) -> solve and check (the graded fallback,
:mod:`qpik.ik.control.recovery`, takes over when the fast path fails) -> strict levels
(:mod:`qpik.ik.control.hierarchy`) -> integrate (:mod:`qpik.ik.control.commit`) ->
report (the ledger across ticks, :mod:`qpik.ik.control.ledger`). One
:class:`~qpik.ik.control.ledger.TickState` carries a tick's facts between the stages.
Runtime faults (infeasible QP, backend failure, non-finite or out-of-bounds solution)
are returned as a :class:`~qpik.Status` with a zero velocity and the configuration left
unchanged; programming errors raise at construction or in the setter.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any

import mink
import mujoco
import numpy as np
from mink.tasks import BaseTask

from ..._errors import InvalidInput, QpikError
from ..._status import Status
from .. import inputs
from ..backends.base import Backend
from ..backends.quadprog import require_positive_definite
from ..backends.registry import make_backend
from ..inputs import MIN_PERIOD as _MIN_PERIOD
from ..problem.problem import Problem, log_construction_facts
from ..qp import kernels as _k
from ..qp.assembler import Assembler
from ..qp.kernels import Outcome
from .binding import Binding
from .commit import NONFINITE_STEP, Commit
from .fast import FastTick
from .hierarchy import LevelOutcome
from .ledger import Ledger, TickClock, TickState, outcomes
from .levels import all_levels, lower_levels
from .recovery import Recovery
from .result import _NO_INFO, StepResult
from .stall import DEFAULT_STUCK_TOLERANCE, StallJudge

__all__ = ["Controller", "StepResult"]


def _set_floor(ctrl: Controller, hessian: Callable[[], np.ndarray]) -> bool:
    """Set ``ctrl``'s damping to qpik's floor for ``hessian()``; whether it is still
    pending (a task's target is not set yet: the first tick's Hessian will do)."""
    try:
        ctrl.damping = ctrl._recovery.damping = regularization_floor(hessian())
    except QpikError:
        return True
    return False


def regularization_floor(hessian: np.ndarray) -> float:
    """qpik's default damping for a tasks' Hessian (nv, nv) without damping:
    :data:`REGULARIZATION` times its largest diagonal entry, at least 1e-12."""
    diag = np.diag(hessian)
    scale = float(np.max(diag)) if diag.size and np.isfinite(diag).all() else 0.0
    return max(1e-12, REGULARIZATION * scale)


SINGULARITY_DAMPING = (0.2, 0.04)
"""The default ``(lambda_max, epsilon)`` of the frame tasks' singularity-robust damping:
below ``sigma_min = 0.04`` (a Panda's TCP about 4 cm from the stretched boundary, or its
wrist axes nearly aligned) the damping grows to ``lambda_max^2 = 0.04``: enough to stop the
tick-to-tick reversal at the stretched boundary (benchmarks/bench_singularity.py)."""
REGULARIZATION = 3e-6
"""qpik's default Hessian damping, relative: ``damping = REGULARIZATION * max_i H_ii`` (the
tasks' Hessian at ``q0``, at least 1e-12; fixed at construction, or at the first tick when
a target is not set yet), which caps the QP's condition
number near 3e5 whatever the costs' scale. It is a floor under the directions no task
prices, or prices only through a light posture: without it a humanoid whose feet are
contacts and whose posture costs 1e-2 (reduced-Hessian eigenvalues ~1e-4 against ~1e2 for
the CoM) takes steps along those directions that grow ~1.8x per tick until they reverse at
the velocity bounds every tick (``docs/smoothness.md``). On an arm tracking at cost 1 it
is ~1e-6: below anything a task prices. ``Controller(damping=None)`` and every spec use
it; ``damping=1e-12`` (the Controller's default) is mink's QP exactly."""
_NONE = (None, None, -1.0)
_perf_counter = time.perf_counter
_OVERFLOWING_Q = (
    "the configuration was written behind the controller's back with values whose squares "
    "overflow (|q|^2 is not finite: a quaternion of 1e308s, say); restored the last valid "
    "one (use sync() to set q)"
)
_LATCHED = "controller latched after repeated failures; call reset()"


class Controller:
    """Differential IK controller: one quadratic program per tick.

    Args:
        model: A ``qpik.Robot`` (its metadata supplies velocity limits), a
            ``mujoco.MjModel``, or a ``mink.Configuration`` (its model, and its ``q`` as
            the initial configuration unless ``q0`` is given; the controller keeps its
            own configuration and never writes the one given).
        tasks: Objectives: any ``mink.Task`` / ``BaseTask``. A flat list is one weighted
            level (the tasks weighed against each other by their costs). A list of lists
            is strict priority levels, the first highest (``[[reach], [look], [posture]]``):
            each level is optimal only among the commands that keep every higher level's
            achieved residual (``docs/priorities.md``); tasks in one level are weighted.
        limits: ``mink.Limit`` objects. ``None`` selects qpik's safe default set (joint
            position limits, joint velocity limits, floating-base velocity limit).
            ``[]`` disables limits.
        constraints: ``mink.Task`` objects enforced exactly (``J v = -gain e / dt``),
            above every priority level.
        solver: Backend name: ``"daqp"``, ``"osqp"``, ``"proxqp"``, ``"quadprog"``.
        solver_settings: Backend settings merged over qpik's defaults.
        fallback: Backends tried in order when ``solver`` fails on a tick.
        relax_constraints: When the QP with exact constraints is infeasible, solve again
            with them as objectives of cost ``relax_cost`` and report ``RELAXED``.
        relax_cost: Cost [1/m or 1/rad] of relaxed constraints.
        damping: Global Levenberg-Marquardt damping added to the Hessian diagonal
            (same meaning as ``mink.solve_ik``'s ``damping``); must be >= 0 (> 0 with
            quadprog when the tasks do not make H positive definite). Default 1e-12
            (mink's); None: qpik's floor :data:`REGULARIZATION` (every spec's default).
        q0: Initial configuration (nq,). Default: ``configuration.q`` when ``model`` is a
            ``mink.Configuration``, else the model's ``qpos0``. A ``q0`` given wins.
        strict: Raise :class:`qpik.StepFailed` instead of returning a non-OK status.
        max_dt: Largest period integrated in one tick [s]; longer ``dt`` are clamped and
            flagged as overrun.
        period: Nominal control period [s]; a tick whose wall time exceeds it is flagged.
        latch_after: Consecutive failed ticks before the controller latches
            ``FAULT_LATCHED`` (until ``reset()``).
        stuck_ticks: Consecutive ticks with the weighted error above ``stuck_error``,
            ``|v| < stuck_speed`` and some task beyond ``stuck_tolerance`` before the
            status becomes ``STUCK``; with strict levels only level 0 counts
            (``qpik.ik.control.stall``).
        stuck_speed: Velocity norm [rad/s] below which the robot counts as not moving.
        stuck_error: Weighted task error norm [cost * (m or rad)] above which the tasks
            count as unmet.
        stuck_tolerance: ``(position [m], orientation [rad])``: a task whose error is
            within these (per part: a frame task's translation and rotation, any other
            row task's error norm) has converged; a robot that stops with every task of
            its highest level within them reads OK (a converged compromise), not STUCK.
        bound_tol: Tolerance on bound and constraint residuals of a solution [rad/s].
        singularity_damping: ``(lambda_max, epsilon)``: singularity-robust damping of
            each frame task. When the smallest singular value ``sigma`` of the task's
            (unweighted) Jacobian falls below ``epsilon`` [m/rad, rad/rad], the task gets
            damped least squares with ``lambda^2 = lambda_max^2 (1 - (sigma /
            epsilon)^2)`` (Chiaverini's variable damping), added to the Hessian's diagonal
            in the task's weighted units (times its largest row cost squared). Above
            ``epsilon`` nothing changes (mink's QP exactly). ``None`` turns it off.
    """

    def __init__(
        self,
        model: Any,
        *,
        tasks: Sequence[BaseTask] | Sequence[Sequence[BaseTask]],
        limits: Sequence[mink.Limit] | None = None,
        constraints: Sequence[mink.Task] = (),
        solver: str = "native",
        solver_settings: Mapping[str, Any] | None = None,
        fallback: Sequence[str] = (),
        relax_constraints: bool = True,
        relax_cost: float = 1e3,
        damping: float | None = 1e-12,
        q0: np.ndarray | None = None,
        strict: bool = False,
        max_dt: float = 0.1,
        period: float | None = None,
        latch_after: int = 50,
        stuck_ticks: int = 100,
        stuck_speed: float = 1e-3,
        stuck_error: float = 1e-4,
        stuck_tolerance: tuple[float, float] = DEFAULT_STUCK_TOLERANCE,
        bound_tol: float = 1e-6,
        singularity_damping: tuple[float, float] | None = SINGULARITY_DAMPING,
    ) -> None:
        if isinstance(model, mink.Configuration):
            # The configuration's q is where the user's robot is: start there.
            if q0 is None:
                q0 = model.q.copy()
            model = model.model
        mj_model = getattr(model, "model", model)
        if not isinstance(mj_model, mujoco.MjModel):
            raise InvalidInput(
                "model must be a qpik.Robot, mujoco.MjModel or mink.Configuration, got "
                f"{type(model).__name__}"
            )
        self._robot = model if model is not mj_model else None
        self.model = mj_model
        self.nq, self.nv = mj_model.nq, mj_model.nv
        nv = self.nv
        self._configuration = mink.Configuration(mj_model)
        self._data = self._configuration.data
        problem = Problem.build(
            self._configuration,
            tasks=tasks,
            limits=limits,
            robot=model,
            constraints=constraints,
            damping=1e-12 if damping is None else damping,
            singularity_damping=singularity_damping,
            bound_tol=bound_tol,
            relax=relax_constraints,
            relax_cost=relax_cost,
        )
        self.problem = problem
        """The validated problem: tasks and levels, limits, constraints, tolerances."""
        self.damping, self.relax_cost = problem.damping, problem.relax_cost
        self.bound_tol, self.relax = problem.bound_tol, problem.relax
        self.singularity_damping = problem.singularity_damping
        self.tasks, self.limits = problem.tasks, problem.limits
        self.priorities = problem.priorities
        """Priority level of each task of ``tasks`` (0 highest; all 0: one weighted level)."""
        self.constraints = problem.constraints
        self.max_dt = inputs.period(max_dt)
        self.period = None if period is None else inputs.period(period)
        self.stuck_speed = inputs.nonnegative("stuck_speed", stuck_speed)
        self.stuck_error = inputs.nonnegative("stuck_error", stuck_error)
        self.stuck_tolerance = inputs.stuck_tolerance(stuck_tolerance)
        self.latch_after = inputs.count("latch_after", latch_after)
        self.stuck_ticks = inputs.count("stuck_ticks", stuck_ticks)
        self.strict = bool(strict)

        _k.warm_up()  # the compiled kernels now (or the one error saying how to build them)
        names = [solver, *fallback]
        backends: list[Backend] = [
            make_backend(n, nv, settings=solver_settings if i == 0 else None)
            for i, n in enumerate(names)
        ]
        self._recovery = Recovery(backends, problem)
        self.solver = self._recovery.primary
        self._binding = b = Binding(
            problem, backends, self._recovery, solvers=names, solver_settings=solver_settings
        )
        require_positive_definite([self.solver], self.damping, lambda: b.hessian(self.damping))
        self._commit = Commit(self._configuration, b.qp)
        log_construction_facts(mj_model, self.tasks, self.limits)
        b.allow_one_call(not self._commit.clamp_needed and not self._commit.neq)
        self._ledger = Ledger(
            latch_after=self.latch_after,
            stuck_ticks=self.stuck_ticks,
            stuck_speed=self.stuck_speed,
            stuck_error=self.stuck_error,
            max_dt=self.max_dt,
            period=self.period,
            strict=self.strict,
        )
        self._stall = StallJudge(self.tasks, self.priorities, self.stuck_tolerance)
        self._tick = TickState()
        self._levels_out: LevelOutcome | None = None
        # 1: the strict levels' native call integrates q too (nothing needed after it).
        self._commit_levels = float(not self._commit.clamp_needed and not self._commit.neq)
        self._tol2 = self.bound_tol**2 * nv  # on |x - clip(x)|^2
        self._zero_v = np.zeros(nv)
        self._info: Mapping[str, Any] = _NO_INFO  # the last fast-path solve's backend info
        self._v_prev = self._zero_v  # the last command (zero after a hold)
        self._copy_v_prev = b.qp.uses_previous_command
        self._v_shape = (nv,)
        self._clock = TickClock(self.period)
        tols = (self.damping, self._tol2, self.bound_tol)
        self._fast = FastTick.build(b, self._ledger, self._stall, self._commit, tols, self.solver)
        # The last committed or synced q (None: the fast tick's last result's q).
        self._q_good: np.ndarray | None = mj_model.qpos0.copy()
        self._q0 = mj_model.qpos0.copy() if q0 is None else self._validated_q(q0)
        self._set_q(self._q0)
        self._floor_pending = damping is None and _set_floor(self, lambda: b.hessian(0.0))

    @property
    def q(self) -> np.ndarray:
        """Current configuration (nq,), read-only view."""
        view = self._data.qpos.view()
        view.flags.writeable = False
        return view

    @property
    def configuration(self) -> mink.Configuration:
        """The ``mink.Configuration`` the tasks read (for ``set_target_from_configuration``).

        Do not write its ``qpos``; use :meth:`sync`.
        """
        return self._configuration

    @property
    def robot(self) -> Any:
        """The ``qpik.Robot`` the controller was built from, or None."""
        return self._robot

    @property
    def one_call(self) -> bool:
        """True when the usual tick runs whole in one native call (assembly, solve, check,
        integration, next kinematics): solver ``"native"``, every task and limit one the
        native tick assembles, no equality constraints in the model. Else, and on ticks
        the call hands back, the general path runs, with the same results."""
        return self._binding.one_call

    @property
    def latched(self) -> bool:
        """True while the controller holds with ``FAULT_LATCHED``."""
        return self._ledger.latched

    @property
    def overruns(self) -> int:
        """Number of ticks flagged as overrun so far."""
        return self._ledger.overruns

    def _validated_q(self, q: Any) -> np.ndarray:
        return inputs.configuration(q, self.nq, self.nv, self._commit.quat_adr.tolist())

    def _restore_point(self) -> np.ndarray:
        """The last committed or synced configuration (nq,), read-only."""
        if self._q_good is None:  # the fast tick's last result's q, made now
            self._q_good = self._fast.last.q  # type: ignore[union-attr]
        return self._q_good

    def _set_q(self, q: np.ndarray) -> None:
        self._data.qpos[:] = q
        self._configuration.update()
        self._q_good = q.copy()

    def sync(self, q: Any, *, v: Any = None) -> None:
        """Set the measured configuration (closed loop) before a step.

        Args:
            q: Measured configuration (nq,). Quaternions are normalized.
            v: Measured velocity (nv,) [rad/s or m/s], optional: the next tick's limits
                and tasks that read the previous command (``qpik.AccelerationLimit``,
                ``qpik.AccelerationTask``) start from it instead of the last command.

        Raises:
            InvalidInput: Wrong shape of ``q`` or ``v``.
            InvalidState: Non-finite entries or a zero quaternion; the state is unchanged.
        """
        q_ok = self._validated_q(q)
        v_ok = None if v is None else inputs.measured_velocity(v, self.nv)
        self._set_q(q_ok)
        if v_ok is not None:
            self._v_prev = v_ok

    def reset(self, q: Any = None) -> None:
        """Clear the latched fault, the failure counters and warm starts.

        Args:
            q: Optional new configuration (nq,); default: keep the current one.
        """
        if q is not None:
            self.sync(q)
        self._ledger.reset()
        self._v_prev = self._zero_v
        self._recovery.reset()
        if self._binding.hierarchy is not None:
            self._binding.hierarchy.reset()

    def step(self, *, dt: float | None = None, t: float | None = None) -> StepResult:
        """Run one tick: validate, assemble, solve, check, integrate, report.

        Args:
            dt: Control period in [s] (clamped to ``max_dt``). May be omitted when ``t``
                is given after the first tick.
            t: Timestamp of this tick in [s] (for example ``time.monotonic()``). When
                given, ``dt`` defaults to the time since the previous timestamped tick (on
                the first one, ``dt`` or the controller's ``period`` is used). Timestamps
                must increase strictly.

        Returns:
            The tick's :class:`StepResult`. ``result.status.moves`` tells whether the
            configuration advanced.

        Raises:
            InvalidInput: ``dt`` not positive and finite, ``t`` not increasing, or a task
                target is malformed.
            StepFailed: With ``strict=True``, when the status is not OK (the tick then
                commits nothing).
        """
        t_start = _perf_counter()
        if t is not None:  # validate
            dt = self._clock.dt(t, dt)
        if not (type(dt) is float and _MIN_PERIOD <= dt <= self.max_dt):  # the usual
            dt = inputs.period(dt)
        overrun = dt > self.max_dt
        fast = self._fast
        if (
            fast is not None
            and not overrun
            and not self._ledger.latched
            and (done := fast.step(dt, t_start, self._q_good)) is not None
        ):
            self._q_good = None  # the fast tick's result.q, made when needed
            return done
        tick = self._tick
        tick.start(self.max_dt if overrun else dt, t_start, overrun)
        if self._ledger.latched:  # holds without counting another failure
            tick.status = Status.FAULT_LATCHED
            return self._report(tick, _LATCHED, self._binding.qp.error_spec())
        b = self._binding
        if b.switchable:  # a contact activated or released: assemble anew
            b.follow()
        qp = b.qp
        self._levels_out = None
        code = self._assemble(qp, tick)  # the usual tick: the whole tick in one native call
        if code == Outcome.COMMITTED:
            return self._advanced(qp, tick, self._restore_point())
        if code == Outcome.NONFINITE_STEP:
            return self._hold(tick, Status.SOLVER_ERROR, NONFINITE_STEP)
        # The general path (or a tick the native call handed back): the QP is in place.
        if _overflows(self._data.qpos):  # finite entries written behind our back
            self._commit.rollback(self._restore_point())
            return self._hold(tick, Status.INVALID_STATE, _OVERFLOWING_Q)
        if not (qp.finite if qp.finite_flag_is_complete else qp.is_finite()):
            return self._hold_non_finite(qp, tick)
        tick.status = Status.LIMIT_VIOLATION if qp.limit_violation else Status.OK
        if qp.command_relaxed and tick.status is Status.OK:
            tick.status = Status.RELAXED  # a bound from the previous command gave way
        levels = b.hierarchy
        if levels is not None and (
            out := all_levels(levels, qp, tick, self._commit_levels, self.solver)
        ):
            self._levels_out, self._info = out, _NO_INFO  # in one native call
            if out.committed:  # ... which integrated q too
                return self._advanced(qp, tick, self._restore_point())
        if self._levels_out is None and (held := self._solve(qp, tick)) is not None:
            return held  # no command from the fast solve and check, nor the fallback
        if levels is not None and self._levels_out is None:
            self._levels_out = lower_levels(levels, qp, tick)  # in the higher levels' freedom
        return self._integrate(qp, tick)

    def _assemble(self, qp: Assembler, tick: TickState) -> int:
        """The one native call (assembly, solve, check, integration, kinematics) on the
        one-call path, else the assembly alone. Returns the native call's outcome
        (``Outcome.COMMITTED``: q and its kinematics are the new ones), or -1."""
        if self._fast is not None and self._fast.pending is not None:
            return self._fast.resume(tick)  # its native call did not commit
        try:
            if self._binding.one_call and not self._floor_pending:
                v = np.empty(self._v_shape)
                code, iters, solve_time, v_norm2, active = qp.step_native(
                    tick.dt, self.damping, v, self._tol2, self.bound_tol, self._v_prev
                )
                if code == Outcome.COMMITTED:
                    self._info = MappingProxyType({"active": active})
                    tick.status = Status.RELAXED if qp.command_relaxed else Status.OK
                    tick.solved(v, v_norm2, solve_time, iters, self.solver)
                elif code == Outcome.NONFINITE_STEP:
                    tick.solve_time, tick.iterations = solve_time, iters
                return int(code)
            qp.assemble(tick.dt, self.damping, self._v_prev)
            self._floor_pending = self._floor_pending and _set_floor(self, lambda: qp.H)
            if qp.A is not None:
                qp.assemble_equalities(tick.dt)
        except mink.MinkError as err:
            raise InvalidInput(f"a mink task or limit failed to evaluate: {err}") from err
        except (ValueError, TypeError, IndexError) as err:
            # A task or limit that cannot evaluate on this model (mink's equality task on
            # a tendon equality, say): a programming error, named, not a foreign type.
            raise InvalidInput(
                f"a task or limit failed to evaluate on this model: {type(err).__name__}: {err}"
            ) from err
        return -1

    def _solve(self, qp: Assembler, tick: TickState) -> StepResult | None:
        """The command into ``tick``: the primary backend's answer on the fast path (no
        joint out of range, no exact constraints), else the graded fallback's; None, or
        the hold when there is no command."""
        fast = not qp.limit_violation and qp.A is None
        v, res, v_norm2 = self._binding.solve_fast(self._tol2, self.bound_tol) if fast else _NONE
        if v is not None and res is not None:
            self._info = res.info
            tick.solved(v, v_norm2, res.solve_time, res.iterations, self.solver)
            return None
        rec = self._recovery.recover(qp, tick.dt, tick.status, res, fast=fast, v_prev=self._v_prev)
        tick.recovered = rec
        if rec.velocity is None:
            return self._hold(tick, rec.status, rec.message)
        tick.status = rec.status
        tick.solved(rec.velocity, -1.0, rec.solve_time, rec.iterations, rec.backend)
        return None

    def _integrate(self, qp: Assembler, tick: TickState) -> StepResult:
        """Commit the tick's command (all or nothing, :class:`Commit`) and report."""
        q_prev = self._restore_point()
        assert tick.v is not None
        failure = self._commit.integrate(qp, tick.v, tick.dt, q_prev)
        if failure is not None:
            return self._hold(tick, *failure, keep_solve=True)
        return self._advanced(qp, tick, q_prev)

    def _advanced(self, qp: Assembler, tick: TickState, q_prev: np.ndarray) -> StepResult:
        """After the configuration advanced (q and its kinematics are the new ones): stall
        detection and the report; rolled back to ``q_prev`` on any exception (a strict
        controller that raises here commits nothing)."""
        try:
            # Stall detection: the tasks (posture and damping rows excluded, they are
            # regularization) keep an error while the robot no longer moves.
            b = self._binding
            r = b.r_task if b.stall_rows is None else qp.r[b.stall_rows]
            v = tick.v
            assert v is not None
            v_norm2 = tick.v_norm2 if tick.v_norm2 >= 0.0 else v.dot(v)
            dt = tick.dt
            tick.status = self._ledger.moved(
                tick.status, v_norm2, r.dot(r) * dt * dt, self._stall, qp
            )
            return self._report(tick, qp.command_message, qp.error_spec())
        except BaseException:
            self._commit.rollback(q_prev)
            raise

    def _hold_non_finite(self, qp: Assembler, tick: TickState) -> StepResult:
        """Hold on a non-finite QP; restore a corrupted configuration."""
        source = qp.describe_non_finite()
        if not _finite_norm(self._data.qpos):
            self._commit.rollback(self._restore_point())
            source += "; restored the last valid configuration (use sync() to set q)"
        return self._hold(tick, Status.INVALID_STATE, f"the QP has non-finite entries: {source}")

    def _hold(
        self, tick: TickState, status: Status, message: str, *, keep_solve: bool = False
    ) -> StepResult:
        """Hold: zero velocity, q unchanged; count the failure (and latch). The solve's
        time and iterations stay in the record when it ran (``keep_solve``, or a
        fallback's outcome)."""
        qpos = self._data.qpos
        if not _finite_norm(qpos):
            # q was corrupted past sync() (its NaN reached only the bounds): hold at the
            # last valid configuration, never report a non-finite one.
            source = self._binding.qp.describe_non_finite()
            self._commit.rollback(self._restore_point())
            status = Status.INVALID_STATE
            message = (
                f"the configuration is not finite: {source}; restored the last valid one "
                f"(use sync() to set q); {message}"
            )
        message = self._ledger.failed(message)
        rec = tick.recovered
        if rec is not None and not keep_solve:
            tick.solve_time, tick.iterations = rec.solve_time, rec.iterations
        tick.v, tick.status = None, status
        return self._report(tick, message, self._binding.qp.error_spec())

    def _report(
        self, tick: TickState, message: str, errors: tuple[slice | np.ndarray, ...]
    ) -> StepResult:
        """The tick's StepResult (``tick.v`` None: the tick held); the overrun, the
        status log and strict mode."""
        qp = self._binding.qp
        v = tick.v
        moved = v is not None
        status = tick.status
        tick_time = time.perf_counter() - tick.t_start
        overrun = self._ledger.overran(tick.overrun, tick_time)
        recovered, levels = tick.recovered, self._levels_out
        attempts: tuple[Any, ...] = ()
        unmet: tuple[str, ...] = ()
        if recovered is not None or levels is not None:
            message, attempts, unmet = outcomes(message, recovered, levels if moved else None)
        q = self._data.qpos.copy()
        q.flags.writeable = False  # also the restore point: nobody may write into it
        q_start = self._restore_point()
        if v is not None:
            self._q_good = q  # also the restore point, should q be corrupted
            self._v_prev = v.copy() if self._copy_v_prev else v
        else:
            self._v_prev = self._zero_v
        telemetry = self._binding.telemetry
        result = StepResult(
            status=status,
            velocity=v if v is not None else self._zero_v.copy(),
            q=q,
            dt=tick.dt,
            solve_time=tick.solve_time,
            tick_time=tick_time,
            iterations=tick.iterations,
            backend=tick.backend,
            errors=errors,
            telemetry=telemetry,
            snapshot=telemetry.snapshot(),
            moved=moved,
            ranges=self._commit.ranges,
            backend_info=self._info if recovered is None and moved else _NO_INFO,
        )
        if self._binding.hierarchy is not None:
            result.set_levels(self.priorities, levels.residuals if levels and moved else None)
        # The usual tick leaves the rest at their defaults (fewer keywords: faster).
        if overrun or message or recovered is not None or qp.A is not None or attempts:
            result.overrun = overrun
            result.message = message
            result.unmet_constraints = unmet
            result.attempts = attempts
            result.constraint_errors = qp.constraint_errors() if qp.A is not None else ()
        if self.strict or status is not self._ledger.last_status:
            cause = self._recovery.cause if not moved else None
            self._ledger.close(
                status, message, result, qp, cause, lambda: self._commit.violation_detail(q_start)
            )
        return result


def _overflows(q: np.ndarray) -> bool:
    """Every entry of ``q`` is finite but ``|q|^2`` is not (a NaN or an infinity is the
    non-finite hold's case, with its own message)."""
    return not _finite_norm(q) and bool(np.isfinite(q).all())


def _finite_norm(q: np.ndarray) -> bool:
    """``|q|^2`` is finite (the rule the native tick applies too), without numpy's overflow
    warning (an overflow is the answer here, not an accident)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return math.isfinite(q.dot(q))

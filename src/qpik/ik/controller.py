"""The controller: one QP per tick from mink tasks and limits.

``Controller.step`` runs validate -> assemble -> solve -> check -> integrate -> commit.
Runtime faults (infeasible QP, backend failure, non-finite or out-of-bounds solution)
are returned as a :class:`~qpik.Status` with a zero velocity and the configuration left
unchanged; programming errors raise at construction or in the setter.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import mink
import mujoco
import numpy as np
from mink.tasks import BaseTask

from .._errors import (
    InvalidInput,
    InvalidState,
    ModelError,
    ModelMismatch,
    NotWithinLimits,
    QpikError,
    SolverError,
    StepFailed,
)
from .._status import Status
from ..model.robot import model_fingerprint
from .backends.base import Backend, BackendOutcome, BackendResult
from .backends.registry import make_backend
from .limits import default_limits, robot_limit_facts
from .qp import kernels as _k
from .qp.assembler import Assembler

_log = logging.getLogger("qpik")

_OK_INFO = (Status.OK, "")
_F64 = np.dtype(np.float64)
_SolveOutcome = tuple[
    "np.ndarray | None",
    "tuple[Status, str]",
    float,
    int,
    str,
    "tuple[tuple[str, Status, str], ...]",
]
"""(velocity or None, (status, message) of the last failure, solve time [s], iterations,
backend name, failed attempts) of a solve through the backend chain."""
_FREE = mujoco.mjtJoint.mjJNT_FREE
_BALL = mujoco.mjtJoint.mjJNT_BALL


class StepResult:
    """Outcome of one control tick.

    Attributes:
        status: What happened (:class:`qpik.Status`).
        velocity: Commanded velocity (nv,) in [rad/s] / [m/s]; zeros when the tick holds.
        q: Configuration (nq,) after the tick (unchanged when the tick holds). Treat it as
            read-only: the controller keeps it to restore a corrupted configuration.
        dt: Period actually integrated [s] (clamped to ``max_dt``).
        solve_time: Wall time of the backend call(s) [s].
        tick_time: Wall time of the whole step [s].
        iterations: Backend iterations (active-set changes or ADMM iterations).
        backend: Name of the backend that produced the command ("" when none did).
        task_errors: Unweighted error vector of each task, in task order, at the start of
            the tick (frame tasks: body twist [m, rad]; CoM: [m]; posture: [rad]).
        constraint_errors: Error vector of each exact constraint at the start of the tick.
        active_bounds: Indices of dofs whose velocity sits on a bound (within 1e-9).
        sigma_min: Smallest singular value of the stacked weighted task Jacobian.
        progress: Fraction of the requested task correction the command achieves
            (1 = all of it; near 0 = no progress, as at a singular or unreachable target).
        limit_margin: Smallest distance [rad or m] of a limited joint to its range in ``q``
            (negative: outside).
        overrun: True when ``dt`` exceeded ``max_dt`` or the tick exceeded ``period``.
        message: Human-readable detail for non-OK statuses.
        unmet_constraints: Exact constraints the command does not meet (RELAXED: those
            whose residual exceeds ``bound_tol``; INFEASIBLE: those the diagnostic solve
            could not meet), as ``"constraints[i] (TaskType)"``.
        attempts: The fallback chain's failures on this tick, in order, as
            ``(backend, status, message)``; empty when the first backend succeeded.
    """

    __slots__ = (
        "_active",
        "_block",
        "_errors",
        "_layout",
        "_margin",
        "_ranges",
        "_sigma_min",
        "_snap",
        "_task_errors",
        "attempts",
        "backend",
        "constraint_errors",
        "dt",
        "iterations",
        "message",
        "overrun",
        "q",
        "solve_time",
        "status",
        "tick_time",
        "unmet_constraints",
        "velocity",
    )

    def __init__(
        self,
        status: Status,
        velocity: np.ndarray,
        q: np.ndarray,
        dt: float,
        solve_time: float,
        tick_time: float,
        iterations: int,
        backend: str,
        errors: tuple[slice | np.ndarray, ...],
        constraint_errors: tuple[np.ndarray, ...],
        overrun: bool,
        message: str,
        unmet_constraints: tuple[str, ...],
        snap: np.ndarray,
        moved: bool,
        layout: tuple[int, int, int, int],
        ranges: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        attempts: tuple[tuple[str, Status, str], ...] = (),
    ) -> None:
        self.status = status
        self.velocity = velocity
        self.q = q
        self.dt = dt
        self.solve_time = solve_time
        self.tick_time = tick_time
        self.iterations = iterations
        self.backend = backend
        self._errors = errors
        self._snap = snap
        self._task_errors: tuple[np.ndarray, ...] | None = None
        self.constraint_errors = constraint_errors
        self.overrun = overrun
        self.message = message
        self.unmet_constraints = unmet_constraints
        self._block = snap if moved else None
        self._layout = layout
        self._ranges = ranges
        self.attempts = attempts
        self._active: np.ndarray | None = None
        self._sigma_min: float | None = None
        self._margin: float | None = None

    @property
    def progress(self) -> float:
        """Fraction of the requested task correction this tick's command achieves:
        ``-(r . W v) / (r . r)`` over the task rows (posture and damping excluded), with
        ``W`` the weighted task Jacobian and ``r`` the weighted error per second. 1 is
        all of it; about 0 no progress (singular or unreachable target); negative when
        other objectives (posture) pull against the tasks. 1.0 when the tasks are met or
        the tick held. Computed lazily."""
        if self._block is None:
            return 1.0
        k, nv, _, task_rows = self._layout
        W = self._block[: task_rows * nv].reshape(task_rows, nv)
        r = self._block[k * nv : k * nv + task_rows]
        e2 = float(r.dot(r))
        if e2 * self.dt * self.dt <= 1e-16:
            return 1.0
        return -float(r.dot(W @ self.velocity)) / e2

    @property
    def limit_margin(self) -> float:
        """Smallest distance [rad or m] of a limited hinge/slide joint to its range in
        ``q`` (negative: outside; ``inf`` when no joint is limited). Computed lazily."""
        if self._margin is None:
            r = self._ranges
            if r is None or not len(r[0]):
                self._margin = math.inf
            else:
                qa = self.q[r[0]]
                self._margin = float(min((qa - r[1]).min(), (r[2] - qa).min()))
        return self._margin

    @property
    def ok(self) -> bool:
        """True when ``status`` is ``Status.OK``."""
        return self.status is Status.OK

    @property
    def sigma_min(self) -> float:
        """Smallest singular value of the stacked cost-weighted task Jacobian (rows of the
        frame, relative-frame, CoM and other residual tasks with non-zero cost; posture
        and damping excluded).
        Computed on first access. ``nan`` when there are no such rows."""
        if self._sigma_min is None:
            W = None
            if self._block is not None:
                _, nv, _, task_rows = self._layout
                W = self._block[: task_rows * nv].reshape(task_rows, nv)
                # Rows of zero cost (a position-only frame task's orientation) are not
                # part of the task: they would make every sigma_min zero.
                W = W[np.abs(W).max(axis=1) > 0.0]
            if W is None or W.shape[0] == 0:
                self._sigma_min = math.nan
            else:
                self._sigma_min = float(np.linalg.svd(W, compute_uv=False)[-1])
        return self._sigma_min

    @property
    def active_bounds(self) -> np.ndarray:
        """Indices of dofs whose velocity sits on a bound (within 1e-9) [computed lazily]."""
        if self._active is None:
            if self._block is None:
                self._active = np.zeros(0, dtype=np.intp)
            else:
                k, nv, nb, _ = self._layout
                ub = self._block[k * nv + k : k * nv + k + nv]
                lb = self._block[k * nv + k + nb : k * nv + k + nb + nv]
                v = self.velocity
                self._active = np.flatnonzero((v <= lb + 1e-9) | (v >= ub - 1e-9))
        return self._active

    @property
    def task_errors(self) -> tuple[np.ndarray, ...]:
        """Unweighted error vector of each task, in task order, at the start of the tick
        (frame tasks: body twist [m, rad]; CoM: [m]; posture: [rad]). Read-only views."""
        if self._task_errors is None:
            snap = self._snap
            errs = tuple(snap[e] if type(e) is slice else e for e in self._errors)
            for e in errs:
                e.flags.writeable = False
            self._task_errors = errs
        return self._task_errors

    @property
    def task_error_norms(self) -> tuple[float, ...]:
        """Euclidean norm of each task error."""
        return tuple(float(np.linalg.norm(e)) for e in self.task_errors)

    def __repr__(self) -> str:
        return (
            f"StepResult(status={self.status.name}, |v|={np.linalg.norm(self.velocity):.3g}, "
            f"tick={self.tick_time * 1e6:.1f}us, backend={self.backend!r})"
        )


def _check_dt(dt: Any) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise InvalidInput(f"dt must be a number in [s], got {dt!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidInput(f"dt must be positive and finite in [s], got {value}")
    return value


class Controller:
    """Differential IK controller: one quadratic program per tick.

    Args:
        model: A ``qpik.Robot`` (its metadata supplies velocity limits) or a
            ``mujoco.MjModel``.
        tasks: Objectives: any ``mink.Task`` / ``BaseTask``.
        limits: ``mink.Limit`` objects. ``None`` selects qpik's safe default set (joint
            position limits, joint velocity limits, floating-base velocity limit).
            ``[]`` disables limits.
        constraints: ``mink.Task`` objects enforced exactly (``J v = -gain e / dt``).
        solver: Backend name: ``"daqp"``, ``"osqp"``, ``"proxqp"``, ``"quadprog"``.
        solver_settings: Backend settings merged over qpik's defaults.
        fallback: Backends tried in order when ``solver`` fails on a tick.
        relax_constraints: When the QP with exact constraints is infeasible, solve again
            with them as objectives of cost ``relax_cost`` and report ``RELAXED``.
        relax_cost: Cost [1/m or 1/rad] of relaxed constraints.
        damping: Global Levenberg-Marquardt damping added to the Hessian diagonal
            (same meaning as ``mink.solve_ik``'s ``damping``); must be >= 0 (> 0 with
            quadprog when the tasks do not make H positive definite).
        q0: Initial configuration (nq,). Default: the model's ``qpos0``.
        strict: Raise :class:`qpik.StepFailed` instead of returning a non-OK status.
        max_dt: Largest period integrated in one tick [s]; longer ``dt`` are clamped and
            flagged as overrun.
        period: Nominal control period [s]; a tick whose wall time exceeds it is flagged.
        latch_after: Consecutive failed ticks before the controller latches
            ``FAULT_LATCHED`` (until ``reset()``).
        stuck_ticks: Consecutive ticks with the tasks' weighted error above
            ``stuck_error`` while ``|v| < stuck_speed`` before the status becomes
            ``STUCK`` (a far, unreachable or singular target: the robot stalls short).
        stuck_speed: Velocity norm [rad/s] below which the robot counts as not moving.
        stuck_error: Weighted task error norm [cost * (m or rad)] above which the tasks
            count as unmet.
        bound_tol: Tolerance on bound and constraint residuals of a solution [rad/s].
    """

    def __init__(
        self,
        model: Any,
        *,
        tasks: Sequence[BaseTask],
        limits: Sequence[mink.Limit] | None = None,
        constraints: Sequence[mink.Task] = (),
        solver: str = "daqp",
        solver_settings: Mapping[str, Any] | None = None,
        fallback: Sequence[str] = (),
        relax_constraints: bool = True,
        relax_cost: float = 1e3,
        damping: float = 1e-12,
        q0: np.ndarray | None = None,
        strict: bool = False,
        max_dt: float = 0.1,
        period: float | None = None,
        latch_after: int = 50,
        stuck_ticks: int = 100,
        stuck_speed: float = 1e-3,
        stuck_error: float = 1e-4,
        bound_tol: float = 1e-6,
    ) -> None:
        mj_model = getattr(model, "model", model)
        if not isinstance(mj_model, mujoco.MjModel):
            raise InvalidInput(
                f"model must be a qpik.Robot or mujoco.MjModel, got {type(model).__name__}"
            )
        if mj_model.nv == 0:
            raise ModelError("the model has no degrees of freedom: nothing to control")
        _check_model_ranges(mj_model)
        self._robot = model if model is not mj_model else None
        self.model = mj_model
        nq, nv = mj_model.nq, mj_model.nv
        self.nq, self.nv = nq, nv
        if isinstance(tasks, (BaseTask, str)) or not isinstance(tasks, Sequence):
            raise InvalidInput("tasks must be a sequence of mink tasks")
        if not tasks:
            raise InvalidInput("tasks is empty: give at least one task")
        self.damping = _nonneg("damping", damping)
        self.relax_cost = _nonneg("relax_cost", relax_cost)
        self.max_dt = _check_dt(max_dt)
        self.period = None if period is None else _check_dt(period)
        self.bound_tol = _nonneg("bound_tol", bound_tol)
        self.stuck_speed = _nonneg("stuck_speed", stuck_speed)
        self.stuck_error = _nonneg("stuck_error", stuck_error)
        for name, val in (("latch_after", latch_after), ("stuck_ticks", stuck_ticks)):
            if not isinstance(val, int) or val < 1:
                raise InvalidInput(f"{name} must be an int >= 1, got {val!r}")
        self.latch_after = latch_after
        self.stuck_ticks = stuck_ticks
        self.strict = bool(strict)
        self.relax = bool(relax_constraints)

        self._configuration = mink.Configuration(mj_model)
        self._data = self._configuration.data
        if limits is None:
            vel, free = robot_limit_facts(model)
            limits = default_limits(mj_model, velocity_limits=vel, free_joint_velocity_limit=free)
        self.tasks = tuple(tasks)
        self.limits = tuple(limits)
        self.constraints = tuple(constraints)
        _check_limit_models(mj_model, self.limits)
        self._qp = Assembler(
            self._configuration, tasks=self.tasks, limits=self.limits, constraints=self.constraints
        )
        self._relaxed_qp: Assembler | None = None

        names = [solver, *fallback]
        self._backends: list[Backend] = [
            make_backend(n, nv, settings=solver_settings if i == 0 else None)
            for i, n in enumerate(names)
        ]
        self.solver = _bname(self._backends[0])
        if self.damping == 0.0 and self.solver == "quadprog" and not self._hessian_is_pd():
            raise InvalidInput(
                "quadprog needs a positive-definite Hessian: these tasks give a singular one "
                "with damping=0; set damping > 0 (e.g. 1e-12) or add a posture task"
            )

        # Joint bookkeeping.
        jt = mj_model.jnt_type
        # int(): a pybind enum compares unequal to a numpy int inside ``in (...)``.
        free, ball = int(_FREE), int(_BALL)
        self._quat_adr = np.array(
            [
                a + (3 if int(t) == free else 0)
                for t, a in zip(jt, mj_model.jnt_qposadr, strict=True)
                if int(t) in (free, ball)
            ],
            dtype=np.intp,
        )
        lim = mink.ConfigurationLimit(mj_model)
        self._lim_dofs = np.asarray(lim.indices, dtype=np.intp)
        qadr = self._qp._qadr_of_dof[self._lim_dofs] if len(self._lim_dofs) else np.zeros(0, int)
        self._lim_qadr = np.asarray(qadr, dtype=np.intp)
        self._lim_lo = mj_model.jnt_range[mj_model.dof_jntid[self._lim_dofs], 0].copy()
        self._lim_hi = mj_model.jnt_range[mj_model.dof_jntid[self._lim_dofs], 1].copy()
        self._lim_names = [mj_model.joint(int(mj_model.dof_jntid[d])).name for d in self._lim_dofs]
        _log_construction_facts(mj_model, self.tasks, self.limits)

        # Position limits in the QP keep integrated joints in range by construction
        # (dq <= gain * (q_max - q)); clamp explicitly only when some limited joint is
        # not covered by the QP's position box.
        covered = set(self._qp._pos_dofs.tolist())
        self._clamp_needed = not set(self._lim_dofs.tolist()) <= covered
        self._neq = int(mj_model.neq)
        self._tol2 = self.bound_tol**2 * nv
        self._stuck_e2 = self.stuck_error**2
        self._stuck_v2 = self.stuck_speed**2
        self._zero_v = np.zeros(nv)
        self._bindings: dict[int, list[Any]] = {}
        self._primary = self._bound(self._qp)[0]
        self._layout = (*self._qp.layout, self._qp.task_rows)
        self._r_task = self._qp.r[: self._qp.task_rows]
        self._need_backup = not bool(np.isfinite(self._qp._vel_hi).all())
        # Without dense task terms, general limit rows or equality rows, the kernel's own
        # finiteness flag covers the whole QP.
        qp0 = self._qp
        self._plain_checks = not (qp0._other_terms or qp0._has_dynamic_rows or qp0.A is not None)
        # The clamp needs the old configuration too.
        self._backup = self._need_backup or self._clamp_needed
        self._v_shape = (nv,)
        self._no_rows, self._no_rhs = np.zeros((0, nv)), np.zeros(0)
        self._ranges = (self._lim_qadr, self._lim_lo, self._lim_hi)
        self._fail_count = 0
        self._latched = False
        self._last_status: Status | None = None
        self._stuck_count = 0
        self._overruns = 0
        self._last_overrun = False
        self._t_prev: float | None = None
        self._cause: BaseException | None = None  # exception behind the last failure
        self._q_good = mj_model.qpos0.copy()  # last committed or synced q

        self._q0 = mj_model.qpos0.copy() if q0 is None else self._validated_q(q0)
        self._set_q(self._q0)

    # ------------------------------------------------------------------ properties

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
    def latched(self) -> bool:
        """True while the controller holds with ``FAULT_LATCHED``."""
        return self._latched

    @property
    def overruns(self) -> int:
        """Number of ticks flagged as overrun so far."""
        return self._overruns

    # ------------------------------------------------------------------ state

    def _validated_q(self, q: Any) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            hint = ""
            if arr.shape == (self.nv,) and self.nq != self.nv:
                hint = f" (this looks like a velocity: the model's nq = {self.nq}, nv = {self.nv})"
            raise InvalidInput(f"q has shape {arr.shape}, expected (nq={self.nq},){hint}")
        if not np.all(np.isfinite(arr)):
            idx = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise InvalidState(f"q[{idx}] = {arr[idx]} is not finite")
        arr = arr.copy()
        for a in self._quat_adr:
            quat = arr[a : a + 4]
            norm = float(np.linalg.norm(quat))
            if norm < 1e-9:
                raise InvalidState(f"quaternion q[{a}:{a + 4}] has norm {norm:.3g} < 1e-9")
            quat /= norm
        return arr

    def _set_q(self, q: np.ndarray) -> None:
        self._data.qpos[:] = q
        self._configuration.update()
        self._q_good = q.copy()

    def _restore_good_q(self) -> None:
        """Put back the last committed (or synced) configuration and its kinematics."""
        self._rollback(self._q_good)

    def sync(self, q: Any) -> None:
        """Set the measured configuration (closed loop) before a step.

        Args:
            q: Measured configuration (nq,). Quaternions are normalized.

        Raises:
            InvalidInput: Wrong shape.
            InvalidState: Non-finite entries or a zero quaternion; the state is unchanged.
        """
        self._set_q(self._validated_q(q))

    def reset(self, q: Any = None) -> None:
        """Clear the latched fault, the failure counters and warm starts.

        Args:
            q: Optional new configuration (nq,); default: keep the current one.
        """
        if q is not None:
            self.sync(q)
        self._latched = False
        self._fail_count = 0
        self._stuck_count = 0
        self._last_status = None
        for backend in self._backends:
            backend.reset()

    def _hessian_is_pd(self) -> bool:
        try:
            self._qp.assemble(1.0, self.damping)
        except Exception:
            return True  # targets not set yet; the backend reports it later
        try:
            np.linalg.cholesky(self._qp.H)
        except np.linalg.LinAlgError:
            return False
        return True

    # ------------------------------------------------------------------ step

    def step(self, *, dt: float | None = None, t: float | None = None) -> StepResult:
        """Run one tick: assemble, solve, check, integrate, commit.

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
        t_start = time.perf_counter()
        if t is not None:
            dt = self._dt_from_timestamp(t, dt)
        if not (type(dt) is float and 0.0 < dt <= self.max_dt):  # fast path for the usual
            dt = _check_dt(dt)
        overrun = dt > self.max_dt
        if overrun:
            dt = self.max_dt
        if self._latched:
            return self._finish(
                Status.FAULT_LATCHED,
                None,
                dt,
                t_start,
                0.0,
                0,
                "",
                overrun,
                "controller latched after repeated failures; call reset()",
            )
        qp = self._qp
        try:
            qp.assemble(dt, self.damping)
            if qp.A is not None:
                qp.assemble_equalities(dt)
        except mink.MinkError as err:
            raise InvalidInput(f"a mink task or limit failed to evaluate: {err}") from err
        if not (qp.finite if self._plain_checks else self._problem_finite(qp)):
            source = self._non_finite_source(qp)
            if not math.isfinite(self._data.qpos.dot(self._data.qpos)):
                self._restore_good_q()
                source += "; restored the last valid configuration (use sync() to set q)"
            return self._fail(
                Status.INVALID_STATE,
                dt,
                t_start,
                0.0,
                0,
                overrun,
                f"the QP has non-finite entries: {source}",
            )
        status = Status.LIMIT_VIOLATION if qp.limit_violation else Status.OK
        # Fast path: the primary backend's answer, checked (finite, right shape, inside
        # the bounds and rows); anything else goes through the graded fallback.
        v = None
        vv = -1.0  # |v|^2 when the fast path computed it
        extra = None  # (attempts, unmet constraints, message) of a recovered tick
        if not qp.limit_violation and qp.A is None:
            try:
                res = self._primary()
            except Exception as err:  # the graded fallback below reports it
                res = None
                self._cause = err
            if res is not None and res.found:
                x = res.x
                if (
                    type(x) is np.ndarray
                    and x.shape == self._v_shape
                    and x.dtype is _F64
                    and (fl := x.flags).c_contiguous
                    and fl.writeable  # the kernels' compiled argument types
                ):
                    xc = np.empty(self._v_shape)
                    G, h = (self._no_rows, self._no_rhs) if qp.G is None else (qp.G, qp.h)
                    dev, vv, excess, hmax = _k.check_solution(x, qp.lb, qp.ub, xc, G, h)
                    tol = self.bound_tol
                    if dev <= self._tol2 and (excess <= tol or excess <= tol * (1.0 + hmax)):
                        v = xc
                        solve_time, iters, backend_name = (
                            res.solve_time,
                            res.iterations,
                            self.solver,
                        )
        else:
            res = None
        if v is None:
            vv = -1.0
            out = self._recover(qp, dt, t_start, overrun, status, res)
            if type(out) is StepResult:
                return out  # held
            v, status, solve_time, iters, backend_name, extra = out

        # Integrate on the manifold in place. The commit either completes (new q and its
        # kinematics) or, on any exception (KeyboardInterrupt included), is rolled back to
        # the configuration the tick started from (``_q_good``, kept without a copy).
        qpos = self._data.qpos
        q_old = qpos.copy() if self._backup or qp.limit_violation else qpos
        q_prev = self._q_good
        try:
            mujoco.mj_integratePos(self.model, qpos, v, dt)
            if self._clamp_needed or qp.limit_violation:
                self._clamp(qpos, q_old)
            # With every dof bounded, a checked v cannot make q non-finite.
            if self._need_backup and not math.isfinite(qpos.dot(qpos)):
                qpos[:] = q_old
                bad_q = not math.isfinite(q_old.dot(q_old))
                if bad_q:
                    self._restore_good_q()
                return self._fail(
                    Status.INVALID_STATE if bad_q else Status.SOLVER_ERROR,
                    dt,
                    t_start,
                    solve_time,
                    iters,
                    overrun,
                    "the configuration was not finite (written directly into the "
                    "configuration's data?); restored the last valid one (use sync())"
                    if bad_q
                    else "integration produced a non-finite configuration",
                    extra=extra,
                )

            # Stall detection: the tasks (posture and damping rows excluded, they are
            # regularization) keep an error while the robot no longer moves.
            r = self._r_task
            if vv < 0.0:
                vv = v.dot(v)
            if vv < self._stuck_v2 and r.dot(r) * dt * dt > self._stuck_e2:
                self._stuck_count += 1
                if self._stuck_count >= self.stuck_ticks and status is Status.OK:
                    status = Status.STUCK
            else:
                self._stuck_count = 0

            # Commit: kinematics of the new configuration for the next tick and the
            # tasks. A configuration that started in range stays in range (position box,
            # clip); one that started outside is checked again next tick.
            errors = qp.error_spec()
            mujoco.mj_kinematics(self.model, self._data)
            mujoco.mj_comPos(self.model, self._data)
            if self._neq:
                mujoco.mj_makeConstraint(self.model, self._data)
            self._fail_count = 0
            if (
                status is Status.OK
                and self._last_status is Status.OK
                and extra is None
                and qp.A is None
                and not overrun
                and not self._last_overrun
            ):
                # The usual tick: what _finish does, without the branches it cannot take.
                tick_time = time.perf_counter() - t_start
                if self.period is None or tick_time <= self.period:
                    q = qpos.copy()
                    self._q_good = q
                    return StepResult(
                        status,
                        v,
                        q,
                        dt,
                        solve_time,
                        tick_time,
                        iters,
                        backend_name,
                        errors,
                        (),
                        False,
                        "",
                        (),
                        qp.telemetry(),
                        True,
                        self._layout,
                        self._ranges,
                    )
            # Inside the try: a strict controller that raises here commits nothing.
            return self._finish(
                status,
                v,
                dt,
                t_start,
                solve_time,
                iters,
                backend_name,
                overrun,
                "",
                errors=errors,
                extra=extra,
            )
        except BaseException:
            self._rollback(q_prev)
            raise

    def _dt_from_timestamp(self, t: Any, dt: Any) -> Any:
        try:
            now = float(t)
        except (TypeError, ValueError):
            raise InvalidInput(f"t must be a timestamp in [s], got {t!r}") from None
        if not math.isfinite(now):
            raise InvalidInput(f"t must be finite, got {now}")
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

    def _rollback(self, q_old: np.ndarray) -> None:
        """Restore ``q_old`` and its kinematics after an interrupted commit."""
        self._data.qpos[:] = q_old
        mujoco.mj_kinematics(self.model, self._data)
        mujoco.mj_comPos(self.model, self._data)
        if self._neq:
            mujoco.mj_makeConstraint(self.model, self._data)

    def _clamp(self, qpos: np.ndarray, q_old: np.ndarray) -> None:
        """Keep limited joints in range, never pushing one further out than it was."""
        adr = self._lim_qadr
        if not len(adr):
            return
        qa = qpos[adr]
        old = q_old[adr]
        hi = np.maximum(self._lim_hi, old)
        lo = np.minimum(self._lim_lo, old)
        qpos[adr] = np.minimum(np.maximum(qa, lo), hi)

    # ------------------------------------------------------------------ internals

    @staticmethod
    def _problem_finite(qp: Assembler) -> bool:
        # The assembly's own flag covers the task errors, Jacobians and configuration (its
        # kernel's |c|^2 and position margin carry any NaN/inf); H and c are checked again
        # only when dense task terms add to them. Rows of general limits and equality
        # constraints are checked on their own.
        finite = qp.finite
        if finite and qp._other_terms:  # they add to H and c after the kernel
            Hf = qp.H.ravel()
            finite = math.isfinite(Hf.dot(Hf)) and math.isfinite(qp.c.dot(qp.c))
        if finite and qp._has_dynamic_rows and qp.G is not None and qp.h is not None:
            finite = bool(np.isfinite(qp.G).all()) and not bool(np.isnan(qp.h).any())
        if finite and qp.A is not None and qp.b is not None:
            finite = bool(np.isfinite(qp.A).all() and np.isfinite(qp.b).all())
        return finite

    def _non_finite_source(self, qp: Assembler) -> str:
        """Name what made the assembled QP non-finite (fault path only)."""
        q = self._data.qpos
        bad = np.flatnonzero(~np.isfinite(q))
        if bad.size:
            return f"q[{int(bad[0])}] = {q[bad[0]]} (the configuration)"
        found = []
        for i, (task, term) in enumerate(zip(self.tasks, qp._terms, strict=True)):
            cost = np.asarray(getattr(task, "cost", 0.0), dtype=float)
            err = np.asarray(getattr(term, "error", ()), dtype=float)
            what = type(task).__name__
            if not np.isfinite(cost).all():
                found.append(f"tasks[{i}] ({what}) cost")
            elif not np.isfinite(err).all():
                found.append(f"tasks[{i}] ({what}) error (its target?)")
        for i, (term, _) in enumerate(qp._eq_terms):
            if not np.isfinite(np.asarray(term.error, dtype=float)).all():
                found.append(f"constraints[{i}] ({type(term.task).__name__}) error")
        if (
            qp.G is not None
            and qp.h is not None
            and not (np.isfinite(qp.G).all() and not np.isnan(qp.h).any())
        ):
            found.append("inequality rows of the limits (G, h)")
        if not found and not (np.isfinite(qp.H).all() and np.isfinite(qp.c).all()):
            found.append("the objective (H, c)")
        return ", ".join(found) or "unknown source"

    def _recover(
        self,
        qp: Assembler,
        dt: float,
        t_start: float,
        overrun: bool,
        status: Status,
        res: BackendResult | None,
    ) -> Any:
        """The graded fallback (fault path only): a cold retry of the primary after a
        failed fast path, the rest of the chain, relaxation of the exact constraints, and
        finally a hold. Returns the held tick's StepResult, or (v, status, solve time,
        iterations, backend, (attempts, unmet, message)) to integrate."""
        attempts: tuple[tuple[str, Status, str], ...] = ()
        skip = 0
        fast = not qp.limit_violation and qp.A is None
        if fast:
            attempts, skip = self._fast_failure(qp, res, self._cause)
        v, info, solve_time, iters, backend_name, more = self._solve(qp, skip=skip, retry=fast)
        if not more and attempts:  # nothing left to try after the fast path's failure
            info = (attempts[-1][1], attempts[-1][2])
        attempts += more
        unmet: tuple[str, ...] = ()
        message = ""
        if v is None:
            v, status, info, unmet, attempts, solve_time, iters, backend_name = self._degrade(
                dt, status, info, attempts, solve_time, iters
            )
            if v is not None:
                message = info[1]
        elif attempts and status is Status.OK:
            status = Status.FALLBACK
        if v is None:
            return self._fail(
                info[0],
                dt,
                t_start,
                solve_time,
                iters,
                overrun,
                info[1],
                extra=(attempts, unmet, ""),
            )
        if not message and attempts:
            message = "; ".join(m for _, _, m in attempts)
        return v, status, solve_time, iters, backend_name, (attempts, unmet, message)

    def _fast_failure(
        self, qp: Assembler, res: BackendResult | None, err: BaseException | None
    ) -> tuple[tuple[tuple[str, Status, str], ...], int]:
        """Record why the primary's fast-path answer was not used (fault path only) and
        make its retry in the chain a cold one. Returns (attempts, backends to skip)."""
        name = self.solver
        primary = self._backends[0]
        primary.reset()
        if err is not None or res is None:
            text = f"{name}: {err}" if isinstance(err, SolverError) else f"{name} raised {err!r}"
            return ((name, Status.SOLVER_ERROR, text),), 0
        checked = self._check_solution(qp, res)
        if isinstance(checked, np.ndarray):  # cannot happen: the fast check is the same
            checked = (Status.INACCURATE, "rejected by the fast-path check")
        # A second run would only double an iteration or time limit.
        skip = 1 if res.outcome is BackendOutcome.LIMIT_REACHED else 0
        return ((name, checked[0], f"{name}: {checked[1]}"),), skip

    def _solve(self, qp: Assembler, *, skip: int = 0, retry: bool = False) -> _SolveOutcome:
        """Try the backends of the chain in turn (after the first ``skip``; ``retry``: the
        primary already failed this tick and runs again from cold). Returns (v or None,
        (status, message) of the last failure, time, iterations, backend name, failed
        attempts)."""
        if not retry:
            self._cause = None
        if qp.limit_violation and (qp.lb > qp.ub + self.bound_tol).any():
            bad = np.flatnonzero(qp.lb > qp.ub + self.bound_tol)
            msg = f"empty bounds on {self._dof_names(bad)}"
            return None, (Status.INFEASIBLE, msg), 0.0, 0, "", ()
        solve_time = 0.0
        iters = 0
        attempts: tuple[tuple[str, Status, str], ...] = ()
        for i, backend in enumerate(self._backends):
            if i < skip:
                continue
            name = _bname(backend)
            retried = retry and i == 0
            x, attempt, res, st, it = self._attempt(
                backend, f"{name} (cold retry)" if retried else name, qp, cold=False
            )
            solve_time += st
            iters += it
            if x is not None:
                return x, _OK_INFO, solve_time, iters, name, attempts
            attempts += (attempt,)
            limit = res is not None and res.outcome is BackendOutcome.LIMIT_REACHED
            warm = res is not None and bool(res.info.get("warm_started"))
            if not retried and not limit and (i == 0 or warm):
                # First step of the fallback: retry the configured backend once from
                # cold (a warm start misleads proxqp into spurious infeasibility; a
                # transient fault passes), and any warm-started fallback the same way.
                # Not after an iteration or time limit, which a retry would only double.
                x, attempt, res, st, it = self._attempt(
                    backend, f"{name} (cold retry)", qp, cold=True
                )
                solve_time += st
                iters += it
                if x is not None:
                    return x, _OK_INFO, solve_time, iters, name, attempts
                attempts += (attempt,)
        last = attempts[-1] if attempts else ("", Status.SOLVER_ERROR, "no backend ran")
        return None, (last[1], last[2]), solve_time, iters, "", attempts

    def _attempt(
        self, backend: Backend, label: str, qp: Assembler, *, cold: bool
    ) -> tuple[np.ndarray | None, tuple[str, Status, str], BackendResult | None, float, int]:
        """One checked solve. Returns (v or None, the attempt's record, the backend's
        result or None when it raised, solve time, iterations)."""
        if cold:
            backend.reset()
        try:
            res = backend.solve(qp.H, qp.c, qp.lb, qp.ub, qp.G, qp.h, qp.A, qp.b, check=False)
        except SolverError as err:
            self._cause = err
            return None, (label, Status.SOLVER_ERROR, f"{label}: {err}"), None, 0.0, 0
        except QpikError:
            raise
        except Exception as err:  # a backend bug must not escape as a foreign type
            backend.reset()
            self._cause = err
            return None, (label, Status.SOLVER_ERROR, f"{label} raised {err!r}"), None, 0.0, 0
        checked = self._check_solution(qp, res)
        if isinstance(checked, np.ndarray):
            return checked, (label, Status.OK, ""), res, res.solve_time, res.iterations
        if res.found:
            # The backend believes it succeeded: forget its warm start, which may hold
            # the rejected (non-finite or infeasible) iterate.
            backend.reset()
        attempt = (label, checked[0], f"{label}: {checked[1]}")
        return None, attempt, res, res.solve_time, res.iterations

    def _dof_names(self, dofs: np.ndarray) -> str:
        m = self.model
        out = []
        for d in dofs.tolist():
            j = int(m.dof_jntid[d])
            out.append(f"dof {d} (joint {m.joint(j).name!r})")
        return ", ".join(out)

    def _degrade(
        self,
        dt: float,
        status: Status,
        info: tuple[Status, str],
        attempts: tuple[tuple[str, Status, str], ...],
        solve_time: float,
        iters: int,
    ) -> tuple[
        np.ndarray | None,
        Status,
        tuple[Status, str],
        tuple[str, ...],
        tuple[tuple[str, Status, str], ...],
        float,
        int,
        str,
    ]:
        """Last steps of the fallback (fault path only): the whole chain failed. With
        exact constraints, solve again with them relaxed into objectives and report the
        constraints that cannot be met; otherwise hold, with a diagnosis. Returns v (None:
        hold) and the tick's facts."""
        qp = self._qp
        if info[0] is Status.INFEASIBLE and self._hold_feasible(qp):
            # v = 0 satisfies every bound, row and equality: the QP is feasible (and
            # strictly convex), so the backends' claim is wrong.
            info = (
                Status.SOLVER_ERROR,
                f"{info[1]}; but holding still satisfies every limit and constraint, so the "
                "QP is feasible: the backend failed",
            )
        if qp.A is None:
            if info[0] is Status.INFEASIBLE:
                info = (info[0], f"{info[1]}; {self._infeasibility_detail(qp, dt)}")
            return None, status, info, (), attempts, solve_time, iters, ""
        cause = self._cause
        v, _, st2, it2, name, att2 = self._solve_relaxed(dt)
        self._cause = cause
        solve_time += st2
        iters += it2
        attempts = attempts + tuple((f"{a} (relaxed)", s, m) for a, s, m in att2)
        if v is None:
            return None, status, info, (), attempts, solve_time, iters, ""
        unmet, detail = self._unmet_constraints(v)
        if self.relax:
            if status is Status.OK:
                status = Status.RELAXED
            note = f"unmet: {detail}" if detail else "all met within tolerance"
            info = (Status.RELAXED, f"{info[1]}; exact constraints relaxed into objectives, {note}")
            return v, status, info, unmet, attempts, solve_time, iters, name
        # Relaxation disabled: hold, but say which constraints conflict.
        if unmet:
            info = (info[0], f"{info[1]}; cannot be met together: {detail}")
        return None, status, info, unmet, attempts, solve_time, iters, ""

    def _hold_feasible(self, qp: Assembler) -> bool:
        tol = self.bound_tol
        if (qp.lb > tol).any() or (qp.ub < -tol).any():
            return False
        if qp.G is not None and qp.h is not None and (qp.h < -tol).any():
            return False
        return not (qp.b is not None and (np.abs(qp.b) > tol).any())

    def _unmet_constraints(self, v: np.ndarray) -> tuple[tuple[str, ...], str]:
        qp = self._qp
        A, b = qp.A, qp.b
        if A is None or b is None:
            return (), ""
        names: list[str] = []
        parts: list[str] = []
        for i, (term, sl) in enumerate(qp._eq_terms):
            res = float(np.max(np.abs(A[sl] @ v - b[sl])))
            if res > self.bound_tol * (1.0 + float(np.max(np.abs(b[sl])))):
                name = f"constraints[{i}] ({type(term.task).__name__})"
                names.append(name)
                parts.append(f"{name} residual {res:.3g}")
        return tuple(names), ", ".join(parts)

    def _infeasibility_detail(self, qp: Assembler, dt: float) -> str:
        """Which limits exclude holding still (fault path only; Drake's
        GetInfeasibleConstraintNames in spirit)."""
        out = []
        bad = np.flatnonzero(qp.lb > qp.ub + self.bound_tol)
        if bad.size:
            out.append(f"empty velocity bounds on {self._dof_names(bad)}")
        cfg = self._configuration
        for i, limit in enumerate(self.limits):
            try:
                con = limit.compute_qp_inequalities(cfg, dt)
            except Exception:  # diagnostics must not raise
                continue
            if con.G is None or con.h is None or not len(con.h):
                continue
            worst = float(np.min(con.h))
            if worst < -self.bound_tol * dt:
                out.append(
                    f"limits[{i}] ({type(limit).__name__}) excludes v = 0 "
                    f"(row needs {worst / dt:.3g} from a zero command)"
                )
        return "; ".join(out) or "no single limit excludes holding still (a combination does)"

    def _row_violation(
        self, M: np.ndarray | None, rhs: np.ndarray | None, x: np.ndarray, *, equality: bool
    ) -> float | None:
        """The largest violation of ``M x <= rhs`` (``== rhs`` with ``equality``) when it
        exceeds ``bound_tol`` (absolute, or relative to the largest finite ``|rhs|``); else
        None."""
        if M is None or rhs is None:
            return None
        if equality:
            res = M @ x
            res -= rhs
            viol = float(np.abs(res).max())
        else:
            viol = _k.row_excess(M, rhs, x)
        tol = self.bound_tol
        if viol <= tol:
            return None
        finite = np.abs(rhs[np.isfinite(rhs)])
        if viol <= tol * (1.0 + float(finite.max(initial=0.0))):
            return None
        return viol

    def _bound(self, qp: Assembler) -> list[Any]:
        """Per-backend solve functions bound to ``qp``'s persistent arrays."""
        fns = self._bindings.get(id(qp))
        if fns is None:
            fns = [backend.bind(qp) for backend in self._backends]
            self._bindings[id(qp)] = fns
        return fns

    def _check_solution(self, qp: Assembler, res: BackendResult) -> np.ndarray | tuple[Status, str]:
        if not res.found:
            return Status.INFEASIBLE, f"no solution ({res.status})"
        x = res.x
        if type(x) is not np.ndarray or x.shape != (self.nv,):
            shape = None if x is None else getattr(x, "shape", type(x).__name__)
            return Status.SOLVER_ERROR, f"solution has shape {shape}, expected ({self.nv},)"
        # Clip into the bounds and measure how far that moved x; NaN and inf show up here.
        xc = np.empty(self.nv)
        dev = _k.bound_deviation(np.array(x, dtype=float), qp.lb, qp.ub, xc)
        if not dev <= self._tol2:
            if not np.isfinite(x).all():
                return Status.SOLVER_ERROR, "solution is not finite"
            return Status.INACCURATE, f"solution violates its bounds by {math.sqrt(dev):.3g}"
        viol = self._row_violation(qp.G, qp.h, xc, equality=False)
        if viol is not None:
            return Status.INACCURATE, f"solution violates an inequality by {viol:.3g}"
        viol = self._row_violation(qp.A, qp.b, xc, equality=True)
        if viol is not None:
            return Status.INACCURATE, f"solution violates an equality by {viol:.3g}"
        return xc

    def _solve_relaxed(self, dt: float) -> _SolveOutcome:
        """Re-solve with the exact constraints as heavily weighted objectives."""
        if self._relaxed_qp is None:
            self._relaxed_qp = Assembler(
                self._configuration,
                tasks=self.tasks,
                limits=self.limits,
                constraints=(),
            )
        rq = self._relaxed_qp
        rq.assemble(dt, self.damping)
        qp = self._qp
        if qp.A is not None and qp.b is not None:
            w2 = self.relax_cost**2
            rq.H += w2 * (qp.A.T @ qp.A)
            rq.c -= w2 * (qp.b @ qp.A)
        if not self._problem_finite(rq):
            return None, (Status.INVALID_STATE, "non-finite relaxed problem"), 0.0, 0, "", ()
        return self._solve(rq, retry=True)

    def _fail(
        self,
        status: Status,
        dt: float,
        t_start: float,
        solve_time: float,
        iters: int,
        overrun: bool,
        message: str,
        *,
        extra: tuple[tuple[tuple[str, Status, str], ...], tuple[str, ...], str] | None = None,
    ) -> StepResult:
        qpos = self._data.qpos
        if not math.isfinite(qpos.dot(qpos)):
            # q was corrupted past sync() (its NaN reached only the bounds): hold at the
            # last valid configuration, never report a non-finite one.
            source = self._non_finite_source(self._qp)
            self._restore_good_q()
            status = Status.INVALID_STATE
            message = (
                f"the configuration is not finite: {source}; restored the last valid one "
                f"(use sync() to set q); {message}"
            )
        self._fail_count += 1
        if self._fail_count >= self.latch_after:
            self._latched = True
            message += f" (latched after {self._fail_count} consecutive failures)"
        return self._finish(
            status, None, dt, t_start, solve_time, iters, "", overrun, message, extra=extra
        )

    def _finish(
        self,
        status: Status,
        v: np.ndarray | None,
        dt: float,
        t_start: float,
        solve_time: float,
        iters: int,
        backend: str,
        overrun: bool,
        message: str,
        *,
        errors: tuple[slice | np.ndarray, ...] | None = None,
        extra: tuple[tuple[tuple[str, Status, str], ...], tuple[str, ...], str] | None = None,
    ) -> StepResult:
        qp = self._qp
        moved = v is not None
        if errors is None:
            errors = qp.error_spec()
        tick_time = time.perf_counter() - t_start
        if self.period is not None and tick_time > self.period:
            overrun = True
        if overrun:
            self._overruns += 1
            if not self._last_overrun:
                # Edge-triggered, like the status log: one record when overruns start.
                _log.warning(
                    "qpik tick overrun: dt clamped to max_dt = %g s or tick time %.3g ms "
                    "above the period",
                    self.max_dt,
                    tick_time * 1e3,
                )
                self._last_overrun = True
        elif self._last_overrun:
            self._last_overrun = False
        if extra is None:
            attempts: tuple[tuple[str, Status, str], ...] = ()
            unmet: tuple[str, ...] = ()
        else:
            attempts, unmet, note = extra
            message = message or note
        q = self._data.qpos.copy()
        q_start = self._q_good
        if moved:
            self._q_good = q  # also the restore point, should q be corrupted
        result = StepResult(
            status,
            v if v is not None else self._zero_v.copy(),
            q,
            dt,
            solve_time,
            tick_time,
            iters,
            backend,
            errors,
            qp.constraint_errors() if qp.A is not None else (),
            overrun,
            message,
            unmet,
            qp.telemetry(),
            moved,
            self._layout,
            self._ranges,
            attempts,
        )
        if status is not self._last_status:
            level = logging.DEBUG if status is Status.OK else logging.WARNING
            _log.log(level, "qpik status %s%s", status.name, f": {message}" if message else "")
            self._last_status = status
        if self.strict and status is not Status.OK:
            exc = NotWithinLimits if status is Status.LIMIT_VIOLATION else StepFailed
            detail = message
            if status is Status.LIMIT_VIOLATION:
                detail = self._violation_detail(q_start)
            cause = self._cause if not moved else None
            raise exc(f"tick returned {status.name}: {detail}", result=result, problem=qp) from (
                cause
            )
        return result

    def _violation_detail(self, q_start: np.ndarray | None) -> str:
        """The joints outside their range at the start of the tick."""
        q = (self._data.qpos if q_start is None else q_start)[self._lim_qadr]
        out = []
        for name, val, lo, hi in zip(self._lim_names, q, self._lim_lo, self._lim_hi, strict=True):
            if val < lo - 1e-9 or val > hi + 1e-9:
                out.append(f"joint {name!r} = {val:.4g} outside [{lo:.4g}, {hi:.4g}]")
        return "; ".join(out) or "configuration outside its joint ranges"


def _check_model_ranges(model: mujoco.MjModel) -> None:
    """Raise ModelError for a joint with a non-finite range. Limited, it would have no
    limit at all (daqp, proxqp and quadprog silently drop a NaN bound); unlimited (MuJoCo's
    autolimits turns a NaN range off), the model file is still wrong."""
    for j in range(model.njnt):
        lo, hi = model.jnt_range[j]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ModelError(f"joint {model.joint(j).name!r} has non-finite range [{lo}, {hi}]")


def _check_limit_models(model: mujoco.MjModel, limits: Sequence[Any]) -> None:
    """A limit that keeps its model must have been built for this one (nq, nv, names)."""
    mine = model_fingerprint(model)
    for i, limit in enumerate(limits):
        other = getattr(limit, "model", None)
        if isinstance(other, mujoco.MjModel) and other is not model:
            theirs = model_fingerprint(other)
            if theirs != mine:
                raise ModelMismatch(
                    f"limits[{i}] ({type(limit).__name__}) was built for another model "
                    f"(nq={theirs[0]}, nv={theirs[1]}, joints {list(theirs[2][:5])}...); the "
                    f"controller's has nq={mine[0]}, nv={mine[1]}, joints {list(mine[2][:5])}..."
                )


_COST_RATIO_WARN = 1e10


def _log_construction_facts(
    model: mujoco.MjModel, tasks: Sequence[Any], limits: Sequence[Any]
) -> None:
    """One-time notes: joints without a position range, ill-conditioned task weights."""
    hinge_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    unbounded = [
        model.joint(j).name or f"#{j}"
        for j in range(model.njnt)
        if int(model.jnt_type[j]) in hinge_slide and not model.jnt_limited[j]
    ]
    if unbounded and any(isinstance(lim, mink.ConfigurationLimit) for lim in limits):
        _log.info(
            "%d joint(s) have no position range (velocity limits still apply): %s",
            len(unbounded),
            ", ".join(unbounded[:10]) + (" ..." if len(unbounded) > 10 else ""),
        )
    costs: list[float] = []
    for task in tasks:
        cost = np.asarray(getattr(task, "cost", ()), dtype=float).ravel()
        costs.extend(float(c) for c in cost if c > 0.0)
    if costs and max(costs) / min(costs) > _COST_RATIO_WARN:
        _log.warning(
            "task costs span %.3g (from %.3g to %.3g): the QP is ill-conditioned; backends "
            "may lose accuracy (keep the ratio below %.0e)",
            max(costs) / min(costs),
            min(costs),
            max(costs),
            _COST_RATIO_WARN,
        )


def _bname(backend: Backend) -> str:
    name = backend.name
    return str(getattr(name, "value", name))


def _nonneg(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v >= 0.0):
        raise InvalidInput(f"{name} must be finite and >= 0, got {v}")
    return v


def solve_ik(
    configuration: mink.Configuration,
    tasks: Sequence[BaseTask],
    dt: float,
    *,
    solver: str = "daqp",
    damping: float = 1e-12,
    limits: Sequence[mink.Limit] | None = None,
    constraints: Sequence[mink.Task] = (),
    solver_settings: Mapping[str, Any] | None = None,
) -> np.ndarray:
    """One-shot differential IK with mink's meaning: returns the velocity (nv,).

    Unlike ``mink.solve_ik``, ``limits=None`` means qpik's safe default set, limits are
    passed to the backend as bounds, and a failure raises :class:`qpik.StepFailed`
    carrying the problem. For a control loop, build a :class:`Controller` once instead.

    Args:
        configuration: mink configuration (read, not modified).
        tasks: mink tasks.
        dt: Integration period in [s].
        solver: Backend name.
        damping: Global Levenberg-Marquardt damping.
        limits: mink limits (None: safe defaults; []: none).
        constraints: mink tasks enforced exactly.
        solver_settings: Backend settings.

    Returns:
        The velocity (nv,) in [rad/s] / [m/s].
    """
    ctrl = Controller(
        configuration.model,
        tasks=tasks,
        limits=limits,
        constraints=constraints,
        solver=solver,
        solver_settings=solver_settings,
        damping=damping,
        q0=configuration.q,
    )
    result = ctrl.step(dt=dt)
    if not result.status.moves:
        raise StepFailed(
            f"solve_ik: {result.status.name}: {result.message}", result=result, problem=ctrl._qp
        )
    return result.velocity

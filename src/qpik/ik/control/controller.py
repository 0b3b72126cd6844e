"""The controller: one QP per tick from mink tasks and limits.

``Controller.step`` runs validate -> assemble -> solve -> check -> integrate -> report; the
graded fallback (:mod:`qpik.ik.control.recovery`) takes over when the fast path fails.
Runtime faults (infeasible QP, backend failure, non-finite or out-of-bounds solution)
are returned as a :class:`~qpik.Status` with a zero velocity and the configuration left
unchanged; programming errors raise at construction or in the setter.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import mink
import mujoco
import numpy as np
from mink.tasks import BaseTask

from ..._errors import (
    InvalidInput,
    ModelError,
    ModelMismatch,
    NotWithinLimits,
    StepFailed,
)
from ..._status import Status
from ...model.robot import model_fingerprint
from .. import inputs
from ..backends.base import Backend, BackendResult
from ..backends.native import NativeBackend
from ..backends.registry import make_backend
from ..problem.limits import default_limits, robot_limit_facts
from ..qp import kernels as _k
from ..qp.assembler import Assembler
from .hierarchy import Hierarchy, LevelOutcome
from .recovery import Recovered, Recovery
from .result import _NO_INFO, StepResult
from .stall import DEFAULT_STUCK_TOLERANCE, StallJudge

__all__ = ["Controller", "StepResult"]

_log = logging.getLogger("qpik")

_F64 = np.dtype(np.float64)

SINGULARITY_DAMPING = (0.2, 0.04)
"""The default ``(lambda_max, epsilon)`` of the frame tasks' singularity-robust damping:
below ``sigma_min = 0.04`` (a Panda's TCP about 4 cm from the stretched boundary, or its
wrist axes nearly aligned) the damping grows to ``lambda_max^2 = 0.04``: enough to stop the
tick-to-tick reversal at the stretched boundary (benchmarks/bench_singularity.py)."""
_NONFINITE_STEP = "integration produced a non-finite configuration"
_FREE = mujoco.mjtJoint.mjJNT_FREE
_BALL = mujoco.mjtJoint.mjJNT_BALL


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
            quadprog when the tasks do not make H positive definite).
        q0: Initial configuration (nq,). Default: ``configuration.q`` when ``model`` is a
            ``mink.Configuration``, else the model's ``qpos0``. A ``q0`` given wins.
        strict: Raise :class:`qpik.StepFailed` instead of returning a non-OK status.
        max_dt: Largest period integrated in one tick [s]; longer ``dt`` are clamped and
            flagged as overrun.
        period: Nominal control period [s]; a tick whose wall time exceeds it is flagged.
        latch_after: Consecutive failed ticks before the controller latches
            ``FAULT_LATCHED`` (until ``reset()``).
        stuck_ticks: Consecutive ticks with the tasks' weighted error above
            ``stuck_error`` while ``|v| < stuck_speed``, and some task farther from its
            target than ``stuck_tolerance``, before the status becomes ``STUCK`` (a far,
            unreachable or singular target: the robot stalls short). With strict levels
            only level 0's row tasks count: a lower level left unmet is the compromise
            the hierarchy chose, not a stall (``qpik.ik.control.stall``).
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
        damping: float = 1e-12,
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
        if mj_model.nv == 0:
            raise ModelError("the model has no degrees of freedom: nothing to control")
        _check_model_ranges(mj_model)
        self._robot = model if model is not mj_model else None
        self.model = mj_model
        nq, nv = mj_model.nq, mj_model.nv
        self.nq, self.nv = nq, nv
        flat, priorities = inputs.priority_levels(tasks)
        self.damping = inputs.nonnegative("damping", damping)
        self.relax_cost = inputs.nonnegative("relax_cost", relax_cost)
        self.max_dt = inputs.period(max_dt)
        self.period = None if period is None else inputs.period(period)
        self.bound_tol = inputs.nonnegative("bound_tol", bound_tol)
        self.stuck_speed = inputs.nonnegative("stuck_speed", stuck_speed)
        self.stuck_error = inputs.nonnegative("stuck_error", stuck_error)
        self.stuck_tolerance = inputs.stuck_tolerance(stuck_tolerance)
        self.latch_after = inputs.count("latch_after", latch_after)
        self.stuck_ticks = inputs.count("stuck_ticks", stuck_ticks)
        self.strict = bool(strict)
        self.relax = bool(relax_constraints)
        self.singularity_damping = inputs.singularity_damping(singularity_damping)

        self._configuration = mink.Configuration(mj_model)
        self._data = self._configuration.data
        if limits is None:
            vel, free = robot_limit_facts(model)
            limits = default_limits(mj_model, velocity_limits=vel, free_joint_velocity_limit=free)
        self.tasks = flat
        self.priorities = priorities
        """Priority level of each task of ``tasks`` (0 highest; all 0: one weighted level)."""
        self.limits = tuple(limits)
        self.constraints = tuple(constraints)
        _check_limit_models(mj_model, self.limits)
        self._qp = self._assembler(self.constraints)

        names = [solver, *fallback]
        backends: list[Backend] = [
            make_backend(n, nv, settings=solver_settings if i == 0 else None)
            for i, n in enumerate(names)
        ]
        self._recovery = Recovery(
            backends,
            configuration=self._configuration,
            tasks=self.tasks,
            limits=self.limits,
            bound_tol=self.bound_tol,
            relax=self.relax,
            relax_cost=self.relax_cost,
            damping=self.damping,
            singularity_damping=self.singularity_damping,
        )
        self.solver = self._recovery.primary
        self._backends = backends
        # Constraints with an ``active`` flag (qpik.Contact): only the active ones are
        # rows of the QP; the assembly is rebuilt when the active set changes (a released
        # contact's rows would be 0 v = 0, which the backends read as dependent rows).
        self._switchable = tuple(c for c in self.constraints if hasattr(c, "active"))
        self._active_set = tuple(bool(c.active) for c in self._switchable)
        if self._switchable and not all(self._active_set):
            self._qp = self._assembler(self._active_constraints())
        self._solver_names, self._solver_settings = names, solver_settings
        self._hierarchy: Hierarchy | None = self._new_hierarchy()
        self._levels_out: LevelOutcome | None = None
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
        qp = self._qp
        qadr = qp.qpos_address[self._lim_dofs] if len(self._lim_dofs) else np.zeros(0, int)
        self._lim_qadr = np.asarray(qadr, dtype=np.intp)
        self._lim_lo = mj_model.jnt_range[mj_model.dof_jntid[self._lim_dofs], 0].copy()
        self._lim_hi = mj_model.jnt_range[mj_model.dof_jntid[self._lim_dofs], 1].copy()
        self._lim_names = [mj_model.joint(int(mj_model.dof_jntid[d])).name for d in self._lim_dofs]
        _log_construction_facts(mj_model, self.tasks, self.limits)

        # Position limits in the QP keep integrated joints in range by construction
        # (dq <= gain * (q_max - q)); clamp explicitly only when some limited joint is
        # not covered by the QP's position box.
        covered = set(qp.position_box_dofs.tolist())
        self._clamp_needed = not set(self._lim_dofs.tolist()) <= covered
        self._neq = int(mj_model.neq)
        self._commit_levels = float(not self._clamp_needed and not self._neq)  # 1: natively
        self._tol2 = self.bound_tol**2 * nv  # on |x - clip(x)|^2
        self._stuck_e2 = self.stuck_error**2
        self._stuck_v2 = self.stuck_speed**2
        self._zero_v = np.zeros(nv)
        self._info: Mapping[str, Any] = _NO_INFO  # the last fast-path solve's backend info
        self._v_prev = self._zero_v  # the last command (zero after a hold)
        self._copy_v_prev = qp.uses_previous_command
        self._primary = backends[0].bind(qp)
        self._telemetry = qp.telemetry
        self._r_task = qp.r[: qp.task_rows]
        # With strict levels a lower level left unmet is the hierarchy's answer, not a
        # stall: only level 0's rows count for STUCK.
        self._stall_rows = qp.level_row_indices(0) if qp.n_levels > 1 else None
        self._stall = StallJudge(self.tasks, self.priorities, self.stuck_tolerance)
        # With every dof's velocity bounded, a checked command cannot make q non-finite.
        self._need_backup = not qp.every_velocity_bounded
        # The clamp needs the old configuration too.
        self._backup = self._need_backup or self._clamp_needed
        # The whole usual tick in one native call: the primary is qpik's own solver, every
        # task and limit is assembled natively, and a committed q needs neither the clamp
        # nor the model's equality constraints (mj_makeConstraint) after the kinematics.
        self._one_call = self._bind_one_call(qp)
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
    def one_call(self) -> bool:
        """True when the usual tick runs whole in one native call (assembly, qpik's own
        solver, the check, the integration and the next tick's kinematics): the solver is
        ``"native"``, every task and limit is one the native tick assembles (frame, CoM and
        posture tasks; position, velocity and free-joint velocity limits) and the model has
        no equality constraints. Otherwise, and on ticks the call hands back (a joint
        outside its range, a non-finite QP, a failed solve or check), the tick runs the
        general path with the same results."""
        return self._one_call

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
        return inputs.configuration(q, self.nq, self.nv, self._quat_adr.tolist())

    def _set_q(self, q: np.ndarray) -> None:
        self._data.qpos[:] = q
        self._configuration.update()
        self._q_good = q.copy()

    def _restore_good_q(self) -> None:
        """Put back the last committed (or synced) configuration and its kinematics."""
        self._rollback(self._q_good)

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
        self._latched = False
        self._fail_count = 0
        self._stuck_count = 0
        self._last_status = None
        self._v_prev = self._zero_v
        self._recovery.reset()
        if self._hierarchy is not None:
            self._hierarchy.reset()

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
        t_start = time.perf_counter()
        # Validate.
        if t is not None:
            dt = self._dt_from_timestamp(t, dt)
        if not (type(dt) is float and inputs.MIN_PERIOD <= dt <= self.max_dt):  # the usual
            dt = inputs.period(dt)
        overrun = dt > self.max_dt
        if overrun:
            dt = self.max_dt
        if self._latched:
            message = "controller latched after repeated failures; call reset()"
            return self._report(Status.FAULT_LATCHED, None, dt, t_start, overrun, message)
        # Assemble (and the equality rows of exact constraints). The usual tick runs
        # whole in one native call (assemble, solve, check, integrate, kinematics) and
        # stops at the first stage that needs the general path below.
        if self._switchable:
            self._follow_active_constraints()
        qp = self._qp
        code = -1
        self._levels_out = None
        try:
            if self._one_call:
                v_one = np.empty(self._v_shape)
                code, iters, solve_time, v_norm2, active = qp.step_native(
                    dt, self.damping, v_one, self._tol2, self.bound_tol, self._v_prev
                )
            else:
                qp.assemble(dt, self.damping, self._v_prev)
                if qp.A is not None:
                    qp.assemble_equalities(dt)
        except mink.MinkError as err:
            raise InvalidInput(f"a mink task or limit failed to evaluate: {err}") from err
        except (ValueError, TypeError, IndexError) as err:
            # A task or limit that cannot evaluate on this model (mink's equality task on
            # a tendon equality, say): a programming error, named, not a foreign type.
            raise InvalidInput(
                f"a task or limit failed to evaluate on this model: {type(err).__name__}: {err}"
            ) from err
        if code == 0:  # committed in the native call: q and its kinematics are the new ones
            self._info = MappingProxyType({"active": active})
            return self._advanced(
                qp,
                v_one,
                v_norm2,
                Status.RELAXED if qp.command_relaxed else Status.OK,
                dt,
                t_start,
                overrun,
                solve_time,
                iters,
                self.solver,
                None,
                self._q_good,
            )
        if code == 4:
            return self._fail(
                Status.SOLVER_ERROR, dt, t_start, overrun, _NONFINITE_STEP, None, solve_time, iters
            )
        # Codes 1-3 (and the general path): the assembled QP is in place.
        if not (qp.finite if qp.finite_flag_is_complete else qp.is_finite()):
            return self._hold_non_finite(qp, dt, t_start, overrun)
        # Solve and check: the primary backend's answer on the fast path (no joint out of
        # range, no exact constraints); anything else goes through the graded fallback.
        status = Status.LIMIT_VIOLATION if qp.limit_violation else Status.OK
        if qp.command_relaxed and status is Status.OK:
            status = Status.RELAXED  # a bound from the previous command gave way
        hierarchy = self._hierarchy
        # Strict levels: all in one native call if it can (which then integrates q too, as
        # the one-call tick does), else level 0 on the general path below.
        if hierarchy is not None and (out := hierarchy.solve_all(qp, dt * self._commit_levels)):
            self._levels_out, self._info = out, _NO_INFO
            args = (qp, out.velocity, -1.0, out.tick_status(status), dt, t_start, overrun)
            args2 = (out.solve_time, out.iterations, self.solver, None)
            if out.committed:
                return self._advanced(*args, *args2, self._q_good)
            return self._commit(*args, *args2)
        fast = not qp.limit_violation and qp.A is None
        v, res, v_norm2 = self._solve_fast() if fast else (None, None, -1.0)
        recovered = None
        if v is not None and res is not None:
            solve_time, iters, backend = res.solve_time, res.iterations, self.solver
            self._info = res.info
        else:
            recovered = self._recovery.recover(qp, dt, status, res, fast=fast, v_prev=self._v_prev)
            v = recovered.velocity
            if v is None:
                return self._fail(
                    recovered.status, dt, t_start, overrun, recovered.message, recovered
                )
            status, solve_time = recovered.status, recovered.solve_time
            iters, backend = recovered.iterations, recovered.backend
        if hierarchy is not None:  # the lower levels, in the freedom the higher ones leave
            self._levels_out = out = hierarchy.solve_lower(qp, v)
            v, v_norm2, status = out.velocity, -1.0, out.tick_status(status)
            solve_time, iters = solve_time + out.solve_time, iters + out.iterations
        # Integrate, commit and report.
        return self._commit(
            qp, v, v_norm2, status, dt, t_start, overrun, solve_time, iters, backend, recovered
        )

    def _active_constraints(self) -> list[Any]:
        return [c for c in self.constraints if bool(getattr(c, "active", True))]

    def _assembler(self, constraints: Sequence[Any]) -> Assembler:
        """The QP assembly of this controller's tasks, levels and limits with these exact
        constraints."""
        return Assembler(
            self._configuration,
            tasks=self.tasks,
            limits=self.limits,
            constraints=constraints,
            singularity_damping=self.singularity_damping,
            priorities=self.priorities,
        )

    def _new_hierarchy(self) -> Hierarchy | None:
        """The lexicographic solve over the assembly's levels (None: one level)."""
        if self._qp.n_levels <= 1:
            return None
        return Hierarchy(
            self._qp,
            damping=self.damping,
            solvers=self._solver_names,
            solver_settings=self._solver_settings,
            configuration=self._configuration,
            tasks=self.tasks,
            limits=self.limits,
            bound_tol=self.bound_tol,
        )

    def _follow_active_constraints(self) -> None:
        """Rebuild the assembly when a switchable constraint (``qpik.Contact``) was
        activated or released since the last tick (the backends are bound anew)."""
        now = tuple([bool(c.active) for c in self._switchable])
        if now == self._active_set:
            return
        self._active_set = now
        qp = self._assembler(self._active_constraints())
        self._qp = qp
        self._hierarchy = self._new_hierarchy()
        self._recovery.reset()
        self._primary = self._backends[0].bind(qp)
        self._telemetry = qp.telemetry
        self._r_task = qp.r[: qp.task_rows]
        self._one_call = self._bind_one_call(qp)

    def _bind_one_call(self, qp: Assembler) -> bool:
        """Whether ``qp``'s ticks run in one native call (then bound to a solver): the
        primary is qpik's own solver, every task and limit is assembled natively, and a
        committed q needs neither the clamp nor the model's equality constraints
        (mj_makeConstraint) after the kinematics."""
        primary = self._backends[0]
        one = (
            isinstance(primary, NativeBackend)
            and qp.one_call
            and not self._clamp_needed
            and not self._neq
            and self._hierarchy is None
        )
        if one and isinstance(primary, NativeBackend):
            qp.bind_native(primary.make_solver())
        return one

    def _solve_fast(self) -> tuple[np.ndarray | None, BackendResult | None, float]:
        """The primary backend's bound solve and the one-pass check of its answer: (the
        answer clipped into the bounds or None, the backend's result or None when it
        raised, |v|^2 or -1)."""
        try:
            res = self._primary()
        except Exception as err:  # the graded fallback reports it
            self._recovery.cause = err
            return None, None, -1.0
        if not res.found:
            return None, res, -1.0
        x = res.x
        if not (
            type(x) is np.ndarray
            and x.shape == self._v_shape
            and x.dtype is _F64
            and (flags := x.flags).c_contiguous
            and flags.writeable  # the kernels' compiled argument types
        ):
            return None, res, -1.0
        qp = self._qp
        clipped = np.empty(self._v_shape)
        G, h = (self._no_rows, self._no_rhs) if qp.G is None or qp.h is None else (qp.G, qp.h)
        moved2, v_norm2, excess, h_max = _k.check_solution(x, qp.lb, qp.ub, clipped, G, h)
        tol = self.bound_tol
        if moved2 <= self._tol2 and (excess <= tol or excess <= tol * (1.0 + h_max)):
            return clipped, res, v_norm2
        return None, res, -1.0

    def _commit(
        self,
        qp: Assembler,
        v: np.ndarray,
        v_norm2: float,
        status: Status,
        dt: float,
        t_start: float,
        overrun: bool,
        solve_time: float,
        iters: int,
        backend: str,
        recovered: Recovered | None,
    ) -> StepResult:
        """Integrate ``v`` on the manifold in place, detect a stall, update the
        kinematics and report. The commit either completes (new q and its kinematics) or,
        on any exception (KeyboardInterrupt included), is rolled back to the configuration
        the tick started from (``_q_good``, kept without a copy)."""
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
                    overrun,
                    "the configuration was not finite (written directly into the "
                    "configuration's data?); restored the last valid one (use sync())"
                    if bad_q
                    else _NONFINITE_STEP,
                    recovered,
                    solve_time,
                    iters,
                )

            # Commit: kinematics of the new configuration for the next tick and the
            # tasks. A configuration that started in range stays in range (position box,
            # clip); one that started outside is checked again next tick.
            mujoco.mj_kinematics(self.model, self._data)
            mujoco.mj_comPos(self.model, self._data)
            if self._neq:
                mujoco.mj_makeConstraint(self.model, self._data)
        except BaseException:
            self._rollback(q_prev)
            raise
        return self._advanced(
            qp,
            v,
            v_norm2,
            status,
            dt,
            t_start,
            overrun,
            solve_time,
            iters,
            backend,
            recovered,
            q_prev,
        )

    def _advanced(
        self,
        qp: Assembler,
        v: np.ndarray,
        v_norm2: float,
        status: Status,
        dt: float,
        t_start: float,
        overrun: bool,
        solve_time: float,
        iters: int,
        backend: str,
        recovered: Recovered | None,
        q_prev: np.ndarray,
    ) -> StepResult:
        """After the configuration advanced (q and its kinematics are the new ones): stall
        detection and the report; rolled back to ``q_prev`` on any exception (a strict
        controller that raises here commits nothing)."""
        try:
            # Stall detection: the tasks (posture and damping rows excluded, they are
            # regularization) keep an error while the robot no longer moves.
            r = self._r_task if self._stall_rows is None else qp.r[self._stall_rows]
            if v_norm2 < 0.0:
                v_norm2 = v.dot(v)
            if (
                v_norm2 < self._stuck_v2
                and r.dot(r) * dt * dt > self._stuck_e2
                and self._stall.unmet(qp)
            ):
                self._stuck_count += 1
                if self._stuck_count >= self.stuck_ticks and status is Status.OK:
                    status = Status.STUCK
            else:
                self._stuck_count = 0
            self._fail_count = 0
            return self._report(
                status,
                v,
                dt,
                t_start,
                overrun,
                qp.command_message,
                recovered,
                solve_time,
                iters,
                backend,
                qp.error_spec(),
            )
        except BaseException:
            self._rollback(q_prev)
            raise

    def _dt_from_timestamp(self, t: Any, dt: Any) -> Any:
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

    # ------------------------------------------------------------------ holds, report

    def _hold_non_finite(
        self, qp: Assembler, dt: float, t_start: float, overrun: bool
    ) -> StepResult:
        """Hold on a non-finite QP; restore a corrupted configuration."""
        source = qp.describe_non_finite()
        if not math.isfinite(self._data.qpos.dot(self._data.qpos)):
            self._restore_good_q()
            source += "; restored the last valid configuration (use sync() to set q)"
        message = f"the QP has non-finite entries: {source}"
        return self._fail(Status.INVALID_STATE, dt, t_start, overrun, message)

    def _fail(
        self,
        status: Status,
        dt: float,
        t_start: float,
        overrun: bool,
        message: str,
        recovered: Recovered | None = None,
        solve_time: float | None = None,
        iters: int | None = None,
    ) -> StepResult:
        """Hold: zero velocity, q unchanged; count the failure (and latch)."""
        qpos = self._data.qpos
        if not math.isfinite(qpos.dot(qpos)):
            # q was corrupted past sync() (its NaN reached only the bounds): hold at the
            # last valid configuration, never report a non-finite one.
            source = self._qp.describe_non_finite()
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
        if recovered is not None:
            solve_time = recovered.solve_time if solve_time is None else solve_time
            iters = recovered.iterations if iters is None else iters
        return self._report(
            status, None, dt, t_start, overrun, message, recovered, solve_time or 0.0, iters or 0
        )

    def _report(
        self,
        status: Status,
        v: np.ndarray | None,
        dt: float,
        t_start: float,
        overrun: bool,
        message: str,
        recovered: Recovered | None = None,
        solve_time: float = 0.0,
        iters: int = 0,
        backend: str = "",
        errors: tuple[slice | np.ndarray, ...] | None = None,
    ) -> StepResult:
        """The tick's StepResult (``v`` None: the tick held); the overrun, status-change
        log and strict-mode bookkeeping."""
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
        attempts: tuple[Any, ...] = ()
        unmet: tuple[str, ...] = ()
        if recovered is not None:
            attempts, unmet = recovered.attempts, recovered.unmet
            message = message or recovered.message
        levels = self._levels_out
        if levels is not None and moved:
            attempts = (*attempts, *levels.attempts)
            if levels.message:
                message = f"{message}; {levels.message}" if message else levels.message
        q = self._data.qpos.copy()
        q.flags.writeable = False  # also the restore point: nobody may write into it
        q_start = self._q_good
        if v is not None:
            self._q_good = q  # also the restore point, should q be corrupted
            self._v_prev = v.copy() if self._copy_v_prev else v
        else:
            self._v_prev = self._zero_v
        result = StepResult(
            status=status,
            velocity=v if v is not None else self._zero_v.copy(),
            q=q,
            dt=dt,
            solve_time=solve_time,
            tick_time=tick_time,
            iterations=iters,
            backend=backend,
            errors=errors,
            telemetry=self._telemetry,
            snapshot=self._telemetry.snapshot(),
            moved=moved,
            ranges=self._ranges,
            backend_info=self._info if recovered is None and moved else _NO_INFO,
        )
        if self._hierarchy is not None:
            result.set_levels(self.priorities, levels.residuals if levels and moved else None)
        # The usual tick leaves the rest at their defaults (fewer keywords: faster).
        if overrun or message or recovered is not None or qp.A is not None or attempts:
            result.overrun = overrun
            result.message = message
            result.unmet_constraints = unmet
            result.attempts = attempts
            result.constraint_errors = qp.constraint_errors() if qp.A is not None else ()
        if status is not self._last_status:
            level = logging.DEBUG if status is Status.OK else logging.WARNING
            _log.log(level, "qpik status %s%s", status.name, f": {message}" if message else "")
            self._last_status = status
        if self.strict and status is not Status.OK:
            exc = NotWithinLimits if status is Status.LIMIT_VIOLATION else StepFailed
            detail = message
            if status is Status.LIMIT_VIOLATION:
                detail = self._violation_detail(q_start)
            cause = self._recovery.cause if not moved else None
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

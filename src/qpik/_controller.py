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

from ._backends import Backend, BackendResult, make_backend
from ._errors import (
    InvalidInput,
    InvalidState,
    NotWithinLimits,
    QpikError,
    SolverError,
    StepFailed,
)
from ._limits import default_limits, robot_limit_facts
from ._qp import Assembler
from ._status import Status

_log = logging.getLogger("qpik")

# The clip ufunc itself: np.clip's Python wrapper costs about 1 us per call.
_clip = (getattr(np, "_core", None) or np.core).umath.clip
_FREE = mujoco.mjtJoint.mjJNT_FREE
_BALL = mujoco.mjtJoint.mjJNT_BALL


class StepResult:
    """Outcome of one control tick.

    Attributes:
        status: What happened (:class:`qpik.Status`).
        velocity: Commanded velocity (nv,) in [rad/s] / [m/s]; zeros when the tick holds.
        q: Configuration (nq,) after the tick (unchanged when the tick holds).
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
        unmet_constraints: Names of exact constraints relaxed into objectives (RELAXED).
    """

    __slots__ = (
        "_active",
        "_block",
        "_layout",
        "_margin",
        "_ranges",
        "_sigma_min",
        "backend",
        "constraint_errors",
        "dt",
        "iterations",
        "message",
        "overrun",
        "q",
        "solve_time",
        "status",
        "task_errors",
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
        task_errors: tuple[np.ndarray, ...],
        constraint_errors: tuple[np.ndarray, ...],
        overrun: bool,
        message: str,
        unmet_constraints: tuple[str, ...],
        block: np.ndarray | None,
        layout: tuple[int, int, int, int],
        ranges: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ) -> None:
        self.status = status
        self.velocity = velocity
        self.q = q
        self.dt = dt
        self.solve_time = solve_time
        self.tick_time = tick_time
        self.iterations = iterations
        self.backend = backend
        self.task_errors = task_errors
        self.constraint_errors = constraint_errors
        self.overrun = overrun
        self.message = message
        self.unmet_constraints = unmet_constraints
        self._block = block
        self._layout = layout
        self._ranges = ranges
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
    def task_error_norms(self) -> tuple[float, ...]:
        """Euclidean norm of each task error."""
        return tuple(float(np.linalg.norm(e)) for e in self.task_errors)

    def __repr__(self) -> str:
        return (
            f"StepResult(status={self.status.name}, |v|={np.linalg.norm(self.velocity):.3g}, "
            f"tick={self.tick_time * 1e6:.1f}us, backend={self.backend!r})"
        )


def _check_dt(dt: float) -> float:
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
            from ._errors import ModelError

            raise ModelError("the model has no degrees of freedom: nothing to control")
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
        self._quat_adr = np.array(
            [
                a + (3 if t == _FREE else 0)
                for t, a in zip(jt, mj_model.jnt_qposadr, strict=True)
                if t in (_FREE, _BALL)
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
        bad = ~(np.isfinite(self._lim_lo) & np.isfinite(self._lim_hi))
        if bad.any():
            from ._errors import ModelError

            raise ModelError(
                f"joint(s) {[n for n, b in zip(self._lim_names, bad, strict=True) if b]} "
                "have a non-finite range"
            )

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
        self._v_shape = (nv,)
        self._ranges = (self._lim_qadr, self._lim_lo, self._lim_hi)
        self._fail_count = 0
        self._latched = False
        self._last_status: Status | None = None
        self._stuck_count = 0
        self._overruns = 0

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
        self._maybe_outside = True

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
            self._qp.assemble_objective(1.0, self.damping)
        except Exception:
            return True  # targets not set yet; the backend reports it later
        try:
            np.linalg.cholesky(self._qp.H)
        except np.linalg.LinAlgError:
            return False
        return True

    # ------------------------------------------------------------------ step

    def step(self, *, dt: float) -> StepResult:
        """Run one tick: assemble, solve, check, integrate, commit.

        Args:
            dt: Control period in [s] (clamped to ``max_dt``).

        Returns:
            The tick's :class:`StepResult`. ``result.status.moves`` tells whether the
            configuration advanced.

        Raises:
            InvalidInput: ``dt`` not positive and finite, or a task target is malformed.
            StepFailed: With ``strict=True``, when the status is not OK.
        """
        t_start = time.perf_counter()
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
            qp.assemble_objective(dt, self.damping)
            qp.assemble_bounds(dt, check_range=self._maybe_outside)
            if qp.A is not None:
                qp.assemble_equalities(dt)
        except mink.MinkError as err:
            raise InvalidInput(f"a mink task or limit failed to evaluate: {err}") from err
        if not self._problem_finite(qp):
            return self._fail(
                Status.INVALID_STATE,
                dt,
                t_start,
                0.0,
                0,
                overrun,
                "the assembled QP has non-finite entries (state, target or limit)",
            )
        status = Status.LIMIT_VIOLATION if qp.limit_violation else Status.OK
        # Fast path: the primary backend's answer, checked (finite, right shape, inside
        # the bounds and rows); anything else goes through the full fallback chain.
        v = None
        if not qp.limit_violation and qp.A is None:
            try:
                res = self._primary()
            except Exception:  # the full chain below reports it
                res = None
            if res is not None and res.found:
                x = res.x
                if type(x) is np.ndarray and x.shape == self._v_shape:
                    xc = _clip(x, qp.lb, qp.ub)
                    d = x - xc
                    if d.dot(d) <= self._tol2 and (qp.G is None or self._rows_ok(qp, xc)):
                        v = xc
                        solve_time, iters, backend_name = (
                            res.solve_time,
                            res.iterations,
                            self.solver,
                        )
        if v is None:
            v, info, solve_time, iters, backend_name = self._solve(qp)
        unmet: tuple[str, ...] = ()
        if v is None and qp.A is not None and self.relax:
            v, info2, st2, it2, backend_name = self._solve_relaxed(dt)
            solve_time += st2
            iters += it2
            if v is not None:
                status = Status.RELAXED
                unmet = tuple(
                    f"constraints[{i}] ({type(t).__name__})" for i, t in enumerate(self.constraints)
                )
            else:
                info = info2
        if v is None:
            fail_status, message = info
            return self._fail(fail_status, dt, t_start, solve_time, iters, overrun, message)

        # Integrate on the manifold (in place; the solution is already checked, and the
        # old configuration is kept to roll back should the result not be finite).
        qpos = self._data.qpos
        q_old = qpos.copy() if self._need_backup or qp.limit_violation else qpos
        mujoco.mj_integratePos(self.model, qpos, v, dt)
        if self._clamp_needed or qp.limit_violation:
            self._clamp(qpos, q_old)
        # With every dof bounded, a checked v cannot make q non-finite.
        if self._need_backup and not math.isfinite(qpos.dot(qpos)):
            qpos[:] = q_old
            return self._fail(
                Status.SOLVER_ERROR,
                dt,
                t_start,
                solve_time,
                iters,
                overrun,
                "integration produced a non-finite configuration",
            )

        # Progress ratio of the requested correction (Drake's alpha, per tick).
        # Stall detection: the tasks (posture and damping rows excluded, they are
        # regularization) keep an error while the robot no longer moves.
        r = self._r_task
        if float(r.dot(r)) * dt * dt > self._stuck_e2 and float(v.dot(v)) < self._stuck_v2:
            self._stuck_count += 1
            if self._stuck_count >= self.stuck_ticks and status is Status.OK:
                status = Status.STUCK
        else:
            self._stuck_count = 0

        # Commit: kinematics of the new configuration for the next tick and the tasks.
        # A configuration that started in range stays in range (position box, clip);
        # one that started outside is checked again next tick.
        self._maybe_outside = qp.limit_violation
        errors = qp.task_errors()
        mujoco.mj_kinematics(self.model, self._data)
        mujoco.mj_comPos(self.model, self._data)
        if self._neq:
            mujoco.mj_makeConstraint(self.model, self._data)
        self._fail_count = 0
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
            unmet=unmet,
        )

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
        # c = r @ W carries any NaN/inf of the task errors, Jacobians and configuration
        # (a dot product propagates them at a fraction of isfinite().all()'s cost); H is
        # checked itself only when dense task terms add to it. Rows of general limits
        # and equality constraints are checked on their own.
        finite = math.isfinite(qp.c.dot(qp.c))
        if finite and qp._other_terms:
            Hf = qp.H.ravel()
            finite = math.isfinite(Hf.dot(Hf))
        if finite and qp._has_dynamic_rows and qp.G is not None and qp.h is not None:
            finite = bool(np.isfinite(qp.G).all()) and not bool(np.isnan(qp.h).any())
        if finite and qp.A is not None and qp.b is not None:
            finite = bool(np.isfinite(qp.A).all() and np.isfinite(qp.b).all())
        return finite

    def _solve(
        self, qp: Assembler
    ) -> tuple[np.ndarray | None, tuple[Status, str], float, int, str]:
        """Try each backend in turn. Returns (v or None, (status, message), time, iters,
        backend name)."""
        if qp.limit_violation and (qp.lb > qp.ub + self.bound_tol).any():
            bad = np.flatnonzero(qp.lb > qp.ub + self.bound_tol)
            return None, (Status.INFEASIBLE, f"empty bounds on dofs {bad.tolist()}"), 0.0, 0, ""
        solve_time = 0.0
        iters = 0
        info: tuple[Status, str] = (Status.SOLVER_ERROR, "no backend ran")
        for backend in self._backends:
            try:
                res = backend.solve(qp.H, qp.c, qp.lb, qp.ub, qp.G, qp.h, qp.A, qp.b, check=False)
            except SolverError as err:
                info = (Status.SOLVER_ERROR, f"{_bname(backend)}: {err}")
                continue
            except QpikError:
                raise
            except Exception as err:  # a backend bug must not escape as a foreign type
                info = (Status.SOLVER_ERROR, f"{_bname(backend)} raised {err!r}")
                continue
            solve_time += res.solve_time
            iters += res.iterations
            checked = self._check_solution(qp, res)
            if isinstance(checked, np.ndarray):
                return checked, (Status.OK, ""), solve_time, iters, _bname(backend)
            info = (checked[0], f"{_bname(backend)}: {checked[1]}")
        return None, info, solve_time, iters, ""

    def _rows_ok(self, qp: Assembler, x: np.ndarray) -> bool:
        if qp.G is None or qp.h is None:
            return True
        res_rows = qp.G @ x
        res_rows -= qp.h
        viol = float(res_rows.max())
        return viol <= self.bound_tol or viol <= self.bound_tol * (1.0 + float(np.abs(qp.h).max()))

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
        xc = np.maximum(x, qp.lb)
        np.minimum(xc, qp.ub, out=xc)
        d = x - xc
        dev = d.dot(d)
        if not dev <= self._tol2:
            if not np.isfinite(x).all():
                return Status.SOLVER_ERROR, "solution is not finite"
            return Status.INACCURATE, f"solution violates its bounds by {math.sqrt(dev):.3g}"
        if qp.G is not None and qp.h is not None:
            res_rows = qp.G @ xc
            res_rows -= qp.h
            viol = float(res_rows.max())
            if viol > self.bound_tol and viol > self.bound_tol * (1.0 + float(np.abs(qp.h).max())):
                return Status.INACCURATE, f"solution violates an inequality by {viol:.3g}"
        if qp.A is not None and qp.b is not None:
            viol = float(np.abs(qp.A @ xc - qp.b).max())
            if viol > self.bound_tol and viol > self.bound_tol * (1.0 + float(np.abs(qp.b).max())):
                return Status.INACCURATE, f"solution violates an equality by {viol:.3g}"
        return xc

    def _solve_relaxed(
        self, dt: float
    ) -> tuple[np.ndarray | None, tuple[Status, str], float, int, str]:
        """Re-solve with the exact constraints as heavily weighted objectives."""
        if self._relaxed_qp is None:
            self._relaxed_qp = Assembler(
                self._configuration,
                tasks=self.tasks,
                limits=self.limits,
                constraints=(),
            )
        rq = self._relaxed_qp
        rq.assemble_objective(dt, self.damping)
        rq.assemble_bounds(dt)
        qp = self._qp
        if qp.A is not None and qp.b is not None:
            w2 = self.relax_cost**2
            rq.H += w2 * (qp.A.T @ qp.A)
            rq.c -= w2 * (qp.b @ qp.A)
        if not self._problem_finite(rq):
            return None, (Status.INVALID_STATE, "non-finite relaxed problem"), 0.0, 0, ""
        return self._solve(rq)

    def _fail(
        self,
        status: Status,
        dt: float,
        t_start: float,
        solve_time: float,
        iters: int,
        overrun: bool,
        message: str,
    ) -> StepResult:
        self._fail_count += 1
        if self._fail_count >= self.latch_after:
            self._latched = True
            message += f" (latched after {self._fail_count} consecutive failures)"
        return self._finish(status, None, dt, t_start, solve_time, iters, "", overrun, message)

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
        errors: tuple[np.ndarray, ...] | None = None,
        unmet: tuple[str, ...] = (),
    ) -> StepResult:
        qp = self._qp
        moved = v is not None
        if errors is None:
            errors = qp.task_errors()
        tick_time = time.perf_counter() - t_start
        if self.period is not None and tick_time > self.period:
            overrun = True
        if overrun:
            self._overruns += 1
        result = StepResult(
            status,
            v if v is not None else self._zero_v.copy(),
            self._data.qpos.copy(),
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
            qp.telemetry() if moved else None,
            self._layout,
            self._ranges,
        )
        if status is not self._last_status:
            level = logging.DEBUG if status is Status.OK else logging.WARNING
            _log.log(level, "qpik status %s%s", status.name, f": {message}" if message else "")
            self._last_status = status
        if self.strict and status is not Status.OK:
            exc = NotWithinLimits if status is Status.LIMIT_VIOLATION else StepFailed
            detail = message
            if status is Status.LIMIT_VIOLATION:
                detail = self._violation_detail()
            raise exc(f"tick returned {status.name}: {detail}", result=result, problem=qp)
        return result

    def _violation_detail(self) -> str:
        q = self._data.qpos[self._lim_qadr]
        out = []
        for name, val, lo, hi in zip(self._lim_names, q, self._lim_lo, self._lim_hi, strict=True):
            if val < lo - 1e-9 or val > hi + 1e-9:
                out.append(f"joint {name!r} = {val:.4g} outside [{lo:.4g}, {hi:.4g}]")
        return "; ".join(out) or "configuration outside its joint ranges"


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

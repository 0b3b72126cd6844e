"""The outcome of one control tick (:class:`StepResult`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, cast

import numpy as np

from ..._status import Status
from ..qp.workspace import Telemetry

_NO_INFO: Mapping[str, Any] = MappingProxyType({})
_new = object.__new__
_get = getattr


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
        backend_info: What the backend reported beyond the solution on the usual tick
            (``BackendResult.info``: ``primal_residual``, ``dual_residual``, ``refined``,
            ...); empty on ticks the fallback answered.
        primal_residual: The backend's own primal residual of this tick's solve [rad/s],
            where it has one (osqp, proxqp); None otherwise.
        dual_residual: The backend's own dual residual, where it has one; None otherwise.
        level_residuals: Norm of each priority level's weighted residual after the command
            [1/s], level 0 first (one entry for a weighted controller).
        level_errors: The task errors grouped by priority level.

    Built by the controller with keywords: ``errors`` says where each task's error is
    (a slice of the ``snapshot`` or an array), ``telemetry`` reads the ``snapshot`` (a
    copy of the QP workspace's telemetry block), ``moved`` tells whether the tick
    commanded a velocity (the snapshot's rows then describe it), ``ranges`` are the
    limited joints' (qpos addresses, lower, upper) for ``limit_margin``.
    """

    __slots__ = (
        "_active",
        "_errors",
        "_info",
        "_level_residuals",
        "_levels",
        "_margin",
        "_moved",
        "_n_active",
        "_nvq",
        "_q",
        "_ranges",
        "_rec",
        "_row",
        "_sigma_min",
        "_snap",
        "_task_errors",
        "_telemetry",
        "_v",
        "attempts",
        "backend",
        "constraint_errors",
        "dt",
        "iterations",
        "message",
        "overrun",
        "solve_time",
        "status",
        "tick_time",
        "unmet_constraints",
    )

    def __init__(
        self,
        *,
        status: Status,
        velocity: np.ndarray,
        q: np.ndarray,
        dt: float,
        solve_time: float,
        tick_time: float,
        iterations: int,
        backend: str,
        errors: tuple[slice | np.ndarray, ...],
        telemetry: Telemetry,
        snapshot: np.ndarray,
        moved: bool,
        ranges: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        constraint_errors: tuple[np.ndarray, ...] = (),
        overrun: bool = False,
        message: str = "",
        unmet_constraints: tuple[str, ...] = (),
        attempts: tuple[Any, ...] = (),
        backend_info: Mapping[str, Any] = _NO_INFO,
    ) -> None:
        self.status = status
        self._v: np.ndarray | None = velocity
        self._q: np.ndarray | None = q
        self._rec: np.ndarray | None = None  # the fast tick's record block (CommittedResult)
        self._row = 0
        self._nvq = (0, 0)
        self._n_active = 0
        self.dt = dt
        self.solve_time = solve_time
        self.tick_time = tick_time
        self.iterations = iterations
        self.backend = backend
        self._errors = errors
        self._telemetry = telemetry
        self._snap: np.ndarray | None = snapshot
        self._moved = moved
        self._ranges = ranges
        self.constraint_errors = constraint_errors
        self.overrun = overrun
        self.message = message
        self.unmet_constraints = unmet_constraints
        self.attempts = attempts
        self._info: Mapping[str, Any] | None = backend_info
        self._task_errors: tuple[np.ndarray, ...] | None = None
        self._active: np.ndarray | None = None
        self._sigma_min: float | None = None
        self._margin: float | None = None
        self._levels: tuple[int, ...] | None = None
        self._level_residuals: tuple[float, ...] | None = None

    @property
    def velocity(self) -> np.ndarray:
        """Commanded velocity (nv,) in [rad/s] / [m/s]; zeros when the tick held."""
        v = _get(self, "_v", None)
        if v is None:  # the controller's fast tick: a view of its record row
            assert self._rec is not None
            v = self._v = self._rec[self._row, : self._nvq[0]]
        return v

    @property
    def q(self) -> np.ndarray:
        """Configuration (nq,) after the tick (read-only)."""
        q = _get(self, "_q", None)
        if q is None:
            nv, nq = self._nvq
            assert self._rec is not None
            q = self._rec[self._row, nv : nv + nq]
            q.flags.writeable = False
            self._q = q
        return q

    @property
    def backend_info(self) -> Mapping[str, Any]:
        """What the backend reported beyond the solution (see the class docstring)."""
        info = _get(self, "_info", None)
        if info is None:
            info = self._info = MappingProxyType({"active": self._n_active})
        return info

    def _snapshot(self) -> np.ndarray:
        snap = _get(self, "_snap", None)
        if snap is None:
            nv, nq = self._nvq
            assert self._rec is not None
            snap = self._snap = self._rec[self._row, nv + nq :]
        return snap

    def set_levels(self, levels: tuple[int, ...], residuals: tuple[float, ...] | None) -> None:
        """Record the priority level of each task and each level's residual norm (None:
        the tick held and no level was solved) (the controller of several levels)."""
        self._levels = levels
        self._level_residuals = () if residuals is None else residuals

    @property
    def level_residuals(self) -> tuple[float, ...]:
        """Norm of each priority level's weighted residual ``|F_k v + r_k|`` after this
        tick's command [1/s], level 0 first; empty when a controller of several levels
        held. With several levels the rows of every task count (posture and damping as
        ``cost * (v + gain e / dt)``); with one weighted level the value is computed lazily
        over its task rows (posture and damping excluded, as for :attr:`progress`)."""
        if _get(self, "_level_residuals", None) is None:
            tel, snap = self._telemetry, self._snapshot()
            W = tel.task_jacobian(snap)
            r = tel.task_residual(snap)
            res = W @ self.velocity + r if self._moved else r
            self._level_residuals = (float(np.linalg.norm(res)),)
        return cast(tuple[float, ...], self._level_residuals)

    @property
    def level_errors(self) -> tuple[tuple[np.ndarray, ...], ...]:
        """The task errors (:attr:`task_errors`) grouped by priority level, level 0 first,
        in task order within a level."""
        errs = self.task_errors
        levels = _get(self, "_levels", None)
        if levels is None:
            return (errs,)
        return tuple(
            tuple(e for e, p in zip(errs, levels, strict=True) if p == k)
            for k in range(max(levels) + 1)
        )

    @property
    def progress(self) -> float:
        """Fraction of the requested task correction this tick's command achieves:
        ``-(r . W v) / (r . r)`` over the task rows (posture and damping excluded), with
        ``W`` the weighted task Jacobian and ``r`` the weighted error per second. 1 is
        all of it; about 0 no progress (singular or unreachable target); negative when
        other objectives (posture) pull against the tasks. 1.0 when the tasks are met or
        the tick held. Computed lazily."""
        if not self._moved:
            return 1.0
        tel, snap = self._telemetry, self._snapshot()
        W = tel.task_jacobian(snap)
        r = tel.task_residual(snap)
        e2 = float(r.dot(r))
        if e2 * self.dt * self.dt <= 1e-16:
            return 1.0
        return -float(r.dot(W @ self.velocity)) / e2

    @property
    def limit_margin(self) -> float:
        """Smallest distance [rad or m] of a limited hinge/slide joint to its range in
        ``q`` (negative: outside; ``inf`` when no joint is limited). Computed lazily."""
        if _get(self, "_margin", None) is None:
            r = self._ranges
            if r is None or not len(r[0]):
                self._margin = math.inf
            else:
                qa = self.q[r[0]]
                self._margin = float(min((qa - r[1]).min(), (r[2] - qa).min()))
        return cast(float, self._margin)

    @property
    def primal_residual(self) -> float | None:
        """The backend's own primal residual of the tick's solve, where it has one."""
        value = self.backend_info.get("primal_residual")
        return None if value is None else float(value)

    @property
    def dual_residual(self) -> float | None:
        """The backend's own dual residual of the tick's solve, where it has one."""
        value = self.backend_info.get("dual_residual")
        return None if value is None else float(value)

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
        if _get(self, "_sigma_min", None) is None:
            W = None
            if self._moved:
                W = self._telemetry.task_jacobian(self._snapshot())
                # Rows of zero cost (a position-only frame task's orientation) are not
                # part of the task: they would make every sigma_min zero.
                W = W[np.abs(W).max(axis=1) > 0.0]
            if W is None or W.shape[0] == 0:
                self._sigma_min = math.nan
            else:
                self._sigma_min = float(np.linalg.svd(W, compute_uv=False)[-1])
        return cast(float, self._sigma_min)

    @property
    def active_bounds(self) -> np.ndarray:
        """Indices of dofs whose velocity sits on a bound (within 1e-9) [computed lazily]."""
        if _get(self, "_active", None) is None:
            if not self._moved:
                self._active = np.zeros(0, dtype=np.intp)
            else:
                tel, snap = self._telemetry, self._snapshot()
                ub, lb = tel.upper_bounds(snap), tel.lower_bounds(snap)
                v = self.velocity
                self._active = np.flatnonzero((v <= lb + 1e-9) | (v >= ub - 1e-9))
        return cast(np.ndarray, self._active)

    @property
    def task_errors(self) -> tuple[np.ndarray, ...]:
        """Unweighted error vector of each task, in task order, at the start of the tick
        (frame tasks: body twist [m, rad]; CoM: [m]; posture: [rad]). Read-only views."""
        if _get(self, "_task_errors", None) is None:
            snap = self._snapshot()
            errs = tuple(snap[e] if type(e) is slice else e for e in self._errors)
            for e in errs:
                e.flags.writeable = False
            self._task_errors = errs
        return cast(tuple[np.ndarray, ...], self._task_errors)

    def __repr__(self) -> str:
        return (
            f"StepResult(status={self.status.name}, |v|={np.linalg.norm(self.velocity):.3g}, "
            f"tick={self.tick_time * 1e6:.1f}us, backend={self.backend!r})"
        )


def _ctx_field(i: int, name: str) -> property:
    return property(lambda self: self._ctx[i], doc=f"The fast tick's {name} (shared).")


class CommittedResult(StepResult):
    """The result of a tick that committed on the controller's fast path
    (:mod:`qpik.ik.control.fast`): a :class:`StepResult` whose velocity, configuration and
    telemetry snapshot are ``_rec[_row]`` (``[v (nv) | q (nq) | telemetry block]``,
    written by the native tick), whose backend info is the size of the solver's active
    set (``_n_active``), and whose other fields are those of a usual tick: what all of a
    controller's fast results share is one tuple, ``_ctx`` = (backend, errors,
    telemetry, ranges, (nv, nq)), and the constants are the class's, so that a tick sets
    ten fields (built by ``FastTick.step``, without ``__init__``)."""

    __slots__ = ("_ctx",)
    _ctx: tuple[Any, ...]

    constraint_errors: tuple[np.ndarray, ...] = ()
    unmet_constraints: tuple[str, ...] = ()
    attempts: tuple[Any, ...] = ()
    message: str = ""
    _moved: bool = True
    backend = _ctx_field(0, "backend")
    _errors = _ctx_field(1, "task errors' places")
    _telemetry = _ctx_field(2, "telemetry reader")
    _ranges = _ctx_field(3, "limited joints' ranges")
    _nvq = _ctx_field(4, "(nv, nq)")

    def __reduce_ex__(self, protocol: Any) -> Any:
        """Pickled and copied as the plain :class:`StepResult` of the same tick (the shared
        fields are read-only here)."""
        fields = {
            "status": self.status,
            "velocity": self.velocity,
            "q": self.q,
            "dt": self.dt,
            "solve_time": self.solve_time,
            "tick_time": self.tick_time,
            "iterations": self.iterations,
            "backend": self.backend,
            "errors": self._errors,
            "telemetry": self._telemetry,
            "snapshot": self._snapshot(),
            "moved": True,
            "ranges": self._ranges,
            "overrun": self.overrun,
            "backend_info": dict(self.backend_info),
        }
        return (_plain_result, (fields,))


def _plain_result(fields: dict[str, Any]) -> StepResult:
    """A :class:`StepResult` of these fields (a :class:`CommittedResult` unpickled)."""
    info = fields.pop("backend_info")
    return StepResult(**fields, backend_info=MappingProxyType(info))

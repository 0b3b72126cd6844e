"""The controller's assembly bound to its backends, rebuilt when a contact switches.

A :class:`Binding` holds what one tick runs on: the assembly of the problem with its
active exact constraints, the primary backend's bound solve over it, the strict-priority
solve (several levels) and whether the whole tick runs in one native call. Constraints
with an ``active`` flag (``qpik.Contact``) are rows of the QP only while active: when the
active set changes, :meth:`Binding.follow` builds the assembly anew and binds the
backends to it (a released contact's rows would be ``0 v = 0``, which the backends read
as dependent rows).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..backends.base import Backend, BackendResult
from ..backends.native import NativeBackend
from ..problem.problem import Problem
from ..qp import kernels as _k
from ..qp.assembler import Assembler
from .hierarchy import Hierarchy
from .recovery import Recovery

__all__ = ["Binding"]

_F64 = np.dtype(np.float64)


class Binding:
    """The assembly, its bound primary solve, the levels and the one-call flag.

    Args:
        problem: The controller's problem (every exact constraint, active or not).
        backends: The chain (the primary first), shared with ``recovery``.
        recovery: The graded fallback (its warm starts are reset on a rebuild).
        solvers, solver_settings: The chain's names and the primary's settings (for the
            levels' own chains).

    Attributes:
        qp: The assembly of the problem with its active constraints.
        primary: The primary backend's bound solve over ``qp``'s arrays.
        hierarchy: The lexicographic solve of ``qp``'s levels, or None (one level).
        one_call: The usual tick runs whole in one native call.
        fast_run: The one native call that also reads the tasks' inputs and writes the
            tick's record (``Assembler.bind_sources``), or None.
        telemetry: ``qp``'s telemetry reader.
        r_task: The row tasks' residuals in ``qp`` (a view).
        stall_rows: The rows that count for STUCK (level 0's with several levels), or
            None (every row task's).
    """

    def __init__(
        self,
        problem: Problem,
        backends: Sequence[Backend],
        recovery: Recovery,
        *,
        solvers: Sequence[str],
        solver_settings: Mapping[str, Any] | None,
    ) -> None:
        self.problem = problem
        self._backends, self._recovery = backends, recovery
        self._solvers, self._settings = solvers, solver_settings
        self._switchable = tuple(c for c in problem.constraints if hasattr(c, "active"))
        self.switchable = bool(self._switchable)
        self._active_set = tuple(bool(c.active) for c in self._switchable)
        self._one_call_allowed = False
        self.one_call = False
        self.fast_run: Callable[..., Any] | None = None
        nv = problem.model.nv
        self._v_shape = (nv,)
        self._no_rows, self._no_rhs = np.zeros((0, nv)), np.zeros(0)
        if not all(self._active_set):
            Assembler(problem)  # every constraint checked now, active or not
        self._build()

    def allow_one_call(self, allowed: bool) -> None:
        """Whether a committed q may come from the native call alone (it needs neither
        the clamp nor the model's equality constraints after the kinematics)."""
        self._one_call_allowed = allowed
        self.one_call = self._bind_one_call()

    def follow(self) -> None:
        """Rebuild when a switchable constraint was activated or released since the last
        tick (the backends are bound anew and their warm starts reset)."""
        now = tuple([bool(c.active) for c in self._switchable])
        if now == self._active_set:
            return
        self._active_set = now
        self._build()
        self._recovery.reset()
        self.one_call = self._bind_one_call()

    def hessian(self, damping: float) -> np.ndarray:
        """The Hessian (nv, nv) of one assembly at the current configuration (dt = 1 s)."""
        self.qp.assemble(1.0, damping)
        return self.qp.H

    def _build(self) -> None:
        active = tuple(c for c in self.problem.constraints if bool(getattr(c, "active", True)))
        qp = Assembler(self.problem.replace(constraints=active))
        self.qp = qp
        self.hierarchy = (
            Hierarchy(qp, self.problem, solvers=self._solvers, solver_settings=self._settings)
            if qp.n_levels > 1
            else None
        )
        self.primary: Callable[[], BackendResult] = self._backends[0].bind(qp)
        self.telemetry = qp.telemetry
        self.r_task: np.ndarray = qp.r[: qp.task_rows]
        # With strict levels a lower level left unmet is the hierarchy's answer, not a
        # stall: only level 0's rows count for STUCK.
        self.stall_rows = qp.level_row_indices(0) if qp.n_levels > 1 else None

    def _bind_one_call(self) -> bool:
        """Whether the assembly's ticks run in one native call (then bound to a solver):
        the primary is qpik's own solver, every task and limit is assembled natively, the
        commit needs nothing after the kinematics, and there is one level."""
        primary = self._backends[0]
        one = (
            isinstance(primary, NativeBackend)
            and self.qp.one_call
            and self._one_call_allowed
            and self.hierarchy is None
        )
        self.fast_run = None
        if one and isinstance(primary, NativeBackend):
            self.qp.bind_native(primary.make_solver())
            self.fast_run = self.qp.bind_sources()
        return one

    def solve_fast(
        self, tol2: float, bound_tol: float
    ) -> tuple[np.ndarray | None, BackendResult | None, float]:
        """The primary backend's bound solve and the one-pass check of its answer: (the
        answer clipped into the bounds or None, the backend's result or None when it
        raised, |v|^2 or -1), with ``tol2`` the bound on ``|x - clip(x)|^2`` and
        ``bound_tol`` on the rows' excess [rad/s]."""
        try:
            res = self.primary()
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
        qp = self.qp
        clipped = np.empty(self._v_shape)
        G, h = (self._no_rows, self._no_rhs) if qp.G is None or qp.h is None else (qp.G, qp.h)
        moved2, v_norm2, excess, h_max = _k.check_solution(x, qp.lb, qp.ub, clipped, G, h)
        tol = bound_tol
        if moved2 <= tol2 and (excess <= tol or excess <= tol * (1.0 + h_max)):
            return clipped, res, v_norm2
        return None, res, -1.0

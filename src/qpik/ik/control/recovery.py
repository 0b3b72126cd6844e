"""The graded fallback of a tick whose fast path failed (fault path only).

:class:`Recovery` holds the backend chain. When the primary backend's answer is not
usable (it raised, found nothing, or its solution fails the checks), or the tick needs
the general path (a joint outside its range, exact constraints), :meth:`Recovery.recover`
tries in turn: a cold retry of the primary, the rest of the chain (each warm-started one
retried cold once), the QP with its exact constraints relaxed into heavily weighted
objectives, and finally a hold with a diagnosis. It returns a :class:`Recovered`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..._errors import QpikError, SolverError
from ..._status import Status
from ..backends.base import Backend, BackendOutcome, BackendResult
from ..problem.problem import Problem
from ..qp import kernels as _k
from ..qp.assembler import Assembler


class Attempt(NamedTuple):
    """One failed solve of the chain: ``(backend, status, message)``."""

    backend: str
    status: Status
    message: str


@dataclass(frozen=True)
class Recovered:
    """What the fallback produced.

    Attributes:
        velocity: The command (nv,), or None: the tick holds.
        status: The tick's status when a command was found (``FALLBACK``, ``RELAXED``, or
            the status the tick had); otherwise the failure's.
        message: Detail of the failures (or of the relaxation).
        solve_time: Wall time of all backend calls [s].
        iterations: Their iterations.
        backend: The backend that produced the command ("" when none did).
        attempts: The chain's failures, in order.
        unmet: Exact constraints the command (or the diagnostic solve) does not meet.
    """

    velocity: np.ndarray | None
    status: Status
    message: str
    solve_time: float
    iterations: int
    backend: str
    attempts: tuple[Attempt, ...]
    unmet: tuple[str, ...]


@dataclass(frozen=True)
class _ChainOutcome:
    """A solve through the backend chain."""

    velocity: np.ndarray | None
    failure: tuple[Status, str]  # (status, message) of the last failure
    solve_time: float
    iterations: int
    backend: str
    attempts: tuple[Attempt, ...]


_OK_INFO = (Status.OK, "")


def backend_name(backend: Backend) -> str:
    """The backend's name as a string."""
    name = backend.name
    return str(getattr(name, "value", name))


class Recovery:
    """The graded fallback over a backend chain (the first backend is the primary).

    Args:
        backends: The chain.
        problem: The controller's problem: its configuration, tasks and limits (for the
            relaxed QP and the diagnosis), ``bound_tol`` (on bound and row residuals
            [rad/s]), ``relax`` and ``relax_cost`` (exact constraints relaxed into
            objectives of that cost when the QP is infeasible) and ``damping`` (for the
            relaxed QP).
    """

    def __init__(self, backends: Sequence[Backend], problem: Problem) -> None:
        self.backends = list(backends)
        self.primary = backend_name(self.backends[0])
        self.problem = problem
        self._configuration = problem.configuration
        self._model = problem.model
        self.bound_tol = problem.bound_tol
        self._tol2 = self.bound_tol**2 * self._model.nv  # on |x - clip(x)|^2
        self.relax = problem.relax
        self.relax_cost = problem.relax_cost
        self.damping = problem.damping
        self._relaxed_qp: Assembler | None = None
        self.cause: BaseException | None = None
        """The exception behind the last failure (kept for ``raise ... from``)."""

    def reset(self) -> None:
        """Forget every backend's warm start."""
        for backend in self.backends:
            backend.reset()

    # ------------------------------------------------------------------ checks

    def check(self, qp: Assembler, res: BackendResult) -> np.ndarray | tuple[Status, str]:
        """The backend's solution clipped into the bounds, or why it is not usable."""
        nv = qp.nv
        if not res.found:
            return Status.INFEASIBLE, f"no solution ({res.status})"
        x = res.x
        if type(x) is not np.ndarray or x.shape != (nv,):
            shape = None if x is None else getattr(x, "shape", type(x).__name__)
            return Status.SOLVER_ERROR, f"solution has shape {shape}, expected ({nv},)"
        # Clip into the bounds and measure how far that moved x; NaN and inf show up here.
        clipped = np.empty(nv)
        moved2 = _k.bound_deviation(np.array(x, dtype=float), qp.lb, qp.ub, clipped)
        if not moved2 <= self._tol2:
            if not np.isfinite(x).all():
                return Status.SOLVER_ERROR, "solution is not finite"
            return Status.INACCURATE, f"solution violates its bounds by {math.sqrt(moved2):.3g}"
        viol = self._row_violation(qp.G, qp.h, clipped, equality=False)
        if viol is not None:
            return Status.INACCURATE, f"solution violates an inequality by {viol:.3g}"
        viol = self._row_violation(qp.A, qp.b, clipped, equality=True)
        if viol is not None:
            return Status.INACCURATE, f"solution violates an equality by {viol:.3g}"
        return clipped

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

    # ------------------------------------------------------------------ the fallback

    def recover(
        self,
        qp: Assembler,
        dt: float,
        status: Status,
        res: BackendResult | None,
        *,
        fast: bool,
        v_prev: np.ndarray | None = None,
    ) -> Recovered:
        """The graded fallback: a cold retry of the primary after a failed fast path
        (``fast``: the fast path ran and gave ``res``, None when it raised), the rest of
        the chain, relaxation of the exact constraints, and finally a hold."""
        attempts: tuple[Attempt, ...] = ()
        skip = 0
        if fast:
            attempts, skip = self._fast_failure(qp, res, self.cause)
        out = self._solve(qp, skip=skip, retry=fast)
        info = out.failure
        if not out.attempts and attempts:  # nothing left to try after the fast path's
            info = (attempts[-1].status, attempts[-1].message)
        attempts += out.attempts
        v, solve_time, iters, name = out.velocity, out.solve_time, out.iterations, out.backend
        unmet: tuple[str, ...] = ()
        message = ""
        if v is None:
            v, status, info, unmet, attempts, solve_time, iters, name = self._degrade(
                qp, dt, status, info, attempts, solve_time, iters, v_prev
            )
            if v is not None:
                message = info[1]
        elif attempts and status is Status.OK:
            status = Status.FALLBACK
        if v is None:
            return Recovered(None, info[0], info[1], solve_time, iters, "", attempts, unmet)
        if not message and attempts:
            message = "; ".join(a.message for a in attempts)
        return Recovered(v, status, message, solve_time, iters, name, attempts, unmet)

    def solve_chain(self, qp: Any, *, skip: int = 0) -> _ChainOutcome:
        """Solve a QP other than the tick's (a lower priority level, with the attributes
        ``nv, H, c, lb, ub, G, h, A, b, limit_violation``) through the chain: each backend
        in turn (after the first ``skip``, which already failed on it), the first and any
        warm-started one retried cold once; nothing relaxed."""
        return self._solve(qp, skip=skip)

    def _fast_failure(
        self, qp: Assembler, res: BackendResult | None, err: BaseException | None
    ) -> tuple[tuple[Attempt, ...], int]:
        """Record why the primary's fast-path answer was not used and make its retry in
        the chain a cold one. Returns (attempts, backends to skip)."""
        name = self.primary
        self.backends[0].reset()
        if err is not None or res is None:
            text = f"{name}: {err}" if isinstance(err, SolverError) else f"{name} raised {err!r}"
            return (Attempt(name, Status.SOLVER_ERROR, text),), 0
        checked = self.check(qp, res)
        if isinstance(checked, np.ndarray):
            # The full check accepts what the fast path's did not: an answer of another
            # dtype or memory layout than the fast path's compiled check takes.
            checked = (Status.INACCURATE, "rejected by the fast-path check")
        # A second run would only double an iteration or time limit.
        skip = 1 if res.outcome is BackendOutcome.LIMIT_REACHED else 0
        return (Attempt(name, checked[0], f"{name}: {checked[1]}"),), skip

    def _solve(self, qp: Assembler, *, skip: int = 0, retry: bool = False) -> _ChainOutcome:
        """Try the backends of the chain in turn (after the first ``skip``; ``retry``: the
        primary already failed this tick and runs again from cold)."""
        if not retry:
            self.cause = None
        if qp.limit_violation and (qp.lb > qp.ub + self.bound_tol).any():
            bad = np.flatnonzero(qp.lb > qp.ub + self.bound_tol)
            msg = f"empty bounds on {self._dof_names(bad)}"
            return _ChainOutcome(None, (Status.INFEASIBLE, msg), 0.0, 0, "", ())
        solve_time = 0.0
        iters = 0
        attempts: tuple[Attempt, ...] = ()
        for i, backend in enumerate(self.backends):
            if i < skip:
                continue
            name = backend_name(backend)
            retried = retry and i == 0
            x, attempt, res, st, it = self._attempt(
                backend, f"{name} (cold retry)" if retried else name, qp, cold=False
            )
            solve_time += st
            iters += it
            if x is not None:
                return _ChainOutcome(x, _OK_INFO, solve_time, iters, name, attempts)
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
                    return _ChainOutcome(x, _OK_INFO, solve_time, iters, name, attempts)
                attempts += (attempt,)
        last = attempts[-1] if attempts else Attempt("", Status.SOLVER_ERROR, "no backend ran")
        return _ChainOutcome(None, (last.status, last.message), solve_time, iters, "", attempts)

    def _attempt(
        self, backend: Backend, label: str, qp: Assembler, *, cold: bool
    ) -> tuple[np.ndarray | None, Attempt, BackendResult | None, float, int]:
        """One checked solve. Returns (v or None, the attempt's record, the backend's
        result or None when it raised, solve time, iterations)."""
        if cold:
            backend.reset()
        try:
            res = backend.solve(qp.H, qp.c, qp.lb, qp.ub, qp.G, qp.h, qp.A, qp.b, check=False)
        except SolverError as err:
            self.cause = err
            return None, Attempt(label, Status.SOLVER_ERROR, f"{label}: {err}"), None, 0.0, 0
        except QpikError:
            raise
        except Exception as err:  # a backend bug must not escape as a foreign type
            backend.reset()
            self.cause = err
            return None, Attempt(label, Status.SOLVER_ERROR, f"{label} raised {err!r}"), None, 0, 0
        checked = self.check(qp, res)
        if isinstance(checked, np.ndarray):
            return checked, Attempt(label, Status.OK, ""), res, res.solve_time, res.iterations
        if res.found:
            # The backend believes it succeeded: forget its warm start, which may hold
            # the rejected (non-finite or infeasible) iterate.
            backend.reset()
        attempt = Attempt(label, checked[0], f"{label}: {checked[1]}")
        return None, attempt, res, res.solve_time, res.iterations

    def _degrade(
        self,
        qp: Assembler,
        dt: float,
        status: Status,
        info: tuple[Status, str],
        attempts: tuple[Attempt, ...],
        solve_time: float,
        iters: int,
        v_prev: np.ndarray | None,
    ) -> tuple[
        np.ndarray | None,
        Status,
        tuple[Status, str],
        tuple[str, ...],
        tuple[Attempt, ...],
        float,
        int,
        str,
    ]:
        """Last steps of the fallback: the whole chain failed. With exact constraints,
        solve again with them relaxed into objectives and report the constraints that
        cannot be met; otherwise hold, with a diagnosis. Returns v (None: hold) and the
        tick's facts (status, (failure status, message), unmet, attempts, solve time,
        iterations, backend)."""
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
        cause = self.cause
        relaxed = self._solve_relaxed(qp, dt, v_prev)
        self.cause = cause
        solve_time += relaxed.solve_time
        iters += relaxed.iterations
        attempts = attempts + tuple(
            Attempt(f"{a.backend} (relaxed)", a.status, a.message) for a in relaxed.attempts
        )
        v = relaxed.velocity
        if v is None:
            return None, status, info, (), attempts, solve_time, iters, ""
        unmet, detail = qp.unmet_constraints(v, self.bound_tol)
        if self.relax:
            if status is Status.OK:
                status = Status.RELAXED
            note = f"unmet: {detail}" if detail else "all met within tolerance"
            info = (Status.RELAXED, f"{info[1]}; exact constraints relaxed into objectives, {note}")
            return v, status, info, unmet, attempts, solve_time, iters, relaxed.backend
        # Relaxation disabled: hold, but say which constraints conflict.
        if unmet:
            info = (info[0], f"{info[1]}; cannot be met together: {detail}")
        return None, status, info, unmet, attempts, solve_time, iters, ""

    def _solve_relaxed(self, qp: Assembler, dt: float, v_prev: np.ndarray | None) -> _ChainOutcome:
        """Re-solve with the exact constraints as heavily weighted objectives."""
        if self._relaxed_qp is None:
            # Every task weighted (one level), no exact constraint: they become objectives.
            self._relaxed_qp = Assembler(self.problem.replace(constraints=(), priorities=()))
        rq = self._relaxed_qp
        rq.assemble(dt, self.damping, v_prev)
        if qp.A is not None and qp.b is not None:
            w2 = self.relax_cost**2
            rq.H += w2 * (qp.A.T @ qp.A)
            rq.c -= w2 * (qp.b @ qp.A)
        if not rq.is_finite():
            return _ChainOutcome(
                None, (Status.INVALID_STATE, "non-finite relaxed problem"), 0, 0, "", ()
            )
        return self._solve(rq, retry=True)

    # ------------------------------------------------------------------ diagnosis

    def _hold_feasible(self, qp: Assembler) -> bool:
        tol = self.bound_tol
        if (qp.lb > tol).any() or (qp.ub < -tol).any():
            return False
        if qp.G is not None and qp.h is not None and (qp.h < -tol).any():
            return False
        return not (qp.b is not None and (np.abs(qp.b) > tol).any())

    def _infeasibility_detail(self, qp: Assembler, dt: float) -> str:
        """Which limits exclude holding still (Drake's GetInfeasibleConstraintNames in
        spirit)."""
        out = []
        bad = np.flatnonzero(qp.lb > qp.ub + self.bound_tol)
        if bad.size:
            out.append(f"empty velocity bounds on {self._dof_names(bad)}")
        cfg = self._configuration
        for i, limit in enumerate(self.problem.limits):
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

    def _dof_names(self, dofs: np.ndarray) -> str:
        m = self._model
        out = []
        for d in dofs.tolist():
            j = int(m.dof_jntid[d])
            out.append(f"dof {d} (joint {m.joint(j).name!r})")
        return ", ".join(out)

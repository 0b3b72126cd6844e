"""Strict task priorities: the lexicographic solve of a controller's levels.

A controller built with a list of levels (``tasks=[[t_a], [t_b, t_c], [posture]]``)
assembles one QP per tick as usual (one workspace: every level's rows of ``W`` and ``r``,
the bounds, the limit rows and the exact constraints), then solves it level by level.
Level 0 is the tick's QP with only level 0's objective (the controller solves it on its
general path: the primary backend, the graded fallback). Each lower level ``k`` solves::

    minimize    1/2 v^T (H_k + mu I) v + c_k^T v
    subject to  lb <= v <= ub,   G v <= h,   Q_k v = Q_k v_{k-1}

``H_k, c_k`` are level ``k``'s objective (:meth:`Assembler.level_objective`), ``mu`` the
tick's regularization (damping and the Levenberg-Marquardt terms) and ``Q_k`` an
orthonormal basis of the row space of the exact constraints and of every higher level's
weighted rows ``[A; F_0; ...; F_{k-1}]`` (:meth:`Assembler.level_rows`). The equality keeps
each higher level's achieved task velocity ``F_j v = F_j v_j``, so its residual
``F_j v + r_j`` stays what that level achieved: this is the slack formulation of the
hierarchical QP (Kanoun et al. 2011; Escande et al. 2014) with every higher level's slack
fixed at its optimum. Because ``v_{k-1}`` meets all of it (the bounds, the limit rows and
the higher levels' rows), a level is never infeasible because a higher one could not be
met exactly; and an orthonormal basis (instead of the stacked rows themselves, which are
linearly dependent as soon as the levels have more rows than the robot has dofs) keeps
active-set backends away from degenerate equalities. When the basis spans every dof no
freedom is left and the remaining levels are skipped (their answer is ``v_{k-1}``).

With qpik's own solver (``"native"``) first in the chain, every level runs in one native
call per tick (``qpik._native.Levels``, ``src/native/hierarchy.cpp``: the same QPs, the
basis grown by Gram-Schmidt instead of an SVD, one persistent ``DenseQP`` per level, each
answer checked as :meth:`Recovery.check` does). Where that call stops (a level's QP
fails or its answer is rejected) the general path takes over: level 0 on the controller's
graded fallback, a lower level on the rest of its chain. Levels with dense task terms
(mink tasks without rows) and other primary backends run on the general path throughout.

Each lower level has its own persistent backend chain (the controller's solver and
fallbacks, one adapter each, warm-started from the level's previous tick). A level whose
chain fails keeps the level above's command, which meets every limit and every higher
level; the tick then reports ``FALLBACK`` with the level and the failures, as it does
when a level needed a backend of its chain after the first.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import mink
import numpy as np

from ..._status import Status
from ..backends.base import Backend
from ..backends.native import NativeBackend, _module
from ..backends.quadprog import require_positive_definite
from ..backends.registry import make_backend
from ..problem.problem import Problem
from ..qp.assembler import Assembler
from ..qp.kernels import Outcome
from .recovery import Attempt, Recovery

__all__ = ["Hierarchy", "LevelOutcome"]

RANK_TOL = 1e-9
"""Singular values of the (row-normalized) stacked higher-level rows below ``RANK_TOL``
times the largest are not kept in the equality basis ``Q_k``."""


class LevelOutcome(NamedTuple):
    """What the lower levels of one tick produced.

    Attributes:
        velocity: The command (nv,) after the last level that solved [rad/s or m/s].
        residuals: Norm of each level's weighted residual ``|F_k v + r_k|`` [1/s] at
            ``velocity``, level 0 first.
        solve_time: Wall time of the lower levels' backend calls [s].
        iterations: Their iterations.
        failed: The first level whose chain failed (it and the levels below it kept the
            level above's command), or None.
        message: Detail of the levels that needed their fallback or failed ("" when
            every level's first backend solved it).
        attempts: The failed solves of the lower levels, in order (non-empty: the tick
            reports ``FALLBACK``).
        committed: The native call also integrated the configuration by ``velocity`` and
            updated its kinematics (:meth:`Hierarchy.solve_all` with ``dt``).
    """

    velocity: np.ndarray
    residuals: tuple[float, ...]
    solve_time: float
    iterations: int
    failed: int | None
    message: str
    attempts: tuple[Attempt, ...]
    committed: bool = False

    def tick_status(self, status: Status) -> Status:
        """The tick's status after these levels: ``FALLBACK`` instead of ``OK`` when a
        level needed its fallback or failed."""
        if (self.attempts or self.failed is not None) and status is Status.OK:
            return Status.FALLBACK
        return status


class _LevelQP:
    """One lower level's QP in the attributes the backend chain and its check read."""

    __slots__ = ("A", "G", "H", "b", "c", "h", "lb", "limit_violation", "nv", "ub")

    def __init__(self, qp: Assembler) -> None:
        self.nv = qp.nv
        self.H = np.zeros((qp.nv, qp.nv))
        self.c = np.zeros(qp.nv)
        self.lb, self.ub = qp.lb, qp.ub
        self.G, self.h = qp.G, qp.h
        self.A: np.ndarray | None = None
        self.b: np.ndarray | None = None
        self.limit_violation = qp.limit_violation


class Hierarchy:
    """The lexicographic solve of an assembler's priority levels (more than one).

    Args:
        qp: The controller's assembler (of a problem with several priority levels).
        solvers: The backend names of the chain (the controller's solver, then its
            fallbacks); each lower level gets its own adapters.
        solver_settings: Settings of the first backend.
        problem: The controller's problem (its configuration for the chain's diagnosis,
            its tasks and limits, ``bound_tol`` on bound, row and equality residuals
            [rad/s], and ``damping``: quadprog, which needs a positive-definite Hessian,
            is refused without it).
    """

    def __init__(
        self,
        qp: Assembler,
        problem: Problem,
        *,
        solvers: Sequence[str],
        solver_settings: Mapping[str, Any] | None,
    ) -> None:
        require_positive_definite(solvers, problem.damping, None)
        self.n_levels = qp.n_levels
        bound_tol = problem.bound_tol
        self._bound_tol = bound_tol
        # Each lower level's chain: no relaxation and no damping of its own.
        chain_problem = problem.replace(relax=False, relax_cost=0.0, damping=0.0)
        self._chains: list[Recovery] = []
        for _ in range(1, self.n_levels):
            backends: list[Backend] = [
                make_backend(n, qp.nv, settings=solver_settings if i == 0 else None)
                for i, n in enumerate(solvers)
            ]
            self._chains.append(Recovery(backends, chain_problem))
        self._objectives: list[tuple[np.ndarray, np.ndarray]] = []
        self._rows: list[tuple[np.ndarray, np.ndarray]] = []
        self._mu = 0.0
        self._native: _NativeLevels | None = None
        if self._chains and isinstance(self._chains[0].backends[0], NativeBackend):
            self._native = _NativeLevels.of(
                qp, solver_settings or {}, bound_tol, problem.configuration
            )

    @property
    def native(self) -> bool:
        """Every level runs in one native call per tick (while it succeeds)."""
        return self._native is not None

    def reset(self) -> None:
        """Forget every lower level's warm start."""
        for chain in self._chains:
            chain.reset()

    def load_level_zero(self, qp: Assembler) -> None:
        """After an assembly: read every level's objective and rows from the workspace
        and put level 0's objective (with the regularization) into ``qp.H``, ``qp.c``,
        where the controller's general path solves it."""
        self._load(qp)
        H0, c0 = self._objectives[0]
        qp.H[:] = H0
        qp.H.reshape(-1)[:: qp.nv + 1] += self._mu
        qp.c[:] = c0

    def _load(self, qp: Assembler) -> None:
        self._mu = float(qp.regularization)
        self._objectives = [qp.level_objective(k) for k in range(self.n_levels)]
        self._rows = [qp.level_rows(k) for k in range(self.n_levels)]

    def residuals(self, v: np.ndarray) -> tuple[float, ...]:
        """``|F_k v + r_k|`` [1/s] of each level at the last :meth:`load_level_zero`."""
        return tuple(float(np.linalg.norm(F @ v + r)) for F, r in self._rows)

    def solve_all(self, qp: Assembler, dt: float = 0.0) -> LevelOutcome | None:
        """Every level in one native call (qpik's solver first in the chain, no joint out
        of its range); a lower level that call cannot solve continues on its chain. None:
        level 0 needs the controller's general path; its objective is then in ``qp.H``,
        ``qp.c`` (:meth:`load_level_zero`) and :meth:`solve_lower` follows.

        Args:
            qp: The assembled tick.
            dt: When positive, the call also integrates the configuration by the command
                over ``dt`` [s] and updates its kinematics if every level solved in it
                (the outcome says ``committed``), as the one-call tick does."""
        native = self._native
        if native is not None and not qp.limit_violation and native.ready(qp):
            self._rows = []  # a new assembly: read again only if a level needs its chain
            done = native.solve(qp, 0, dt)
            if done.level < 0:  # the usual tick
                v = native.v.copy()
                return LevelOutcome(
                    v,
                    done.residuals,
                    done.solve_time,
                    done.iterations,
                    None,
                    "",
                    (),
                    done.committed,
                )
            if done.level > 0:
                return self._levels(qp, native.v.copy(), done.level, done)
        self.load_level_zero(qp)
        return None

    def solve_lower(self, qp: Assembler, v0: np.ndarray) -> LevelOutcome:
        """Levels 1.. after level 0's checked command ``v0`` (same tick, same assembly,
        after :meth:`load_level_zero`)."""
        out = self._levels(qp, v0.copy(), 1)
        if out is None:  # only a failure of level 0 in the native call gives None
            raise RuntimeError("the lower levels returned no outcome")
        return out

    def _levels(
        self, qp: Assembler, v: np.ndarray, first: int, done: _NativeRun | None = None
    ) -> LevelOutcome | None:
        """Levels ``first``.. into ``v`` (which holds level ``first - 1``'s command): in
        the native call while it succeeds, a level it stops at on the rest of that
        level's chain, then natively again (``done``: the native call already stopped at
        ``first``). None: level 0 failed in the native call."""
        native = self._native
        if native is not None and (qp.limit_violation or not native.ready(qp)):
            native = None
        solve_time, iters = 0.0, 0
        attempts: tuple[Attempt, ...] = ()
        notes: list[str] = []
        failed: int | None = None
        residuals: tuple[float, ...] | None = None
        k = first
        while k < self.n_levels:
            skip = 0
            if native is not None:
                if done is None:
                    native.v[:] = v
                    done = native.solve(qp, k)
                    v = native.v.copy()  # level done.level - 1's command when it stopped
                solve_time += done.solve_time
                iters += done.iterations
                if done.level < 0:
                    residuals = done.residuals
                    break
                if done.level == 0:
                    return None
                k, skip = done.level, 1
                attempts += (done.attempt,)
                done = None
            if not self._rows:
                self._load(qp)
            Q = self._basis(qp, k)
            if Q.shape[0] >= qp.nv:
                break  # no freedom left: the remaining levels are decided
            out = self._chains[k - 1].solve_chain(self._level_qp(qp, k, Q, v), skip=skip)
            solve_time += out.solve_time
            iters += out.iterations
            tried = tuple(
                Attempt(f"level {k}: {a.backend}", a.status, f"level {k}: {a.message}")
                for a in out.attempts
            )
            prefix = f"level {k}: "
            failures = [
                a.message.removeprefix(prefix) for a in attempts if a.backend.startswith(prefix)
            ]
            failures += [a.message for a in out.attempts]
            attempts += tried
            if out.velocity is None:
                failed = k
                reason = out.failure[1] if out.attempts or not failures else failures[-1]
                notes.append(
                    f"priority level {k} could not be solved ({reason}); levels >= {k} keep "
                    f"level {k - 1}'s command"
                )
                break
            if failures:
                notes.append(
                    f"priority level {k} solved by {out.backend} after: {'; '.join(failures)}"
                )
            v = out.velocity
            k += 1
        if residuals is None:
            if not self._rows:
                self._load(qp)
            residuals = self.residuals(v)
        return LevelOutcome(v, residuals, solve_time, iters, failed, "; ".join(notes), attempts)

    def _basis(self, qp: Assembler, k: int) -> np.ndarray:
        """``Q_k``: the orthonormal basis of ``[A; F_0; ...; F_{k-1}]``'s rows."""
        stack = [] if qp.A is None else [qp.A]
        return _row_basis(np.vstack([*stack, *(self._rows[j][0] for j in range(k))]))

    def _level_qp(self, qp: Assembler, k: int, Q: np.ndarray, v: np.ndarray) -> _LevelQP:
        """Level ``k``'s QP after the command ``v`` of the level above."""
        nv = qp.nv
        H, c = self._objectives[k]
        lq = _LevelQP(qp)
        lq.H[:] = H
        lq.H.reshape(-1)[:: nv + 1] += self._mu
        lq.c[:] = c
        if Q.shape[0]:
            lq.A, lq.b = Q, Q @ v
        return lq


class _NativeRun(NamedTuple):
    """What one call of :class:`_NativeLevels` did.

    Attributes:
        level: The level it stopped at (-1: every level from the start was solved).
        attempt: That level's failed attempt (meaningless when ``level < 0``).
        residuals: Every level's residual at the command (when ``level < 0``).
        solve_time: Wall time of the call [s].
        iterations: The solver's iterations over the levels it ran.
        committed: It also integrated the configuration (a run with ``dt``).
    """

    level: int
    attempt: Attempt
    residuals: tuple[float, ...]
    solve_time: float
    iterations: int
    committed: bool = False


_NO_ATTEMPT = Attempt("", Status.OK, "")
_QP_WORDS = {1: "infeasible", 2: "iteration limit", 3: "non-finite input"}
_QP_WORDS |= {4: "H not positive definite", 5: "dependent constraints"}
_CHECK_WORDS = {1: "its bounds", 2: "an inequality", 3: "an equality"}


class _NativeLevels:
    """The levels in one call of ``qpik._native.Levels`` over the assembler's workspace:
    level ``k``'s rows of ``W`` and ``r`` (by index), its diagonal terms gathered into row
    ``k`` of ``D2`` / ``CD`` each tick, the bounds and the limit and equality rows (bound
    once; bound again when the assembler hands other row arrays)."""

    def __init__(
        self,
        qp: Assembler,
        diagonals: list[tuple[tuple[np.ndarray, np.ndarray], ...]],
        settings: Mapping[str, Any],
        bound_tol: float,
        configuration: mink.Configuration,
    ) -> None:
        nv, n = qp.nv, qp.n_levels
        self._levels = _module().Levels(nv, n)
        self._levels.bind_model(configuration.model, configuration.data)
        if "feas_tol" in settings:
            self._levels.feas_tol = float(settings["feas_tol"])
        rows = [np.asarray(qp.level_row_indices(k), dtype=np.int64) for k in range(n)]
        self._rows = np.ascontiguousarray(np.concatenate(rows), dtype=np.int64)
        self._offsets = np.cumsum([0, *(len(r) for r in rows)]).astype(np.int64)
        # Each level's diagonal terms: the term's own arrays (read in place) when it has
        # one, zeros without, their sum (each tick, into a row of _sums) with several.
        zero = np.zeros(nv)
        self._D2: list[np.ndarray] = [zero] * n
        self._CD: list[np.ndarray] = [zero] * n
        self._sums: list[tuple[np.ndarray, np.ndarray, tuple[Any, ...]]] = []
        for k, terms in enumerate(diagonals):
            if len(terms) == 1:
                self._D2[k], self._CD[k] = terms[0]
            elif terms:
                self._D2[k], self._CD[k] = np.zeros(nv), np.zeros(nv)
                self._sums.append((self._D2[k], self._CD[k], terms))
        self.v = np.zeros(nv)
        """The command (nv,): level ``start - 1``'s on entry, the last solved level's on
        return [rad/s or m/s]."""
        self._res = np.zeros(n)
        self._none = np.zeros((0, nv)), np.zeros(0)
        self._bound_tol = bound_tol
        self._G: Any = False  # the row arrays last bound (False: none yet)
        self._h: Any = False
        self._A: Any = False
        self._b: Any = False

    @classmethod
    def of(
        cls,
        qp: Assembler,
        settings: Mapping[str, Any],
        bound_tol: float,
        configuration: mink.Configuration,
    ) -> _NativeLevels | None:
        """For this assembler, or None when a level has dense task terms (or the
        solver's settings are ones the native call does not take)."""
        diagonals = [qp.level_diagonals(k) for k in range(qp.n_levels)]
        if any(d is None for d in diagonals) or set(settings) - {"feas_tol"}:
            return None
        diag = [d for d in diagonals if d is not None]
        return cls(qp, diag, settings, bound_tol, configuration)

    def ready(self, qp: Assembler) -> bool:
        """Prepare a tick's calls after an assembly: the sums of the levels with several
        diagonal terms, the row arrays bound again if the assembler's changed. False:
        the binding does not take the assembler's arrays as they are (no native call)."""
        for d2_sum, c_sum, terms in self._sums:
            np.copyto(d2_sum, terms[0][0])
            np.copyto(c_sum, terms[0][1])
            for d2, c in terms[1:]:
                d2_sum += d2
                c_sum += c
        if qp.G is not self._G or qp.h is not self._h or qp.A is not self._A or qp.b is not self._b:
            try:
                self._bind(qp)
            except (TypeError, ValueError):  # another dtype or layout: the general path
                self._G = False
                return False
        return True

    def solve(self, qp: Assembler, start: int, dt: float = 0.0) -> _NativeRun:
        """Levels ``start``.. into :attr:`v` (holding level ``start - 1``'s command;
        after :meth:`ready`); with ``dt`` > 0 [s] and every level solved, the
        configuration integrated too."""
        code, level, qp_status, iters, solve_time, check, excess, committed = self._levels.run(
            float(qp.regularization), start, self._bound_tol, dt
        )
        if code == Outcome.COMMITTED:
            res = tuple(self._res.tolist())
            return _NativeRun(-1, _NO_ATTEMPT, res, solve_time, iters, committed)
        name = f"level {level}: {NativeBackend.name.value}"
        if code == Outcome.NOT_SOLVED:
            word = _QP_WORDS.get(qp_status, f"status {qp_status}")
            attempt = Attempt(name, Status.INFEASIBLE, f"{name}: no solution ({word})")
        elif math.isfinite(excess):
            detail = f"solution violates {_CHECK_WORDS.get(check, 'a check')} by {excess:.3g}"
            attempt = Attempt(name, Status.INACCURATE, f"{name}: {detail}")
        else:
            attempt = Attempt(name, Status.SOLVER_ERROR, f"{name}: solution is not finite")
        return _NativeRun(level, attempt, (), solve_time, iters)

    def _bind(self, qp: Assembler) -> None:
        self._G, self._h, self._A, self._b = qp.G, qp.h, qp.A, qp.b
        G, h = (qp.G, qp.h) if qp.G is not None and qp.h is not None else self._none
        A, b = (qp.A, qp.b) if qp.A is not None and qp.b is not None else self._none
        self._levels.bind(
            qp.W, qp.r, self._rows, self._offsets, self._D2, self._CD, qp.lb, qp.ub,
            G, h, A, b, self.v, self._res,
        )  # fmt: skip


def _row_basis(M: np.ndarray) -> np.ndarray:
    """An orthonormal basis ``(r, nv)`` of the row space of ``M`` (rows scaled to unit
    norm first; singular values below ``RANK_TOL`` times the largest dropped)."""
    norms = np.sqrt(np.einsum("ij,ij->i", M, M))
    M = M[norms > 0.0] / norms[norms > 0.0, None]
    if not M.shape[0]:
        return np.zeros((0, M.shape[1]))
    _, s, Vt = np.linalg.svd(M, full_matrices=False)
    rank = int(np.count_nonzero(s > RANK_TOL * s[0])) if math.isfinite(s[0]) else 0
    return Vt[:rank]

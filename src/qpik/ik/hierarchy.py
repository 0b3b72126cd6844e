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

Each lower level has its own persistent backend chain (the controller's solver and
fallbacks, one adapter each, warm-started from the level's previous tick). A level whose
chain fails keeps the level above's command, which meets every limit and every higher
level; the tick then reports ``FALLBACK`` with the level and the failures, as it does
when a level needed a backend of its chain after the first.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mink
import numpy as np

from .backends.base import Backend
from .backends.registry import make_backend
from .qp.assembler import Assembler
from .recovery import Attempt, Recovery

__all__ = ["Hierarchy", "LevelOutcome"]

RANK_TOL = 1e-9
"""Singular values of the (row-normalized) stacked higher-level rows below ``RANK_TOL``
times the largest are not kept in the equality basis ``Q_k``."""


@dataclass(frozen=True)
class LevelOutcome:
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
    """

    velocity: np.ndarray
    residuals: tuple[float, ...]
    solve_time: float
    iterations: int
    failed: int | None
    message: str
    attempts: tuple[Attempt, ...]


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
        qp: The controller's assembler (built with ``priorities=``).
        solvers: The backend names of the chain (the controller's solver, then its
            fallbacks); each lower level gets its own adapters.
        solver_settings: Settings of the first backend.
        configuration: The controller's configuration (for the chain's diagnosis).
        tasks, limits: The controller's.
        bound_tol: Tolerance on bound, row and equality residuals [rad/s].
    """

    def __init__(
        self,
        qp: Assembler,
        *,
        solvers: Sequence[str],
        solver_settings: Mapping[str, Any] | None,
        configuration: mink.Configuration,
        tasks: Sequence[Any],
        limits: Sequence[Any],
        bound_tol: float,
    ) -> None:
        self.n_levels = qp.n_levels
        self._chains: list[Recovery] = []
        for _ in range(1, self.n_levels):
            backends: list[Backend] = [
                make_backend(n, qp.nv, settings=solver_settings if i == 0 else None)
                for i, n in enumerate(solvers)
            ]
            self._chains.append(
                Recovery(
                    backends,
                    configuration=configuration,
                    tasks=tasks,
                    limits=limits,
                    bound_tol=bound_tol,
                    relax=False,
                    relax_cost=0.0,
                    damping=0.0,
                )
            )
        self._objectives: list[tuple[np.ndarray, np.ndarray]] = []
        self._rows: list[tuple[np.ndarray, np.ndarray]] = []
        self._mu = 0.0

    def reset(self) -> None:
        """Forget every lower level's warm start."""
        for chain in self._chains:
            chain.reset()

    def load_level_zero(self, qp: Assembler) -> None:
        """After an assembly: read every level's objective and rows from the workspace
        and put level 0's objective (with the regularization) into ``qp.H``, ``qp.c``,
        where the controller's general path solves it."""
        self._mu = mu = float(qp.regularization)
        self._objectives = [qp.level_objective(k) for k in range(self.n_levels)]
        self._rows = [qp.level_rows(k) for k in range(self.n_levels)]
        H0, c0 = self._objectives[0]
        qp.H[:] = H0
        qp.H.reshape(-1)[:: qp.nv + 1] += mu
        qp.c[:] = c0

    def residuals(self, v: np.ndarray) -> tuple[float, ...]:
        """``|F_k v + r_k|`` [1/s] of each level at the last assembly."""
        return tuple(float(np.linalg.norm(F @ v + r)) for F, r in self._rows)

    def solve_lower(self, qp: Assembler, v0: np.ndarray) -> LevelOutcome:
        """Levels 1.. after level 0's checked command ``v0`` (same tick, same assembly)."""
        nv = qp.nv
        v = v0
        solve_time, iters = 0.0, 0
        attempts: tuple[Attempt, ...] = ()
        failed: int | None = None
        notes: list[str] = []
        # The stacked higher rows, each row scaled to unit norm (the rank decision then
        # does not depend on the levels' costs).
        stack: list[np.ndarray] = []
        if qp.A is not None:
            stack.append(qp.A)
        for k in range(1, self.n_levels):
            stack.append(self._rows[k - 1][0])
            Q = _row_basis(np.vstack(stack))
            if Q.shape[0] >= nv:
                break  # no freedom left: the remaining levels are decided
            H, c = self._objectives[k]
            lq = _LevelQP(qp)
            lq.H[:] = H
            lq.H.reshape(-1)[:: nv + 1] += self._mu
            lq.c[:] = c
            if Q.shape[0]:
                lq.A, lq.b = Q, Q @ v
            out = self._chains[k - 1].solve_chain(lq)
            solve_time += out.solve_time
            iters += out.iterations
            attempts += tuple(
                Attempt(f"level {k}: {a.backend}", a.status, f"level {k}: {a.message}")
                for a in out.attempts
            )
            if out.velocity is None:
                failed = k
                notes.append(
                    f"priority level {k} could not be solved ({out.failure[1]}); levels "
                    f">= {k} keep level {k - 1}'s command"
                )
                break
            if out.attempts:
                failures = "; ".join(a.message for a in out.attempts)
                notes.append(f"priority level {k} solved by {out.backend} after: {failures}")
            v = out.velocity
        message = "; ".join(notes)
        return LevelOutcome(v, self.residuals(v), solve_time, iters, failed, message, attempts)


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

"""quadprog adapter: Goldfarb-Idnani dual active set, dense, no warm start."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..._errors import InvalidInput
from .base import (
    Backend,
    BackendName,
    BackendOutcome,
    BackendResult,
    FloatArray,
    QPData,
    _result,
    _Rule,
)

_QUADPROG_INFEASIBLE = "constraints are inconsistent"


def require_positive_definite(
    solvers: Sequence[str], damping: float, hessian: Callable[[], FloatArray] | None
) -> None:
    """Refuse quadprog where its Hessian cannot be positive definite (quadprog's
    Goldfarb-Idnani method needs one). With ``damping > 0`` every Hessian is. Without,
    ``hessian`` computes the one QP's Hessian (None: strict priority levels, each of
    whose QPs has only its own tasks' Hessian, singular whenever a level leaves freedom,
    which is what levels are for).

    Raises:
        InvalidInput: quadprog is in ``solvers``, ``damping`` is 0 and the Hessian is
            singular (or there are levels).
    """
    if damping != 0.0 or "quadprog" not in solvers:
        return
    if hessian is None:
        raise InvalidInput(
            "quadprog needs a positive-definite Hessian and strict priority levels give "
            "each level only its own tasks' (singular when a level leaves freedom); set "
            "damping > 0 (e.g. 1e-12)"
        )
    try:
        H = hessian()
    except Exception:
        return  # targets not set yet; the backend reports it later
    try:
        np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        raise InvalidInput(
            "quadprog needs a positive-definite Hessian: these tasks give a singular one "
            "with damping=0; set damping > 0 (e.g. 1e-12) or add a posture task"
        ) from None


class QuadprogBackend(Backend):
    """quadprog (Goldfarb-Idnani), which is stateless.

    Every solve starts from scratch: quadprog has no warm start and no workspace to
    keep, so ``warm_start`` and :meth:`reset` have no effect. Bounds become rows
    (``x >= lb``, ``-x >= -ub``, finite entries only; ``lb == ub`` becomes an equality,
    since the two opposite inequalities are degenerate for its active-set method). A QP
    without any constraint is given one that always holds (quadprog fails on none).
    quadprog signals infeasibility by raising ``ValueError``; that is reported as
    ``found=False`` with :attr:`BackendOutcome.INFEASIBLE`, and any other exception is wrapped.
    """

    name = BackendName.QUADPROG
    package = "quadprog"

    @classmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        return {}

    def reset(self) -> None:
        self._eye = np.eye(self.n)
        self._no_rows = (np.zeros((1, self.n)), np.full(1, -1.0))

    def _solve(self, qp: QPData, warm_start: FloatArray | None) -> BackendResult:
        import quadprog

        eye = self._eye
        fixed = qp.lb == qp.ub
        lo = np.isfinite(qp.lb)
        hi = np.isfinite(qp.ub)
        blocks: list[FloatArray] = []
        rhs: list[Any] = []
        # quadprog's constraints are C^T x >= b with the first meq rows as equalities.
        if qp.A is not None:
            blocks.append(qp.A)
            rhs.append(qp.b)
        if fixed.any():
            lo &= ~fixed
            hi &= ~fixed
            blocks.append(eye[fixed])
            rhs.append(qp.lb[fixed])
        meq = sum(blk.shape[0] for blk in blocks)
        if qp.G is not None:
            blocks.append(-qp.G)
            rhs.append(-qp.h)  # type: ignore[operator]
        blocks += [eye[lo], -eye[hi]]
        rhs += [qp.lb[lo], -qp.ub[hi]]
        C = np.concatenate(blocks)
        bvec = np.concatenate(rhs)
        if not C.shape[0]:
            # No constraint at all: quadprog indexes its first constraint column even
            # when there is none (IndexError). One row that always holds, 0 x >= -1,
            # never enters the active set, so the answer is the unconstrained optimum.
            C, bvec = self._no_rows
        t1 = time.perf_counter()
        try:
            x, _f, _xu, iterations, _lagr, _iact = quadprog.solve_qp(qp.H, -qp.c, C.T, bvec, meq)
        except ValueError as err:
            if _QUADPROG_INFEASIBLE not in str(err):
                raise
            return _result(
                None,
                found=False,
                status=str(err),
                iterations=0,
                solve_time=time.perf_counter() - t1,
                outcome=BackendOutcome.INFEASIBLE,
                update_time=0.0,
                setup=True,
                warm_started=False,
            )
        t2 = time.perf_counter()
        return _result(
            x,
            found=True,
            status="solved",
            iterations=int(iterations[0]),
            solve_time=t2 - t1,
            outcome=BackendOutcome.SOLVED,
            update_time=0.0,
            setup=True,
            warm_started=False,
        )


# --------------------------------------------------------------------------------------
# Registry

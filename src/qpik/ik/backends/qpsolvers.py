"""Any solver qpsolvers knows, as backend ``"qpsolvers:NAME"`` (e.g. ``qpsolvers:clarabel``).

A stateless adapter around :func:`qpsolvers.solve_problem`: every solve builds a
``qpsolvers.Problem`` and starts from scratch (no workspace is kept, no warm start unless
an explicit guess is given). It is slower than qpik's persistent adapters (measured in
``benchmarks/bench_backends.py``) and exists so that a solver qpik has no adapter for can be
used, and compared, without writing one. Settings are passed to the solver unchanged; bad
ones fail at construction on a 1-variable test problem.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from ..._errors import BackendConfigError
from .base import Backend, BackendOutcome, BackendResult, FloatArray, QPData, _label, _result, _Rule
from .osqp import _DropPolishNotice

PREFIX = "qpsolvers:"
"""Backend names of this adapter are ``PREFIX + <qpsolvers solver name>``."""


def qpsolvers_solvers() -> list[str]:
    """The solvers qpsolvers finds installed (imports qpsolvers, about 1 s the first time)."""
    try:
        import qpsolvers
    except ImportError:
        return []
    return sorted(qpsolvers.available_solvers)


class QpsolversBackend(Backend):
    """One qpsolvers solver behind qpik's adapter interface (see the module docstring)."""

    name: ClassVar[str] = PREFIX
    package = "qpsolvers"
    solver: ClassVar[str] = ""

    @classmethod
    def for_solver(cls, solver: str) -> type[QpsolversBackend]:
        """The adapter class of qpsolvers solver ``solver``."""
        return type(f"Qpsolvers_{solver}", (cls,), {"name": f"{PREFIX}{solver}", "solver": solver})

    @classmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        return {}

    @classmethod
    def _validate_settings(cls, settings: Mapping[str, object] | None) -> dict[str, object]:
        if settings is None:
            return {}
        if not isinstance(settings, Mapping) or not all(isinstance(k, str) for k in settings):
            raise BackendConfigError(
                f"{_label(cls.name)} settings must be a mapping of names to values"
            )
        return dict(settings)

    def reset(self) -> None:
        self._x: FloatArray | None = None

    def _solve(self, qp: QPData, warm_start: FloatArray | None) -> BackendResult:
        import qpsolvers

        guess = warm_start if warm_start is not None else (self._x if self.warm_start else None)
        H, G, A = qp.H, qp.G, qp.A
        if self.solver not in qpsolvers.dense_solvers:
            # A sparse-only solver (osqp, scs, clarabel, ...) gets sparse matrices: qpsolvers
            # would convert them itself, with a SparseConversionWarning at every solve.
            import scipy.sparse as sp

            H = sp.csc_matrix(H)
            G = None if G is None else sp.csc_matrix(G)
            A = None if A is None else sp.csc_matrix(A)
        problem = qpsolvers.Problem(H, qp.c, G, qp.h, A, qp.b, qp.lb, qp.ub)
        settings: dict[str, Any] = dict(self._settings)
        saved = sys.stdout
        if self.solver == "osqp":
            # osqp >= 1.0 warns at every solve unless raise_error is given (statuses are read
            # from the solution here), and prints its polish notice even when not verbose.
            settings.setdefault("raise_error", False)
            sys.stdout = _DropPolishNotice(saved)
        t1 = time.perf_counter()
        try:
            solution = qpsolvers.solve_problem(
                problem, solver=self.solver, initvals=guess, verbose=False, **settings
            )
        finally:
            sys.stdout = saved
        t2 = time.perf_counter()
        found = bool(solution.found) and solution.x is not None
        x = None if solution.x is None else np.asarray(solution.x, dtype=np.float64)
        if found and self.warm_start:
            self._x = np.array(x, copy=True)
        return _result(
            x,
            found=found,
            status="found" if found else "not found",
            iterations=0,
            solve_time=t2 - t1,
            outcome=BackendOutcome.SOLVED if found else BackendOutcome.FAILED,
            update_time=0.0,
            setup=True,
            warm_started=guess is not None,
        )

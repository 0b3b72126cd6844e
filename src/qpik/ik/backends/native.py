"""qpik's own dense QP solver (``qpik._native.DenseQP``): Goldfarb-Idnani, exact, in C++.

The same dual active-set method as quadprog, with box bounds kept as bounds (a unit
normal, O(n) per use) instead of dense rows, ``lb == ub`` as an equality, and a workspace
allocated once per adapter (grown only when the row counts grow). Each solve starts from
the unconstrained minimum, as the dual method does: there is no warm start to poison.
Non-finite input is reported as a failed solve (``"non-finite input"``), never solved.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from .base import (
    Backend,
    BackendName,
    BackendOutcome,
    BackendResult,
    FloatArray,
    QPData,
    _pos,
    _result,
    _Rule,
)

NAME = BackendName.NATIVE.value
"""Registry name of this backend (qpik ships it; not a third-party package)."""

_STATUS: dict[int, tuple[str, BackendOutcome]] = {
    0: ("solved", BackendOutcome.SOLVED),
    1: ("infeasible", BackendOutcome.INFEASIBLE),
    2: ("iteration limit", BackendOutcome.LIMIT_REACHED),
    3: ("non-finite input", BackendOutcome.FAILED),
    4: ("H not positive definite", BackendOutcome.FAILED),
    5: ("dependent constraints", BackendOutcome.FAILED),
}


def _module() -> Any:
    """The compiled extension, imported on first use (``import qpik`` never needs it)."""
    import qpik._native as native

    return native


class NativeBackend(Backend):
    """qpik's compiled Goldfarb-Idnani solver (persistent workspace, no warm start).

    Settings: ``feas_tol`` (a row counts as violated when ``n'x - rhs < -feas_tol (1 +
    |rhs|)``, default 1e-12) and ``iter_limit`` (default ``10 (n + rows) + 100``).
    """

    name = BackendName.NATIVE
    package = "qpik"
    defaults: ClassVar[Mapping[str, object]] = MappingProxyType({})

    @classmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        return {"feas_tol": _pos(), "iter_limit": _pos("int")}

    def make_solver(self) -> Any:
        """A new ``qpik._native.DenseQP`` of this size with this backend's settings (the
        controller's one-call tick owns one)."""
        qp = _module().DenseQP(self.n)
        if "feas_tol" in self._settings:
            qp.feas_tol = float(self._settings["feas_tol"])  # type: ignore[arg-type]
        if "iter_limit" in self._settings:
            qp.iter_limit = int(self._settings["iter_limit"])  # type: ignore[call-overload]
        return qp

    def reset(self) -> None:
        self._qp = self.make_solver()
        self._x = np.zeros(self.n)
        self._no_rows = np.zeros((0, self.n))
        self._no_rhs = np.zeros(0)

    def _run_native(
        self,
        H: FloatArray,
        c: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        G: FloatArray | None,
        h: FloatArray | None,
        A: FloatArray | None,
        b: FloatArray | None,
    ) -> BackendResult:
        if G is None or h is None:
            G, h = self._no_rows, self._no_rhs
        if A is None or b is None:
            A, b = self._no_rows, self._no_rhs
        x = self._x
        t0 = time.perf_counter()
        code = self._qp.solve(H, c, lb, ub, G, h, A, b, x)
        elapsed = time.perf_counter() - t0
        word, outcome = _STATUS.get(code, (f"status {code}", BackendOutcome.FAILED))
        return _result(
            x,
            found=code == 0,
            status=word,
            iterations=self._qp.iterations,
            solve_time=elapsed,
            outcome=outcome,
            update_time=0.0,
            setup=True,  # every solve starts from the unconstrained minimum
            warm_started=False,
            active=self._qp.active,
        )

    def _solve(self, qp: QPData, warm_start: FloatArray | None) -> BackendResult:
        return self._run_native(qp.H, qp.c, qp.lb, qp.ub, qp.G, qp.h, qp.A, qp.b)

    def bind(self, source: Any) -> Callable[[], BackendResult]:
        """Each call solves the source's arrays in place (no copy of the problem)."""

        def solve() -> BackendResult:
            src = source
            try:
                result = self._run_native(src.H, src.c, src.lb, src.ub, src.G, src.h, src.A, src.b)
            except Exception:
                # A shape or dtype the binding rejects: the general path wraps it.
                return self.solve(
                    src.H, src.c, src.lb, src.ub, src.G, src.h, src.A, src.b, check=False
                )
            if not result.found:
                self.reset()
            return result

        return solve

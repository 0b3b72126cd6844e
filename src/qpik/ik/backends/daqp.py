"""daqp adapter: dual active-set, exact up to its feasibility tolerance (the default)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from .base import (
    _ANY_FLOAT,
    Backend,
    BackendName,
    BackendOutcome,
    BackendResult,
    FloatArray,
    QPData,
    _nonneg,
    _pos,
    _result,
    _Rule,
)

_DAQP_EXIT = {
    2: ("EXIT_SOFT_OPTIMAL", BackendOutcome.SOLVED),
    1: ("EXIT_OPTIMAL", BackendOutcome.SOLVED),
    -1: ("EXIT_INFEASIBLE", BackendOutcome.INFEASIBLE),
    -2: ("EXIT_CYCLE", BackendOutcome.FAILED),
    -3: ("EXIT_UNBOUNDED", BackendOutcome.FAILED),
    -4: ("EXIT_ITERLIMIT", BackendOutcome.LIMIT_REACHED),
    -5: ("EXIT_NONCONVEX", BackendOutcome.FAILED),
    -6: ("EXIT_OVERDETERMINED_INITIAL", BackendOutcome.FAILED),
    -7: ("EXIT_TIMELIMIT", BackendOutcome.LIMIT_REACHED),
}
_DAQP_EQUALITY = 5  # daqp "sense" flag: active + immutable, i.e. an equality row


class DaqpBackend(Backend):
    """DAQP through its persistent ``daqp.Model`` (set up once, ``update`` each tick).

    Bounds are passed as daqp's simple bounds (the first ``n`` entries of
    ``bupper``/``blower``), ``G`` and ``A`` as general rows (``A`` with the equality sense).
    Warm start: ``Model.update`` keeps the previous solve's active set; a cold solve
    passes an all-inactive sense vector. An explicit ``warm_start`` guess sets the model
    up anew with ``primal_start``.
    """

    name = BackendName.DAQP
    package = "daqp"
    # daqp's own defaults are kept: primal_tol 1e-6 is an absolute constraint tolerance,
    # here in [rad/s], which bounds the error of an exact active-set answer (see docs).
    defaults: ClassVar[Mapping[str, object]] = MappingProxyType({})

    @classmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        return {
            "primal_tol": _pos(),
            "dual_tol": _pos(),
            "zero_tol": _pos(),
            "pivot_tol": _pos(),
            "progress_tol": _pos(),
            "cycle_tol": _nonneg("int"),
            "iter_limit": _pos("int"),
            "fval_bound": _pos(),
            "eps_prox": _ANY_FLOAT,
            "eta_prox": _ANY_FLOAT,
            "rho_soft": _pos(),
            "w_soft": _nonneg(),
            "rel_subopt": _nonneg(),
            "abs_subopt": _nonneg(),
            "sing_tol": _pos(),
            "refactor_tol": _pos(),
            "time_limit": _nonneg(),
            "eq_reduction": _Rule("choice", choices=(-1, 0, 1)),
            "presolve": _Rule("choice", choices=(0, 1)),
        }

    def reset(self) -> None:
        self._model: Any = None
        self._shape: tuple[int, int] | None = None
        self._buffers: tuple[Any, ...] = ()
        state = getattr(self, "_bound_state", None)
        if state is not None:
            state[0] = None

    def _fill(self, qp: QPData, m: int, p: int) -> None:
        """Copy the tick's data into the adapter-owned arrays daqp points to."""
        n = self.n
        H, f, rows, bupper, blower, _sense = self._buffers
        np.copyto(H, qp.H)
        np.copyto(f, qp.c)
        bupper[:n] = qp.ub
        blower[:n] = qp.lb
        if m:
            rows[:m] = qp.G
            bupper[n : n + m] = qp.h
        if p:
            rows[m:] = qp.A
            bupper[n + m :] = qp.b
            blower[n + m :] = qp.b

    def bind(self, source: Any) -> Callable[[], BackendResult]:
        """daqp reads the source's arrays in place: each call is ``update`` + ``solve``.

        Used while the source's bounds and inequality rows are the stacked views
        ``[ub; h]`` / ``[lb; -inf]`` of two persistent arrays and there are no equality
        rows; otherwise (and after any failure) the general path runs."""
        import daqp

        generic = super().bind(source)
        solved = BackendOutcome.SOLVED
        perf = time.perf_counter
        state: list[Any] = [None, None]  # [model, rows it was set up with]
        self._bound_state = state
        no_rows = np.zeros((0, self.n))

        def solve() -> BackendResult:
            src = source
            G = src.G
            model, rows = state
            if model is None or G is not rows or src.A is not None:
                stacked_fn = getattr(src, "stacked_bounds", None)
                stacked = stacked_fn() if stacked_fn is not None else None
                if stacked is None or not self.warm_start:
                    state[0] = None
                    return generic()
                model = daqp.Model()
                model.settings = dict(self._settings)
                self._bound_sense = np.zeros(stacked[0].shape[0], dtype=np.intc)
                rows_arg = G if G is not None else no_rows
                t0 = perf()
                flag, _ = model.setup(
                    src.H, src.c, rows_arg, stacked[0], stacked[1], self._bound_sense
                )
                self._bound_arrays = (stacked[0], stacked[1])
            else:
                upper, lower = self._bound_arrays
                t0 = perf()
                # Positional: daqp's update(H, f, A, bupper, blower).
                flag = model.update(src.H, src.c, G, upper, lower)
            if flag < 0:
                state[0] = None
                return generic()
            x, _fval, exitflag, info = model.solve()
            elapsed = perf() - t0
            if exitflag == 1:
                state[0], state[1] = model, G
                # daqp returns a new array per solve: no copy needed.
                return BackendResult(x, True, "EXIT_OPTIMAL", info["iterations"], elapsed, solved)
            state[0] = None  # a failed solve forgets the workspace, like reset()
            word, outcome = _DAQP_EXIT.get(
                exitflag, (f"exitflag {exitflag}", BackendOutcome.FAILED)
            )
            return _result(
                x,
                found=exitflag > 0,
                status=word,
                iterations=info["iterations"],
                solve_time=elapsed,
                outcome=outcome,
            )

        return solve

    def _solve(self, qp: QPData, warm_start: FloatArray | None) -> BackendResult:
        import daqp

        n = self.n
        m = 0 if qp.G is None else qp.G.shape[0]
        p = 0 if qp.A is None else qp.A.shape[0]
        t0 = time.perf_counter()
        setup = self._model is None or self._shape != (m, p) or warm_start is not None
        if setup:
            # daqp.Model keeps pointers to the arrays it is given (an update() re-reads
            # them), so they are owned by the adapter, kept alive, and only written here.
            blower = np.empty(n + m + p)
            blower[n : n + m] = -np.inf
            sense = np.zeros(n + m + p, dtype=np.intc)
            sense[n + m :] = _DAQP_EQUALITY
            self._buffers = (
                np.empty((n, n)),
                np.empty(n),
                np.empty((m + p, n)),
                np.empty(n + m + p),
                blower,
                sense,
            )
            self._fill(qp, m, p)
            model = daqp.Model()
            model.settings = dict(self._settings)
            flag, _ = model.setup(*self._buffers, primal_start=warm_start)
            self._model, self._shape = model, (m, p)
        else:
            self._fill(qp, m, p)
            H, f, rows, bupper, blower, sense = self._buffers
            kwargs: dict[str, Any] = {"H": H, "f": f, "bupper": bupper, "blower": blower}
            if m + p:
                kwargs["A"] = rows  # daqp 0.11's update() fails on a (0, n) matrix
            if not self.warm_start:
                kwargs["sense"] = sense  # all inactive: forget the previous active set
            flag = self._model.update(**kwargs)
        t1 = time.perf_counter()
        if flag < 0:
            word, outcome = _DAQP_EXIT.get(flag, (f"exitflag {flag}", BackendOutcome.FAILED))
            return _result(
                None,
                found=False,
                status=f"{word} ({'setup' if setup else 'update'})",
                iterations=0,
                solve_time=0.0,
                outcome=outcome,
                update_time=t1 - t0,
                setup=setup,
                warm_started=False,
            )
        x, _fval, exitflag, info = self._model.solve()
        t2 = time.perf_counter()
        word, outcome = _DAQP_EXIT.get(exitflag, (f"exitflag {exitflag}", BackendOutcome.FAILED))
        return _result(
            x,
            found=exitflag > 0,
            status=word,
            iterations=info["iterations"],
            solve_time=t2 - t1,
            outcome=outcome,
            update_time=t1 - t0,
            setup=setup,
            warm_started=self.warm_start and (not setup or warm_start is not None),
            exitflag=exitflag,
        )


# --------------------------------------------------------------------------------------
# OSQP

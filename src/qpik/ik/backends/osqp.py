"""osqp adapter: ADMM, accurate only with polishing and tight tolerances."""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar, Protocol

import numpy as np

from .base import (
    _BOOL,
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
from .refine import refine


class _OsqpSolver(Protocol):
    def setup(self, *args: Any, **kwargs: Any) -> Any: ...
    def update(self, **kwargs: Any) -> Any: ...
    def solve(self, *args: Any, **kwargs: Any) -> Any: ...
    def warm_start(self, x: Any = None, y: Any = None) -> Any: ...


class OsqpBackend(Backend):
    """OSQP with a fixed sparsity pattern, updated in place each tick.

    ``P`` is the dense upper triangle of ``H``; the constraint matrix is
    ``[I; G; A]`` (identity for the bounds, then the dense ``G`` and ``A`` blocks) with
    ``l = [lb; -inf; b]`` and ``u = [ub; h; b]``. Both patterns are fixed for given row
    counts, so a tick is ``update(Px, Ax, q, l, u)`` plus ``solve``; a change of row
    counts sets the solver up anew. OSQP keeps its previous primal-dual iterate
    (``warm_starting``) and its adapted ``rho`` between solves.
    """

    name = BackendName.OSQP
    package = "osqp"
    # ADMM is a first-order method: at osqp's defaults (eps 1e-3, no polishing) the
    # velocity was off by up to 4.8 rad/s on the G1 sequence. Polishing (solving the KKT
    # system of the guessed active set) recovers the exact solution when it succeeds;
    # eps 1e-9 makes the active-set guess reliable and bounds the error to 1e-5..6e-5
    # rad/s where it does not (1e-8: up to 5.8e-4). Measurements in docs/backends.md.
    defaults: ClassVar[Mapping[str, object]] = MappingProxyType(
        {
            "eps_abs": 1e-9,
            "eps_rel": 1e-9,
            "polishing": True,
            "polish_refine_iter": 5,
            "adaptive_rho": 1,
            "max_iter": 20000,
            "verbose": False,
            "refine": True,
        }
    )
    qpik_settings = ("refine",)

    @classmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        import osqp.ext_builtin as ext

        rules: dict[str, _Rule] = {
            k: _Rule("any") for k in ext.OSQPSettings.__dict__ if not k.startswith("_")
        }
        rules.update(
            {
                "device": _nonneg("int"),
                "verbose": _BOOL,
                "scaling": _nonneg("int"),
                "polishing": _BOOL,
                "rho": _pos(),
                "rho_is_vec": _BOOL,
                "sigma": _pos(),
                "alpha": _Rule("float", low=0.0, high=2.0, low_open=True, high_open=True),
                "cg_max_iter": _pos("int"),
                "cg_tol_reduction": _pos("int"),
                "cg_tol_fraction": _Rule("float", low=0.0, high=1.0, low_open=True),
                "adaptive_rho": _Rule("choice", choices=(0, 1, 2, 3, 4, False, True)),
                "adaptive_rho_interval": _nonneg("int"),
                "adaptive_rho_fraction": _pos(),
                "adaptive_rho_tolerance": _Rule("float", low=1.0),
                "max_iter": _pos("int"),
                "eps_abs": _nonneg(),
                "eps_rel": _nonneg(),
                "eps_prim_inf": _pos(),
                "eps_dual_inf": _pos(),
                "scaled_termination": _BOOL,
                "check_termination": _nonneg("int"),
                "check_dualgap": _BOOL,
                "time_limit": _nonneg(),
                "delta": _pos(),
                "polish_refine_iter": _nonneg("int"),
                "solver_type": _Rule("choice", choices=("direct", "indirect")),
                "cg_preconditioner": _Rule("choice", choices=(None, "diagonal")),
                "refine": _BOOL,
            }
        )
        # Set by qpik (see _managed_settings), and not settings of the C solver.
        for key in ("warm_starting", "linsys_solver", "cg_precond"):
            rules.pop(key, None)
        return rules

    @classmethod
    def _managed_settings(cls) -> Mapping[str, str]:
        return {
            "warm_starting": "use make_backend(..., warm_start=True/False)",
            "warm_start": "use make_backend(..., warm_start=True/False)",
            "raise_error": "qpik reads osqp's status and wraps exceptions itself",
        }

    def reset(self) -> None:
        self._solver: _OsqpSolver | None = None
        self._shape: tuple[int, int] | None = None

    def _setup(self, qp: QPData, m: int, p: int) -> None:
        import osqp
        import scipy.sparse as sp

        n = self.n
        # Upper triangle of P, column by column (CSC order): column j holds rows 0..j.
        iu_cols = np.repeat(np.arange(n), np.arange(1, n + 1))
        iu_rows = np.concatenate([np.arange(j + 1) for j in range(n)])
        self._p_index = (iu_rows, iu_cols)
        p_indptr = np.concatenate(([0], np.cumsum(np.arange(1, n + 1))))
        P = sp.csc_matrix((qp.H[iu_rows, iu_cols], iu_rows, p_indptr), shape=(n, n))
        # [I; G; A]: column j holds row j, then every row of G and A (explicit zeros kept,
        # so the pattern never changes with the data).
        k = 1 + m + p
        a_rows = np.empty((n, k), dtype=np.int64)
        a_rows[:, 0] = np.arange(n)
        a_rows[:, 1:] = n + np.arange(m + p)
        self._ax = np.empty((n, k))
        self._fill_ax(qp, m)
        A_os = sp.csc_matrix(
            (self._ax.ravel(), a_rows.ravel(), np.arange(0, n * k + 1, k)),
            shape=(n + m + p, n),
        )
        lo, up = self._bounds(qp, m, p)
        solver = osqp.OSQP()
        solver.setup(
            P, qp.c, A_os, lo, up, warm_starting=self.warm_start, **self._backend_settings()
        )
        self._solver, self._shape = solver, (m, p)

    def _fill_ax(self, qp: QPData, m: int) -> None:
        self._ax[:, 0] = 1.0
        if qp.G is not None:
            self._ax[:, 1 : 1 + m] = qp.G.T
        if qp.A is not None:
            self._ax[:, 1 + m :] = qp.A.T

    def _bounds(self, qp: QPData, m: int, p: int) -> tuple[FloatArray, FloatArray]:
        n = self.n
        lo = np.empty(n + m + p)
        up = np.empty(n + m + p)
        lo[:n], up[:n] = qp.lb, qp.ub
        if m:
            lo[n : n + m], up[n : n + m] = -np.inf, qp.h
        if p:
            lo[n + m :], up[n + m :] = qp.b, qp.b
        return lo, up

    def _solve(self, qp: QPData, warm_start: FloatArray | None) -> BackendResult:
        from osqp import OSQPException

        m = 0 if qp.G is None else qp.G.shape[0]
        p = 0 if qp.A is None else qp.A.shape[0]
        t0 = time.perf_counter()
        setup = self._solver is None or self._shape != (m, p)
        if setup:
            self._setup(qp, m, p)
        else:
            self._fill_ax(qp, m)
            lo, up = self._bounds(qp, m, p)
            self._solver.update(  # type: ignore[union-attr]
                Px=qp.H[self._p_index], Ax=self._ax.ravel(), q=qp.c, l=lo, u=up
            )
        solver = self._solver
        assert solver is not None  # set just above; not user input
        if warm_start is not None:
            solver.warm_start(x=warm_start)
        t1 = time.perf_counter()
        quiet = not self._settings.get("verbose")
        saved = sys.stdout
        if quiet:
            sys.stdout = _DropPolishNotice(saved)
        try:
            # osqp >= 1.0 warns that raise_error will default to True; ask for statuses.
            res = solver.solve(raise_error=False)
        except TypeError:
            res = solver.solve()  # osqp < 1.0 has no raise_error and returns statuses
        except OSQPException as err:
            # A future osqp may raise on non-solved statuses despite raise_error=False.
            return _result(
                None,
                found=False,
                status=f"OSQPException {err.args[0] if err.args else ''}".strip(),
                iterations=0,
                solve_time=time.perf_counter() - t1,
                outcome=BackendOutcome.FAILED,
                update_time=t1 - t0,
                setup=setup,
                warm_started=False,
            )
        finally:
            if quiet:
                sys.stdout = saved
        t2 = time.perf_counter()
        info = res.info
        status = str(info.status)
        outcome = _outcomes().get(int(info.status_val), BackendOutcome.FAILED)
        x, refined = res.x, False
        # The refinement confirms an exact optimum itself (KKT conditions), so one found
        # from the last iterate is the answer also when osqp stopped at its iteration
        # limit or called it inaccurate (ill-conditioned QPs, where ADMM stalls).
        retry = outcome in (
            BackendOutcome.SOLVED,
            BackendOutcome.INACCURATE,
            BackendOutcome.LIMIT_REACHED,
        )
        if retry and self._settings.get("refine"):
            exact = refine(qp.H, qp.c, qp.lb, qp.ub, qp.G, qp.h, qp.A, qp.b, np.asarray(x))
            if exact is not None:
                x, refined = exact, True
                if outcome is not BackendOutcome.SOLVED:
                    outcome, status = BackendOutcome.SOLVED, f"{status} (refined: exact)"
        t3 = time.perf_counter()
        return _result(
            x,
            found=outcome is BackendOutcome.SOLVED,
            status=status,
            iterations=info.iter,
            solve_time=t2 - t1,
            outcome=outcome,
            update_time=t1 - t0,
            setup=setup,
            warm_started=self.warm_start and (not setup or warm_start is not None),
            status_polish=int(info.status_polish),
            primal_residual=float(info.prim_res),
            dual_residual=float(info.dual_res),
            refined=refined,
            refine_time=t3 - t2,
        )


_POLISH_NOTICE = "Polishing not needed - no active set detected at optimal point"
"""Printed by osqp >= 1.0 at every solve whose optimum has no active constraint, even with
``verbose=False`` (an unguarded ``c_print`` in osqp's ``polish.c``: osqp/osqp#785)."""


class _DropPolishNotice:
    """A stand-in for ``sys.stdout`` during a quiet solve: drops osqp's unguarded polish
    notice (written through ``PySys_WriteStdout``) and forwards everything else, so
    output of other threads written meanwhile is kept."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        if text.startswith(_POLISH_NOTICE):
            text = text[len(_POLISH_NOTICE) :].lstrip("\n")
            if not text:
                return len(_POLISH_NOTICE) + 1
        return int(self._stream.write(text))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@functools.cache
def _outcomes() -> dict[int, BackendOutcome]:
    """osqp's status values (``info.status_val``) by their names in osqp >= 1.0's enum
    (1.0 renumbered them: the iteration limit is 7, no longer -2)."""
    from osqp.ext_builtin import osqp_status_type as status

    def value(name: str) -> int:
        member = getattr(status, name)
        return int(getattr(member, "value", member))

    names = {
        "OSQP_SOLVED": BackendOutcome.SOLVED,
        "OSQP_SOLVED_INACCURATE": BackendOutcome.INACCURATE,
        "OSQP_PRIMAL_INFEASIBLE": BackendOutcome.INFEASIBLE,
        "OSQP_PRIMAL_INFEASIBLE_INACCURATE": BackendOutcome.INFEASIBLE,
        "OSQP_MAX_ITER_REACHED": BackendOutcome.LIMIT_REACHED,
        "OSQP_TIME_LIMIT_REACHED": BackendOutcome.LIMIT_REACHED,
    }
    return {value(n): o for n, o in names.items() if hasattr(status, n)}

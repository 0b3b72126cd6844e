"""proxqp adapter: proxsuite's dense proximal augmented-Lagrangian solver."""

from __future__ import annotations

import time
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from .base import (
    _ANY_FLOAT,
    _BOOL,
    _UNIT_OPEN,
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


class ProxqpBackend(Backend):
    """proxsuite's dense ProxQP with native box constraints.

    ``proxqp.dense.QP(n, p, m, box_constraints=True)`` is initialized once and
    ``update``-d each tick; a change of row counts builds it anew. Warm start uses
    ``InitialGuess.COLD_START_WITH_PREVIOUS_RESULT``: the previous primal-dual solution
    with freshly reset proximal parameters. (``WARM_START_WITH_PREVIOUS_RESULT`` also
    keeps the previous penalties and took up to 700 iterations on some G1 ticks instead
    of at most 22.) A cold adapter uses ``EQUALITY_CONSTRAINED_INITIAL_GUESS``
    (proxsuite's default) on every solve.

    Unlike the other backends, two adapters given the same QPs are not bitwise
    reproducible: proxsuite's vectorized kernels (its AVX2/AVX-512 build is chosen at
    import) round differently with the heap alignment of its own workspace, so answers
    can differ at the 1e-15 level from one instance to the next.

    ``refine`` (default True) makes the answer exact: the solution is taken as a guess of
    the active set and the KKT system of that set is solved and checked
    (:func:`qpik.ik.backends.refine.refine`); the backend's own answer stands where that
    cannot be confirmed (``info["refined"]`` says which).
    """

    name = BackendName.PROXQP
    package = "proxsuite"
    # eps_abs bounds proxsuite's primal and dual residuals, not the distance to the
    # optimum, which can be about eps_abs / lambda_min(H) larger (complementarity is not
    # checked). At 1e-9 the velocity missed by up to 4.6e-5 rad/s on the Panda sequence;
    # 1e-11 keeps it below 1e-7 for a few percent more time. eps_primal_inf stays at
    # proxsuite's 1e-4: tighter values stop it from calling a few degenerate feasible QPs
    # infeasible, but then a really infeasible QP takes up to max_iter (over 100 ms) to
    # get its verdict. Measurements in docs/backends.md.
    defaults: ClassVar[Mapping[str, object]] = MappingProxyType(
        {
            "eps_abs": 1e-11,
            "eps_rel": 0.0,
            "max_iter": 500,
            "max_iter_in": 200,
            "verbose": False,
            "refine": True,
        }
    )
    qpik_settings = ("refine",)

    @classmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        from proxsuite import proxqp

        rules: dict[str, _Rule] = {
            k: _Rule("any") for k in dir(proxqp.Settings()) if not k.startswith("_")
        }
        rules.update(
            {
                "eps_abs": _nonneg(),
                "eps_rel": _nonneg(),
                "max_iter": _pos("int"),
                "max_iter_in": _pos("int"),
                "verbose": _BOOL,
                "compute_timings": _BOOL,
                "compute_preconditioner": _BOOL,
                "update_preconditioner": _BOOL,
                "check_duality_gap": _BOOL,
                "primal_infeasibility_solving": _BOOL,
                "bcl_update": _BOOL,
                "eps_primal_inf": _pos(),
                "eps_dual_inf": _pos(),
                "eps_duality_gap_abs": _nonneg(),
                "eps_duality_gap_rel": _nonneg(),
                "nb_iterative_refinement": _pos("int"),
                "default_rho": _pos(),
                "default_mu_eq": _pos(),
                "default_mu_in": _pos(),
                "mu_update_factor": _UNIT_OPEN,
                "alpha_bcl": _UNIT_OPEN,
                "beta_bcl": _UNIT_OPEN,
                "alpha_gpdal": _UNIT_OPEN,
                "cold_reset_mu_eq": _pos(),
                "cold_reset_mu_in": _pos(),
                "mu_min_eq": _pos(),
                "mu_min_in": _pos(),
                "mu_max_eq_inv": _pos(),
                "mu_max_in_inv": _pos(),
                "preconditioner_max_iter": _nonneg("int"),
                "preconditioner_accuracy": _pos(),
                "frequence_infeasibility_check": _pos("int"),
                "refactor_dual_feasibility_threshold": _pos(),
                "refactor_rho_threshold": _pos(),
                "default_H_eigenvalue_estimate": _ANY_FLOAT,
                "refine": _BOOL,
            }
        )
        rules.pop("initial_guess", None)
        return rules

    @classmethod
    def _managed_settings(cls) -> Mapping[str, str]:
        return {"initial_guess": "use make_backend(..., warm_start=True/False)"}

    def reset(self) -> None:
        self._qp: Any = None
        self._shape: tuple[int, int] | None = None

    def _solve(self, qp: QPData, warm_start: FloatArray | None) -> BackendResult:
        from proxsuite import proxqp

        m = 0 if qp.G is None else qp.G.shape[0]
        p = 0 if qp.A is None else qp.A.shape[0]
        # proxsuite copies the data into its own workspace, so the arrays need not live on.
        data = {
            "H": qp.H,
            "g": qp.c,
            "A": qp.A,
            "b": qp.b,
            "C": qp.G,
            "l": None if qp.G is None else np.full(m, -np.inf),
            "u": qp.h,
            "l_box": qp.lb,
            "u_box": qp.ub,
        }
        t0 = time.perf_counter()
        setup = self._qp is None or self._shape != (m, p)
        if setup:
            solver = proxqp.dense.QP(self.n, p, m, True)
            for key, value in self._backend_settings().items():
                setattr(solver.settings, key, value)
            solver.settings.initial_guess = (
                proxqp.InitialGuess.COLD_START_WITH_PREVIOUS_RESULT
                if self.warm_start
                else proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            )
            solver.init(**data)
            self._qp, self._shape = solver, (m, p)
        else:
            self._qp.update(**data)
        solver = self._qp
        t1 = time.perf_counter()
        if warm_start is not None:
            previous = solver.settings.initial_guess
            solver.settings.initial_guess = proxqp.InitialGuess.WARM_START
            try:
                solver.solve(warm_start, None, None)
            finally:
                solver.settings.initial_guess = previous
        else:
            solver.solve()
        t2 = time.perf_counter()
        results = solver.results
        status = results.info.status
        outcome = {
            proxqp.QPSolverOutput.PROXQP_SOLVED: BackendOutcome.SOLVED,
            proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: BackendOutcome.INFEASIBLE,
            proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: BackendOutcome.LIMIT_REACHED,
            proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: BackendOutcome.INACCURATE,
        }.get(status, BackendOutcome.FAILED)
        x, refined = results.x, False
        # A verdict of infeasibility is checked too: proxsuite calls some thin but
        # feasible QPs infeasible (eps_primal_inf, see docs/backends.md); a KKT point found
        # from its last iterate proves the QP feasible and is its optimum.
        retry = outcome in (BackendOutcome.SOLVED, BackendOutcome.INFEASIBLE)
        if retry and self._settings.get("refine"):
            exact = refine(qp.H, qp.c, qp.lb, qp.ub, qp.G, qp.h, qp.A, qp.b, np.asarray(x))
            if exact is not None:
                x, refined = exact, True
                if outcome is BackendOutcome.INFEASIBLE:
                    outcome, status = BackendOutcome.SOLVED, "PROXQP_SOLVED"
        t3 = time.perf_counter()
        return _result(
            x,
            found=outcome is BackendOutcome.SOLVED,
            status=str(getattr(status, "name", status)),
            iterations=results.info.iter,
            solve_time=t2 - t1,
            outcome=outcome,
            update_time=t1 - t0,
            setup=setup,
            warm_started=self.warm_start and (not setup or warm_start is not None),
            primal_residual=float(results.info.pri_res),
            dual_residual=float(results.info.dua_res),
            refined=refined,
            refine_time=t3 - t2,
        )


# --------------------------------------------------------------------------------------
# quadprog

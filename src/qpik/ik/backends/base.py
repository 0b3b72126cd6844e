"""Persistent, warm-started QP backend adapters.

Each control tick the controller solves one QP in velocity units:

.. code-block:: text

    minimize    0.5 v^T H v + c^T v
    subject to  lb <= v <= ub
                G v <= h          (optional)
                A v  = b          (optional)

An adapter (:class:`Backend`) keeps its solver object from tick to tick: it is set up
once, its data is updated in place each tick, and it is set up again only when the row
counts change (or after :meth:`Backend.reset` or a failed solve). Backends that support
it start from the previous tick's solution. See ``docs/backends.md`` for the measured
accuracy and timing of each backend and why the default settings are what they are.

Adapters are thin: they check shapes (a programming error raises
:class:`~qpik.InvalidInput`), but do not check finiteness, which is the controller's job.
They report what the backend said (``found``, ``status``) and never return a solution for
a failed solve. Exceptions raised by a backend are wrapped in :class:`~qpik.SolverError`,
chained to the original, with the QP attached for post-mortem.
"""

from __future__ import annotations

import abc
import dataclasses
import enum
import importlib
import math
import time
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from ..._errors import (
    BackendConfigError,
    BackendUnavailable,
    InvalidInput,
    SolverError,
    did_you_mean,
)

FloatArray = NDArray[np.float64]


class BackendName(str, enum.Enum):
    """The QP backends qpik ships adapters for."""

    DAQP = "daqp"
    """Dual active-set solver (exact up to its feasibility tolerance); fastest here."""
    OSQP = "osqp"
    """ADMM solver (first-order; accurate only with polishing and tight tolerances)."""
    PROXQP = "proxqp"
    """proxsuite's dense proximal augmented-Lagrangian solver, with native box bounds."""
    QUADPROG = "quadprog"
    """Goldfarb-Idnani dual active-set solver (exact; stateless, no warm start)."""


class BackendOutcome(enum.Enum):
    """Backend-independent meaning of a solve's termination (``BackendResult.outcome``)."""

    SOLVED = "solved"
    """The backend reports an optimal solution (``found`` is True)."""
    INFEASIBLE = "infeasible"
    """The backend (or qpik's ``lb <= ub`` pre-check) reports the QP primal infeasible."""
    INACCURATE = "inaccurate"
    """The backend stopped with a solution it flags as low accuracy."""
    LIMIT_REACHED = "limit_reached"
    """The iteration or time limit was reached first."""
    FAILED = "failed"
    """Any other failure (non-convex, unbounded, cycling, setup rejected, ...)."""


class BackendResult(NamedTuple):
    """What one :meth:`Backend.solve` call returned.

    Attributes:
        x: Solution ``(n,)`` in the QP's units ([rad/s] for the controller), or None when
            ``found`` is False (the backend's raw iterate is then in ``info["x_raw"]``).
            Not checked for finiteness: daqp and quadprog report success on NaN input.
        found: The backend reports an optimal solution.
        status: The backend's own word for its termination (``"solved"``,
            ``"EXIT_OPTIMAL"``, ``"PROXQP_SOLVED"``, ...).
        iterations: Backend iterations of this solve (0 when it did not run).
        solve_time: Wall-clock time in [s] around the backend's solve call only (data
            update and setup are in ``info["update_time"]``).
        outcome: Backend-independent classification of the termination.
        info: Extra diagnostics: ``update_time`` [s], ``setup`` (whether the solver was
            set up anew on this call), ``warm_started``, and backend-specific entries.
    """

    x: FloatArray | None
    found: bool
    status: str
    iterations: int
    solve_time: float
    outcome: BackendOutcome
    info: Mapping[str, Any] = MappingProxyType({})


class QPData(NamedTuple):
    """A copy of one QP, attached to :class:`~qpik.SolverError` for post-mortem.

    Shapes: ``H (n, n)``, ``c (n,)``, ``lb, ub (n,)``, ``G (m, n)``, ``h (m,)``,
    ``A (p, n)``, ``b (p,)``; absent blocks are None.
    """

    H: FloatArray
    c: FloatArray
    lb: FloatArray
    ub: FloatArray
    G: FloatArray | None
    h: FloatArray | None
    A: FloatArray | None
    b: FloatArray | None


def _label(name: str) -> str:
    """The plain name of a backend (``"daqp"``, not ``"BackendName.DAQP"``)."""
    return str(name.value) if isinstance(name, enum.Enum) else str(name)


def _copy_problem(qp: QPData) -> QPData:
    def copy(a: FloatArray | None) -> Any:
        return None if a is None else np.array(a, copy=True)

    return QPData(*(copy(a) for a in qp))


# --------------------------------------------------------------------------------------
# Settings validation


@dataclasses.dataclass(frozen=True)
class _Rule:
    """Admissible values of one backend setting."""

    kind: str  # "float", "int", "bool", "choice" or "any"
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] = ()

    def describe(self) -> str:
        if self.kind == "bool":
            return "a bool"
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "any":
            return "a value the backend accepts"
        noun = "an int" if self.kind == "int" else "a finite number"
        parts = []
        if self.low > -math.inf:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high < math.inf:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        return noun + (" " + " and ".join(parts) if parts else "")

    def accepts(self, value: object) -> bool:
        if self.kind == "any":
            return True
        if self.kind == "bool":
            return isinstance(value, (bool, np.bool_)) or (
                isinstance(value, (int, np.integer)) and value in (0, 1)
            )
        if self.kind == "choice":
            return any(value == c and type(value) is type(c) for c in self.choices)
        if isinstance(value, (bool, np.bool_)):
            return False
        if self.kind == "int":
            if not isinstance(value, (int, np.integer)):
                return False
        elif not isinstance(value, (int, float, np.integer, np.floating)):
            return False
        v = float(value)
        if not math.isfinite(v):
            return False
        lo_ok = v > self.low if self.low_open else v >= self.low
        hi_ok = v < self.high if self.high_open else v <= self.high
        return lo_ok and hi_ok


def _pos(kind: str = "float") -> _Rule:
    return _Rule(kind, low=0.0, low_open=True) if kind == "float" else _Rule(kind, low=1)


def _nonneg(kind: str = "float") -> _Rule:
    return _Rule(kind, low=0.0)


_BOOL = _Rule("bool")
_ANY_FLOAT = _Rule("float")
_UNIT_OPEN = _Rule("float", low=0.0, high=1.0, low_open=True, high_open=True)


# --------------------------------------------------------------------------------------
# The adapter interface


class Backend(abc.ABC):
    """A persistent QP solver for problems with ``n`` variables.

    Build with :func:`make_backend`. One instance serves one controller: it keeps the
    backend's workspace (factorizations, previous solution) between calls.

    Attributes:
        name: The backend's registry name (a :class:`BackendName` for the built-ins).
        n: Number of variables.
        warm_start: Whether each solve starts from the previous solve's solution.
    """

    name: ClassVar[str]
    package: ClassVar[str]
    """The PyPI package that provides the backend (for install hints)."""
    supports_warm_start: ClassVar[bool] = True
    defaults: ClassVar[Mapping[str, object]] = MappingProxyType({})
    """qpik's default settings, merged under the user's."""

    def __init__(
        self,
        n: int,
        *,
        settings: Mapping[str, object] | None = None,
        warm_start: bool = True,
    ) -> None:
        """Set up the adapter; the backend itself is set up on the first solve.

        Args:
            n: Number of variables (``nv`` for the controller), at least 1.
            settings: Backend settings merged over :attr:`defaults`. Unknown names and
                out-of-range values raise :class:`~qpik.BackendConfigError`.
            warm_start: Start each solve from the previous solution where the backend
                supports it.

        Raises:
            InvalidInput: ``n`` is not a positive int.
            BackendConfigError: A setting is unknown or out of range, or the backend
                rejects the settings on a 1-variable test problem.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InvalidInput(f"number of variables n must be a positive int, got {n!r}")
        self.n = int(n)
        self.warm_start = bool(warm_start)
        self._settings: Mapping[str, object] = MappingProxyType(self._validate_settings(settings))
        self._probe_settings()
        self.reset()

    # --- subclass interface ------------------------------------------------------------

    @classmethod
    @abc.abstractmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        """Every setting name the backend accepts, with its admissible values."""

    @classmethod
    def _managed_settings(cls) -> Mapping[str, str]:
        """Backend settings qpik sets itself, with what to use instead."""
        return {}

    @abc.abstractmethod
    def _solve(self, qp: QPData, warm_start: FloatArray | None) -> BackendResult:
        """Solve ``qp`` (already shape-checked; ``G``/``A`` None when they have no rows)."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget the warm start and the solver workspace: the next solve sets up anew,
        exactly as on a fresh adapter."""

    # --- public API ---------------------------------------------------------------------

    @property
    def settings(self) -> Mapping[str, object]:
        """The effective settings (qpik's defaults merged with the user's), read-only."""
        return self._settings

    def solve(
        self,
        H: FloatArray,
        c: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        G: FloatArray | None = None,
        h: FloatArray | None = None,
        A: FloatArray | None = None,
        b: FloatArray | None = None,
        *,
        warm_start: FloatArray | None = None,
        check: bool = True,
    ) -> BackendResult:
        """Solve ``min 0.5 x'Hx + c'x  s.t.  lb <= x <= ub, Gx <= h, Ax = b``.

        Args:
            H: Symmetric positive-definite cost matrix ``(n, n)``.
            c: Cost vector ``(n,)``.
            lb: Lower bounds ``(n,)``; ``-inf`` where unbounded.
            ub: Upper bounds ``(n,)``; ``+inf`` where unbounded.
            G: Inequality matrix ``(m, n)``, or None (also for ``m = 0``).
            h: Inequality bounds ``(m,)``, or None.
            A: Equality matrix ``(p, n)``, or None (also for ``p = 0``).
            b: Equality values ``(p,)``, or None.
            warm_start: Explicit primal initial guess ``(n,)``, used instead of the
                previous solution (ignored by backends without warm start).
            check: Validate shapes, dtypes and ``lb <= ub``. The controller passes False:
                its assembler owns C-contiguous float64 arrays of fixed shapes and checks
                ``lb <= ub`` itself, and the checks cost more than a small solve.

        Returns:
            The backend's answer. A failed solve (``found`` False) also resets the
            adapter, so a bad tick cannot poison the next one's warm start.

        Raises:
            InvalidInput: Inconsistent shapes (a programming error).
            SolverError: The backend raised; the original exception is chained and the
                QP is attached as ``err.problem`` (a :class:`QPData`).
        """
        if not check:
            qp = QPData(H, c, lb, ub, G, h, A, b)
            return self._run(qp, None)
        qp = self._check_problem(H, c, lb, ub, G, h, A, b)
        x0 = None
        if warm_start is not None:
            x0 = np.ascontiguousarray(warm_start, dtype=np.float64)
            if x0.shape != (self.n,):
                raise InvalidInput(f"warm_start has shape {x0.shape}, expected ({self.n},)")
        bad = np.flatnonzero(qp.lb > qp.ub)
        if bad.size:
            # Checked here because osqp rejects such data inside update() without raising
            # and then solves the previous tick's problem. Reset like any failed solve, so
            # the tick after a fault is answered as by a fresh adapter.
            i = int(bad[0])
            self.reset()
            return BackendResult(
                x=None,
                found=False,
                status=f"lb[{i}] = {qp.lb[i]:g} > ub[{i}] = {qp.ub[i]:g} (qpik pre-check)",
                iterations=0,
                solve_time=0.0,
                outcome=BackendOutcome.INFEASIBLE,
                info={"update_time": 0.0, "setup": False, "warm_started": False},
            )
        return self._run(qp, x0)

    def bind(self, source: Any) -> Callable[[], BackendResult]:
        """Bind a persistent problem and return a function that solves its current data.

        ``source`` has attributes ``H, c, lb, ub, G, h, A, b`` (the controller's
        assembler) holding C-contiguous float64 arrays of fixed shapes (``G``/``h``
        and ``A``/``b`` may be None), rewritten in place between calls, with
        ``lb <= ub``. Each call solves the data as they are then, without re-validating
        them. Adapters may override this with a leaner path; the result is the same as
        ``solve``'s.
        """

        def solve() -> BackendResult:
            src = source
            return self.solve(src.H, src.c, src.lb, src.ub, src.G, src.h, src.A, src.b, check=False)

        return solve

    def _run(self, qp: QPData, x0: FloatArray | None) -> BackendResult:
        try:
            result = self._solve(qp, x0)
        except BaseException as err:
            self.reset()
            if not isinstance(err, Exception):
                raise  # KeyboardInterrupt and friends pass through, state already reset
            raise SolverError(
                f"{_label(self.name)} raised {type(err).__name__}: {err}", problem=_copy_problem(qp)
            ) from err
        if not result.found:
            self.reset()
        return result

    # --- helpers ------------------------------------------------------------------------

    def _check_problem(
        self,
        H: object,
        c: object,
        lb: object,
        ub: object,
        G: object,
        h: object,
        A: object,
        b: object,
    ) -> QPData:
        n = self.n
        H_ = np.ascontiguousarray(H, dtype=np.float64)
        if H_.shape != (n, n):
            raise InvalidInput(f"H has shape {H_.shape}, expected ({n}, {n})")
        vecs = []
        for label, v in (("c", c), ("lb", lb), ("ub", ub)):
            arr = np.ascontiguousarray(v, dtype=np.float64)
            if arr.shape != (n,):
                raise InvalidInput(f"{label} has shape {arr.shape}, expected ({n},)")
            vecs.append(arr)
        G_, h_ = self._check_block("G", "h", G, h)
        A_, b_ = self._check_block("A", "b", A, b)
        return QPData(H_, vecs[0], vecs[1], vecs[2], G_, h_, A_, b_)

    def _check_block(
        self, mname: str, vname: str, M: object, v: object
    ) -> tuple[FloatArray | None, FloatArray | None]:
        if M is None and v is None:
            return None, None
        if M is None or v is None:
            raise InvalidInput(f"{mname} and {vname} must be given together")
        M_ = np.ascontiguousarray(M, dtype=np.float64)
        v_ = np.ascontiguousarray(v, dtype=np.float64)
        if M_.size == 0 and v_.size == 0:
            return None, None
        if M_.ndim != 2 or M_.shape[1] != self.n:
            raise InvalidInput(f"{mname} has shape {M_.shape}, expected (rows, {self.n})")
        if v_.shape != (M_.shape[0],):
            raise InvalidInput(f"{vname} has shape {v_.shape}, expected ({M_.shape[0]},)")
        return M_, v_

    @classmethod
    def _validate_settings(cls, settings: Mapping[str, object] | None) -> dict[str, object]:
        merged = dict(cls.defaults)
        if settings is None:
            return merged
        if not isinstance(settings, Mapping):
            raise BackendConfigError(
                f"{_label(cls.name)} settings must be a mapping of names to values, "
                f"got {type(settings).__name__}"
            )
        rules = cls._setting_rules()
        managed = cls._managed_settings()
        for key, value in settings.items():
            if key in managed:
                raise BackendConfigError(
                    f"{_label(cls.name)} setting {key!r} is managed by qpik: {managed[key]}"
                )
            if key not in rules:
                valid = ", ".join(sorted(rules)) or "(none)"
                raise BackendConfigError(
                    f"unknown {_label(cls.name)} setting {key!r}{did_you_mean(str(key), rules)}. "
                    f"Valid settings: {valid}"
                )
            rule = rules[key]
            if not rule.accepts(value):
                raise BackendConfigError(
                    f"{_label(cls.name)} setting {key}={value!r} is out of range: "
                    f"expected {rule.describe()}"
                )
            merged[key] = value
        return merged

    def _probe_settings(self) -> None:
        """Solve a 1-variable QP with the settings, so bad ones fail at construction."""
        probe = type(self).__new__(type(self))
        probe.n = 1
        probe.warm_start = self.warm_start
        probe._settings = self._settings
        probe.reset()
        one = np.ones(1)
        try:
            result = probe._solve(
                QPData(one.reshape(1, 1), -one, -one, 0.5 * one, None, None, None, None), None
            )
        except Exception as err:
            raise BackendConfigError(
                f"{_label(self.name)} rejected the settings {dict(self._settings)!r} on a "
                f"1-variable test problem: {type(err).__name__}: {err}"
            ) from err
        if not result.found:
            raise BackendConfigError(
                f"{_label(self.name)} with settings {dict(self._settings)!r} fails a 1-variable "
                f"test problem (status {result.status!r})"
            )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, warm_start={self.warm_start})"


def _result(
    x: FloatArray | None,
    *,
    found: bool,
    status: str,
    iterations: int,
    solve_time: float,
    outcome: BackendOutcome,
    **info: Any,
) -> BackendResult:
    if not found:
        info["x_raw"] = None if x is None else np.array(x, copy=True)
        x = None
    else:
        x = np.array(x, dtype=np.float64, copy=True)
    return BackendResult(x, found, status, int(iterations), solve_time, outcome, info)


# --------------------------------------------------------------------------------------
# DAQP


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
        }
    )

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
        solver.setup(P, qp.c, A_os, lo, up, warm_starting=self.warm_start, **self._settings)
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
        t2 = time.perf_counter()
        info = res.info
        status = str(info.status)
        outcome = {
            1: BackendOutcome.SOLVED,
            2: BackendOutcome.INACCURATE,
            3: BackendOutcome.INFEASIBLE,
            4: BackendOutcome.INFEASIBLE,
            -2: BackendOutcome.LIMIT_REACHED,
            -6: BackendOutcome.LIMIT_REACHED,
        }.get(int(info.status_val), BackendOutcome.FAILED)
        return _result(
            res.x,
            found=outcome is BackendOutcome.SOLVED,
            status=status,
            iterations=info.iter,
            solve_time=t2 - t1,
            outcome=outcome,
            update_time=t1 - t0,
            setup=setup,
            warm_started=self.warm_start and (not setup or warm_start is not None),
            status_polish=int(info.status_polish),
            prim_res=float(info.prim_res),
            dual_res=float(info.dual_res),
        )


# --------------------------------------------------------------------------------------
# ProxQP (proxsuite, dense)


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
        {"eps_abs": 1e-11, "eps_rel": 0.0, "max_iter": 500, "max_iter_in": 200, "verbose": False}
    )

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
            for key, value in self._settings.items():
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
        return _result(
            results.x,
            found=outcome is BackendOutcome.SOLVED,
            status=str(status.name),
            iterations=results.info.iter,
            solve_time=t2 - t1,
            outcome=outcome,
            update_time=t1 - t0,
            setup=setup,
            warm_started=self.warm_start and (not setup or warm_start is not None),
            pri_res=float(results.info.pri_res),
            dua_res=float(results.info.dua_res),
        )


# --------------------------------------------------------------------------------------
# quadprog


_QUADPROG_INFEASIBLE = "constraints are inconsistent"


class QuadprogBackend(Backend):
    """quadprog (Goldfarb-Idnani), which is stateless.

    Every solve starts from scratch: quadprog has no warm start and no workspace to
    keep, so ``warm_start`` and :meth:`reset` have no effect. Bounds become rows
    (``x >= lb``, ``-x >= -ub``, finite entries only; ``lb == ub`` becomes an equality,
    since the two opposite inequalities are degenerate for its active-set method).
    quadprog signals infeasibility by raising ``ValueError``; that is reported as
    ``found=False`` with :attr:`BackendOutcome.INFEASIBLE`, and any other exception is wrapped.
    """

    name = BackendName.QUADPROG
    package = "quadprog"
    supports_warm_start = False

    @classmethod
    def _setting_rules(cls) -> Mapping[str, _Rule]:
        return {}

    def reset(self) -> None:
        self._eye = np.eye(self.n)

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


BackendFactory = Callable[..., Backend]
"""``factory(n, *, settings=None, warm_start=True) -> Backend``."""


@dataclasses.dataclass(frozen=True)
class _Entry:
    factory: BackendFactory
    module: str | None
    """Module whose import tells whether the backend is installed (None: always)."""
    package: str


_REGISTRY: dict[str, _Entry] = {
    BackendName.DAQP.value: _Entry(DaqpBackend, "daqp", "daqp"),
    BackendName.OSQP.value: _Entry(OsqpBackend, "osqp", "osqp"),
    BackendName.PROXQP.value: _Entry(ProxqpBackend, "proxsuite", "proxsuite"),
    BackendName.QUADPROG.value: _Entry(QuadprogBackend, "quadprog", "quadprog"),
}

_ALIASES = {"proxsuite": BackendName.PROXQP.value}


def _installed(entry: _Entry) -> bool:
    if entry.module is None:
        return True
    try:
        importlib.import_module(entry.module)
    except ImportError:
        return False
    return True


def available_backends() -> list[BackendName]:
    """The built-in backends whose package imports, in qpik's order of preference."""
    return [
        name
        for name in BackendName
        if name.value in _REGISTRY and _installed(_REGISTRY[name.value])
    ]


def _registered_installed() -> list[str]:
    return [key for key, entry in _REGISTRY.items() if _installed(entry)]


def make_backend(
    name: str | BackendName,
    n: int,
    *,
    settings: Mapping[str, object] | None = None,
    warm_start: bool = True,
) -> Backend:
    """Build the persistent adapter of backend ``name`` for ``n`` variables.

    Args:
        name: A :class:`BackendName` or its string value (case-insensitive;
            ``"proxsuite"`` is accepted for ``"proxqp"``), or a name given to
            :func:`register_backend`.
        n: Number of variables, at least 1.
        settings: Backend settings merged over the adapter's defaults.
        warm_start: Start each solve from the previous solution where supported.

    Raises:
        BackendUnavailable: The name is unknown (the message lists the installed
            backends) or the backend's package is not installed (with a pip hint).
        BackendConfigError: A setting is unknown or out of range.
        InvalidInput: ``n`` is not a positive int.
    """
    if isinstance(name, BackendName):
        key = name.value
    elif isinstance(name, str):
        key = name.strip().lower()
        key = _ALIASES.get(key, key)
    else:
        raise TypeError(f"backend name must be a str or BackendName, got {type(name).__name__}")
    entry = _REGISTRY.get(key)
    if entry is None:
        installed = _registered_installed()
        raise BackendUnavailable(
            f"unknown QP backend {name!r}{did_you_mean(key, list(_REGISTRY) + list(_ALIASES))}. "
            f"Installed backends: {', '.join(installed) or '(none)'}"
        )
    if not _installed(entry):
        installed = _registered_installed()
        raise BackendUnavailable(
            f"QP backend {key!r} is not installed: pip install {entry.package}. "
            f"Installed backends: {', '.join(installed) or '(none)'}"
        )
    return entry.factory(n, settings=settings, warm_start=warm_start)


def register_backend(
    name: str, factory: BackendFactory, *, module: str | None = None, replace: bool = False
) -> None:
    """Make ``factory`` available to :func:`make_backend` as ``name`` (for test doubles).

    Args:
        name: Registry name (lower case, not an alias of a built-in).
        factory: Called as ``factory(n, settings=..., warm_start=...)``; returns a
            :class:`Backend`.
        module: Module whose import tells whether the backend is installed (None:
            always available).
        replace: Allow replacing an existing entry (including a built-in one).

    Raises:
        InvalidInput: The name is empty, not lower case, or already registered and
            ``replace`` is False.
    """
    if not isinstance(name, str) or not name or name != name.strip().lower():
        raise InvalidInput(f"backend name must be a non-empty lower-case str, got {name!r}")
    if name in _ALIASES:
        raise InvalidInput(f"backend name {name!r} is an alias of {_ALIASES[name]!r}")
    if name in _REGISTRY and not replace:
        raise InvalidInput(f"backend {name!r} is already registered (pass replace=True)")
    if not callable(factory):
        raise InvalidInput(f"backend factory must be callable, got {factory!r}")
    _REGISTRY[name] = _Entry(factory, module, module or name)


def unregister_backend(name: str) -> None:
    """Remove a backend added with :func:`register_backend`; built-ins cannot be removed.

    Raises:
        InvalidInput: ``name`` is a built-in backend or not registered.
    """
    if name in {b.value for b in BackendName}:
        raise InvalidInput(f"built-in backend {name!r} cannot be unregistered")
    if name not in _REGISTRY:
        raise InvalidInput(f"backend {name!r} is not registered")
    del _REGISTRY[name]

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
import math
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..._errors import (
    BackendConfigError,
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
    NATIVE = "native"
    """qpik's own compiled Goldfarb-Idnani solver (exact; persistent workspace, no warm
    start); needs the compiled extension ``qpik._native``."""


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

    qpik_settings: ClassVar[tuple[str, ...]] = ()
    """Settings that qpik's adapter reads itself (for example ``refine``) and does not pass
    to the backend."""

    def _backend_settings(self) -> dict[str, object]:
        """The settings to hand to the backend itself."""
        return {k: v for k, v in self._settings.items() if k not in self.qpik_settings}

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

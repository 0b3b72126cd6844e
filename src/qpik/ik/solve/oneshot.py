"""``qpik.solve_ik``: mink's one-shot differential IK call, as a drop-in.

``qpik.solve_ik(configuration, tasks, dt, solver, damping, safety_break, limits,
constraints, **kwargs)`` has ``mink.solve_ik``'s signature and meaning (``limits=None`` is
a ``mink.ConfigurationLimit``, ``**kwargs`` are solver settings, failures raise an
exception that is also ``mink.NoSolutionFound``), and returns the same velocity.

It is fast in the usual loop because the problem is not rebuilt on every call: the
assembled QP (:class:`~qpik.ik.qp.assembler.Assembler`) and its persistent backend are
cached per configuration and reused while the call names the same model, the same task,
limit and constraint objects (by identity, in the same order), the same solver, damping
and settings. Anything else builds a new entry. Each call reads the configuration as it
is (its ``data`` must be up to date, as for mink: ``Configuration.update`` or
``integrate_inplace`` ran) and leaves it unchanged; targets, costs and gains of the
tasks are read afresh on every call.

The cache is bounded and weak: entries live in a ``WeakKeyDictionary`` keyed by the
configuration (dropping the configuration drops its entries), at most
:data:`CACHE_SIZE` per configuration, least recently used first out. An entry holds its
tasks and limits, so tasks created anew on every call cost one rebuild per call (as in
mink) and at most :data:`CACHE_SIZE` stale entries.

Warm starts are used only where they cannot change the answer: with daqp (its active-set
solve returns the exact optimum from any start) and the stateless backends. osqp and
proxqp start cold on every call, so the velocity is the one of a fresh solve.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mink
import numpy as np
from mink.tasks import BaseTask

from ..._errors import InvalidInput, NotWithinLimits, SolverError, StepFailed
from .. import inputs
from ..backends.base import Backend, BackendName, BackendResult
from ..backends.registry import make_backend, resolve_name
from ..control.recovery import Recovery
from ..problem.problem import Problem
from ..qp.assembler import Assembler
from .cache import ProblemCache

__all__ = ["CACHE_SIZE", "clear_cache", "solve_ik"]

CACHE_SIZE = 4
"""Problems kept per configuration (least recently used dropped first)."""

_EXACT_WARM = frozenset({BackendName.DAQP.value})
"""Backends whose warm-started answer is the exact optimum (active-set, exact)."""

_MINK_NOOP_KWARGS = {"verbose": False, "initvals": None}
"""qpsolvers-level arguments of ``mink.solve_ik`` that are accepted at these values (they
change nothing here); any other value is rejected with the backend's settings."""

_DEFAULT_LIMITS = object()
"""Key marker of ``limits=None`` (mink's default: one ``ConfigurationLimit``)."""


@dataclass
class _Cached:
    """One cached problem: the assembled QP over the configuration's data, its backend."""

    key: tuple[Any, ...]
    refs: tuple[Any, ...]  # keeps the keyed objects alive, so their ids stay unique
    data: Any
    qp: Assembler
    backend: Backend
    solve: Callable[[], BackendResult]
    recovery: Recovery  # its full check of a solution (bounds, rows, finiteness)
    damping: float
    solver: str


_CACHE: ProblemCache[_Cached] = ProblemCache(CACHE_SIZE)


def clear_cache() -> None:
    """Drop every cached problem (their backends included)."""
    _CACHE.clear()


def cache_size(configuration: mink.Configuration) -> int:
    """Number of problems cached for ``configuration`` (for tests and diagnostics)."""
    return _CACHE.count(configuration)


def solve_ik(
    configuration: mink.Configuration,
    tasks: Sequence[BaseTask],
    dt: float,
    solver: str = "daqp",
    damping: float = 1e-12,
    safety_break: bool = False,
    limits: Sequence[mink.Limit] | None = None,
    constraints: Sequence[mink.Task] | None = None,
    **kwargs: Any,
) -> np.ndarray:
    """Solve the differential IK problem once: ``mink.solve_ik``'s call and meaning.

    Args:
        configuration: The mink configuration (read, not modified; its kinematics must be
            up to date, as for mink).
        tasks: mink tasks (any ``BaseTask``); empty: only the limits act (zero velocity
            inside them).
        dt: Integration period in [s].
        solver: Backend name (``"daqp"``, ``"osqp"``, ``"proxqp"``, ``"quadprog"``, ...),
            positional as in mink or by keyword; default ``"daqp"``.
        damping: Levenberg-Marquardt damping added to the Hessian's diagonal (>= 0).
        safety_break: Raise :class:`qpik.NotWithinLimits` (also mink's
            ``NotWithinConfigurationLimits``) when the configuration is outside its joint
            limits (mink's ``Configuration.check_limits``, tolerance 1e-6 rad); when False
            the QP's limits bring it back.
        limits: mink limits; None: a ``mink.ConfigurationLimit`` (mink's default, *not*
            qpik's safe set of :class:`qpik.Controller`); ``[]``: none.
        constraints: mink tasks enforced exactly (``J v = -gain e / dt``); None: none.
        **kwargs: Backend settings (for example ``eps_abs=1e-9`` with osqp); unknown names
            raise :class:`qpik.BackendConfigError` listing the backend's settings.
            ``verbose=False`` and ``initvals=None`` (qpsolvers' defaults) are accepted.

    Returns:
        The velocity ``v`` (nv,) in [rad/s] / [m/s] (tangent space; integrate with
        ``configuration.integrate_inplace(v, dt)``).

    Raises:
        StepFailed: No usable solution (infeasible, backend failure, non-finite or
            inaccurate answer, even after a cold retry); also a ``mink.NoSolutionFound``.
        NotWithinLimits: ``safety_break`` and the configuration is outside its limits.
        InvalidInput: ``dt`` or ``damping`` out of range, a task or limit of another model.
        BackendUnavailable, BackendConfigError: Unknown backend or settings.
    """
    if safety_break:
        _check_limits(configuration)
    dt = inputs.period(dt)
    problem = _problem(configuration, tasks, solver, damping, limits, constraints, kwargs)
    qp = problem.qp
    qp.assemble(dt, problem.damping)
    if qp.A is not None:
        qp.assemble_equalities(dt)
    if not (qp.finite if qp.finite_flag_is_complete else qp.is_finite()):
        raise StepFailed(
            f"solve_ik: the QP has non-finite entries: {qp.describe_non_finite()}", problem=qp
        )
    cause: BaseException | None = None
    message = ""
    for attempt in range(2):  # the second one from cold
        if attempt:
            problem.backend.reset()
        try:
            res = problem.solve()
        except SolverError as err:
            cause, message = err, str(err)
            continue
        checked = problem.recovery.check(qp, res)
        if isinstance(checked, np.ndarray):
            return checked
        message = f"{checked[0].name}: {checked[1]}"
    raise StepFailed(
        f"QP solver {problem.solver} failed to find a solution ({message})", problem=qp
    ) from cause


def _problem(
    configuration: Any,
    tasks: Sequence[Any],
    solver: Any,
    damping: Any,
    limits: Sequence[Any] | None,
    constraints: Sequence[Any] | None,
    settings: Mapping[str, Any],
) -> _Cached:
    """The cached problem of this call, built (and cached) when there is none."""
    if isinstance(tasks, (BaseTask, str)) or not isinstance(tasks, Sequence):
        raise InvalidInput("tasks must be a sequence of mink tasks")
    data = getattr(configuration, "data", None)
    model = getattr(configuration, "model", None)
    if not (type(damping) is float and 0.0 <= damping <= inputs.MAX_PARAMETER):
        damping = inputs.nonnegative("damping", damping)
    key = (
        id(model),
        id(data),
        tuple(map(id, tasks)),
        _DEFAULT_LIMITS if limits is None else tuple(map(id, limits)),
        () if constraints is None else tuple(map(id, constraints)),
        solver,
        damping,
        _settings_key(settings),
    )
    found = _CACHE.get(configuration, key)
    if found is not None:
        return found
    problem = _build(configuration, key, tasks, solver, damping, limits, constraints, settings)
    _CACHE.put(configuration, key, problem)
    return problem


def _build(
    configuration: Any,
    key: tuple[Any, ...],
    tasks: Sequence[Any],
    solver: Any,
    damping: Any,
    limits: Sequence[Any] | None,
    constraints: Sequence[Any] | None,
    settings: Mapping[str, Any],
) -> _Cached:
    if not isinstance(configuration, mink.Configuration):
        raise InvalidInput(
            f"configuration must be a mink.Configuration, got {type(configuration).__name__}"
        )
    model = configuration.model
    if model.nv == 0:
        raise InvalidInput("the model has no degrees of freedom: nothing to solve")
    damping_f = float(damping)
    name = resolve_name(solver)
    backend_settings = {
        k: v
        for k, v in settings.items()
        if not (k in _MINK_NOOP_KWARGS and v is _MINK_NOOP_KWARGS[k])
    }
    lims = (mink.ConfigurationLimit(model),) if limits is None else tuple(limits)
    cons = () if constraints is None else tuple(constraints)
    # A shallow copy shares the user's model and MjData (the QP reads them as they are
    # at each call) but is another object: the cache's value must not hold its key.
    view = copy.copy(configuration)
    problem = Problem(view, tuple(tasks), lims, cons, damping=damping_f, bound_tol=1e-6)
    qp = Assembler(problem)
    backend = make_backend(
        name, model.nv, settings=backend_settings or None, warm_start=name in _EXACT_WARM
    )
    recovery = Recovery([backend], problem)
    refs = (model, configuration.data, qp.tasks, lims, cons)
    return _Cached(
        key, refs, configuration.data, qp, backend, backend.bind(qp), recovery, damping_f, name
    )


def _settings_key(settings: Mapping[str, Any]) -> tuple[Any, ...]:
    if not settings:
        return ()
    items = []
    for k in sorted(settings):
        v = settings[k]
        try:
            hash(v)
        except TypeError:
            v = ("unhashable", repr(v))
        items.append((k, type(v).__name__, v))
    return tuple(items)


def _check_limits(configuration: Any) -> None:
    """mink's ``check_limits`` (tolerance 1e-6 rad), raising qpik's exception."""
    try:
        configuration.check_limits(safety_break=True)
    except mink.NotWithinConfigurationLimits as err:
        raise NotWithinLimits(f"solve_ik(safety_break=True): {err}") from err

"""The backend registry: the single source of backend names.

Built-in adapters are registered here under their :class:`~qpik.BackendName`; others join
with :func:`register_backend`. Specs, the command line and the controller all resolve a
backend name through :func:`resolve_name` and list them with :func:`backend_names`.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping

from ..._errors import BackendUnavailable, InvalidInput, did_you_mean
from .base import Backend, BackendName
from .daqp import DaqpBackend
from .native import NativeBackend
from .osqp import OsqpBackend
from .proxqp import ProxqpBackend
from .qpsolvers import PREFIX, QpsolversBackend, qpsolvers_solvers
from .quadprog import QuadprogBackend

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
    # qpik's compiled solver: available when the extension imports (a source checkout
    # without a build, or a MuJoCo version mismatch, leaves it out).
    BackendName.NATIVE.value: _Entry(
        NativeBackend, "qpik._native", "qpik (or build it in place: docs/native.md)"
    ),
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


def backend_names(*, installed: bool = False) -> list[str]:
    """The registered backend names (built-ins first, in qpik's order of preference).

    Any solver qpsolvers has installed is also available as ``"qpsolvers:NAME"``
    (resolved on first use, so not listed here unless used).

    Args:
        installed: Only those whose package imports.
    """
    return [key for key, entry in _REGISTRY.items() if not installed or _installed(entry)]


def resolve_name(name: str | BackendName) -> str:
    """The registry name of backend ``name`` (case-insensitive; aliases resolved).

    Raises:
        BackendUnavailable: No backend of that name is registered (the message lists the
            installed ones and the closest name).
        TypeError: ``name`` is not a str.
    """
    if isinstance(name, BackendName):
        return name.value
    if not isinstance(name, str):
        raise TypeError(f"backend name must be a str or BackendName, got {type(name).__name__}")
    key = name.strip().lower()
    key = _ALIASES.get(key, key)
    if key.startswith(PREFIX) and key not in _REGISTRY:
        solver = key[len(PREFIX) :]
        if solver in qpsolvers_solvers():
            _REGISTRY[key] = _Entry(QpsolversBackend.for_solver(solver), "qpsolvers", "qpsolvers")
        else:
            raise BackendUnavailable(
                f"qpsolvers has no installed solver {solver!r} (installed: "
                f"{', '.join(qpsolvers_solvers()) or 'none'})"
                f"{did_you_mean(solver, qpsolvers_solvers())}"
            )
    if key not in _REGISTRY:
        installed = _registered_installed()
        raise BackendUnavailable(
            f"unknown QP backend {name!r}{did_you_mean(key, list(_REGISTRY) + list(_ALIASES))}. "
            f"Installed backends: {', '.join(installed) or '(none)'}"
        )
    return key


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
    key = resolve_name(name)
    entry = _REGISTRY[key]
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

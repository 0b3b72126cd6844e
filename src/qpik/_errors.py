"""The qpik exception hierarchy.

Every exception qpik raises derives from :class:`QpikError`. Subclasses also inherit
the builtin category they belong to (``ValueError``, ``LookupError``, ...), so code that
catches builtin categories keeps working. Messages are composed inside the exception.

Programming errors (wrong shapes, unknown names, invalid parameters, missing backends)
raise; runtime faults of a control tick are reported as a :class:`qpik.Status` instead,
unless the controller was built with ``strict=True``.

Where mink has an exception of the same meaning, qpik's also derives from it, so code
written for mink (``except mink.NoSolutionFound``) keeps catching qpik's failures:
:class:`StepFailed` is a ``mink.exceptions.NoSolutionFound``, :class:`NotWithinLimits` a
``NotWithinConfigurationLimits``, :class:`InvalidTarget` mink's ``InvalidTarget``,
:class:`FrameNotFound` an ``InvalidFrame`` and :class:`InvalidLimit` a
``LimitDefinitionError``. mink's exception constructors take mink's arguments; qpik's
take a message (their ``__init__`` never calls mink's).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

from mink import exceptions as _mink


def did_you_mean(name: str, choices: Iterable[str], *, n: int = 1) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest choice, or ``""``."""
    name = str(name)
    if len(name) > 200:  # no name is that long; spare difflib a quadratic comparison
        return ""
    matches = difflib.get_close_matches(name, [str(c) for c in choices], n=n, cutoff=0.6)
    if not matches:
        return ""
    return "; did you mean " + " or ".join(repr(m) for m in matches) + "?"


MESSAGE_LIMIT = 300
"""Longest error message qpik composes [characters]: values, names and listings beyond it
are shortened (:func:`shown`, :func:`listing`, :func:`shorten`)."""


def shorten(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """``text`` on one line, cut to at most ``limit`` characters (``…`` marks the cut)."""
    text = " ".join(str(text).split())
    if len(text) <= limit:
        return text
    return text[: limit - 1] + "…"


def shown(value: Any, limit: int = 40) -> str:
    """``repr(value)`` for a message, with long strings and huge numbers shortened."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**15:
        digits = len(str(abs(value))) if abs(value) < 10**4000 else "over 4000"
        return f"{'-' if value < 0 else ''}<an integer of {digits} digits>"
    text = repr(value)
    if len(text) <= limit:
        return text
    size = f" ({len(value)} characters)" if isinstance(value, str) else ""
    return text[: limit - 1] + "…" + size


def listing(names: Iterable[Any], n: int = 8) -> str:
    """``"a, b, c, ... (N more)"``: the first ``n`` names (each shortened) of ``names``."""
    names = [str(x) for x in names]
    head = ", ".join(x if len(x) <= 40 else x[:39] + "…" for x in names[:n])
    more = f", ... ({len(names) - n} more)" if len(names) > n else ""
    return (head or "none") + more


class QpikError(Exception):
    """Root of every exception raised by qpik."""


class InvalidInput(QpikError, ValueError):
    """An argument has the wrong shape, range or value."""


class InvalidTarget(InvalidInput, _mink.InvalidTarget):
    """A task target is non-finite, of the wrong shape, or not a valid rotation.

    Also a ``mink.exceptions.InvalidTarget``."""


class InvalidState(InvalidInput):
    """A configuration (measured or given) is non-finite or not a valid element of the
    configuration manifold (for example a zero quaternion)."""


class FrameNotFound(InvalidInput, LookupError, _mink.InvalidFrame):
    """A task or limit names a frame (site, body, geom) the model lacks.

    Also a ``mink.exceptions.InvalidFrame``."""

    def __init__(self, name: str | int, kind: str, available: list[str]) -> None:
        self.name = name
        self.kind = kind
        self.available = available
        shown = ", ".join(repr(a) for a in available[:40])
        more = f" (+{len(available) - 40} more)" if len(available) > 40 else ""
        # Exception.__init__ directly: mink's InvalidFrame.__init__ wants a model.
        Exception.__init__(
            self,
            f"{kind} {name!r} not found in the model{did_you_mean(str(name), available)} "
            f"Available {kind}s: {shown or '(none)'}{more}",
        )


class InvalidLimit(InvalidInput, _mink.LimitDefinitionError):
    """A limit's parameters are out of range (for example a collision limit's minimum
    distance). Also a ``mink.exceptions.LimitDefinitionError``."""


class ModelError(QpikError, ValueError):
    """A model cannot be found, does not compile, or cannot be controlled."""


class ModelMismatch(InvalidInput):
    """A task or limit was built for another model than the controller's."""


class BackendError(QpikError):
    """Base class of QP backend problems."""


class BackendUnavailable(BackendError, ImportError):
    """The requested backend is unknown or not installed."""


class BackendConfigError(BackendError, ValueError):
    """A backend setting is unknown or out of range."""


class SolverError(BackendError, RuntimeError):
    """A backend raised or returned garbage while solving. Carries the problem."""

    def __init__(self, message: str, *, problem: Any = None) -> None:
        super().__init__(message)
        self.problem = problem


class StepFailed(QpikError, RuntimeError, _mink.NoSolutionFound):
    """Raised by a ``strict=True`` controller when a tick does not return OK, and by
    :func:`qpik.solve_ik` when the QP has no usable solution.

    Also a ``mink.exceptions.NoSolutionFound``.

    Attributes:
        result: The :class:`qpik.StepResult` of the failed tick.
        problem: The QP of the failed tick (for post-mortem), or None.
    """

    def __init__(self, message: str, *, result: Any = None, problem: Any = None) -> None:
        # Exception.__init__ directly: mink's NoSolutionFound.__init__ wants a solver name.
        Exception.__init__(self, message)
        self.result = result
        self.problem = problem


class NotWithinLimits(StepFailed, _mink.NotWithinConfigurationLimits):
    """Raised by a strict controller whose configuration is outside its joint ranges, and
    by :func:`qpik.solve_ik` with ``safety_break=True``.

    Also a ``mink.exceptions.NotWithinConfigurationLimits`` (and, as a
    :class:`StepFailed`, a ``NoSolutionFound``)."""


class SpecError(QpikError, ValueError):
    """An experiment spec file is malformed. The message names the file and key path; it
    is one line of at most :data:`MESSAGE_LIMIT` characters."""

    def __init__(self, message: str) -> None:
        super().__init__(shorten(message))


class NativeExtensionError(QpikError, ImportError):
    """qpik's compiled extension (``qpik._native``) cannot be used: it was built for another
    MuJoCo than the one the ``mujoco`` package loaded, or that library cannot be found.
    The message names both versions."""


class MotionError(QpikError, ValueError):
    """A motion file (BVH or keypoint ``.npz``) or a retargeting map is malformed, or the
    two do not fit (a joint the map names that the motion lacks). The message names the
    file and the line, joint or key; it is one line of at most :data:`MESSAGE_LIMIT`
    characters."""

    def __init__(self, message: str) -> None:
        super().__init__(shorten(message))

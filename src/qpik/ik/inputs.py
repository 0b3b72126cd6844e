"""Converting what a caller passes (configurations, velocities, periods, timestamps,
parameters) into what the controller computes with: one function per kind, used by every
entry point (``Controller(...)``, ``sync``, ``reset``, ``step``, ``solve_ik``).

Each one accepts exactly the values it documents and raises :class:`~qpik.InvalidInput`
(or :class:`~qpik.InvalidState` for a configuration that is the right kind of thing but
not a valid state) with a message naming the argument; never numpy's or Python's own
``ValueError``/``TypeError``/``OverflowError``. Strings, bytes, booleans, complex numbers,
dates and object arrays are refused, not converted. Returned arrays are fresh copies.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from mink.tasks import BaseTask

from .._errors import InvalidInput, InvalidState, InvalidTarget

QUAT_MIN_NORM = 1e-9
"""A free- or ball-joint quaternion with a smaller norm encodes no rotation: refused."""
MIN_PERIOD = 1e-9
"""Smallest accepted control period [s] (1 ns: below it ``1/dt`` scales the QP past any
meaningful precision, and at 5e-324 it overflows)."""
MAX_PERIOD = 3600.0
"""Largest accepted control period [s] (an hour; ``max_dt`` clamps far below this)."""
MAX_COORDINATE = 1e9
"""Largest accepted magnitude of a configuration coordinate [m or rad] (quaternion entries
excepted, which are normalized): beyond it no robot is, and squares of the coordinates
would overflow the finiteness checks."""
MAX_PARAMETER = 1e12
"""Largest accepted value of a non-negative controller parameter (damping, tolerances)."""
_MESSAGE_VALUE = 60
"""Characters of a refused value shown in a message."""


def _show(value: Any) -> str:
    text = repr(value)
    if len(text) > _MESSAGE_VALUE:
        text = f"{text[: _MESSAGE_VALUE - 10]}... ({len(text)} characters)"
    return text


def _real(name: str, value: Any, unit: str) -> float:
    """A real scalar (Python or numpy), never a bool, str, bytes or complex."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidInput(f"{name} must be a real number{unit}, got {_show(value)}")
    try:
        return float(value)
    except (OverflowError, ValueError, TypeError):
        raise InvalidInput(f"{name} must be a real number{unit}, got {_show(value)}") from None


def period(value: Any, *, name: str = "dt") -> float:
    """A control period [s] in ``[MIN_PERIOD, MAX_PERIOD]``."""
    v = _real(name, value, " in [s]")
    if not (math.isfinite(v) and MIN_PERIOD <= v <= MAX_PERIOD):
        raise InvalidInput(
            f"{name} must be positive and finite in [s] (a period in "
            f"[{MIN_PERIOD:g}, {MAX_PERIOD:g}] s), got {v!r}"
        )
    return v


def timestamp(value: Any, *, name: str = "t") -> float:
    """A finite timestamp [s]."""
    v = _real(name, value, " in [s]")
    if not math.isfinite(v):
        raise InvalidInput(f"{name} must be finite, got {v!r}")
    return v


def nonnegative(name: str, value: Any, *, upper: float = MAX_PARAMETER) -> float:
    """A finite parameter in ``[0, upper]``."""
    v = _real(name, value, "")
    if not (math.isfinite(v) and v >= 0.0):
        raise InvalidInput(f"{name} must be finite and >= 0, got {v!r}")
    if v > upper:
        raise InvalidInput(f"{name} must be at most {upper:g}, got {v!r}")
    return v


def count(name: str, value: Any, *, low: int = 1) -> int:
    """An ``int`` (not a bool) of at least ``low``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InvalidInput(f"{name} must be an int >= {low}, got {_show(value)}")
    if int(value) < low:
        raise InvalidInput(f"{name} must be an int >= {low}, got {_show(int(value))}")
    return int(value)


def real_vector(name: str, value: Any, n: int, *, hint: str = "", size: str = "") -> np.ndarray:
    """A float64 copy of a real vector of shape ``(n,)`` (entries may be non-finite; the
    caller decides what that means). ``size`` names ``n`` in messages (``"nq="``)."""
    if isinstance(value, (str, bytes)):
        raise InvalidInput(f"{name} must be a numeric array of shape ({n},), got {_show(value)}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} must be a numeric array of shape ({n},)") from None
    if raw.dtype.kind not in "iuf":  # bool, complex, str, object, dates...
        raise InvalidInput(
            f"{name} must hold real numbers, got an array of dtype {raw.dtype} ({_show(value)})"
        )
    if raw.shape != (n,):
        raise InvalidInput(f"{name} has shape {raw.shape}, expected ({size}{n},){hint}")
    return np.array(raw, dtype=np.float64)


def configuration(
    value: Any, nq: int, nv: int, quaternions: Sequence[int], *, name: str = "q"
) -> np.ndarray:
    """A configuration (nq,): real, finite, every free/ball quaternion normalized.

    Args:
        value: What the caller passed.
        nq: The model's ``nq``.
        nv: The model's ``nv`` (for the hint when a velocity is passed by mistake).
        quaternions: ``qpos`` addresses of the free/ball-joint quaternions.
        name: Argument name for messages.

    Raises:
        InvalidInput: Not a real array of shape (nq,).
        InvalidState: A non-finite entry, a coordinate beyond :data:`MAX_COORDINATE`, or
            a quaternion whose norm is below :data:`QUAT_MIN_NORM`; the caller's state is
            unchanged.
    """
    hint = ""
    try:
        shape = np.shape(value)
    except (TypeError, ValueError):  # ragged nested lists
        shape = None
    if nq != nv and shape == (nv,):
        hint = f" (this looks like a velocity: the model's nq = {nq}, nv = {nv})"
    q = real_vector(name, value, nq, hint=hint, size="nq=")
    bad = np.flatnonzero(~np.isfinite(q))
    if bad.size:
        i = int(bad[0])
        raise InvalidState(f"{name}[{i}] = {q[i]} is not finite")
    coordinates = np.ones(nq, dtype=bool)
    for a in quaternions:
        coordinates[a : a + 4] = False
    big = np.flatnonzero(coordinates & (np.abs(q) > MAX_COORDINATE))
    if big.size:
        i = int(big[0])
        raise InvalidState(
            f"{name}[{i}] = {q[i]:.3g} is beyond {MAX_COORDINATE:g} [m or rad]: not a "
            "configuration of a robot"
        )
    for a in quaternions:
        quat = q[a : a + 4]
        # Scale first: the norm of [1e200, 0, 0, 0] overflows to inf, which would turn
        # the quaternion into [0, 0, 0, 0] (and so into no rotation at all).
        peak = float(np.abs(quat).max())
        norm = peak * float(np.linalg.norm(quat / peak)) if peak > 0.0 else 0.0
        if not (norm >= QUAT_MIN_NORM and math.isfinite(norm)):
            raise InvalidState(f"quaternion {name}[{a}:{a + 4}] has norm {norm:.3g} < 1e-9")
        quat /= peak
        quat /= float(np.linalg.norm(quat))
    return q


def measured_velocity(v: Any, nv: int) -> np.ndarray:
    """A measured velocity (nv,): real and finite (``sync(q, v=...)``)."""
    arr = real_vector("v", v, nv, size="nv=")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise InvalidState(f"v[{i}] = {arr[i]} is not finite")
    return arr


def priority_levels(tasks: Any) -> tuple[tuple[BaseTask, ...], tuple[int, ...]]:
    """The tasks in order and the priority level of each, from a flat sequence of tasks
    (one level) or a sequence of levels (sequences of tasks, the first highest)."""
    if isinstance(tasks, (BaseTask, str)) or not isinstance(tasks, Sequence):
        raise InvalidInput("tasks must be a sequence of mink tasks (or of levels of them)")
    if not tasks:
        raise InvalidInput("tasks is empty: give at least one task")
    nested = [not isinstance(t, BaseTask) for t in tasks]
    if not any(nested):
        return tuple(tasks), (0,) * len(tasks)
    if not all(nested):
        raise InvalidInput(
            "tasks mixes tasks and levels: give a flat list of tasks (one weighted level) "
            "or a list of levels (lists of tasks), e.g. [[reach], [posture]]"
        )
    flat: list[BaseTask] = []
    priorities: list[int] = []
    for k, level in enumerate(tasks):
        if isinstance(level, str) or not isinstance(level, Sequence):
            raise InvalidInput(
                f"tasks[{k}] must be a list of mink tasks, got {type(level).__name__}"
            )
        if not level:
            raise InvalidInput(f"priority level {k} (tasks[{k}]) is empty: remove it")
        for i, task in enumerate(level):
            if not isinstance(task, BaseTask):
                raise InvalidInput(
                    f"tasks[{k}][{i}] must be a mink task, got {type(task).__name__}"
                )
            if any(task is t for t in flat):
                raise InvalidInput(f"tasks[{k}][{i}] ({type(task).__name__}) is in two levels")
            flat.append(task)
            priorities.append(k)
    return tuple(flat), tuple(priorities)


def singularity_damping(value: Any) -> tuple[float, float] | None:
    """Validate ``singularity_damping``: None, or (lambda_max >= 0, epsilon > 0)."""
    if value is None:
        return None
    try:
        lam, eps = value
    except (TypeError, ValueError):
        raise InvalidInput(
            f"singularity_damping must be (lambda_max, epsilon) or None, got {value!r}"
        ) from None
    lam = nonnegative("singularity_damping lambda_max", lam)
    eps = nonnegative("singularity_damping epsilon", eps)
    if eps == 0.0:
        raise InvalidInput("singularity_damping epsilon must be > 0 (None turns it off)")
    return (lam, eps)


def stuck_tolerance(value: Any) -> tuple[float, float]:
    """Validate ``stuck_tolerance``: (position [m] >= 0, orientation [rad] >= 0)."""
    try:
        pos, ori = value
    except (TypeError, ValueError):
        raise InvalidInput(
            f"stuck_tolerance must be (position [m], orientation [rad]), got {value!r}"
        ) from None
    return (
        nonnegative("stuck_tolerance position", pos),
        nonnegative("stuck_tolerance orientation", ori),
    )


def positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (>= 0 with ``allow_zero``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InvalidInput(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


def float_array(label: str, value: Any, exc: type[InvalidInput]) -> np.ndarray:
    """A float copy of ``value`` (any shape); ``exc`` for a non-numeric one."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{label} must be numeric, got {type(value).__name__}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise exc(f"{label} must be numeric, got {value!r}") from err
    return arr


def first_non_finite(arr: np.ndarray) -> int | None:
    """The flat index of the first non-finite entry of ``arr``, or None."""
    bad = np.flatnonzero(~np.isfinite(arr.ravel()))
    return int(bad[0]) if bad.size else None


def target_vector(name: str, value: Any, size: int, what: str) -> np.ndarray:
    """Frame ``name``'s target part ``what`` as a finite float vector of shape (size,)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InvalidTarget(f"target of frame {name!r}: {what} is not numeric ({err})") from None
    if arr.shape != (size,):
        raise InvalidTarget(
            f"target of frame {name!r}: {what} has shape {arr.shape}, expected ({size},)"
        )
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise InvalidTarget(
            f"target of frame {name!r}: {what} has a non-finite entry at index {int(bad[0])} "
            f"({arr[bad[0]]})"
        )
    return arr


def unit_quaternion(name: str, wxyz: Any) -> np.ndarray:
    """Frame ``name``'s target quaternion (w, x, y, z), normalized."""
    quat = target_vector(name, wxyz, 4, "quaternion (w, x, y, z)")
    norm = float(np.linalg.norm(quat))
    if norm < QUAT_MIN_NORM:
        raise InvalidTarget(f"target of frame {name!r}: quaternion norm {norm:g} < 1e-9")
    return quat / norm

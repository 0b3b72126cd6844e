"""``solve_pose``'s search in one native call (``qpik._native.PoseSearch``, src/native/pose.cpp).

The native search runs the iterations of :mod:`qpik.ik.solve.pose_search` (the same frame
errors, the same damped step with the joint limits as bounds, the same stall and restart rules, the
same MuJoCo routines in the same order) for the whole solve, restarts included, without
the GIL. The bounded steps are solved exactly by qpik's ``DenseQP`` (as daqp solves them
on the Python path). The restarts draw from numpy's PCG64 stream: the generator's state
goes in and comes back advanced, so a seed (or a ``numpy.random.Generator``) gives the
same draws as on the Python path, whatever thread runs the solve.

:func:`search` is the one entry point (called by :func:`qpik.ik.solve.pose_search.search`, whose
objects it reads: this module imports nothing from the pose modules); it returns None
when the native search does not apply (no built extension, a QP backend other than daqp /
native asked for, a ``Generator`` on a bit generator other than PCG64), and the caller
then runs the Python search.
"""

from __future__ import annotations

import functools
import importlib
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...model.frames import KINDS

__all__ = ["outcome_message", "prepared", "search"]

_native: Any
try:
    _native = importlib.import_module("qpik._native")
    _native.PoseSearch  # noqa: B018  (a stale build without it: the Python search)
except (ImportError, AttributeError):
    _native = None

_METHOD = {"nr": 0, "dls": 1, "lm": 2}
"""pose.Method's values -> PoseSearch's method codes."""
_EXACT_BACKENDS = frozenset({"daqp", "native"})
"""The backends whose bounded steps the native search reproduces (exact active-set QP
solvers); with any other the Python search runs, so the choice is honoured."""
_TIME = 3  # PoseSearch's stop code for the time limit


class _Entry:
    """A problem's PoseSearch and the settings it was last configured with."""

    __slots__ = ("search", "settings")

    def __init__(self, search: Any) -> None:
        self.search = search
        self.settings: Any = None  # pose._Settings


_ATTR = "_native_search"
"""Where a problem (``pose._Problem``) keeps its _Entry (or None when its backend is not one
the native search reproduces): on the problem itself, so that it lives as long as the
problem, and the PoseSearch's references to the model and data with it."""
_UNSET = object()


@functools.lru_cache(maxsize=64)
def _seed_state(seed: int) -> tuple[int, int, int, int]:
    """PCG64's state of ``numpy.random.default_rng(seed)`` as four uint64 (state high,
    low, increment high, low)."""
    return _words(np.random.default_rng(seed).bit_generator)


def _words(bit_generator: Any) -> tuple[int, int, int, int]:
    st = bit_generator.state["state"]
    s, inc = int(st["state"]), int(st["inc"])
    mask = (1 << 64) - 1
    return s >> 64, s & mask, inc >> 64, inc & mask


def _entry(p: Any) -> _Entry | None:
    name = getattr(p.backend, "name", None)
    if str(getattr(name, "value", name)) not in _EXACT_BACKENDS:
        return None
    frames = p.frames
    return _Entry(
        _native.PoseSearch(
            p.model,
            p.data,
            np.array([int(KINDS[f[1]].obj) for f in frames], dtype=np.int64),
            np.array([f[2] for f in frames], dtype=np.int64),
            np.array([int(f[3]) for f in frames], dtype=np.int64),
            np.array([int(f[4]) for f in frames], dtype=np.int64),
            p.simple,
            np.ascontiguousarray(p.lower, dtype=np.float64),
            np.ascontiguousarray(p.upper, dtype=np.float64),
            np.ascontiguousarray(p.dof, dtype=np.int64),
            np.ascontiguousarray(p.adr, dtype=np.int64),
            np.ascontiguousarray(p.sample_adr, dtype=np.int64),
            np.ascontiguousarray(p.sample_lo, dtype=np.float64),
            np.ascontiguousarray(p.sample_hi, dtype=np.float64),
        )
    )


def prepared(p: Any, s: Any) -> Any:
    """The native search of problem ``p`` configured with settings ``s``
    (``qpik._native.PoseSearch``), or None when it does not apply (no built extension, a
    backend it does not reproduce)."""
    if _native is None:
        return None
    entry = p.__dict__.get(_ATTR, _UNSET)
    if entry is _UNSET:
        entry = p.__dict__[_ATTR] = _entry(p)
    if entry is None:
        return None
    ps = entry.search
    if entry.settings is not s:
        ps.configure(
            _METHOD[s.method.value],
            s.position_tolerance,
            s.orientation_tolerance,
            s.max_iterations,
            s.max_restarts,
            s.damping,
            s.lm_gain,
            s.stall_window,
            s.stall_ratio,
        )
        entry.settings = s
    return ps


def outcome_message(
    s: Any,
    converged: bool,
    stop: int,
    iterations: int,
    restarts: int,
    pos: float,
    rot: float,
    backend_failed: bool,
) -> str:
    """``PoseResult.message`` of a native solve with settings ``s``."""
    if converged:
        return f"converged after {iterations} iterations and {restarts} restarts"
    why = (
        f"time limit {s.time_limit:g} s reached after {restarts} restarts"
        if stop == _TIME
        else f"no convergence in {s.max_restarts + 1} searches of at most "
        f"{s.max_iterations} iterations"
    )
    failed = "the QP backend failed in a search; " if backend_failed else ""
    return f"{failed}{why}; best errors {pos:.3g} m, {rot:.3g} rad"


def search(
    p: Any, targets: Sequence[Any], q_init: np.ndarray, s: Any, seed: Any, start: float
) -> tuple[bool, np.ndarray, int, int, float, float, str] | None:
    """:func:`qpik.ik.solve.pose_search.search` in one native call, or None when it does not apply.

    Args:
        p: The cached problem (``pose._Problem``).
        targets: The resolved targets (``pose._Target``: positions [m], unit quaternions
            wxyz).
        q_init: The initial guess (nq,) (clipped into the limits by the search).
        s: The validated settings (``pose._Settings``).
        seed: Seed (int, None) or numpy Generator of the restarts (see
            :func:`qpik.solve_pose`); a Generator is advanced by the numbers drawn.
        start: ``time.perf_counter()`` at the start of the solve [s].

    Returns:
        ``PoseResult``'s fields but its time: (success, q (nq,) read-only, iterations,
        restarts, position error [m], orientation error [rad], message); or None.
    """
    ps = prepared(p, s)
    if ps is None:
        return None
    if isinstance(seed, np.random.Generator):
        if type(seed.bit_generator) is not np.random.PCG64:
            return None
        words = _words(seed.bit_generator)
    elif seed is None:
        words = _words(np.random.default_rng().bit_generator)
    else:
        try:
            words = _seed_state(int(seed))
        except (ValueError, TypeError):  # numpy rejects it (a negative seed): the Python
            return None  # search raises as before, at its first restart only
    err = p.errors
    for i, t in enumerate(targets):
        if t.position is not None:
            err.positions[i] = t.position
        if t.quat is not None:
            err.quats[i] = t.quat
    q, converged, stop, iterations, restarts, pos, rot, backend_failed, draws, hi, lo = ps.solve(
        q_init,
        err.positions,
        err.quats,
        s.time_limit - (time.perf_counter() - start),
        *words,
    )
    if draws and isinstance(seed, np.random.Generator):  # advance the caller's generator
        state = seed.bit_generator.state
        state["state"]["state"] = (hi << 64) | lo
        seed.bit_generator.state = state
    message = outcome_message(s, converged, stop, iterations, restarts, pos, rot, backend_failed)
    return bool(converged), q, iterations, restarts, pos, rot, message

"""The per-tick kernels: the thin Python face of qpik's compiled extension ``qpik._native``.

A control tick is dominated by the fixed cost of each numpy call on small arrays, not by
arithmetic. :func:`assemble` builds a tick's whole QP in one native call over the
assembler's workspace: the rows of the frame tasks and the CoM task, the posture task on
the Hessian's diagonal, ``H = W^T W`` and ``c``, the velocity box from joint position and
velocity limits, and the floating base's linear-velocity rows. :func:`check_solution`
checks a backend's answer in one pass. The smaller kernels serve the assembly paths that
run in Python (a second frame kind, further posture tasks), the recovery and the tests.

The kernels are C++ (``src/native/kernels.hpp``, bound in ``src/native/tick.cpp``),
compiled ahead of time: nothing is compiled at run time. They take float64 / int64
(``np.intp``) C-contiguous arrays without conversion (another dtype or layout is a
``TypeError``, a wrong shape, index or workspace layout a ``ValueError``, raised before
anything is read or written). The SE(3) arithmetic of the frame tasks follows mink's
native operations (``mink.lie._lie_ops_c``) step by step, in the same order of operations
and without fused multiply-adds (tests compare each operation with mink's).

Without the built extension this module still imports (so does ``qpik``), but every
kernel, and so every :class:`~qpik.Controller`, raises one
:class:`~qpik._errors.NativeExtensionError` saying how to build it (``docs/native.md``):
there is no fallback.

Conventions as in mink: quaternions are (w, x, y, z), poses ``wxyz_xyz`` (7,), tangents
``[v; omega]`` (6,), matrices row-major.
"""

from __future__ import annotations

import enum
import importlib
from typing import Any

import numpy as np

from ..._errors import NativeExtensionError
from .workspace import SLOTS

_BUILD_HINT = (
    "qpik's compiled extension qpik._native is not available ({why}); qpik's control tick "
    "runs in it and has no fallback. Install qpik from a wheel (pip install qpik), or "
    "build it in place for a source checkout (cmake -S . -B build/dev && cmake --build "
    "build/dev && cmake --install build/dev --prefix src; see docs/native.md)"
)

_IMPORT_ERROR: ImportError | None = None
try:
    _native: Any = importlib.import_module("qpik._native")
except NativeExtensionError as err:  # built for another MuJoCo: its own message
    _IMPORT_ERROR = err
except ImportError as err:
    _IMPORT_ERROR = err


def native_error() -> NativeExtensionError | None:
    """Why the extension cannot be used (one error naming how to build it), or None."""
    err = _IMPORT_ERROR
    if err is None:
        return None
    if isinstance(err, NativeExtensionError):
        return err
    cause = err.__cause__ if isinstance(err.__cause__, NativeExtensionError) else None
    if cause is not None:  # nanobind chains the init error under its own ImportError
        return cause
    return NativeExtensionError(_BUILD_HINT.format(why=f"{type(err).__name__}: {err}"))


def _require() -> None:
    err = native_error()
    if err is not None:
        raise err


def _missing(name: str) -> Any:
    def kernel(*args: Any, **kwargs: Any) -> Any:
        _require()
        raise AssertionError(name)  # unreachable: the extension imported

    kernel.__name__ = kernel.__qualname__ = name
    return kernel


class _Outcome(enum.IntEnum):
    """The native step outcomes, for a process without the extension (it never ticks)."""

    COMMITTED = 0
    NOT_FINITE = 1
    NOT_SOLVED = 2
    CHECK_FAILED = 3
    NONFINITE_STEP = 4


Outcome: Any
"""How a native tick (``Tick.step``) or the native levels call (``Levels.run``) ended:
``qpik._native.Outcome``, the enum the C++ returns (``COMMITTED``: solved, checked and, on
the one-call tick, integrated; ``NOT_FINITE``, ``NOT_SOLVED``, ``CHECK_FAILED``: q
untouched, the general path takes over; ``NONFINITE_STEP``: the integration was not
finite and q was restored)."""

if _IMPORT_ERROR is None:
    Outcome = _native.Outcome
    assemble = _native.assemble
    Tick = _native.Tick
    CollisionKernel = _native.CollisionKernel
    check_solution = _native.check_solution
    frame_rows = _native.frame_rows
    singular_damping = _native.singular_damping
    scale_rows = _native.scale_rows
    posture_diag = _native.posture_diag
    posture_diag_plain = _native.posture_diag_plain
    box_bounds = _native.box_bounds
    free_rows = _native.free_rows
    _bound_deviation = _native.bound_deviation
    _row_excess = _native.row_excess
else:
    Outcome = _Outcome
    assemble = _missing("assemble")
    Tick = _missing("Tick")
    CollisionKernel = _missing("CollisionKernel")
    check_solution = _missing("check_solution")
    frame_rows = _missing("frame_rows")
    singular_damping = _missing("singular_damping")
    scale_rows = _missing("scale_rows")
    posture_diag = _missing("posture_diag")
    posture_diag_plain = _missing("posture_diag_plain")
    box_bounds = _missing("box_bounds")
    free_rows = _missing("free_rows")
    _bound_deviation = _missing("bound_deviation")
    _row_excess = _missing("row_excess")

# What each kernel computes (the C++ mirrors these docstrings):
#
# assemble(ws, iw, lay, xmat, xpos, qpos, q_target, body_xmat, subtree_com, scale,
#          mu_extra, post_lm) -> (mu, |c|^2, position margin)
#     One tick's QP in the workspace ``ws`` (float) / ``iw`` (int), laid out by ``lay``
#     (slots ``L_*`` of :mod:`qpik.ik.qp.workspace`): the frame rows (as frame_rows,
#     errors into ``E``) and the CoM rows (Jacobian already in its rows of ``W``; inputs
#     ``CIN`` = target (3), cost (3), gain, LM damping; error into ``CE``); the posture
#     task on the diagonal (mode 1: ``e = q - q_target`` computed here; 2: ``e`` given in
#     ``PE``, masked here; 0: none); ``H = W^T W + diag(d_add + d2p + mu)``,
#     ``c = r W + c_add + coef e``; the velocity box (box_bounds) and the floating-base
#     rows (free_rows). The last two results carry any NaN of the inputs.
# Tick(model, data, kind, ids, com).assemble(<assemble's arguments>): the usual tick in one
#     call: the world Jacobians of the core frames (``ids`` of one ``kind``, an mjtObj)
#     into the workspace's frame Jacobians and of the CoM (``com``: mj_jacSubtreeCom of
#     body 1) into its rows of ``W``, through MuJoCo's C API, then ``assemble``.
# CollisionKernel(model, data, g1, g2, sphere, gain, min_dist, distmax, relaxation,
#     prefilter).fill(G, h, dt, scale) -> (finite, active): mink.CollisionAvoidanceLimit's
#     rows of the pairs (g1[i], g2[i]) into G, h (h times scale); see qpik.ik.problem.collision.
# check_solution(x, lb, ub, out, G, h) -> (|x - out|^2, |out|^2, max(G out - h), max
#     finite |h|), ``out = clip(x, lb, ub)``; the first inf when x is not finite.
# frame_rows(xmat, xpos, ids, targets, jac, cost, gain_lm, scale, W, r, E) -> LM term
#     Rows of nf frame tasks (mink's FrameTask) in velocity units: W (6 nf, nv), r, and
#     the errors E (nf, 6) = rminus(target, frame).
# singular_damping(xmat, ids, jac, cost, srd) -> term for H's diagonal: per frame f
#     (srd (nf, 4) = lambda_max, epsilon in; sigma_min, lambda^2 out), sigma_min of its
#     geometric Jacobian in its own frame (rows of non-zero cost that some joint moves),
#     lambda^2 = lambda_max^2 (1 - (sigma_min / epsilon)^2) below epsilon, else 0; returns
#     sum_f lambda_f^2 c_f^2 with c_f the frame's largest row cost.
# scale_rows(W, r, e, cost, g) -> |r|^2: ``W[i] *= cost[i]``, ``r[i] = e[i] cost[i] g``.
# posture_diag(e, mask, d2, coef, c_add) -> sum d2 e^2 (e masked in place, c_add = coef e)
# posture_diag_plain(q, target, e, d2, coef, c_add): the same with ``e = q - target``.
# box_bounds(q, qadr, hi, lo, pgain, vmax, scale, ub, lb) -> position margin:
#     ``ub = min(vmax, pgain (hi - q) / dt)``, ``lb = max(-vmax, pgain (lo - q) / dt)``.
# free_rows(xmat, bodies, dof0, G): ``[R^T; -R^T]`` on each free joint's linear dofs.


def bound_deviation(x: np.ndarray, lb: np.ndarray, ub: np.ndarray, out: np.ndarray) -> float:
    """Clip ``x`` into ``[lb, ub]`` into ``out``; return ``|x - out|^2`` (inf when ``x``
    is not finite). ``x``, ``lb``, ``ub`` of any float layout; ``out`` float64,
    contiguous."""
    return float(_bound_deviation(_f64(x), _f64(lb), _f64(ub), out))


def row_excess(G: np.ndarray, h: np.ndarray, x: np.ndarray) -> float:
    """``max(G x - h)`` (-inf without rows; NaN when a row gives NaN)."""
    return float(_row_excess(_f64(G), _f64(h), _f64(x)))


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def se3_ops(
    xmat: np.ndarray, xpos: np.ndarray, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose, rminus(target, pose), jlog(target^-1 pose)) for a frame at ``xmat`` (9,),
    ``xpos`` (3,): the three SE(3) results a frame task needs, for tests against mink."""
    _require()
    pose, err, jl = np.empty(7), np.empty(6), np.empty((6, 6))
    _native.se3_ops(_f64(xmat), _f64(xpos), _f64(target), pose, err, jl)
    return pose, err, jl


def _compiled_slots() -> tuple[int, ...]:
    """The layout slots as the extension numbers them (``src/native/tick.hpp``)."""
    _require()
    return tuple(_native.compiled_slots())


_READY = [False]


def warm_up() -> None:
    """Check, once per process, that the extension is there and numbers the workspace's
    layout slots as :mod:`qpik.ik.qp.workspace` does (nothing to compile: the kernels
    are compiled ahead of time). Raises :class:`~qpik._errors.NativeExtensionError`
    otherwise."""
    if _READY[0]:
        return
    if _compiled_slots() != SLOTS:
        raise NativeExtensionError(
            "qpik._native numbers the workspace layout differently from "
            "qpik/ik/qp/workspace.py (a stale build?): rebuild it (docs/native.md)"
        )
    _READY[0] = True

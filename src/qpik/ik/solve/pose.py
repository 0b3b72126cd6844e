"""``qpik.solve_pose``: inverse kinematics to convergence, with joint limits as hard bounds.

Each iteration linearizes the frame errors at ``q`` and solves one small QP in the joint
step ``dq`` (tangent space, (nv,)):

.. code-block:: text

    minimize    0.5 |J dq - e|^2 + 0.5 lambda |dq|^2
    subject to  q_min - q <= dq <= q_max - q      (limited hinge and slide joints)

``e`` stacks, per frame, the world position error ``p_target - p`` [m] and the world
rotation error ``log(R_target R^T)`` [rad]; ``J`` the frame Jacobians (6 rows a full pose,
3 a position or orientation target). The method chooses ``lambda``:

- Newton-Raphson (``"nr"``): ``lambda = 1e-10`` (only so the QP is strictly convex; the
  step is the pseudo-inverse step);
- damped least squares (``"dls"``): a constant ``lambda = damping``;
- Levenberg-Marquardt (``"lm"``, the default): ``lambda = lm_gain |e|^2 + damping``, the
  error-adaptive damping of Sugihara (2011, "Solvability-unconcerned inverse kinematics
  by the Levenberg-Marquardt method"): strong far from the target, vanishing near it, so
  the last iterations converge quadratically.

The QP is solved exactly: when the unconstrained minimizer lies inside the bounds it *is*
the QP's solution (computed with one ``(m, m)`` solve); otherwise the bounded QP goes to a
qpik backend (:func:`qpik.make_backend`, daqp by default). The joint limits therefore
hold after every iteration, not only at the end. (A :class:`qpik.Controller` stepped with
``dt = 1`` solves the same QP but also assembles the velocity limits and the safety
checks of a control tick; its time per iteration is measured against this loop's by
``benchmarks/bench_ik.py``, see ``docs/solve_pose.md``.)

A search that has not converged within ``max_iterations``, or stalls (its error shrank by
less than ``stall_ratio`` over ``stall_window`` iterations), restarts from a configuration
drawn uniformly within the joint limits, up to ``max_restarts`` times and within
``time_limit``. The best configuration seen is returned, so an unreachable target gives
``success=False`` with the closest configuration found and its error.

The built problem (a private ``MjData``, frame ids, the limit table, preallocated arrays,
the backend) is cached per model, frames (with their kinds of target) and backend, weakly
keyed by the model. Because the problem owns that ``MjData``, calls on the same model
must not run concurrently (use one model per thread).
"""

from __future__ import annotations

import enum
import functools
import math
import sys
import time
import weakref
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mink
import mujoco
import numpy as np
from numpy.typing import NDArray

from ..._errors import FrameNotFound, InvalidInput, InvalidState, InvalidTarget, did_you_mean
from ...model.frames import KINDS, frame_names, kinds_named, resolve_frame
from ..backends.base import Backend
from ..backends.registry import make_backend, resolve_name

__all__ = ["Method", "PoseResult", "clear_cache", "solve_pose", "solve_poses"]

FloatArray = NDArray[np.float64]

DEFAULT_POSITION_TOLERANCE = 1e-5
"""Default position tolerance [m]."""
DEFAULT_ORIENTATION_TOLERANCE = 1e-4
"""Default orientation tolerance [rad]."""

_NR_DAMPING = 1e-10
"""Newton-Raphson's lambda: keeps the QP strictly convex; small enough not to matter."""
_QUAT_NORM_MIN = 1e-9


class Method(str, enum.Enum):
    """How :func:`solve_pose` damps its Gauss-Newton step."""

    NR = "nr"
    """Newton-Raphson: the pseudo-inverse step (no damping)."""
    DLS = "dls"
    """Damped least squares: constant damping ``lambda = damping``."""
    LM = "lm"
    """Levenberg-Marquardt: ``lambda = lm_gain |e|^2 + damping`` (Sugihara)."""


@dataclass(frozen=True)
class PoseResult:
    """What :func:`solve_pose` found.

    Attributes:
        success: Every frame is within the position and orientation tolerances.
        q: The configuration (nq,): the solution, or the best one found on failure. Within
            the joint limits of every limited hinge and slide joint. Read-only.
        iterations: Iterations over all searches.
        restarts: Random restarts used (0: the initial guess converged).
        position_error: Largest frame position error [m] at ``q`` (0 without position
            targets).
        orientation_error: Largest frame orientation error [rad] at ``q`` (0 without
            orientation targets).
        time: Wall-clock time of the solve [s].
        message: One line: why the solve stopped.
    """

    success: bool
    q: FloatArray
    iterations: int
    restarts: int
    position_error: float
    orientation_error: float
    time: float
    message: str


# --------------------------------------------------------------------------------------
# Targets


@dataclass(frozen=True)
class _Target:
    """One frame's target, resolved."""

    name: str
    kind: str
    fid: int
    position: FloatArray | None  # (3,) [m]
    quat: FloatArray | None  # (4,) wxyz, unit


def _as_vector(name: str, value: Any, size: int, what: str) -> FloatArray:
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


def _unit_quat(name: str, wxyz: Any) -> FloatArray:
    quat = _as_vector(name, wxyz, 4, "quaternion (w, x, y, z)")
    norm = float(np.linalg.norm(quat))
    if norm < _QUAT_NORM_MIN:
        raise InvalidTarget(f"target of frame {name!r}: quaternion norm {norm:g} < 1e-9")
    return quat / norm


def _split_target(name: str, target: Any, orientation_only: bool) -> tuple[Any, Any]:
    """(position or None, quaternion or None) of one user target."""
    if isinstance(target, mink.SE3):
        wxyz_xyz = np.asarray(target.wxyz_xyz, dtype=np.float64)
        if wxyz_xyz.shape == (7,) and np.isfinite(wxyz_xyz).all():  # the usual case, fast
            norm = mujoco.mju_norm(wxyz_xyz[:4])
            if norm >= _QUAT_NORM_MIN:
                return (None if orientation_only else wxyz_xyz[4:]), wxyz_xyz[:4] / norm
        quat = _unit_quat(name, wxyz_xyz[:4])
        if orientation_only:
            return None, quat
        return _as_vector(name, wxyz_xyz[4:], 3, "position"), quat
    if isinstance(target, mink.SO3):
        return None, _unit_quat(name, target.wxyz)
    if orientation_only:
        raise InvalidTarget(
            f"target of frame {name!r}: orientation_only needs a mink.SE3 or mink.SO3 target, "
            f"got {type(target).__name__}"
        )
    return _as_vector(name, target, 3, "position"), None


def _frame_kind(model: mujoco.MjModel, name: Any) -> str:
    """The kind of the frame called ``name``: site, else body, else geom (as in specs)."""
    if not isinstance(name, str):
        raise InvalidInput(f"frame names must be strings, got {type(name).__name__}")
    found = kinds_named(model, name)
    if not found:
        raise FrameNotFound(name, "frame", frame_names(model, "site") + frame_names(model, "body"))
    return found[0]


# --------------------------------------------------------------------------------------
# The cached problem


_Frame = tuple[str, str, int, bool, bool]
"""(name, kind, id, has a position target, has an orientation target)."""


@dataclass
class _Problem:
    """What one (model, frames and target kinds, solver) needs, built once."""

    model: mujoco.MjModel
    data: mujoco.MjData
    frames: tuple[_Frame, ...]
    backend: Backend
    simple: bool
    """nq == nv, qpos[i] belongs to dof i (hinge and slide joints only): integration is
    ``q + dq`` and the bounds are the (nv,) arrays ``lower``/``upper``."""
    lower: FloatArray  # simple: (nv,) with -inf for unlimited; else the limited joints'
    upper: FloatArray
    dof: NDArray[np.intp]  # limited joints' dof indices (not simple)
    adr: NDArray[np.intp]  # and qpos addresses
    sample_adr: NDArray[np.intp]  # qpos addresses drawn on a restart
    sample_lo: FloatArray
    sample_hi: FloatArray
    lb: FloatArray  # (nv,) step bounds of the QP, scratch
    ub: FloatArray
    errors: _Errors


_CACHE: weakref.WeakKeyDictionary[mujoco.MjModel, dict[tuple[Any, ...], _Problem]] = (
    weakref.WeakKeyDictionary()
)


_NAMES: weakref.WeakKeyDictionary[mujoco.MjModel, dict[str, tuple[str, int]]] = (
    weakref.WeakKeyDictionary()
)
"""Per model: frame name -> (kind, id), as resolved once."""


def clear_cache() -> None:
    """Drop every cached problem and frame lookup."""
    _CACHE.clear()
    _NAMES.clear()


def _problem(model: mujoco.MjModel, frames: tuple[_Frame, ...], solver: str) -> _Problem:
    key = (frames, solver)
    entries = _CACHE.setdefault(model, {})
    found = entries.get(key)
    if found is not None:
        return found
    nv = model.nv
    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    dof, adr, lo, hi, s_adr, s_lo, s_hi = [], [], [], [], [], [], []
    simple = model.nq == nv
    for j in range(model.njnt):
        jtype = int(model.jnt_type[j])
        if jtype not in (hinge, slide):
            simple = False
            continue
        a, d = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        simple = simple and a == d
        if model.jnt_limited[j]:
            r0, r1 = (float(x) for x in model.jnt_range[j])
            dof.append(d)
            adr.append(a)
            lo.append(r0)
            hi.append(r1)
            s_adr.append(a)
            s_lo.append(r0)
            s_hi.append(r1)
        elif jtype == hinge:
            s_adr.append(a)
            s_lo.append(-math.pi)
            s_hi.append(math.pi)
    lower, upper = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if simple:
        lower, upper = np.full(nv, -np.inf), np.full(nv, np.inf)
        lower[dof], upper[dof] = lo, hi
    data = mujoco.MjData(model)
    problem = _Problem(
        model=model,
        data=data,
        frames=frames,
        backend=make_backend(solver, nv, warm_start=False),
        simple=simple,
        lower=lower,
        upper=upper,
        dof=np.asarray(dof, dtype=np.intp),
        adr=np.asarray(adr, dtype=np.intp),
        sample_adr=np.asarray(s_adr, dtype=np.intp),
        sample_lo=np.asarray(s_lo, dtype=np.float64),
        sample_hi=np.asarray(s_hi, dtype=np.float64),
        lb=np.full(nv, -np.inf),
        ub=np.full(nv, np.inf),
        errors=_Errors(model, data, frames),
    )
    entries[key] = problem
    return problem


# --------------------------------------------------------------------------------------
# Public API


@dataclass(frozen=True)
class _Settings:
    method: Method
    position_tolerance: float
    orientation_tolerance: float
    max_iterations: int
    max_restarts: int
    time_limit: float
    damping: float
    lm_gain: float
    stall_window: int
    stall_ratio: float


def _positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InvalidInput(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


def _count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InvalidInput(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def _method(value: Any) -> Method:
    try:
        return Method(getattr(value, "value", value))
    except ValueError:
        names = [m.value for m in Method]
        raise InvalidInput(
            f"unknown method {value!r}{did_you_mean(str(value), names)}; methods: "
            + ", ".join(names)
        ) from None


def solve_pose(
    model: mujoco.MjModel,
    targets: Mapping[str, Any],
    *,
    q0: Any = None,
    orientation_only: bool = False,
    method: Method | str = Method.LM,
    position_tolerance: float = DEFAULT_POSITION_TOLERANCE,
    orientation_tolerance: float = DEFAULT_ORIENTATION_TOLERANCE,
    max_iterations: int = 100,
    max_restarts: int = 50,
    time_limit: float = 1.0,
    seed: int | np.random.Generator | None = 0,
    damping: float | None = None,
    lm_gain: float = 0.1,
    stall_window: int = 5,
    stall_ratio: float = 0.5,
    solver: str = "daqp",
) -> PoseResult:
    """Find a configuration that puts each frame at its target, within the joint limits.

    Args:
        model: The MuJoCo model.
        targets: Frame name -> target. A frame is a site, body or geom of the model (looked
            up in that order, as in specs). A target is a ``mink.SE3`` (full pose, world
            frame), a 3-vector (position only [m]) or, with ``orientation_only``, a
            ``mink.SE3`` whose translation is ignored (or a ``mink.SO3``).
        q0: Initial guess (nq,); default: the model's first keyframe, else ``qpos0``.
            Clipped into the joint limits.
        orientation_only: Follow only the orientation of every ``mink.SE3`` target.
        method: ``"lm"`` (Levenberg-Marquardt, default), ``"dls"`` (damped least
            squares) or ``"nr"`` (Newton-Raphson); see :class:`Method`.
        position_tolerance: Success when every position error is at most this [m].
        orientation_tolerance: ... and every orientation error at most this [rad].
        max_iterations: Iterations per search (the first and each restart), >= 1.
        max_restarts: Random restarts after the first search, >= 0.
        time_limit: Wall-clock budget of the whole solve [s]; the best configuration found
            by then is returned.
        seed: Seed (or ``numpy.random.Generator``) of the restarts' random configurations;
            the same seed gives the same result.
        damping: ``lambda`` of DLS, and LM's floor added to ``lm_gain |e|^2``
            [m^2 or rad^2]; default 1e-4 for DLS, 1e-6 for LM. Ignored by NR.
        lm_gain: LM's gain on the squared error norm [1 / (m^2 or rad^2)].
        stall_window: Iterations over which a search must make progress, >= 1.
        stall_ratio: A search whose error did not shrink below this fraction of its value
            ``stall_window`` iterations earlier restarts (0 < ratio <= 1).
        solver: QP backend for the iterations whose step meets a joint limit.

    Returns:
        A :class:`PoseResult`.

    Raises:
        InvalidTarget: A non-finite, wrongly shaped target, or a zero quaternion.
        FrameNotFound: A frame the model lacks (the message lists the frames).
        InvalidState: A non-finite or wrongly shaped ``q0``.
        InvalidInput: Out-of-range settings, no targets, an unknown method.
        BackendUnavailable: Unknown or missing ``solver``.
    """
    start = time.perf_counter()
    resolved = _resolve_targets(model, targets, orientation_only)
    settings = _cached_settings(
        method,
        position_tolerance,
        orientation_tolerance,
        max_iterations,
        max_restarts,
        time_limit,
        damping,
        lm_gain,
        stall_window,
        stall_ratio,
    )
    frames = tuple(
        (t.name, t.kind, t.fid, t.position is not None, t.quat is not None) for t in resolved
    )
    problem = _problem(model, frames, resolve_name(solver))
    if not (seed is None or isinstance(seed, (int, np.integer, np.random.Generator))) or (
        isinstance(seed, bool)
    ):
        raise InvalidInput(f"seed must be an int, a numpy Generator or None, got {seed!r}")
    return _solve(problem, resolved, _initial(model, q0), settings, seed, start)


def solve_poses(
    model: mujoco.MjModel,
    frame: str,
    targets: Iterable[Any],
    *,
    q0: Any = None,
    seed: int | None = 0,
    progress: bool | None = None,
    **options: Any,
) -> list[PoseResult]:
    """:func:`solve_pose` for many targets of one frame.

    Args:
        model: The MuJoCo model.
        frame: The frame (site, body or geom) every target is for.
        targets: Targets as :func:`solve_pose` takes them (``mink.SE3`` or 3-vectors).
        q0: Initial guess of every solve (default as in :func:`solve_pose`).
        seed: Seed of the one random generator the solves draw their restarts from, in
            order: the same seed and targets give the same results.
        progress: Show a progress bar on stderr; None: only for 100 targets or more and
            when stderr is a terminal.
        **options: Every other keyword of :func:`solve_pose`.

    Returns:
        One :class:`PoseResult` per target, in order.
    """
    items = list(targets)
    rng = np.random.default_rng(seed)
    if progress is None:
        progress = len(items) >= 100 and sys.stderr.isatty()
    if not progress:
        return [solve_pose(model, {frame: t}, q0=q0, seed=rng, **options) for t in items]
    from rich.console import Console
    from rich.progress import Progress

    results: list[PoseResult] = []
    with Progress(console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(f"solve_poses {frame}", total=len(items))
        for t in items:
            results.append(solve_pose(model, {frame: t}, q0=q0, seed=rng, **options))
            bar.advance(task)
    return results


def _cached_settings(*args: Any) -> _Settings:
    """:func:`_settings`, memoized on its (hashable) arguments: validating ten numbers
    costs about one iteration."""
    try:
        return _settings_memo(*args)
    except TypeError:  # an unhashable argument: validate it the long way (and raise)
        return _settings(*args)


def _settings(
    method: Any,
    position_tolerance: Any,
    orientation_tolerance: Any,
    max_iterations: Any,
    max_restarts: Any,
    time_limit: Any,
    damping: Any,
    lm_gain: Any,
    stall_window: Any,
    stall_ratio: Any,
) -> _Settings:
    m = _method(method)
    if damping is None:
        damping = {Method.NR: 0.0, Method.DLS: 1e-4, Method.LM: 1e-6}[m]
    ratio = _positive("stall_ratio", stall_ratio)
    if ratio > 1:
        raise InvalidInput(f"stall_ratio must be in (0, 1], got {stall_ratio!r}")
    return _Settings(
        method=m,
        position_tolerance=_positive("position_tolerance", position_tolerance),
        orientation_tolerance=_positive("orientation_tolerance", orientation_tolerance),
        max_iterations=_count("max_iterations", max_iterations, 1),
        max_restarts=_count("max_restarts", max_restarts, 0),
        time_limit=_positive("time_limit", time_limit),
        damping=_positive("damping", damping, allow_zero=True),
        lm_gain=_positive("lm_gain", lm_gain, allow_zero=True),
        stall_window=_count("stall_window", stall_window, 1),
        stall_ratio=ratio,
    )


_settings_memo = functools.lru_cache(maxsize=64)(_settings)


def _resolve_targets(
    model: mujoco.MjModel, targets: Mapping[str, Any], orientation_only: bool
) -> list[_Target]:
    if not isinstance(model, mujoco.MjModel):
        raise InvalidInput(f"model must be a mujoco.MjModel, got {type(model).__name__}")
    if model.nv == 0:
        raise InvalidInput("the model has no degrees of freedom: nothing to solve")
    if not isinstance(targets, Mapping) or not targets:
        raise InvalidInput("targets must be a non-empty mapping frame name -> target")
    names = _NAMES.get(model)
    if names is None:
        names = _NAMES.setdefault(model, {})
    out = []
    for name, target in targets.items():
        found = names.get(name) if isinstance(name, str) else None
        if found is None:
            kind = _frame_kind(model, name)
            found = names[name] = (kind, resolve_frame(model, name, kind))
        position, quat = _split_target(name, target, bool(orientation_only))
        out.append(_Target(name, found[0], found[1], position, quat))
    return out


def _initial(model: mujoco.MjModel, q0: Any) -> FloatArray:
    if q0 is None:
        return np.array(model.key_qpos[0] if model.nkey else model.qpos0, dtype=np.float64)
    try:
        q = np.array(q0, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InvalidState(f"q0 is not numeric ({err})") from None
    if q.shape != (model.nq,):
        raise InvalidState(f"q0 has shape {q.shape}, expected (nq={model.nq},)")
    bad = np.flatnonzero(~np.isfinite(q))
    if bad.size:
        raise InvalidState(f"q0 has a non-finite entry at index {int(bad[0])} ({q[bad[0]]})")
    return q


# --------------------------------------------------------------------------------------
# The iterations


class _Errors:
    """Error vector ``e`` (m,), Jacobian ``J`` (m, nv) and the largest frame errors at
    the problem's current ``data``, written in place: views into ``e`` and ``J`` are
    handed to MuJoCo, so an update allocates nothing. The targets are copied into
    :attr:`positions` / :attr:`quats` before each solve."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, frames: Sequence[_Frame]
    ) -> None:
        rows = sum(3 * has_p + 3 * has_r for _, _, _, has_p, has_r in frames)
        nv = model.nv
        self.e = np.zeros(rows)
        self.J = np.zeros((rows, nv))
        self.A = np.zeros((rows, rows))  # J J^T + lambda I, factorized in place
        self.y = np.zeros(rows)
        self.A_flat = self.A.reshape(-1)  # a view, for MuJoCo's vector routines
        self.eye_flat = np.eye(rows).reshape(-1)
        self.dq = np.zeros(nv)
        self.H = np.zeros((nv, nv))  # the bounded QP's cost J^T J + lambda I
        self.H_flat = self.H.reshape(-1)
        self.eye_nv = np.eye(nv).reshape(-1)
        self.c = np.zeros(nv)  # and -J^T e
        self.qn = np.zeros(nv)
        self.norm2 = 0.0  # |e|^2
        self.positions = np.zeros((len(frames), 3))
        self.quats = np.zeros((len(frames), 4))
        self.pos = 0.0
        self.rot = 0.0
        self._quat = np.zeros(4)
        self._neg = np.zeros(4)
        self._dq = np.zeros(4)
        spare_p, spare_r = np.zeros((3, nv)), np.zeros((3, nv))
        self._items: list[tuple[Any, ...]] = []
        row = 0
        for i, (_, kind, fid, has_p, has_r) in enumerate(frames):
            info = KINDS[kind]
            e_p = e_r = None
            J_p, J_r = spare_p, spare_r
            if has_p:
                e_p, J_p = self.e[row : row + 3], self.J[row : row + 3]
                row += 3
            if has_r:
                e_r, J_r = self.e[row : row + 3], self.J[row : row + 3]
                row += 3
            self._items.append(
                (
                    info.jacobian,
                    fid,
                    getattr(data, info.xpos)[fid],
                    getattr(data, info.xmat)[fid],
                    self.positions[i],
                    self.quats[i],
                    e_p,
                    e_r,
                    J_p,
                    J_r,
                )
            )

    def update(self, p: _Problem, jacobian: bool) -> None:
        model, data = p.model, p.data
        mujoco.mj_kinematics(model, data)
        if jacobian:
            mujoco.mj_comPos(model, data)
        pos = rot = norm2 = 0.0
        quat, neg, dq = self._quat, self._neg, self._dq
        norm3 = mujoco.mju_norm3
        for jac, fid, xpos, xmat, p_t, q_t, e_p, e_r, J_p, J_r in self._items:
            if jacobian:
                jac(model, data, J_p, J_r, fid)
            if e_p is not None:
                np.subtract(p_t, xpos, out=e_p)
                n = norm3(e_p)
                norm2 += n * n
                pos = max(pos, n)
            if e_r is not None:
                mujoco.mju_mat2Quat(quat, xmat)
                mujoco.mju_negQuat(neg, quat)
                mujoco.mju_mulQuat(dq, q_t, neg)
                mujoco.mju_quat2Vel(e_r, dq, 1.0)
                n = norm3(e_r)
                norm2 += n * n
                rot = max(rot, n)
        self.pos, self.rot, self.norm2 = pos, rot, norm2


def _clip(p: _Problem, q: FloatArray) -> None:
    if p.simple:
        np.minimum(q, p.upper, out=q)
        np.maximum(q, p.lower, out=q)
    elif p.adr.size:
        q[p.adr] = np.minimum(np.maximum(q[p.adr], p.lower), p.upper)


def _advance(p: _Problem, err: _Errors, q: FloatArray, lam: float) -> bool:
    """Solve the iteration's QP and apply its step to ``q`` in place (within the limits).

    Returns False when the backend fails (``q`` is then unchanged)."""
    J, e = err.J, err.e
    m, nv = J.shape
    if m <= nv:
        # The unconstrained minimizer in its dual form J^T (J J^T + lambda I)^-1 e: one
        # (m, m) Cholesky solve, with MuJoCo's routines (a fraction of numpy's per-call
        # overhead on arrays this small).
        A = err.A
        mujoco.mju_mulMatMatT(A, J, J)
        mujoco.mju_addToScl(err.A_flat, err.eye_flat, lam)
        mujoco.mju_cholFactor(A, 0.0)
        mujoco.mju_cholSolve(err.y, A, e)
        dq = err.dq
        mujoco.mju_mulMatTVec(dq, J, err.y)
    else:
        H = J.T @ J
        H.flat[:: nv + 1] += lam
        dq = np.linalg.solve(H, J.T @ e)
    if p.simple:
        qn = err.qn
        np.add(q, dq, out=qn)
        if (qn >= p.lower).all() and (qn <= p.upper).all():
            q[:] = qn  # inside the bounds: the bounded QP's solution too
            return True
        lb, ub = p.lb, p.ub
        np.subtract(p.lower, q, out=lb)
        np.subtract(p.upper, q, out=ub)
        np.minimum(lb, 0.0, out=lb)  # q is inside its limits, so 0 is feasible
        np.maximum(ub, 0.0, out=ub)
    else:
        if p.adr.size:
            qa = q[p.adr]
            lo = p.lower - qa
            hi = p.upper - qa
            d = dq[p.dof]
            inside = bool((d >= lo).all() and (d <= hi).all())
        else:
            inside = True
        if inside:
            mujoco.mj_integratePos(p.model, q, dq, 1.0)
            _clip(p, q)
            return True
        lb, ub = p.lb, p.ub
        lb[p.dof] = np.minimum(lo, 0.0)
        ub[p.dof] = np.maximum(hi, 0.0)
    H, c = err.H, err.c
    mujoco.mju_mulMatTMat(H, J, J)
    mujoco.mju_addToScl(err.H_flat, err.eye_nv, max(lam, 1e-9))
    mujoco.mju_mulMatTVec(c, J, e)
    np.negative(c, out=c)
    res = p.backend.solve(H, c, lb, ub, check=False)
    if not res.found or res.x is None or not np.isfinite(res.x).all():
        return False
    step = np.minimum(np.maximum(res.x, lb), ub)
    if p.simple:
        q += step
    else:
        mujoco.mj_integratePos(p.model, q, step, 1.0)
    _clip(p, q)  # rounding: q + (upper - q) can exceed upper by an ulp
    return True


class _Stop(enum.Enum):
    """Why one search ended."""

    CONVERGED = "converged"
    EXHAUSTED = "iteration limit"
    STALLED = "stalled"
    TIME = "time limit"
    BACKEND = "backend failure"


@dataclass
class _Best:
    """The best configuration seen over the searches of one solve, and the counters."""

    q: FloatArray
    cost: float = math.inf  # max(position error / tolerance, orientation error / tolerance)
    pos: float = math.inf
    rot: float = math.inf
    iterations: int = 0


def _search(p: _Problem, s: _Settings, best: _Best, deadline: float) -> _Stop:
    """Iterate from ``p.data.qpos`` (in place) until convergence, a stall, the iteration
    or time limit; record the best configuration in ``best``."""
    err, q = p.errors, p.data.qpos
    ptol, rtol = s.position_tolerance, s.orientation_tolerance
    window, ratio2 = s.stall_window, s.stall_ratio**2
    method, damping, gain = s.method, s.damping, s.lm_gain
    max_k = s.max_iterations
    perf = time.perf_counter
    history: list[float] = []
    for k in range(max_k + 1):
        err.update(p, k < max_k)
        cost = max(err.pos / ptol, err.rot / rtol)  # 1: at tolerance
        if cost < best.cost:
            best.cost, best.pos, best.rot, best.q = cost, err.pos, err.rot, q.copy()
            if cost <= 1.0:
                return _Stop.CONVERGED
        if k == max_k:
            return _Stop.EXHAUSTED
        if perf() > deadline:
            return _Stop.TIME
        norm2 = err.norm2
        if k >= window and norm2 > ratio2 * history[k - window]:
            return _Stop.STALLED
        history.append(norm2)
        if method is Method.LM:
            lam = gain * norm2 + damping
        elif method is Method.DLS:
            lam = damping
        else:
            lam = _NR_DAMPING
        best.iterations += 1
        if not _advance(p, err, q, lam):
            return _Stop.BACKEND
    return _Stop.EXHAUSTED  # not reached: the loop returns at k == max_k


def _solve(
    p: _Problem,
    targets: Sequence[_Target],
    q_init: FloatArray,
    s: _Settings,
    seed: int | np.random.Generator | None,
    start: float,
) -> PoseResult:
    err = p.errors
    for i, t in enumerate(targets):
        if t.position is not None:
            err.positions[i] = t.position
        if t.quat is not None:
            err.quats[i] = t.quat
    # The iterate lives in the problem's MjData: no copy in and out per iteration.
    q = p.data.qpos
    q[:] = q_init
    _clip(p, q)
    best = _Best(q.copy())
    deadline = start + s.time_limit
    rng: np.random.Generator | None = None
    restarts = 0
    backend_failed = False
    stop = _Stop.EXHAUSTED
    for attempt in range(s.max_restarts + 1):
        if attempt:
            restarts = attempt
            if rng is None:  # made on the first restart only: it costs a few iterations
                rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
            q[:] = q_init
            q[p.sample_adr] = rng.uniform(p.sample_lo, p.sample_hi)
        stop = _search(p, s, best, deadline)
        if stop is _Stop.CONVERGED:
            message = f"converged after {best.iterations} iterations and {restarts} restarts"
            return _result(True, best, restarts, start, message)
        if stop is _Stop.TIME:
            break
        backend_failed |= stop is _Stop.BACKEND
    why = (
        f"time limit {s.time_limit:g} s reached after {restarts} restarts"
        if stop is _Stop.TIME
        else f"no convergence in {s.max_restarts + 1} searches of at most "
        f"{s.max_iterations} iterations"
    )
    failed = "the QP backend failed in a search; " if backend_failed else ""
    message = f"{failed}{why}; best errors {best.pos:.3g} m, {best.rot:.3g} rad"
    return _result(False, best, restarts, start, message)


def _result(success: bool, best: _Best, restarts: int, start: float, message: str) -> PoseResult:
    q = best.q.copy()
    q.flags.writeable = False
    return PoseResult(
        success=success,
        q=q,
        iterations=best.iterations,
        restarts=restarts,
        position_error=best.pos,
        orientation_error=best.rot,
        time=time.perf_counter() - start,
        message=message,
    )

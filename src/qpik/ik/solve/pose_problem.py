"""solve_pose's problem, built once per (model, frames, solver) and cached: the joint
bounds and restart ranges, the frame errors and Jacobians written in place, and the
validated settings."""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..._errors import InvalidInput, InvalidState, did_you_mean
from ...model.frames import KINDS
from .. import inputs
from ..backends.base import Backend
from ..backends.registry import make_backend
from .cache import ProblemCache
from .pose_targets import FRAME_IDS, FloatArray, Frame

DEFAULT_POSITION_TOLERANCE = 1e-5
"""Default position tolerance [m]."""


DEFAULT_ORIENTATION_TOLERANCE = 1e-4
"""Default orientation tolerance [rad]."""


NR_DAMPING = 1e-10
"""Newton-Raphson's lambda: keeps the QP strictly convex; small enough not to matter."""


class Method(str, enum.Enum):
    """How :func:`solve_pose` damps its Gauss-Newton step."""

    NR = "nr"
    """Newton-Raphson: the pseudo-inverse step (no damping)."""
    DLS = "dls"
    """Damped least squares: constant damping ``lambda = damping``."""
    LM = "lm"
    """Levenberg-Marquardt: ``lambda = lm_gain |e|^2 + damping`` (Sugihara)."""


@dataclass(frozen=True)
class Settings:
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


def _method(value: Any) -> Method:
    try:
        return Method(getattr(value, "value", value))
    except ValueError:
        names = [m.value for m in Method]
        raise InvalidInput(
            f"unknown method {value!r}{did_you_mean(str(value), names)}; methods: "
            + ", ".join(names)
        ) from None


def cached_settings(*args: Any) -> Settings:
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
) -> Settings:
    m = _method(method)
    if damping is None:
        damping = {Method.NR: 0.0, Method.DLS: 1e-4, Method.LM: 1e-6}[m]
    ratio = inputs.positive("stall_ratio", stall_ratio)
    if ratio > 1:
        raise InvalidInput(f"stall_ratio must be in (0, 1], got {stall_ratio!r}")
    return Settings(
        method=m,
        position_tolerance=inputs.positive("position_tolerance", position_tolerance),
        orientation_tolerance=inputs.positive("orientation_tolerance", orientation_tolerance),
        max_iterations=inputs.count("max_iterations", max_iterations, low=1),
        max_restarts=inputs.count("max_restarts", max_restarts, low=0),
        time_limit=inputs.positive("time_limit", time_limit),
        damping=inputs.positive("damping", damping, allow_zero=True),
        lm_gain=inputs.positive("lm_gain", lm_gain, allow_zero=True),
        stall_window=inputs.count("stall_window", stall_window, low=1),
        stall_ratio=ratio,
    )


_settings_memo = functools.lru_cache(maxsize=64)(_settings)


class FrameErrors:
    """Error vector ``e`` (m,), Jacobian ``J`` (m, nv) and the largest frame errors at
    the problem's current ``data``, written in place: views into ``e`` and ``J`` are
    handed to MuJoCo, so an update allocates nothing. The targets are copied into
    :attr:`positions` / :attr:`quats` before each solve."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, frames: Sequence[Frame]) -> None:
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

    def update(self, p: PoseProblem, jacobian: bool) -> None:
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


@dataclass
class PoseProblem:
    """What one (model, frames and target kinds, solver) needs, built once."""

    model: mujoco.MjModel
    data: mujoco.MjData
    frames: tuple[Frame, ...]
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
    errors: FrameErrors


_CACHE: ProblemCache[PoseProblem] = ProblemCache()


def clear_cache() -> None:
    """Drop every cached problem and frame lookup."""
    _CACHE.clear()
    FRAME_IDS.clear()


def problem_for(
    model: mujoco.MjModel, frames: tuple[Frame, ...], solver: str, *, slot: int = 0
) -> PoseProblem:
    """The cached problem of (``model``, ``frames``, ``solver``) for worker ``slot`` (each
    slot has its own ``MjData``: solves of different slots may run concurrently)."""
    key = (frames, solver, slot)
    found = _CACHE.get(model, key)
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
    problem = PoseProblem(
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
        errors=FrameErrors(model, data, frames),
    )
    _CACHE.put(model, key, problem)
    return problem


def initial_configuration(model: mujoco.MjModel, q0: Any) -> FloatArray:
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

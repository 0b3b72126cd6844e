"""solve_pose's search: damped Gauss-Newton steps with the joint limits as bounds (one
small QP per iteration), stall detection, and random restarts within the limits until
the tolerances, the iteration budget or the time limit."""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from . import pose_native
from .pose_problem import NR_DAMPING, FrameErrors, Method, PoseProblem, Settings
from .pose_targets import FloatArray, Target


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


def _clip(p: PoseProblem, q: FloatArray) -> None:
    if p.simple:
        np.minimum(q, p.upper, out=q)
        np.maximum(q, p.lower, out=q)
    elif p.adr.size:
        q[p.adr] = np.minimum(np.maximum(q[p.adr], p.lower), p.upper)


def _advance(p: PoseProblem, err: FrameErrors, q: FloatArray, lam: float) -> bool:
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


def _descend(p: PoseProblem, s: Settings, best: _Best, deadline: float) -> _Stop:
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
            lam = NR_DAMPING
        best.iterations += 1
        if not _advance(p, err, q, lam):
            return _Stop.BACKEND
    return _Stop.EXHAUSTED  # not reached: the loop returns at k == max_k


def search(
    p: PoseProblem,
    targets: Sequence[Target],
    q_init: FloatArray,
    s: Settings,
    seed: int | np.random.Generator | None,
    start: float,
) -> PoseResult:
    found = pose_native.search(p, targets, q_init, s, seed, start)  # one native call
    if found is not None:
        return PoseResult(*found[:6], time=time.perf_counter() - start, message=found[6])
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
        stop = _descend(p, s, best, deadline)
        if stop is _Stop.CONVERGED:
            message = f"converged after {best.iterations} iterations and {restarts} restarts"
            return pose_result(True, best, restarts, start, message)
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
    return pose_result(False, best, restarts, start, message)


def pose_result(
    success: bool, best: _Best, restarts: int, start: float, message: str
) -> PoseResult:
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

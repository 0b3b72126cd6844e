"""Reference copy of qpik's numba kernels (``qpik/ik/qp/kernels.py`` before the native
port), kept for the tests only: ``tests/ik/test_native.py`` checks the C++ kernels of
``qpik._native`` against them (skipped where numba is not installed). qpik itself no
longer depends on numba.

Original docstring: compiled kernels for the per-tick hot path (numba, compiled on first
use and cached).

A control tick is dominated by the fixed cost of each numpy call on small arrays, not by
arithmetic. :func:`assemble` builds a tick's whole QP in one call over the assembler's
workspace: the rows of the frame tasks and the CoM task, the posture task on the Hessian's
diagonal, ``H = W^T W`` and ``c``, the velocity box from joint position and velocity
limits, and the floating base's linear-velocity rows. :func:`check_solution` checks a
backend's answer in one pass. The smaller kernels serve the assembly paths that run in
Python (a second frame kind, further posture tasks) and the tests.

The SE(3) arithmetic of the frame tasks follows mink's native operations
(``mink.lie._lie_ops_c``) step by step, in the same order of operations: the
orientation-error angle in particular is computed exactly as mink computes it, since the
SE(3) Jacobian is sensitive to rounding there (tests compare each operation with mink's).

Conventions as in mink: quaternions are (w, x, y, z), poses ``wxyz_xyz`` (7,), tangents
``[v; omega]`` (6,), matrices row-major.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from qpik.ik.qp.workspace import (
    L_C,
    L_CADD,
    L_CE,
    L_CIN,
    L_COEF,
    L_COMROW,
    L_COST,
    L_CPOST,
    L_D2P,
    L_DADD,
    L_E,
    L_FB,
    L_G,
    L_GL,
    L_H,
    L_HI,
    L_IDS,
    L_JAC,
    L_K,
    L_LO,
    L_LOW,
    L_MASK,
    L_MODE,
    L_NB,
    L_NCOM,
    L_NF,
    L_NFREE,
    L_NV,
    L_PE,
    L_PGAIN,
    L_QADR,
    L_R,
    L_SIZE,
    L_TGT,
    L_UP,
    L_VMAX,
    L_W,
    POSTURE_GIVEN,
    POSTURE_PLAIN,
    SLOTS,
    Workspace,
)

_EPS = 1e-10


def _kernel(fn: Any) -> Any:
    """Compile ``fn`` with numba on first call, cached on disk (next to this module, or
    in numba's user cache directory) so that later processes load it in milliseconds;
    without any writable cache location, compiled anew in each process."""
    try:
        return njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return njit(nogil=True)(fn)


@_kernel
def _quat_rotate(w, x, y, z, v0, v1, v2):
    """Rotate (v0, v1, v2) by the unit quaternion (w, x, y, z)."""
    tx = 2.0 * (y * v2 - z * v1)
    ty = 2.0 * (z * v0 - x * v2)
    tz = 2.0 * (x * v1 - y * v0)
    return (
        v0 + w * tx + (y * tz - z * ty),
        v1 + w * ty + (z * tx - x * tz),
        v2 + w * tz + (x * ty - y * tx),
    )


@_kernel
def _mat_to_quat(R):
    """Unit quaternion of a row-major rotation matrix (9,) (Shepperd's method)."""
    tr = R[0] + R[4] + R[8]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w, x, y, z = 0.25 * s, (R[7] - R[5]) / s, (R[2] - R[6]) / s, (R[3] - R[1]) / s
    elif R[0] > R[4] and R[0] > R[8]:
        s = math.sqrt(1.0 + R[0] - R[4] - R[8]) * 2.0
        w, x, y, z = (R[7] - R[5]) / s, 0.25 * s, (R[1] + R[3]) / s, (R[2] + R[6]) / s
    elif R[4] > R[8]:
        s = math.sqrt(1.0 + R[4] - R[0] - R[8]) * 2.0
        w, x, y, z = (R[2] - R[6]) / s, (R[1] + R[3]) / s, 0.25 * s, (R[5] + R[7]) / s
    else:
        s = math.sqrt(1.0 + R[8] - R[0] - R[4]) * 2.0
        w, x, y, z = (R[3] - R[1]) / s, (R[2] + R[6]) / s, (R[5] + R[7]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n > 0.0:
        inv = 1.0 / n
        w, x, y, z = w * inv, x * inv, y * inv, z * inv
    return w, x, y, z


@_kernel
def _inverse_multiply(a, b, out):
    """``out = a^-1 b`` for poses ``wxyz_xyz`` (7,)."""
    w, x, y, z = a[0], -a[1], -a[2], -a[3]
    it0, it1, it2 = _quat_rotate(w, x, y, z, -a[4], -a[5], -a[6])
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    out[0] = w * bw - x * bx - y * by - z * bz
    out[1] = w * bx + x * bw + y * bz - z * by
    out[2] = w * by - x * bz + y * bw + z * bx
    out[3] = w * bz + x * by - y * bx + z * bw
    r0, r1, r2 = _quat_rotate(w, x, y, z, b[4], b[5], b[6])
    out[4] = r0 + it0
    out[5] = r1 + it1
    out[6] = r2 + it2


@_kernel
def _skew(v0, v1, v2, out):
    out[0, 0], out[0, 1], out[0, 2] = 0.0, -v2, v1
    out[1, 0], out[1, 1], out[1, 2] = v2, 0.0, -v0
    out[2, 0], out[2, 1], out[2, 2] = -v1, v0, 0.0


@_kernel
def _mm3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@_kernel
def _log(T, out, S):
    """SE(3) logarithm of ``T`` (7,) into ``out`` (6,); ``S`` is (>=3, 3, 3) scratch."""
    w, x, y, z = T[0], T[1], T[2], T[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm = math.sqrt(x * x + y * y + z * z)
    if norm < _EPS:
        o0 = o1 = o2 = 0.0
    else:
        inv = 1.0 / norm
        angle = 2.0 * math.atan2(norm, w)
        o0, o1, o2 = angle * (x * inv), angle * (y * inv), angle * (z * inv)
    theta = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    t2 = theta * theta
    skw, skw2, vinv = S[0], S[1], S[2]
    _skew(o0, o1, o2, skw)
    _mm3(skw, skw, skw2)
    if t2 < _EPS:
        for i in range(3):
            for j in range(3):
                vinv[i, j] = -0.5 * skw[i, j] + skw2[i, j] / 12.0
    else:
        half = 0.5 * theta
        coeff = (1.0 - 0.5 * theta * math.cos(half) / math.sin(half)) / t2
        for i in range(3):
            for j in range(3):
                vinv[i, j] = -0.5 * skw[i, j] + coeff * skw2[i, j]
    for i in range(3):
        vinv[i, i] += 1.0
    t0, t1, t2_ = T[4], T[5], T[6]
    for i in range(3):
        out[i] = vinv[i, 0] * t0 + vinv[i, 1] * t1 + vinv[i, 2] * t2_
    out[3], out[4], out[5] = o0, o1, o2


@_kernel
def _ljacinv(o0, o1, o2, out):
    """SO(3) left-Jacobian inverse (3, 3) of the rotation vector (o0, o1, o2)."""
    theta = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    t2 = theta * theta
    if theta < _EPS:
        beta = (1.0 / 12.0) * (1.0 + t2 / 60.0 * (1.0 + t2 / 42.0 * (1.0 + t2 / 40.0)))
    else:
        beta = (1.0 / t2) * (1.0 - (theta * math.sin(theta) / (2.0 * (1.0 - math.cos(theta)))))
    inner = o0 * o0 + o1 * o1 + o2 * o2
    o = (o0, o1, o2)
    for i in range(3):
        for j in range(3):
            out[i, j] = beta * (o[i] * o[j] - (inner if i == j else 0.0))
    a0, a1, a2 = -0.5 * o0, -0.5 * o1, -0.5 * o2
    out[0, 1] += -a2
    out[0, 2] += a1
    out[1, 0] += a2
    out[1, 2] += -a0
    out[2, 0] += -a1
    out[2, 1] += a0
    for i in range(3):
        out[i, i] += 1.0


@_kernel
def _q_matrix(c, out, S):
    """The Q block (3, 3) of the SE(3) Jacobian of the tangent ``c`` (6,); ``S`` is
    (>=8, 3, 3) scratch."""
    w0, w1, w2 = c[3], c[4], c[5]
    theta = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    t2 = theta * theta
    A = 0.5
    if t2 < _EPS:
        B = (1.0 / 6.0) + (1.0 / 120.0) * t2
        C = -(1.0 / 24.0) + (1.0 / 720.0) * t2
        D = -(1.0 / 60.0)
    else:
        t4 = t2 * t2
        st = math.sin(theta)
        ct = math.cos(theta)
        B = (theta - st) / (t2 * theta)
        C = (1.0 - 0.5 * t2 - ct) / t4
        D = (2.0 * theta - 3.0 * st + theta * ct) / (2.0 * t4 * theta)
    V, W, VW, WVW, VWW, WVWW, WWVW = S[0], S[1], S[2], S[3], S[4], S[5], S[6]
    _skew(c[0], c[1], c[2], V)
    _skew(w0, w1, w2, W)
    _mm3(V, W, VW)
    WV = VW.T  # (VW)^T = WV for skew matrices
    _mm3(WV, W, WVW)
    _mm3(VW, W, VWW)
    _mm3(WVW, W, WVWW)
    _mm3(W, WVW, WWVW)
    for i in range(3):
        for j in range(3):
            out[i, j] = (
                A * V[i, j]
                + B * (WV[i, j] + VW[i, j] + WVW[i, j])
                - C * (VWW[i, j] - VWW[j, i] - 3.0 * WVW[i, j])
                + D * (WVWW[i, j] + WWVW[i, j])
            )


@_kernel
def _jlog(T, out, S, neg):
    """Right-Jacobian inverse (6, 6) of the SE(3) logarithm at ``T`` (7,); ``S`` is
    (12, 3, 3) and ``neg`` (6,) scratch."""
    _log(T, neg, S)
    for i in range(6):
        neg[i] = -neg[i]
    out[:, :] = 0.0
    if neg[3] * neg[3] + neg[4] * neg[4] + neg[5] * neg[5] < _EPS:
        for i in range(6):
            out[i, i] = 1.0
        return
    Q, lji, QJ, JQJ = S[8], S[9], S[10], S[11]
    _q_matrix(neg, Q, S)
    _ljacinv(neg[3], neg[4], neg[5], lji)
    _mm3(Q, lji, QJ)
    _mm3(lji, QJ, JQJ)
    for i in range(3):
        for j in range(3):
            out[i, j] = lji[i, j]
            out[i + 3, j + 3] = lji[i, j]
            out[i, j + 3] = -JQJ[i, j]


@_kernel
def se3_ops(xmat, xpos, target):
    """(pose, rminus(target, pose), jlog(target^-1 pose)) for a frame at ``xmat`` (9,),
    ``xpos`` (3,): the three SE(3) results a frame task needs, for tests against mink."""
    S = np.empty((12, 3, 3))
    pose = np.empty(7)
    pose[0], pose[1], pose[2], pose[3] = _mat_to_quat(xmat)
    pose[4:] = xpos
    tmp = np.empty(7)
    err = np.empty(6)
    _inverse_multiply(pose, target, tmp)
    _log(tmp, err, S)
    _inverse_multiply(target, pose, tmp)
    jl = np.empty((6, 6))
    _jlog(tmp, jl, S, np.empty(6))
    return pose, err, jl


@_kernel
def frame_rows(xmat, xpos, ids, targets, jac, cost, gain_lm, scale, W, r, E):
    """Rows of ``nf`` frame tasks (mink's ``FrameTask``), in velocity units.

    Args:
        xmat, xpos: The frames' kind's world rotations (n, 9) and positions (n, 3).
        ids: Frame ids (nf,) into ``xmat``/``xpos``.
        targets: Target poses ``wxyz_xyz`` (nf, 7).
        jac: World Jacobians (nf, 6, nv), translation rows first (``mj_jac*``).
        cost, gain_lm: Per-frame costs (nf, 6) and (gain, LM damping) (nf, 2).
        scale: 1 / dt [1/s].
        W, r: Out: weighted Jacobian rows (6 nf, nv) and residuals (6 nf,) [1/s].
        E: Out: unweighted errors (nf, 6) [m, rad], ``rminus(target, frame)``.

    Returns:
        mink's Levenberg-Marquardt term ``sum lm |cost gain e|^2`` (displacement units).
    """
    nv = jac.shape[2]
    S = np.empty((12, 3, 3))
    pose = np.empty(7)
    tmp = np.empty(7)
    jl = np.empty((6, 6))
    jb = np.empty((6, nv))
    neg = np.empty(6)
    mu = 0.0
    for f in range(ids.shape[0]):
        fid = ids[f]
        R = xmat[fid]
        pose[0], pose[1], pose[2], pose[3] = _mat_to_quat(R)
        pose[4], pose[5], pose[6] = xpos[fid, 0], xpos[fid, 1], xpos[fid, 2]
        tw = targets[f]
        # Error: rminus(target, frame) = log(frame^-1 target).
        _inverse_multiply(pose, tw, tmp)
        e = E[f]
        _log(tmp, e, S)
        # Jacobian: -jlog(target^-1 frame) (Ad(frame^-1) J_world), Ad = blockdiag(R^T, R^T).
        _inverse_multiply(tw, pose, tmp)
        _jlog(tmp, jl, S, neg)
        J = jac[f]
        for blk in range(2):
            o = 3 * blk
            for i in range(3):
                for k in range(nv):
                    jb[o + i, k] = R[i] * J[o, k] + R[3 + i] * J[o + 1, k] + R[6 + i] * J[o + 2, k]
        g = gain_lm[f, 0] * scale
        lm = gain_lm[f, 1]
        ss = 0.0  # |r|^2 of this frame's rows (for its LM term)
        for i in range(6):
            row = 6 * f + i
            ci = cost[f, i]
            for k in range(nv):
                acc = 0.0
                for m in range(6):
                    acc += jl[i, m] * jb[m, k]
                W[row, k] = -ci * acc
            ri = e[i] * (ci * g)
            r[row] = ri
            ss += ri * ri
        mu += lm * ss
    return mu / (scale * scale)


@_kernel
def scale_rows(W, r, e, cost, g):
    """Weight task rows in place: ``W[i] *= cost[i]``, ``r[i] = e[i] (cost[i] g)``
    (``g`` = gain / dt); returns ``|r|^2``."""
    ss = 0.0
    for i in range(W.shape[0]):
        ci = cost[i]
        for k in range(W.shape[1]):
            W[i, k] *= ci
        ri = e[i] * (ci * g)
        r[i] = ri
        ss += ri * ri
    return ss


@_kernel
def posture_diag(e, mask, d2, coef, c_add):
    """A posture task on the Hessian diagonal: mask ``e`` in place (floating-base dofs),
    ``c_add = coef e``; returns ``sum d2 e^2`` (for the LM term)."""
    ss = 0.0
    for i in range(e.shape[0]):
        ei = e[i] * mask[i]
        e[i] = ei
        c_add[i] = coef[i] * ei
        ss += d2[i] * (ei * ei)
    return ss


@_kernel
def box_bounds(q, qadr, hi, lo, pgain, vmax, scale, ub, lb):
    """Velocity box from position and velocity limits, per dof ``i``:
    ``ub = min(vmax, pgain (hi - q) / dt)``, ``lb = max(-vmax, pgain (lo - q) / dt)``
    (``hi``/``lo`` infinite on dofs without a position limit, where ``q`` is not read).

    Returns the smallest distance of a limited dof to its range [rad or m] (negative:
    outside; inf when no dof is limited; NaN when ``q`` is not finite)."""
    for j in range(q.shape[0]):
        if not math.isfinite(q[j]):
            ub[:] = np.nan
            lb[:] = np.nan
            return np.nan
    margin = np.inf
    for i in range(ub.shape[0]):
        h, lw, v = hi[i], lo[i], vmax[i]
        if h == np.inf and lw == -np.inf:
            ub[i] = v
            lb[i] = -v
            continue
        qi = q[qadr[i]]
        s = pgain[i] * scale
        du, dl = h - qi, lw - qi
        ub[i] = min(v, s * du)
        lb[i] = max(-v, s * dl)
        margin = min(margin, du, -dl)
    return margin


@_kernel
def bound_deviation(x, lb, ub, out):
    """Clip ``x`` into ``[lb, ub]`` into ``out``; return ``|x - out|^2`` (inf when ``x``
    is not finite)."""
    moved2 = 0.0  # |x - clip(x)|^2
    for i in range(x.shape[0]):
        xi = x[i]
        if not math.isfinite(xi):
            return np.inf
        ci = min(max(xi, lb[i]), ub[i])
        out[i] = ci
        d = xi - ci
        moved2 += d * d
    return moved2


@_kernel
def free_rows(xmat, bodies, dof0, G):
    """Rows ``[R^T; -R^T]`` on the linear dofs of each free joint, in place in ``G``
    (6 n, nv): the world-frame linear velocity limit of a floating base (mink's
    ``FreeJointVelocityLimit``). ``R`` is the base body's rotation (``xmat`` row)."""
    for i in range(bodies.shape[0]):
        R = xmat[bodies[i]]
        d = dof0[i]
        for a in range(3):
            for b in range(3):
                v = R[3 * b + a]
                G[6 * i + a, d + b] = v
                G[6 * i + 3 + a, d + b] = -v


@_kernel
def row_excess(G, h, x):
    """``max(G x - h)`` (-inf without rows; NaN when a row gives NaN)."""
    worst = -np.inf
    for i in range(G.shape[0]):
        acc = 0.0
        for k in range(G.shape[1]):
            acc += G[i, k] * x[k]
        d = acc - h[i]
        if d != d:
            return np.nan
        worst = max(worst, d)
    return worst


@_kernel
def posture_diag_plain(q, target, e, d2, coef, c_add):
    """:func:`posture_diag` for a model of hinges and slides only (``nq == nv``): the
    error ``e = q - target`` is computed here (what ``mj_differentiatePos`` gives)."""
    ss = 0.0
    for i in range(e.shape[0]):
        ei = q[i] - target[i]
        e[i] = ei
        c_add[i] = coef[i] * ei
        ss += d2[i] * (ei * ei)
    return ss


@_kernel
def assemble(
    ws, iw, lay, xmat, xpos, qpos, q_target, body_xmat, subtree_com, scale, mu_extra, post_lm
):
    """One tick's QP in the assembler's workspace ``ws`` (float) / ``iw`` (int), laid
    out by ``lay`` (slots ``L_*``, defined by :class:`qpik.ik.qp.workspace.Workspace`):

    1. the rows of the batched frame tasks (as :func:`frame_rows`, errors into ``E``) and
       of the CoM task (Jacobian already in its rows of ``W`` from ``mj_jacSubtreeCom``,
       inputs ``CIN`` = target (3), cost (3), gain, LM damping; error into ``CE``);
    2. the posture task on the diagonal (mode 1: ``e = q - q_target`` computed here;
       mode 2: ``e`` already in ``PE`` from ``mj_differentiatePos``, masked here; 0: none);
    3. ``H = W^T W + diag(d_add + d2p + mu)``, ``c = r W + c_add + coef e`` (``d2p``,
       ``coef``: the posture's ``cost^2`` and ``cost^2 gain / dt``; ``coef e`` into
       ``CPOST``), where ``mu`` sums
       ``mu_extra`` (damping and the LM terms of rows filled outside) and the LM terms
       computed here (``post_lm`` = the posture's ``lm gain^2``);
    4. the velocity box (:func:`box_bounds`) and the floating-base rows (:func:`free_rows`).

    Returns ``(mu, |c|^2, position margin)``; the last two carry any NaN of the inputs.
    """
    nv, k, nb, nf = lay[L_NV], lay[L_K], lay[L_NB], lay[L_NF]
    W = ws[lay[L_W] : lay[L_W] + k * nv].reshape((k, nv))
    r = ws[lay[L_R] : lay[L_R] + k]
    mu = mu_extra
    if nf:
        mu += frame_rows(
            xmat,
            xpos,
            iw[lay[L_IDS] : lay[L_IDS] + nf],
            ws[lay[L_TGT] : lay[L_TGT] + 7 * nf].reshape((nf, 7)),
            ws[lay[L_JAC] : lay[L_JAC] + 6 * nf * nv].reshape((nf, 6, nv)),
            ws[lay[L_COST] : lay[L_COST] + 6 * nf].reshape((nf, 6)),
            ws[lay[L_GL] : lay[L_GL] + 2 * nf].reshape((nf, 2)),
            scale,
            W[: 6 * nf],
            r[: 6 * nf],
            ws[lay[L_E] : lay[L_E] + 6 * nf].reshape((nf, 6)),
        )
    if lay[L_NCOM]:
        o = lay[L_COMROW]
        cin = ws[lay[L_CIN] : lay[L_CIN] + 8]
        ce = ws[lay[L_CE] : lay[L_CE] + 3]
        for i in range(3):
            ce[i] = subtree_com[1, i] - cin[i]
        ss = scale_rows(W[o : o + 3], r[o : o + 3], ce, cin[3:6], cin[6] * scale)
        mu += cin[7] * ss / (scale * scale)
    H = ws[lay[L_H] : lay[L_H] + nv * nv].reshape((nv, nv))
    c = ws[lay[L_C] : lay[L_C] + nv]
    d_add = ws[lay[L_DADD] : lay[L_DADD] + nv]
    c_add = ws[lay[L_CADD] : lay[L_CADD] + nv]
    mode = lay[L_MODE]
    d2p = ws[lay[L_D2P] : lay[L_D2P] + nv]
    c_post = ws[lay[L_CPOST] : lay[L_CPOST] + nv]
    if mode:
        pe = ws[lay[L_PE] : lay[L_PE] + nv]
        coef = ws[lay[L_COEF] : lay[L_COEF] + nv]
        if mode == POSTURE_PLAIN:
            ss = posture_diag_plain(qpos, q_target, pe, d2p, coef, c_post)
        else:
            ss = posture_diag(pe, ws[lay[L_MASK] : lay[L_MASK] + nv], d2p, coef, c_post)
        mu += post_lm * ss
    if k:
        H[:, :] = W.T @ W
        c[:] = r @ W
    else:
        H[:, :] = 0.0
        c[:] = 0.0
    c_norm2 = 0.0
    for i in range(nv):
        ci = c[i] + c_add[i]
        if mode:
            H[i, i] += d_add[i] + d2p[i] + mu
            ci += c_post[i]
        else:
            H[i, i] += d_add[i] + mu
        c[i] = ci
        c_norm2 += ci * ci
    upper = ws[lay[L_UP] : lay[L_UP] + nb]
    lower = ws[lay[L_LO] : lay[L_LO] + nb]
    margin = box_bounds(
        qpos,
        iw[lay[L_QADR] : lay[L_QADR] + nv],
        ws[lay[L_HI] : lay[L_HI] + nv],
        ws[lay[L_LOW] : lay[L_LOW] + nv],
        ws[lay[L_PGAIN] : lay[L_PGAIN] + nv],
        ws[lay[L_VMAX] : lay[L_VMAX] + nv],
        scale,
        upper[:nv],
        lower[:nv],
    )
    nfree = lay[L_NFREE]
    if nfree:
        free_rows(
            body_xmat,
            iw[lay[L_FB] : lay[L_FB] + nfree],
            iw[lay[L_FB] + nfree : lay[L_FB] + 2 * nfree],
            ws[lay[L_G] : lay[L_G] + 6 * nfree * nv].reshape((6 * nfree, nv)),
        )
    return mu, c_norm2, margin


@_kernel
def check_solution(x, lb, ub, out, G, h):
    """A backend's solution checked in one pass: ``x`` clipped into ``[lb, ub]`` into
    ``out``; returns ``(|x - out|^2, |out|^2, max(G out - h), max of the finite |h|)``
    (the first inf when ``x`` is not finite; the third -inf and the last 0 without rows:
    ``G`` (0, n))."""
    moved2 = bound_deviation(x, lb, ub, out)  # |x - clip(x)|^2
    if not moved2 < np.inf:
        return moved2, np.inf, np.inf, 0.0
    norm2 = 0.0  # |clip(x)|^2
    for i in range(out.shape[0]):
        norm2 += out[i] * out[i]
    h_max = 0.0  # largest finite |h|
    for i in range(h.shape[0]):
        a = abs(h[i])
        if a < np.inf:
            h_max = max(h_max, a)
    return moved2, norm2, row_excess(G, h, out), h_max


_WARM = [False]


@_kernel
def _compiled_slots():
    """The layout slots as this compilation (perhaps a cached one) froze them."""
    return (
        L_NV, L_K, L_NB, L_NF, L_W, L_R, L_UP, L_LO, L_E, L_PE, L_H, L_C, L_DADD, L_CADD,
        L_COEF, L_MASK, L_D2P, L_HI, L_LOW, L_PGAIN, L_VMAX, L_TGT, L_COST, L_GL, L_JAC,
        L_G, L_MODE, L_IDS, L_QADR, L_FB, L_NFREE, L_NCOM, L_COMROW, L_CE, L_CIN, L_CPOST,
        L_SIZE,
    )  # fmt: skip


def warm_up() -> None:
    """Compile (or load from the cache) every kernel for the argument types the assembler
    and the controller use, once per process, so that no control tick pays for it (a cold
    cache costs about 10 s once; a warm one about 0.2 s).

    The layout slots live in :mod:`qpik.ik.qp.workspace`; numba's cache is keyed on this
    file only, so a cached :func:`assemble` compiled with other slot values is compiled
    again here."""
    if _WARM[0]:
        return
    if tuple(_compiled_slots()) != SLOTS:
        _compiled_slots.recompile()
        assemble.recompile()
    f = np.zeros
    nv = 6  # >= 3: the floating-base rows address 3 dofs
    ids = np.zeros(1, dtype=np.intp)
    for mode in (POSTURE_PLAIN, POSTURE_GIVEN):
        w = Workspace(
            nv=nv,
            k=9,
            task_rows=9,
            n_fixed_rows=6,
            n_frames=1,
            com_row=6,
            posture_mode=mode,
            frame_ids=ids,
            qpos_adr=np.arange(nv),
            free_bodies=np.ones(1, dtype=np.intp),
            free_dof0=ids,
        )
        w.vel_max[:] = 1.0
        w.frame_targets[:, 0] = 1.0
        xmat, xpos, q = f((1, 9)), f((1, 3)), f(nv)
        xmat[0, ::4] = 1.0
        assemble(w.ws, w.iw, w.lay, xmat, xpos, q, q, f((2, 9)), f((2, 3)), 100.0, 0.0, 0.0)
    x, out = f(nv), f(nv)
    check_solution(x, x - 1.0, x + 1.0, out, f((1, nv)), f(1))
    check_solution(x, x - 1.0, x + 1.0, out, f((0, nv)), f(0))
    bound_deviation(x, x - 1.0, x + 1.0, out)
    row_excess(f((1, nv)), f(1), x)
    frame_rows(
        xmat,
        xpos,
        np.zeros(1, dtype=np.intp),
        f((1, 7)) + 1.0,
        f((1, 6, nv)),
        f((1, 6)),
        f((1, 2)),
        1.0,
        f((6, nv)),
        f(6),
        f((1, 6)),
    )
    scale_rows(f((3, nv)), f(3), f(3), f(3), 1.0)
    posture_diag(x, x, x, x, out)
    posture_diag_plain(x, x, out, x, x, x)
    _WARM[0] = True

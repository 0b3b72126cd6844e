"""Exact refinement of an iterative backend's answer (osqp, proxqp).

First-order and proximal solvers stop on absolute residuals: a dual residual ``r`` leaves
the solution off by up to about ``r / lambda_min(H)``, and ``lambda_min(H)`` of an IK QP is
the posture cost squared (1e-6 for a cost of 1e-3), so an answer with residual 1e-10 can
be 1e-4 rad/s off on a robot whose redundant directions only the posture task fixes.

:func:`refine` takes the backend's solution as a guess of the active set (bounds and rows
within ``guess_tol`` of being active), solves the KKT system of that set exactly, and
corrects the set until the KKT conditions hold: primal feasibility, and multipliers of the
right sign. For a strictly convex QP those conditions mean the result *is* the optimum, up
to floating-point rounding. The guess is usually right or one change away; when the
conditions cannot be met in a few changes (or the KKT system is singular, as with
degenerate rows), it gives up and the backend's own answer stands.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

GUESS_TOL = 1e-6
"""A bound or row within this distance [rad/s] of the backend's solution starts active."""
FEAS_TOL = 1e-10
"""Primal tolerance of the refined solution [rad/s], relative to 1 + |rhs|."""
DUAL_TOL = 1e-10
"""Multiplier sign tolerance, relative to 1 + |c|_inf."""


def refine(
    H: FloatArray,
    c: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    G: FloatArray | None,
    h: FloatArray | None,
    A: FloatArray | None,
    b: FloatArray | None,
    x: FloatArray,
    *,
    max_changes: int = 8,
) -> FloatArray | None:
    """The exact optimum of ``min 0.5 x'Hx + c'x  s.t.  lb <= x <= ub, Gx <= h, Ax = b``
    from the approximate solution ``x`` (n,), or None when it cannot be confirmed.

    ``H`` must be positive definite on the free variables (it is, for the controller's
    QPs). Nothing is modified in place.
    """
    n = c.shape[0]
    G_ = np.zeros((0, n)) if G is None or h is None else G
    h_ = np.zeros(0) if G is None or h is None else h
    A_ = np.zeros((0, n)) if A is None or b is None else A
    b_ = np.zeros(0) if A is None or b is None else b
    m = G_.shape[0]
    if not np.isfinite(x).all():
        return None
    fixed = lb == ub
    at_lo = (x <= lb + GUESS_TOL) & ~fixed
    at_hi = (x >= ub - GUESS_TOL) & ~fixed & ~at_lo
    rows = np.zeros(m, dtype=bool)
    if m:
        rows = G_ @ x >= h_ - GUESS_TOL * (1.0 + np.abs(h_))
    dual_tol = DUAL_TOL * (1.0 + float(np.abs(c).max(initial=0.0)))
    tried_without_rows = False
    for _ in range(max_changes + 1):
        step = _kkt(H, c, lb, ub, G_, h_, A_, b_, at_lo, at_hi, fixed, rows)
        if step is None:
            # A guess with dependent constraints (more active than the free variables
            # allow): start again from its bounds alone; rows join one by one below.
            if tried_without_rows or not rows.any():
                return None
            tried_without_rows = True
            rows[:] = False
            continue
        xr, mult, row_mult = step
        add = _most_violated(xr, lb, ub, G_, h_, at_lo | at_hi | fixed, rows)
        if add is not None:
            kind, i = add
            normal = _normal(kind, i, n, G_)
            leave = _dependent_leaver(normal, at_lo, at_hi, fixed, rows, G_, A_, mult, row_mult)
            if leave == "none":
                return None
            if isinstance(leave, tuple):
                lk, li = leave
                if lk == "row":
                    rows[li] = False
                else:
                    at_lo[li] = at_hi[li] = False
            if kind == "lo":
                at_lo[i] = True
            elif kind == "hi":
                at_hi[i] = True
            else:
                rows[i] = True
            continue
        i = int(np.argmin(mult))
        j = int(np.argmin(row_mult)) if m else -1
        worst_bound = float(mult[i])
        worst_row = float(row_mult[j]) if m else np.inf
        if min(worst_bound, worst_row) >= -dual_tol:
            return xr
        if worst_bound <= worst_row:
            at_lo[i] = at_hi[i] = False
        else:
            rows[j] = False
    return None


def _kkt(
    H: FloatArray,
    c: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    G: FloatArray,
    h: FloatArray,
    A: FloatArray,
    b: FloatArray,
    at_lo: NDArray[np.bool_],
    at_hi: NDArray[np.bool_],
    fixed: NDArray[np.bool_],
    rows: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """Solve the KKT system of a working set: the point and the multipliers of its bounds
    (``inf`` off the set) and rows (``inf`` off the set). None when it is singular."""
    n, m = c.shape[0], G.shape[0]
    bound = at_lo | at_hi | fixed
    free = ~bound
    xb = np.where(bound, np.where(at_hi, ub, lb), 0.0)
    M = np.concatenate((G[rows], A))
    r = np.concatenate((h[rows], b))
    nf, k = int(free.sum()), M.shape[0]
    K = np.zeros((nf + k, nf + k))
    K[:nf, :nf] = H[np.ix_(free, free)]
    K[:nf, nf:] = M[:, free].T
    K[nf:, :nf] = M[:, free]
    top = -(c[free] + H[np.ix_(free, bound)] @ xb[bound])
    bottom = r - M[:, bound] @ xb[bound]
    try:
        sol = np.linalg.solve(K, np.concatenate((top, bottom)))
    except np.linalg.LinAlgError:
        return None
    if not np.isfinite(sol).all() or (k > nf and k > 0):
        return None
    xr = xb.copy()
    xr[free] = sol[:nf]
    lam = sol[nf:]
    # Stationarity H x + c + M' lam + mu = 0 on the bounds.
    g = H @ xr + c + M.T @ lam
    mult = np.full(n, np.inf)
    mult[at_hi] = -g[at_hi]  # x <= ub: mu = -g >= 0
    mult[at_lo] = g[at_lo]  # x >= lb: nu = g >= 0
    row_mult = np.full(m, np.inf)
    row_mult[rows] = lam[: int(rows.sum())]
    return xr, mult, row_mult


def _most_violated(
    x: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    G: FloatArray,
    h: FloatArray,
    bound: NDArray[np.bool_],
    rows: NDArray[np.bool_],
) -> tuple[str, int] | None:
    """The constraint outside the working set that ``x`` violates most, if any."""
    free = ~bound
    viol_lo = np.where(free, lb - x, -np.inf)
    viol_hi = np.where(free, x - ub, -np.inf)
    tol_lo = FEAS_TOL * (1.0 + np.abs(np.where(np.isfinite(lb), lb, 0.0)))
    tol_hi = FEAS_TOL * (1.0 + np.abs(np.where(np.isfinite(ub), ub, 0.0)))
    worst, add = 0.0, None
    i = int(np.argmax(viol_lo - tol_lo))
    if viol_lo[i] > tol_lo[i]:
        worst, add = float(viol_lo[i]), ("lo", i)
    i = int(np.argmax(viol_hi - tol_hi))
    if viol_hi[i] > tol_hi[i] and viol_hi[i] > worst:
        worst, add = float(viol_hi[i]), ("hi", i)
    if G.shape[0]:
        excess = np.where(rows, -np.inf, G @ x - h)
        tol_rows = FEAS_TOL * (1.0 + np.abs(h))
        j = int(np.argmax(excess - tol_rows))
        if excess[j] > tol_rows[j] and excess[j] > worst:
            add = ("row", j)
    return add


def _normal(kind: str, i: int, n: int, G: FloatArray) -> FloatArray:
    """Outward normal of a constraint written as ``a' x <= r``."""
    if kind == "row":
        return G[i]
    a = np.zeros(n)
    a[i] = 1.0 if kind == "hi" else -1.0
    return a


def _dependent_leaver(
    normal: FloatArray,
    at_lo: NDArray[np.bool_],
    at_hi: NDArray[np.bool_],
    fixed: NDArray[np.bool_],
    rows: NDArray[np.bool_],
    G: FloatArray,
    A: FloatArray,
    mult: FloatArray,
    row_mult: FloatArray,
) -> tuple[str, int] | str | None:
    """When ``normal`` depends on the working set's normals, the constraint that must
    leave for it (the dual ratio test: least multiplier per unit of dependence), or
    ``"none"`` when none can; None when it is independent."""
    n = normal.shape[0]
    labels: list[tuple[str, int]] = []
    vecs = []
    for i in np.flatnonzero(at_lo | at_hi | fixed):
        a = np.zeros(n)
        a[i] = -1.0 if at_lo[i] or fixed[i] else 1.0
        vecs.append(a)
        labels.append(("fixed" if fixed[i] else "bound", int(i)))
    for j in np.flatnonzero(rows):
        vecs.append(G[j])
        labels.append(("row", int(j)))
    for row in A:
        vecs.append(row)
        labels.append(("eq", -1))
    if not vecs:
        return None
    N = np.array(vecs)
    alpha, *_ = np.linalg.lstsq(N.T, normal, rcond=None)
    if np.linalg.norm(N.T @ alpha - normal) > 1e-9 * (1.0 + np.linalg.norm(normal)):
        return None  # independent: it can join as it is
    best = np.inf
    leave_at: tuple[str, int] | None = None
    for (kind, k), a_i in zip(labels, alpha, strict=True):
        if kind in ("fixed", "eq") or a_i <= 1e-12:
            continue
        lam = row_mult[k] if kind == "row" else mult[k]
        ratio = max(float(lam), 0.0) / a_i
        if ratio < best:
            best, leave_at = ratio, (kind, k)
    return "none" if leave_at is None else leave_at

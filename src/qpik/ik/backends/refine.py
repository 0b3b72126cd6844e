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
    m, p = G_.shape[0], A_.shape[0]
    if not np.isfinite(x).all():
        return None
    fixed = lb == ub
    at_lo = (x <= lb + GUESS_TOL) & ~fixed
    at_hi = (x >= ub - GUESS_TOL) & ~fixed & ~at_lo
    rows = np.zeros(m, dtype=bool)
    if m:
        rows = G_ @ x >= h_ - GUESS_TOL * (1.0 + np.abs(h_))
    dual_tol = DUAL_TOL * (1.0 + float(np.abs(c).max(initial=0.0)))
    for _ in range(max_changes + 1):
        bound = at_lo | at_hi | fixed
        free = ~bound
        xb = np.where(at_hi, ub, lb)
        xb = np.where(bound, xb, 0.0)
        blocks = []
        rhs = []
        if m and rows.any():
            blocks.append(G_[rows])
            rhs.append(h_[rows])
        if p:
            blocks.append(A_)
            rhs.append(b_)
        M = np.concatenate(blocks) if blocks else np.zeros((0, n))
        r = np.concatenate(rhs) if rhs else np.zeros(0)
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
        if not np.isfinite(sol).all():
            return None
        xr = xb.copy()
        xr[free] = sol[:nf]
        lam = sol[nf:]
        # Primal feasibility of what is not in the working set.
        viol_lo = np.where(free, lb - xr, -np.inf)
        viol_hi = np.where(free, xr - ub, -np.inf)
        scale_lo = FEAS_TOL * (1.0 + np.abs(np.where(np.isfinite(lb), lb, 0.0)))
        scale_hi = FEAS_TOL * (1.0 + np.abs(np.where(np.isfinite(ub), ub, 0.0)))
        worst = 0.0
        add: tuple[str, int] | None = None
        i = int(np.argmax(viol_lo - scale_lo))
        if viol_lo[i] > scale_lo[i]:
            worst, add = float(viol_lo[i]), ("lo", i)
        i = int(np.argmax(viol_hi - scale_hi))
        if viol_hi[i] > scale_hi[i] and viol_hi[i] > worst:
            worst, add = float(viol_hi[i]), ("hi", i)
        if m:
            excess = np.where(rows, -np.inf, G_ @ xr - h_)
            tol_rows = FEAS_TOL * (1.0 + np.abs(h_))
            j = int(np.argmax(excess - tol_rows))
            if excess[j] > tol_rows[j] and excess[j] > worst:
                add = ("row", j)
        if add is not None:
            kind, i = add
            if kind == "lo":
                at_lo[i] = True
            elif kind == "hi":
                at_hi[i] = True
            else:
                rows[i] = True
            continue
        # Multipliers: stationarity H x + c + M' lam + mu = 0 on the bounds.
        g = H @ xr + c + M.T @ lam
        mult = np.full(n, np.inf)
        mult[at_hi] = -g[at_hi]  # x <= ub: mu = -g >= 0
        mult[at_lo] = g[at_lo]  # x >= lb: nu = g >= 0
        row_mult = np.full(m, np.inf)
        if m and rows.any():
            row_mult[rows] = lam[: int(rows.sum())]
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

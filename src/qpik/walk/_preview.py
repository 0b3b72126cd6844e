"""ZMP preview control of the cart-table model (Kajita et al., ICRA 2003).

Per horizontal axis the CoM state ``x = (position [m], velocity [m/s], acceleration
[m/s^2])`` is driven by its jerk ``u`` [m/s^3], held over each period ``dt``:

    x[k+1] = A x[k] + B u[k],     p[k] = C x[k] = x - z_c / g * x_ddot   (the ZMP)

The controller (Katayama's augmented form, Kajita's eq. 8-11) minimises
``sum Qe e^2 + dx^T Qx dx + R du^2`` with ``e = p - p_ref`` over an infinite horizon,
with the reference known ``N`` periods ahead:

    u[k] = -Gi sum_{i<=k} e[i] - Gx x[k] - sum_{j=1..N} Gd[j] p_ref[k+j]

The gains come from the stabilising solution of the discrete algebraic Riccati equation
of the augmented system, solved here by the structure-preserving doubling algorithm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qpik._errors import InvalidInput, QpikError
from qpik.walk._geometry import Array
from qpik.walk._lipm import GRAVITY


def cart_table(*, dt: float, com_height: float, gravity: float = GRAVITY) -> tuple[Array, ...]:
    """The discrete cart-table model ``(A (3, 3), B (3,), C (3,))`` for a period ``dt``
    [s], a CoM height ``com_height`` [m] and ``gravity`` [m/s^2]."""
    for name, value in (("dt", dt), ("com_height", com_height), ("gravity", gravity)):
        if not (math.isfinite(value) and value > 0.0):
            raise InvalidInput(f"{name} must be > 0, got {value!r}")
    A = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([dt**3 / 6.0, dt * dt / 2.0, dt])
    C = np.array([1.0, 0.0, -com_height / gravity])
    return A, B, C


def solve_dare(
    A: Array, B: Array, Q: Array, R: Array, *, tol: float = 1e-13, max_iter: int = 100
) -> Array:
    """The stabilising solution ``P`` of ``P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q``.

    Structure-preserving doubling (Chu et al., 2004): ``A_k, G_k, H_k`` with
    ``G_0 = B R^-1 B'``, ``H_0 = Q`` converge quadratically, ``H_k -> P``.

    Args:
        A: (n, n) state matrix.
        B: (n, m) input matrix.
        Q: (n, n) symmetric positive semi-definite state weight.
        R: (m, m) symmetric positive definite input weight.
        tol: relative change of ``H`` at which to stop.
        max_iter: doubling steps before giving up (each doubles the horizon).

    Raises:
        QpikError: no convergence (the pair is not stabilisable/detectable).
    """
    n = A.shape[0]
    Ak = np.array(A, dtype=float)
    Gk = B @ np.linalg.solve(R, B.T)
    Hk = np.array(Q, dtype=float)
    eye = np.eye(n)
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        WinvA = np.linalg.solve(W, Ak)
        WinvG = np.linalg.solve(W, Gk)
        H_next = Hk + Ak.T @ Hk @ WinvA
        Gk = Gk + Ak @ WinvG @ Ak.T
        Ak = Ak @ WinvA
        change = float(np.linalg.norm(H_next - Hk)) / max(float(np.linalg.norm(H_next)), 1e-300)
        Hk = 0.5 * (H_next + H_next.T)
        if change < tol:
            return Hk
    raise QpikError(f"the Riccati equation did not converge in {max_iter} doubling steps")


@dataclass(frozen=True)
class PreviewGains:
    """Gains of the ZMP preview controller for one period and CoM height.

    Attributes:
        dt: control period [s].
        com_height: CoM height ``z_c`` [m].
        gravity: ``g`` [m/s^2].
        A: (3, 3) cart-table state matrix.
        B: (3,) input vector (the input is the jerk [m/s^3]).
        C: (3,) ZMP output row ``(1, 0, -z_c / g)``.
        P: (4, 4) Riccati solution of the augmented system ``(e_sum, dx)``.
        Gi: integral gain on the summed ZMP error [m/s^3 / m].
        Gx: (3,) state feedback gain.
        Gd: (N,) preview gains, ``Gd[j - 1]`` weighting ``p_ref[k + j]``.
    """

    dt: float
    com_height: float
    gravity: float
    A: Array
    B: Array
    C: Array
    P: Array
    Gi: float
    Gx: Array
    Gd: Array

    @property
    def horizon(self) -> int:
        """The number ``N`` of previewed periods."""
        return int(self.Gd.shape[0])


def preview_gains(
    *,
    dt: float,
    com_height: float,
    gravity: float = GRAVITY,
    preview_time: float = 1.6,
    qe: float = 1.0,
    qx: float = 0.0,
    r: float = 1e-6,
) -> PreviewGains:
    """The preview controller's gains (Kajita 2003: ``Qe = 1``, ``Qx = 0``, ``R = 1e-6``,
    1.6 s of preview).

    Args:
        dt: control period [s].
        com_height: CoM height ``z_c`` [m].
        gravity: ``g`` [m/s^2].
        preview_time: how far ahead the reference is used [s] (``N = round(T / dt)``).
        qe: weight on the ZMP error [1/m^2].
        qx: weight on the state increments (all three components).
        r: weight on the jerk increment.
    """
    A, B, C = cart_table(dt=dt, com_height=com_height, gravity=gravity)
    for name, value in (("preview_time", preview_time), ("qe", qe), ("r", r)):
        if not (math.isfinite(value) and value > 0.0):
            raise InvalidInput(f"{name} must be > 0, got {value!r}")
    if not (math.isfinite(qx) and qx >= 0.0):
        raise InvalidInput(f"qx must be >= 0, got {qx!r}")
    N = max(1, round(preview_time / dt))
    At = np.zeros((4, 4))
    At[0, 0] = 1.0
    At[0, 1:] = C @ A
    At[1:, 1:] = A
    Bt = np.concatenate([[C @ B], B]).reshape(4, 1)
    It = np.array([1.0, 0.0, 0.0, 0.0])
    Qt = np.diag([qe, qx, qx, qx])
    Rm = np.array([[r]])
    P = solve_dare(At, Bt, Qt, Rm)
    S = float(r + (Bt.T @ P @ Bt).item())
    K = (Bt.T @ P @ At).ravel() / S
    Gi, Gx = float(K[0]), K[1:].copy()
    Ac = At - Bt @ K.reshape(1, 4)
    Gd = np.empty(N)
    X = P @ It  # (Ac^T)^(j-1) P I, j = 1..N
    for j in range(N):
        Gd[j] = -float(Bt[:, 0] @ X) / S
        X = Ac.T @ X
    return PreviewGains(dt, com_height, gravity, A, B, C, P, Gi, Gx, Gd)


@dataclass(frozen=True)
class ComTrajectory:
    """A CoM trajectory sampled every ``dt`` [s], per horizontal axis.

    Attributes:
        position: (K, 2) CoM [m].
        velocity: (K, 2) [m/s].
        acceleration: (K, 2) [m/s^2].
        zmp: (K, 2) the cart-table ZMP ``C x`` [m] of each sample.
    """

    position: Array
    velocity: Array
    acceleration: Array
    zmp: Array


def preview_com(
    zmp_ref: Array,
    *,
    gains: PreviewGains,
    position: Array | None = None,
    velocity: Array | None = None,
    acceleration: Array | None = None,
) -> ComTrajectory:
    """The CoM trajectory whose ZMP tracks ``zmp_ref`` under preview control.

    Args:
        zmp_ref: (K, d) reference ZMP [m] at each period (d axes, usually 2); held at its
            last value beyond the end for the preview.
        gains: from :func:`preview_gains`.
        position: (d,) initial CoM [m]; default ``zmp_ref[0]`` (at rest over the ZMP).
        velocity: (d,) initial velocity [m/s]; default 0.
        acceleration: (d,) initial acceleration [m/s^2]; default 0.

    Returns:
        A :class:`ComTrajectory` of K samples, sample k at time ``k * dt``.
    """
    ref = np.asarray(zmp_ref, dtype=float)
    if ref.ndim == 1:
        ref = ref[:, None]
    if ref.ndim != 2 or ref.shape[0] < 1 or not np.all(np.isfinite(ref)):
        raise InvalidInput(f"zmp_ref must be a finite (K, d) array, got shape {ref.shape}")
    K, d = ref.shape
    x = np.zeros((3, d))
    for row, value in enumerate((position, velocity, acceleration)):
        if value is None:
            if row == 0:
                x[0] = ref[0]
            continue
        v = np.asarray(value, dtype=float).reshape(-1)
        if v.shape != (d,) or not np.all(np.isfinite(v)):
            raise InvalidInput(f"the initial state rows must be finite ({d},), got {v.tolist()}")
        x[row] = v
    N = gains.horizon
    padded = np.vstack([ref, np.repeat(ref[-1:], N, axis=0)])
    # sum_j Gd[j] p_ref[k + j] for every k at once.
    windows = np.lib.stride_tricks.sliding_window_view(padded[1:], N, axis=0)[:K]
    preview = np.einsum("kdn,n->kd", windows, gains.Gd)
    A, B, C = gains.A, gains.B, gains.C
    out = np.empty((K, 3, d))
    zmp = np.empty((K, d))
    e_sum = np.zeros(d)
    for k in range(K):
        out[k] = x
        p = C @ x
        zmp[k] = p
        e_sum += p - ref[k]
        u = -gains.Gi * e_sum - gains.Gx @ x - preview[k]
        x = A @ x + np.outer(B, u)
    return ComTrajectory(out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy(), zmp)

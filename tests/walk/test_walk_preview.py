"""ZMP preview control and the LIPM against their textbook forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_discrete_are

from qpik import InvalidInput
from qpik.walk import LinearInvertedPendulum, cart_table, preview_com, preview_gains, solve_dare


@pytest.mark.parametrize(("dt", "com_height"), [(0.005, 0.69), (0.01, 0.8), (0.002, 0.3)])
def test_preview_gains_match_a_direct_riccati_solution(dt: float, com_height: float) -> None:
    """Kajita 2003, eq. 8-11, with P from scipy's DARE solver (Laub's Schur method)."""
    g = 9.81
    gains = preview_gains(dt=dt, com_height=com_height, gravity=g, preview_time=1.6)
    A = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
    B = np.array([[dt**3 / 6], [dt**2 / 2], [dt]])
    C = np.array([[1, 0, -com_height / g]])
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    It = np.array([[1.0], [0], [0], [0]])
    Ft = np.vstack([C @ A, A])
    Q = np.diag([1.0, 0, 0, 0])
    R = np.array([[1e-6]])
    P = solve_discrete_are(At, Bt, Q, R)
    S = R + Bt.T @ P @ Bt
    Gi = np.linalg.solve(S, Bt.T @ P @ It).item()
    Gx = np.linalg.solve(S, Bt.T @ P @ Ft).ravel()
    Ac = At - Bt @ np.linalg.solve(S, Bt.T @ P @ At)
    N = round(1.6 / dt)
    Gd = np.empty(N)
    X = P @ It
    for j in range(N):
        Gd[j] = -np.linalg.solve(S, Bt.T @ X).item()
        X = Ac.T @ X
    np.testing.assert_allclose(gains.P, P, rtol=1e-7, atol=1e-9 * np.abs(P).max())
    assert gains.Gi == pytest.approx(Gi, rel=1e-7)
    np.testing.assert_allclose(gains.Gx, Gx, rtol=1e-7)
    np.testing.assert_allclose(gains.Gd, Gd, rtol=1e-6, atol=1e-9 * np.abs(Gd).max())
    assert gains.Gd[0] == pytest.approx(-gains.Gi, rel=1e-12)  # Gd(1) = -Gi
    a, b, c = cart_table(dt=dt, com_height=com_height, gravity=g)
    np.testing.assert_array_equal(a, A)
    np.testing.assert_array_equal(b, B.ravel())
    np.testing.assert_array_equal(c, C.ravel())


def test_solve_dare_matches_scipy_on_random_systems() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        n, m = rng.integers(2, 6), rng.integers(1, 3)
        A = rng.normal(size=(n, n))
        B = rng.normal(size=(n, m))
        L = rng.normal(size=(n, n))
        Q = L @ L.T + 1e-3 * np.eye(n)
        R = np.eye(m) * rng.uniform(0.1, 2.0)
        np.testing.assert_allclose(
            solve_dare(A, B, Q, R), solve_discrete_are(A, B, Q, R), rtol=1e-8, atol=1e-8
        )


def test_preview_com_zmp_is_the_cart_table_zmp_and_tracks_a_smooth_reference() -> None:
    dt, zc = 0.005, 0.69
    gains = preview_gains(dt=dt, com_height=zc)
    t = np.arange(1600) * dt
    ref = np.where(t < 3.0, 0.0, 0.1 * np.sin(2 * np.pi * 0.5 * (t - 3.0)) ** 2)
    com = preview_com(ref, gains=gains)
    x = com.position[:, 0]
    # The output is C x = x - z_c / g * x_ddot of the state, and the state is consistent:
    # velocity and acceleration are the derivatives of the sampled position.
    np.testing.assert_allclose(com.zmp[:, 0], x - zc / 9.81 * com.acceleration[:, 0], atol=1e-15)
    fd_acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    np.testing.assert_allclose(fd_acc, com.acceleration[1:-1, 0], atol=2e-3)
    assert np.max(np.abs(com.zmp[:, 0] - ref)) < 1e-3  # [m] on a 10 cm, 1 s sway
    assert x[0] == 0.0
    assert com.velocity[0, 0] == 0.0


def test_preview_rejects_bad_input() -> None:
    with pytest.raises(InvalidInput, match="dt must be > 0"):
        preview_gains(dt=0.0, com_height=0.7)
    with pytest.raises(InvalidInput, match="com_height"):
        preview_gains(dt=0.01, com_height=-1.0)
    gains = preview_gains(dt=0.01, com_height=0.7)
    with pytest.raises(InvalidInput, match="finite"):
        preview_com(np.array([0.0, np.nan]), gains=gains)


def test_lipm_closed_form_matches_numerical_integration() -> None:
    pend = LinearInvertedPendulum(com_height=0.69)
    x0, v0, p = np.array([0.02, -0.05]), np.array([0.3, 0.1]), np.array([0.05, -0.1])
    w2 = 9.81 / 0.69

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[2:], w2 * (y[:2] - p)])

    t = np.linspace(0.0, 1.2, 25)
    sol = solve_ivp(rhs, (0.0, 1.2), np.concatenate([x0, v0]), t_eval=t, rtol=1e-12, atol=1e-14)
    x, v = pend.state(t[:, None], position=x0, velocity=v0, zmp=p)
    np.testing.assert_allclose(x, sol.y[:2].T, atol=1e-9)
    np.testing.assert_allclose(v, sol.y[2:].T, atol=1e-9)
    assert pend.omega == pytest.approx(np.sqrt(w2))


def test_lipm_capture_point_brings_the_pendulum_to_rest() -> None:
    """With the ZMP on the capture point x + v / omega, the CoM converges onto it."""
    pend = LinearInvertedPendulum(com_height=0.8)
    x0, v0 = 0.0, 0.4
    cp = pend.capture_point(x0, v0)
    x, v = pend.state(5.0, position=x0, velocity=v0, zmp=cp)
    assert float(x) == pytest.approx(float(cp), abs=1e-6)
    assert float(v) == pytest.approx(0.0, abs=1e-5)
    # ZMP of the cart-table: p = x - z_c/g x_ddot, and x_ddot = omega^2 (x - p) inverts it.
    acc = pend.omega**2 * (0.3 - 0.1)
    assert float(pend.zmp(0.3, acc)) == pytest.approx(0.1, abs=1e-15)
    with pytest.raises(InvalidInput, match="com_height"):
        LinearInvertedPendulum(com_height=0.0)

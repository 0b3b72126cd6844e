"""Smoothness metrics (issue 14) on known synthetic series: peak acceleration and jerk per
joint (from rest), velocity sign changes per second, acceleration-limit violations, and
the acceptance criterion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qpik.experiment.report.metrics import (
    acceleration_limit_stats,
    command_derivatives,
    compute_metrics,
    sign_changes,
    smoothness_stats,
)
from qpik.experiment.report.series import JointTable, TimeSeries
from qpik.experiment.specfile import Criteria


def _series(v: np.ndarray, dt: float, *, amax=None, qvel=None) -> TimeSeries:
    n, nj = v.shape
    joints = JointTable(
        tuple(f"j{i}" for i in range(nj)),
        np.arange(nj),
        np.arange(nj),
        np.full(nj, -math.inf),
        np.full(nj, math.inf),
        np.full(nj, math.inf),
        None if amax is None else np.asarray(amax, dtype=float),
    )
    return TimeSeries(
        t=np.arange(n) * dt,
        q=np.zeros((n, nj)),
        velocity=v,
        qvel=v if qvel is None else qvel,
        errors=np.zeros((n, 0)),
        error_names=(),
        status=np.zeros(n, dtype=np.int8),
        solve_time=np.zeros(n),
        tick_time=np.zeros(n),
        sigma_min=np.full(n, np.nan),
        iterations=np.zeros(n, dtype=np.int32),
        joints=joints,
    )


def test_ramp_then_hold_from_rest() -> None:
    """v ramps 0.1 per tick for 5 ticks, then holds: a = 10 rad/s^2 (dt 0.01), the jerk
    peaks at the start (10 / 0.01) and when the ramp stops (-10 / 0.01)."""
    dt = 0.01
    v = np.concatenate([0.1 * np.arange(1, 6), np.full(5, 0.5)])[:, None]
    acc, jerk = command_derivatives(np.arange(10) * dt, v)
    np.testing.assert_allclose(acc[:5, 0], 10.0)
    np.testing.assert_allclose(acc[5:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(jerk[0, 0], 1000.0)
    np.testing.assert_allclose(jerk[5, 0], -1000.0)
    s = smoothness_stats(_series(v, dt), v)
    assert s["peak_acceleration"]["j0"] == pytest.approx(10.0)
    assert s["peak_jerk"]["j0"] == pytest.approx(1000.0)
    assert s["sign_changes_per_s"]["j0"] == 0.0


def test_step_from_rest_counts_the_first_tick() -> None:
    v = np.array([[2.0], [2.0], [2.0]])
    s = smoothness_stats(_series(v, 0.004), v)
    assert s["max_peak_acceleration"] == pytest.approx(500.0)
    assert s["max_peak_jerk"] == pytest.approx(500.0 / 0.004)


def test_sign_changes_with_a_deadband() -> None:
    v = np.array([1.0, -1.0, 1.0, 0.0, 1e-4, 1.0, -0.5, -1e-4, -0.5, 0.3])[:, None]
    # Signed samples (|v| >= 1e-3): + - + + - - +, so 4 reversals; rest and the tiny
    # values in between neither count nor break a run.
    assert sign_changes(v)[0] == 4
    dt = 0.1
    s = smoothness_stats(_series(v, dt), v)
    assert s["sign_changes_per_s"]["j0"] == pytest.approx(4 / (10 * dt))


def test_two_joints_and_the_max() -> None:
    dt = 0.01
    t = np.arange(200) * dt
    v = np.stack([np.sin(2 * np.pi * t), 0.1 * np.ones_like(t)], axis=1)
    s = smoothness_stats(_series(v, dt), v)
    assert s["max_peak_acceleration_joint"] == "j1"  # 0.1 in one tick from rest: 10 rad/s^2
    assert s["peak_acceleration"]["j1"] == pytest.approx(10.0)
    assert s["peak_acceleration"]["j0"] == pytest.approx(2 * np.pi, rel=1e-3)
    assert s["sign_changes_per_s"]["j0"] == pytest.approx(3 / 2.0)  # 3 crossings in 2 s


def test_acceleration_limit_violations_and_the_criterion() -> None:
    dt = 0.01
    v = np.array([[0.05, 0.0], [0.10, 0.3], [0.15, 0.3]])  # j0: 5 rad/s^2, j1: 30 once
    ts = _series(v, dt, amax=[5.0, 10.0])
    stats = acceleration_limit_stats(ts)
    assert stats["violations"] == 1
    assert stats["violating_joints"] == ["j1"]
    assert stats["max_ratio"] == pytest.approx(3.0)
    m = compute_metrics(ts, Criteria(max_acceleration_limit_violations=0))
    assert not m["acceptance"]["passed"]
    m = compute_metrics(ts, Criteria(max_acceleration_limit_violations=1))
    assert m["acceptance"]["passed"]
    assert m["smoothness"]["measured"] is None  # kinematic: measured == command
    assert acceleration_limit_stats(_series(v, dt))["violations"] == 0  # no limit: none


def test_measured_smoothness_in_physics() -> None:
    dt = 0.01
    v = np.zeros((4, 1))
    qvel = np.array([[0.0], [0.2], [0.0], [0.0]])
    m = compute_metrics(_series(v, dt, qvel=qvel), Criteria())
    assert m["smoothness"]["measured"]["max_peak_acceleration"] == pytest.approx(20.0)
    assert m["smoothness"]["command"]["max_peak_acceleration"] == 0.0

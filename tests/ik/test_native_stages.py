"""The native step's outcome enum (``qpik._native.Outcome``) and its stage timer
(``Tick.timing``, ``Tick.stage_times``): the codes the controller compares, and a timer
that measures every stage of each committed tick without changing what the tick does."""

from __future__ import annotations

import numpy as np
import pytest

import qpik
from scenarios import Scenario, shipped_arm

native = pytest.importorskip("qpik._native", reason="qpik._native is not built")

STAGES = ("jacobians", "rows", "gram", "bounds", "solve", "check", "integrate", "kinematics")


def test_outcome_members_equal_their_codes() -> None:
    outcome = native.Outcome
    assert [(m.name, int(m)) for m in outcome] == [
        ("COMMITTED", 0),
        ("NOT_FINITE", 1),
        ("NOT_SOLVED", 2),
        ("CHECK_FAILED", 3),
        ("NONFINITE_STEP", 4),
    ]
    assert outcome.COMMITTED == 0
    assert outcome.NONFINITE_STEP == 4
    assert isinstance(outcome.NOT_SOLVED, int)


def _controller() -> tuple[qpik.Controller, Scenario]:
    sc = shipped_arm("panda", amplitude=0.1)
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, solver="native", q0=sc.q0)
    assert ctrl.one_call
    return ctrl, sc


def test_step_returns_an_outcome() -> None:
    ctrl, sc = _controller()
    ctrl.step(dt=0.005)  # binds the tick
    qp = ctrl._binding.qp
    out = np.empty(sc.model.nv)
    sc.move(0.005)
    code, *_ = qp.step_native(0.005, ctrl.damping, out, ctrl._tol2, ctrl.bound_tol)
    assert isinstance(code, native.Outcome)
    assert code == native.Outcome.COMMITTED == 0
    # A joint outside its range: nothing solved, q untouched.
    q = ctrl.configuration.data.qpos
    q[0] = 10.0
    q_before = q.copy()
    code, *_ = qp.step_native(0.005, ctrl.damping, out, ctrl._tol2, ctrl.bound_tol)
    assert code == native.Outcome.NOT_FINITE
    np.testing.assert_array_equal(q, q_before)


def test_stage_timer_counts_each_stage_of_each_committed_tick() -> None:
    a, sc_a = _controller()
    b, sc_b = _controller()
    tick = b._binding.qp._tick
    assert all(v == (0.0, 0) for v in tick.stage_times().values())
    tick.timing = True
    n = 50
    for k in range(n):
        sc_a.move(k * 0.005)
        sc_b.move(k * 0.005)
        ra, rb = a.step(dt=0.005), b.step(dt=0.005)
        assert ra.status.moves
        assert rb.status.moves
        # The timer changes nothing the tick computes.
        np.testing.assert_array_equal(ra.velocity, rb.velocity)
    times = tick.stage_times()
    assert tuple(times) == STAGES
    for name, (total, count) in times.items():
        assert count == n, name
        assert total > 0.0, name
    tick.reset_stage_times()
    tick.timing = False
    sc_b.move(n * 0.005)
    b.step(dt=0.005)
    assert all(v == (0.0, 0) for v in tick.stage_times().values())

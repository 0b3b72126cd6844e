"""The controller's fast tick (qpik/ik/control/fast.py): the tasks' inputs read by the
native call and the tick's record written by it give the same ticks, bit for bit, as the
one-call path that gathers in Python (Assembler.step_native), and the same StepResult."""

from __future__ import annotations

import mink
import numpy as np
import pytest

import qpik
from scenarios import Scenario, shipped_arm, shipped_humanoid

pytest.importorskip("qpik._native", reason="qpik._native is not built")

DT = 0.005


def _pair(make) -> tuple[Scenario, Scenario, qpik.Controller, qpik.Controller]:  # type: ignore[no-untyped-def]
    sa, sb = make(), make()
    fast = qpik.Controller(sa.model, tasks=sa.tasks, limits=sa.limits, q0=sa.q0)
    slow = qpik.Controller(sb.model, tasks=sb.tasks, limits=sb.limits, q0=sb.q0)
    assert fast.one_call
    assert fast._fast is not None
    slow._fast = None  # the one-call path with the Python gather
    return sa, sb, fast, slow


def _same(ra: qpik.StepResult, rb: qpik.StepResult) -> None:
    assert ra.status is rb.status
    np.testing.assert_array_equal(ra.velocity, rb.velocity)
    np.testing.assert_array_equal(ra.q, rb.q)
    assert ra.iterations == rb.iterations
    assert ra.backend == rb.backend
    assert ra.dt == rb.dt
    for ea, eb in zip(ra.task_errors, rb.task_errors, strict=True):
        np.testing.assert_array_equal(ea, eb)
    np.testing.assert_array_equal(ra.active_bounds, rb.active_bounds)
    for name in ("sigma_min", "progress", "level_residuals", "limit_margin"):  # NaN == NaN
        np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name), err_msg=name)
    assert dict(ra.backend_info) == dict(rb.backend_info)
    assert (ra.message, ra.attempts, ra.unmet_constraints, ra.overrun) == (
        rb.message,
        rb.attempts,
        rb.unmet_constraints,
        rb.overrun,
    )
    assert ra.constraint_errors == rb.constraint_errors


@pytest.mark.parametrize(
    "make",
    [lambda: shipped_arm("panda", amplitude=0.1), shipped_humanoid],
    ids=["panda", "humanoid"],
)
def test_fast_tick_equals_the_one_call_path(make) -> None:  # type: ignore[no-untyped-def]
    sa, sb, fast, slow = _pair(make)
    first = None
    for k in range(300):  # more than one record block (256 rows)
        sa.move(k * DT)
        sb.move(k * DT)
        ra, rb = fast.step(dt=DT), slow.step(dt=DT)
        _same(ra, rb)
        if first is None:
            first = (ra, ra.velocity.copy(), ra.q.copy(), [e.copy() for e in ra.task_errors])
    assert first is not None
    r0, v0, q0, e0 = first
    # A result keeps its values while later ticks run (its record row is its own).
    np.testing.assert_array_equal(r0.velocity, v0)
    np.testing.assert_array_equal(r0.q, q0)
    for e, ref in zip(r0.task_errors, e0, strict=True):
        np.testing.assert_array_equal(e, ref)
    np.testing.assert_array_equal(fast.q, slow.q)


def test_fast_result_arrays() -> None:
    sc = shipped_arm("panda", amplitude=0.1)
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    r1 = ctrl.step(dt=DT)
    r2 = ctrl.step(dt=DT)
    assert r1.velocity.shape == (sc.model.nv,)
    assert r1.q.shape == (sc.model.nq,)
    assert not r1.q.flags.writeable
    with pytest.raises(ValueError):
        r1.q[0] = 1.0
    np.testing.assert_array_equal(r2.q, ctrl.q)
    assert not np.shares_memory(r1.velocity, r2.velocity)
    r1.velocity[:] = 7.0  # a command the caller scales is the caller's
    assert not np.any(r2.velocity == 7.0)
    np.testing.assert_array_equal(r2.q, ctrl.q)


def test_fast_result_pickles_and_copies_as_a_plain_result() -> None:
    """A fast tick's result (its shared fields read-only) pickles and copies as the
    StepResult of the same tick."""
    import copy
    import pickle

    sc = shipped_arm("panda", amplitude=0.1)
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    for k in range(5):
        sc.move(k * DT)
        res = ctrl.step(dt=DT)
    assert type(res) is not qpik.StepResult  # the fast tick's
    for other in (pickle.loads(pickle.dumps(res)), copy.copy(res)):
        assert type(other) is qpik.StepResult
        _same(other, res)


def test_native_result_and_record_blocks() -> None:
    """The usual committed tick's result is built by the native call (a CommittedResult
    over the record block it was handed at the block's first row); ``Tick.run`` refuses
    ``records=None`` before any block and a block of the wrong width or dtype."""
    from qpik.ik.control.result import CommittedResult

    sc = shipped_arm("panda", amplitude=0.1)
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    fast = ctrl._fast
    assert fast is not None
    tick = ctrl._binding.qp._tick
    args = (DT, fast._damping, fast._tol2, fast._bound_tol)
    with pytest.raises(ValueError, match="records None"):
        tick.run(*args, None, 1)
    with pytest.raises(ValueError, match="records must be"):
        tick.run(*args, np.empty((4, fast._width + 1)), 0)
    with pytest.raises(TypeError, match="float64"):
        tick.run(*args, np.empty((4, fast._width), dtype=np.float32), 0)
    for k in range(260):  # across a block switch
        sc.move(k * DT)
        res = ctrl.step(dt=DT)
        assert type(res) is CommittedResult
        assert res.status is qpik.Status.OK
        assert res.overrun is False
        assert 0.0 < res.solve_time <= res.tick_time
        np.testing.assert_array_equal(res.q, ctrl.q)


def test_inputs_native_cannot_read_go_through_the_python_gather() -> None:
    """A float32 target, then an unset one: the fast tick hands over to the Python gather
    (the same velocities; the same error as before); gains and costs changed
    between fast and gathered ticks are always the current ones."""
    sa, sb, fast, slow = _pair(lambda: shipped_arm("panda", amplitude=0.1))
    fa, fb = sa.tasks[0], sb.tasks[0]
    pa, pb = sa.tasks[1], sb.tasks[1]
    for k in range(40):
        sa.move(k * DT)
        sb.move(k * DT)
        if k % 3 == 1:  # not float64: the native side refuses it, Python converts it
            for task in (fa, fb):
                w = task.transform_target_to_world.wxyz_xyz.astype(np.float32)
                object.__setattr__(task.transform_target_to_world, "wxyz_xyz", w)
        gain = 1.0 if k % 4 < 2 else 0.5
        cost = 1e-2 if k % 5 < 3 else 2e-2
        for task, post in ((fa, pa), (fb, pb)):
            task.gain = gain
            post.set_cost(cost)
        ra, rb = fast.step(dt=DT), slow.step(dt=DT)
        _same(ra, rb)
    fa.transform_target_to_world = None
    fb.transform_target_to_world = None
    with pytest.raises(qpik.InvalidInput, match="target not set"):
        fast.step(dt=DT)
    with pytest.raises(qpik.InvalidInput, match="target not set"):
        slow.step(dt=DT)


def test_a_nan_target_holds_as_on_the_one_call_path() -> None:
    sa, sb, fast, slow = _pair(lambda: shipped_arm("panda", amplitude=0.1))
    for k in range(5):
        sa.move(k * DT)
        sb.move(k * DT)
        _same(fast.step(dt=DT), slow.step(dt=DT))
    for task in (sa.tasks[0], sb.tasks[0]):  # mink's task: no check in the setter
        w = task.transform_target_to_world.wxyz_xyz.copy()
        w[5] = np.nan
        task.set_target(mink.SE3(wxyz_xyz=w))
    q_before = fast.q.copy()
    ra, rb = fast.step(dt=DT), slow.step(dt=DT)
    assert not ra.status.moves
    _same(ra, rb)
    np.testing.assert_array_equal(fast.q, q_before)
    np.testing.assert_array_equal(ra.velocity, np.zeros(sa.model.nv))
    # Back to a finite target: both resume alike.
    for k in range(5, 10):
        sa.move(k * DT)
        sb.move(k * DT)
        _same(fast.step(dt=DT), slow.step(dt=DT))


def test_fast_tick_only_where_the_native_side_reads_every_input() -> None:
    sc = shipped_arm("panda", amplitude=0.1)
    accel = qpik.AccelerationLimit(sc.model, 10.0)
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=[*sc.limits, accel], q0=sc.q0)
    assert ctrl._fast is None  # the previous command is read: Python keeps it
    daqp = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0, solver="daqp")
    assert daqp._fast is None


def test_strict_stuck_raise_commits_nothing() -> None:
    """A strict controller that raises STUCK after a fast tick leaves q where it was."""
    sc = shipped_arm("panda", amplitude=0.1)
    task = sc.tasks[0]
    ctrl = qpik.Controller(
        sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0, strict=True, stuck_ticks=3
    )
    far = mink.SE3.from_translation(np.array([5.0, 0.0, 0.0])) @ task.transform_target_to_world
    task.set_target(far)
    raised = None
    for _ in range(2000):
        q_before = ctrl.q.copy()
        try:
            ctrl.step(dt=DT)
        except qpik.StepFailed as err:
            raised = err
            break
    assert raised is not None
    assert "STUCK" in str(raised)
    np.testing.assert_array_equal(ctrl.q, q_before)

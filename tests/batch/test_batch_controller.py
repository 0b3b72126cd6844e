"""qpik.BatchController: N controllers stepped by one call on the native pool give the same
velocities, configurations and statuses, bit for bit, as N separate controllers stepped
one by one with the same targets, whatever the number of workers; a faulting member (NaN
target, infeasible limits, latched) reports its own status and leaves the others' results
unchanged; bad arguments raise InvalidInput before anything is stepped."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

import batch_scenarios as bs
import qpik

pytest.importorskip("qpik._native", reason="qpik._native is not built")

DT = 0.01


def _batch(m: bs.Members, n: int, workers: int, **options: object) -> qpik.BatchController:
    return qpik.BatchController(
        m.robot, n, tasks=m.tasks, limits=m.limits, q0=m.q0, workers=workers, **options
    )


def _same(got: qpik.BatchResult, want: list[qpik.StepResult], members: range) -> None:
    for i in members:
        assert got.status[i] is want[i].status, i
        assert np.array_equal(got.velocity[i], want[i].velocity), i
        assert np.array_equal(got.q[i], want[i].q), i
        assert bool(got.moved[i]) == want[i].status.moves, i


@pytest.mark.parametrize("make", [bs.panda, bs.humanoid], ids=["panda", "humanoid"])
@pytest.mark.parametrize("workers", [1, 2, 3])
def test_batch_equals_separate_controllers(make, workers: int) -> None:  # type: ignore[no-untyped-def]
    m = make()
    n = 5
    batch = _batch(m, n, workers)
    refs = [m.controller(i) for i in range(n)]
    for k in range(25):
        m.move(refs, k * DT)
        m.move_batch(batch, k * DT)
        _same(batch.step(DT), [c.step(dt=DT) for c in refs], range(n))
    # the members' own state is the separate controllers' (restore point, counters)
    for i in range(n):
        c, r = batch.controller(i), refs[i]
        assert np.array_equal(c._restore_point(), r._restore_point())
        assert c._ledger.stuck_count == r._ledger.stuck_count
        assert c._ledger.fail_count == r._ledger.fail_count
        assert c._binding.qp.c_norm2 == r._binding.qp.c_norm2


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_steady_members_need_no_python(workers: int) -> None:
    """After the first tick (every status new), the steady members' ticks stay native:
    each member's inputs are read before its tick, however the threads share them out."""
    m = bs.panda()
    n = 48
    batch = _batch(m, n, workers)
    m.move_batch(batch, 0.0)
    assert len(batch.step(DT).results) == n  # the first status of each is logged
    for k in range(1, 6):
        m.move_batch(batch, k * DT)
        res = batch.step(DT)
        assert res.results == {}
        assert all(s is qpik.Status.OK for s in res.status)
        assert res.moved.all()


def _nan_target(tasks: list) -> None:  # type: ignore[type-arg]
    tasks[0].set_target(mink.SE3(wxyz_xyz=np.full(7, np.nan)))


@pytest.mark.parametrize("workers", [1, 2])
def test_a_nan_target_faults_only_its_member(workers: int) -> None:
    m = bs.panda()
    n, bad = 4, 2
    batch = _batch(m, n, workers, latch_after=3)
    clean = _batch(m, n, workers, latch_after=3)
    refs = [m.controller(i, latch_after=3) for i in range(n)]
    for k in range(8):
        m.move(refs, k * DT)
        m.move_batch(batch, k * DT)
        m.move_batch(clean, k * DT)
        if 2 <= k < 6:  # the fault: 4 ticks, latched after 3
            _nan_target(refs[bad].tasks)
            _nan_target(batch.controller(bad).tasks)
        got, ok = batch.step(DT), clean.step(DT)
        want = [c.step(dt=DT) for c in refs]
        _same(got, want, range(n))
        others = [i for i in range(n) if i != bad]
        assert np.array_equal(got.velocity[others], ok.velocity[others])
        assert np.array_equal(got.q[others], ok.q[others])
        if k >= 2:
            assert got.status[bad] is not qpik.Status.OK
            assert bad in got.results
    assert got.status[bad] is qpik.Status.FAULT_LATCHED
    # reset the latched member through the batch: it resumes as the separate one does
    batch.controller(bad).reset()
    refs[bad].reset()
    m.move(refs, 9 * DT)
    m.move_batch(batch, 9 * DT)
    _same(batch.step(DT), [c.step(dt=DT) for c in refs], range(n))


@pytest.mark.parametrize("workers", [1, 2])
def test_members_past_a_record_block_and_back_through_python(workers: int) -> None:
    """A member's fast tick keeps its records in blocks of 256 rows, handed to its native
    tick once: a member stepped natively by the batch for more than a block, then by its
    own ``Controller.step`` (a NaN target, then a reset), then natively again, still equals
    the separate controller on every tick."""
    m = bs.panda()
    n, bad = 3, 1
    batch = _batch(m, n, workers, latch_after=2)
    refs = [m.controller(i, latch_after=2) for i in range(n)]
    for k in range(600):
        if k in (300, 301, 302):
            _nan_target(refs[bad].tasks)
            _nan_target(batch.controller(bad).tasks)
        if k == 303:
            batch.controller(bad).reset()
            refs[bad].reset()
        m.move(refs, k * DT)
        m.move_batch(batch, k * DT)
        got = batch.step(DT)
        _same(got, [c.step(dt=DT) for c in refs], range(n))
    assert all(s is qpik.Status.OK for s in got.status)


def test_infeasible_limits_fault_only_their_member() -> None:
    """Member 1 starts beyond a joint limit with a velocity limit too small to return
    within the tick: its box is infeasible (its own status, as a separate controller's),
    the others' results are those of a batch without it."""
    m = bs.panda()
    n, bad = 3, 1
    q_bad = m.q0.copy()
    q_bad[0] = m.robot.model.jnt_range[0, 1] + 0.5
    slow = dict.fromkeys(m.robot.velocity_limits, 0.001)

    def limits(i: int) -> list:  # type: ignore[type-arg]
        if i != bad:
            return m.limits(i)
        return [mink.ConfigurationLimit(m.robot.model), mink.VelocityLimit(m.robot.model, slow)]

    starts = np.stack([q_bad if i == bad else m.q0 for i in range(n)])
    batch = qpik.BatchController(m.robot, n, tasks=m.tasks, limits=limits, q0=starts, workers=2)
    clean = _batch(m, n, 2)
    refs = [
        qpik.Controller(m.robot, tasks=m.tasks(i), limits=limits(i), q0=starts[i]) for i in range(n)
    ]
    for k in range(4):
        m.move(refs, k * DT)
        m.move_batch(batch, k * DT)
        m.move_batch(clean, k * DT)
        got, ok = batch.step(DT), clean.step(DT)
        want = [c.step(dt=DT) for c in refs]
        _same(got, want, range(n))
        assert got.status[bad] is not qpik.Status.OK
        for i in (0, 2):
            assert np.array_equal(got.q[i], ok.q[i])


_TWO_LINK = """
<mujoco>
  <worldbody>
    <body>
      <joint name="j1" type="hinge" axis="0 0 1" range="-90 90"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02"/>
      <body pos="0.5 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-20 20"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02"/>
        <site name="tip" pos="0.5 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def test_a_stalled_member_reports_stuck_as_a_separate_one() -> None:
    """A planar 2-link arm held short of its target by its elbow limit reads STUCK (as in
    tests/ik/test_stall.py); its batch twin reads the same, tick by tick, and the member
    whose target is reachable reads OK."""
    model = mujoco.MjModel.from_xml_string(_TWO_LINK)
    goals = [np.array([0.5, 0.5, 0.0]), np.array([0.7, 0.7, 0.0])]  # held short, reachable

    def make(i: int) -> qpik.Controller:
        tip = mink.FrameTask("tip", "site", position_cost=1.0, orientation_cost=0.0)
        tip.set_target(mink.SE3.from_translation(goals[i]))
        return qpik.Controller(model, tasks=[tip], stuck_ticks=20)

    batch = qpik.BatchController.from_controllers([make(0), make(1)], workers=2)
    refs = [make(0), make(1)]
    seen: list[set[qpik.Status]] = [set(), set()]
    for _ in range(300):
        got = batch.step(0.01)
        _same(got, [c.step(dt=0.01) for c in refs], range(2))
        for i in range(2):
            seen[i].add(got.status[i])
    assert qpik.Status.STUCK in seen[0]
    assert seen[1] == {qpik.Status.OK}


def test_from_controllers_and_member_access() -> None:
    m = bs.panda()
    ctrls = [m.controller(i) for i in range(3)]
    refs = [m.controller(i) for i in range(3)]
    batch = qpik.BatchController.from_controllers(ctrls, workers=2)
    assert len(batch) == 3
    assert batch.controller(-1) is ctrls[2]
    for k in range(3):
        m.move(refs, k * DT)
        m.move_batch(batch, k * DT)
        _same(batch.step(DT), [c.step(dt=DT) for c in refs], range(3))
    assert np.array_equal(batch.q, np.stack([c.q for c in refs]))
    q = np.stack([m.q0] * 3)
    batch.sync(q)
    for c in refs:
        c.sync(m.q0)
    _same(batch.step(DT), [c.step(dt=DT) for c in refs], range(3))


def test_arguments_are_checked_early() -> None:
    m = bs.panda()
    with pytest.raises(qpik.InvalidInput, match="n"):
        qpik.BatchController(m.robot, 0, tasks=m.tasks)
    with pytest.raises(qpik.InvalidInput, match="workers"):
        _batch(m, 2, 0)
    with pytest.raises(qpik.InvalidInput, match="q0 has shape"):
        qpik.BatchController(m.robot, 2, tasks=m.tasks, q0=np.zeros((3, m.robot.model.nq)))
    with pytest.raises(qpik.InvalidInput, match="callables"):
        qpik.BatchController(m.robot, 2, tasks=m.tasks(0))
    with pytest.raises(qpik.InvalidInput, match="strict"):
        _batch(m, 2, 1, strict=True)
    with pytest.raises(qpik.InvalidInput, match="one native call"):
        _batch(m, 2, 1, solver="daqp")
    other = qpik.load_robot("panda")
    with pytest.raises(qpik.InvalidInput, match="one model"):
        qpik.BatchController.from_controllers(
            [m.controller(0), qpik.Controller(other, tasks=m.tasks(1), limits=m.limits(1))]
        )
    c = m.controller(0)
    with pytest.raises(qpik.InvalidInput, match="twice"):
        qpik.BatchController.from_controllers([c, c])
    batch = _batch(m, 3, 2)
    before = [t.transform_target_to_world.wxyz_xyz.copy() for t in (c0.tasks[0] for c0 in batch)]
    with pytest.raises(qpik.InvalidInput, match=r"\(3, 7\)"):
        batch.set_targets(0, np.zeros((2, 7)))
    nq = m.robot.model.nq
    with pytest.raises(qpik.InvalidInput, match=rf"\(3, {nq}\)"):
        batch.set_targets(1, np.zeros((3, 4)))  # the posture task: (n, nq)
    with pytest.raises(qpik.InvalidInput, match="task must be an index"):
        batch.set_targets(5, np.zeros((3, 7)))
    after = [t.transform_target_to_world.wxyz_xyz for t in (c0.tasks[0] for c0 in batch)]
    assert all(np.array_equal(a, b) for a, b in zip(before, after, strict=True))
    with pytest.raises(qpik.InvalidInput, match="dt"):
        batch.step(-1.0)
    with pytest.raises(qpik.InvalidInput, match="member index"):
        batch.controller(3)
    with pytest.raises(qpik.InvalidInput, match=rf"\(3, {nq}\)"):
        batch.sync(np.zeros((2, nq)))

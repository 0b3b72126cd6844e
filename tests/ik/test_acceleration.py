"""qpik.AccelerationLimit and qpik.AccelerationTask (issue 14, docs/acceleration.md): the
bounds hold on every tick, braking keeps joints inside their ranges, v_prev comes from
the last command / sync(v=) / reset, the order in which bounds give way, bad input, and
the task against a hand-built QP."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpik
from dh_arms import random_arm
from qpik import Status
from qpik.ik.problem.acceleration import braking_speed
from scenarios import shipped_arm

TOL = 1e-9


def _limits(model: mujoco.MjModel, robot: qpik.Robot | None = None) -> list:
    vel = dict(robot.velocity_limits) if robot is not None else None
    return qpik.default_limits(model, velocity_limits=vel)


def _run_checked(
    ctrl: qpik.Controller, acc: qpik.AccelerationLimit, move, n: int, dt: float
) -> list[Status]:
    """Step ``n`` ticks, asserting |v - v_prev| <= a dt (within TOL) and the joints in
    range on every moving tick; returns the statuses."""
    model = ctrl.model
    lim = mink.ConfigurationLimit(model)
    idx = np.asarray(lim.indices)
    qadr = model.jnt_qposadr[model.dof_jntid[idx]]
    a = acc.max_acceleration
    v_prev = np.zeros(model.nv)
    statuses = []
    for k in range(n):
        move(k * dt)
        r = ctrl.step(dt=dt)
        statuses.append(r.status)
        assert np.isfinite(r.velocity).all()
        if r.status.moves:
            excess = np.abs(r.velocity - v_prev) - a * dt
            assert excess.max() <= TOL, (k, r.status, excess.max())
            q = np.asarray(r.q)[qadr]
            assert (q >= lim.lower[qadr] - TOL).all()
            assert (q <= lim.upper[qadr] + TOL).all()
        v_prev = np.asarray(r.velocity).copy()
    return statuses


# ------------------------------------------------------------------ the bounds hold


def test_bounds_hold_every_tick_on_panda() -> None:
    sc = shipped_arm("panda", amplitude=0.3)
    acc = qpik.AccelerationLimit(sc.robot)
    ctrl = qpik.Controller(
        sc.robot, tasks=sc.tasks, limits=[*_limits(sc.model, sc.robot), acc], q0=sc.q0
    )
    assert ctrl.one_call  # the acceleration and braking bounds are the tick kernel's
    statuses = _run_checked(ctrl, acc, sc.move, 400, 0.004)
    assert set(statuses) <= {Status.OK, Status.STUCK}


@pytest.mark.parametrize("seed", [3, 11])
def test_bounds_hold_every_tick_on_a_random_arm(seed: int) -> None:
    sc = random_arm(seed)
    acc = qpik.AccelerationLimit(sc.model, 5.0)
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=[*sc.limits, acc], q0=sc.q0)
    statuses = _run_checked(ctrl, acc, sc.move, 400, 0.01)
    assert set(statuses) <= {Status.OK, Status.STUCK}


def test_first_tick_from_rest_is_bounded_and_without_the_limit_it_is_not() -> None:
    sc = shipped_arm("panda")
    T0 = sc.tasks[0].transform_target_to_world.copy()
    sc.tasks[0].set_target(mink.SE3.from_translation(np.array([0.0, 0.2, 0.0])) @ T0)
    a = 10.0
    with_limit = qpik.Controller(
        sc.robot,
        tasks=sc.tasks,
        limits=[*_limits(sc.model, sc.robot), qpik.AccelerationLimit(sc.model, a)],
        q0=sc.q0,
    )
    without = qpik.Controller(sc.robot, tasks=sc.tasks, limits=None, q0=sc.q0)
    dt = 0.004
    assert np.abs(with_limit.step(dt=dt).velocity).max() <= a * dt + TOL
    assert np.abs(without.step(dt=dt).velocity).max() > 10 * a * dt


# ------------------------------------------------------------------ braking


def _hinge(range_deg: float = 30.0) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(
        f"""
<mujoco>
  <worldbody>
    <body>
      <joint name="j" type="hinge" axis="0 0 1" range="-{range_deg} {range_deg}"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1"/>
      <site name="ee" pos="0.5 0 0"/>
    </body>
  </worldbody>
</mujoco>"""
    )


def test_braking_keeps_joints_inside_when_driven_at_them_repeatedly() -> None:
    model = _hinge()
    posture = qpik.PostureTask(model, cost=1.0)
    a = 4.0
    acc = qpik.AccelerationLimit(model, {"j": a})
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, {"j": 3.0}),
        acc,
    ]
    ctrl = qpik.Controller(model, tasks=[posture], limits=limits, q0=np.zeros(1))
    hi = model.jnt_range[0, 1]

    def move(t: float) -> None:  # far beyond each limit in turn, every 1.5 s
        posture.set_target(np.array([5.0 if int(t / 1.5) % 2 == 0 else -5.0]))

    statuses = _run_checked(ctrl, acc, move, 1500, 0.005)
    assert set(statuses) == {Status.OK}  # the braking bound keeps the problem feasible
    # It got there: within a few ticks' braking distance of the limit.
    ctrl.reset(np.zeros(1))
    posture.set_target(np.array([5.0]))
    for _ in range(400):
        r = ctrl.step(dt=0.005)
    assert hi - r.q[0] < 1e-3
    assert r.q[0] <= hi + TOL


def test_braking_bound_is_only_toward_the_limit() -> None:
    d = np.array([0.0, 1e-6, 0.01, 1.0])
    b = braking_speed(d, np.full(4, 10.0), 0.01, 1.0)
    assert b[0] == 0.0
    assert (np.diff(b) > 0).all()
    np.testing.assert_allclose(b[3], np.sqrt(2 * 10.0 * 1.0) - 0.05)
    np.testing.assert_allclose(b[1], 1e-6 / 0.01)  # one tick from stopping: g d / dt
    assert np.isinf(braking_speed(np.array([0.1]), np.array([np.inf]), 0.01)).all()
    # Away from a limit the joint may move at its full velocity limit.
    model = _hinge(range_deg=170.0)
    posture = qpik.PostureTask(model, cost=1.0)
    posture.set_target(np.array([-2.9]))
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, {"j": 1.0})]
    acc = qpik.AccelerationLimit(model, 1e6)
    ctrl = qpik.Controller(model, tasks=[posture], limits=[*limits, acc], q0=np.array([2.9]))
    r = ctrl.step(dt=0.01)  # at 0.07 rad from the upper limit, moving away from it
    assert r.velocity[0] == pytest.approx(-1.0)


# ------------------------------------------------------------------ v_prev


def _one_joint(a: float = 10.0) -> tuple[qpik.Controller, qpik.PostureTask]:
    model = _hinge(range_deg=170.0)
    posture = qpik.PostureTask(model, cost=1.0)
    posture.set_target(np.array([2.0]))
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, {"j": 2.0}),
        qpik.AccelerationLimit(model, a),
    ]
    return qpik.Controller(model, tasks=[posture], limits=limits, q0=np.zeros(1)), posture


def test_v_prev_is_the_last_command_then_the_synced_velocity_then_zero_after_reset() -> None:
    ctrl, _ = _one_joint()
    dt = 0.01
    v = [ctrl.step(dt=dt).velocity[0] for _ in range(5)]
    np.testing.assert_allclose(v, [0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)
    ctrl.sync(ctrl.q, v=np.array([1.5]))
    assert ctrl.step(dt=dt).velocity[0] == pytest.approx(1.6)
    ctrl.sync(ctrl.q, v=np.array([-1.0]))
    assert ctrl.step(dt=dt).velocity[0] == pytest.approx(-0.9)
    ctrl.sync(ctrl.q)  # without v: the last command stays
    assert ctrl.step(dt=dt).velocity[0] == pytest.approx(-0.8)
    ctrl.reset()
    assert ctrl.step(dt=dt).velocity[0] == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("v", "error", "message"),
    [
        (np.zeros(2), qpik.InvalidInput, r"v has shape \(2,\), expected \(nv=1,\)"),
        (np.array([np.nan]), qpik.InvalidState, r"v\[0\] = nan is not finite"),
        (np.array([np.inf]), qpik.InvalidState, r"v\[0\] = inf is not finite"),
        ("fast", qpik.InvalidInput, "v must be a numeric array"),
    ],
)
def test_sync_rejects_a_bad_velocity_and_changes_nothing(v, error, message) -> None:
    ctrl, _ = _one_joint()
    ctrl.step(dt=0.01)
    q = ctrl.q.copy()
    with pytest.raises(error, match=message):
        ctrl.sync(np.array([0.5]), v=v)
    np.testing.assert_array_equal(ctrl.q, q)
    assert ctrl.step(dt=0.01).velocity[0] == pytest.approx(0.2)  # v_prev untouched


# ------------------------------------------------------------------ the order of giving way


def test_acceleration_gives_way_first_to_a_tighter_velocity_limit() -> None:
    """v_prev beyond the velocity limit (a sync): the acceleration bound gives way, the
    velocity limit holds, the tick says RELAXED and names the joint."""
    ctrl, _ = _one_joint(a=10.0)
    ctrl.sync(ctrl.q, v=np.array([3.5]))  # the velocity limit is 2 rad/s
    r = ctrl.step(dt=0.01)
    assert r.status is Status.RELAXED
    assert "acceleration bound gave way" in r.message
    assert "'j'" in r.message
    assert r.velocity[0] == pytest.approx(2.0)  # pinned at the nearest allowed value
    r = ctrl.step(dt=0.01)  # and from there on within the acceleration bound again
    assert r.status is Status.OK
    assert abs(r.velocity[0] - 2.0) <= 0.1 + TOL


def test_acceleration_gives_way_to_braking_after_a_sync_jump_near_the_limit() -> None:
    """Synced close to the limit while moving fast toward it: braking (and the position
    limit) hold, the acceleration bound gives way."""
    ctrl, _ = _one_joint(a=10.0)
    hi = ctrl.model.jnt_range[0, 1]
    dt = 0.01
    ctrl.sync(np.array([hi - 0.01]), v=np.array([2.0]))
    r = ctrl.step(dt=dt)
    assert r.status is Status.RELAXED
    bound = braking_speed(np.array([0.01]), np.array([10.0]), dt, 0.95)[0]
    assert r.velocity[0] == pytest.approx(bound)
    assert r.velocity[0] < 2.0 - 10.0 * dt  # decelerated harder than the limit allows
    assert r.q[0] <= hi


def test_out_of_range_start_returns_at_the_velocity_limit_position_never_gives_way() -> None:
    ctrl, _ = _one_joint(a=10.0)
    hi = ctrl.model.jnt_range[0, 1]
    ctrl.reset(np.array([hi + 0.2]))
    r = ctrl.step(dt=0.01)
    assert r.status is Status.LIMIT_VIOLATION
    assert r.velocity[0] == pytest.approx(-2.0)  # the box of the return into range
    assert r.q[0] < hi + 0.2


def test_strict_raises_on_a_relaxed_tick() -> None:
    model = _hinge(range_deg=170.0)
    posture = qpik.PostureTask(model, cost=1.0)
    posture.set_target(np.array([2.0]))
    limits = [mink.VelocityLimit(model, {"j": 2.0}), qpik.AccelerationLimit(model, 1.0)]
    ctrl = qpik.Controller(model, tasks=[posture], limits=limits, strict=True)
    ctrl.sync(ctrl.q, v=np.array([3.0]))
    with pytest.raises(qpik.StepFailed, match="RELAXED"):
        ctrl.step(dt=0.01)


# ------------------------------------------------------------------ construction


def test_from_robot_metadata_and_per_joint() -> None:
    robot = qpik.load_robot("panda")
    acc = qpik.AccelerationLimit(robot)
    np.testing.assert_array_equal(acc.max_acceleration, [15, 7.5, 10, 12.5, 15, 20, 20])
    part = qpik.AccelerationLimit(robot.model, {"joint2": 3.0})
    assert part.max_acceleration[1] == 3.0
    assert np.isinf(part.max_acceleration[0])
    arr = qpik.AccelerationLimit(robot.model, np.arange(1.0, 8.0))
    assert arr.joints["joint7"] == 7.0


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (-1.0, "must be positive and finite"),
        (0.0, "must be positive and finite"),
        (float("nan"), "must be positive and finite"),
        (float("inf"), "must be positive and finite"),
        ({"joint9": 1.0}, "no hinge or slide joint 'joint9'"),
        ({"joint1": -2.0}, "joint 'joint1' must be positive"),
        (np.ones(3), r"shape \(3,\), expected \(nv=7,\)"),
        (None, "no acceleration limits in its robot metadata"),
    ],
)
def test_bad_acceleration_raises_at_construction(value, message) -> None:
    model = qpik.load_robot("panda").model
    with pytest.raises(qpik.InvalidLimit, match=message):
        qpik.AccelerationLimit(model, value)


def test_unknown_joint_suggests_a_name() -> None:
    model = qpik.load_robot("panda").model
    with pytest.raises(qpik.InvalidInput, match="did you mean 'joint1'"):
        qpik.AccelerationLimit(model, {"jont1": 1.0})


def test_braking_rows_for_mink() -> None:
    """Used with mink directly, the limit gives the braking bound as rows."""
    model = _hinge()
    acc = qpik.AccelerationLimit(model, 4.0)
    cfg = mink.Configuration(model, np.array([0.4]))
    con = acc.compute_qp_inequalities(cfg, 0.01)
    hi, lo = model.jnt_range[0, 1], model.jnt_range[0, 0]
    expected = braking_speed(np.array([hi - 0.4, 0.4 - lo]), np.full(2, 4.0), 0.01, 0.95)
    np.testing.assert_allclose(con.h, expected * 0.01)
    np.testing.assert_array_equal(con.G[:, 0], [1.0, -1.0])


# ------------------------------------------------------------------ the task


def test_acceleration_task_matches_a_hand_built_qp() -> None:
    """Frame task + posture + AccelerationTask, no limits: the command is the minimizer of
    the QP built by hand in numpy, to 1e-10."""
    robot = qpik.load_robot("panda")
    model = robot.model
    q0 = model.key("home").qpos.copy()
    cost = np.linspace(0.2, 0.8, model.nv)
    frame = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=0)
    posture = qpik.PostureTask(model, cost=0.1)
    smooth = qpik.AccelerationTask(cost)
    ctrl = qpik.Controller(model, tasks=[frame, posture, smooth], limits=[], q0=q0, damping=0.0)
    cfg = mink.Configuration(model, q0)
    T = cfg.get_transform_frame_to_world("tcp", "site")
    frame.set_target(mink.SE3.from_translation(np.array([0.02, -0.01, 0.03])) @ T)
    posture.set_target(q0 + 0.05)
    dt = 0.01
    v_prev = np.linspace(-0.3, 0.4, model.nv)
    ctrl.sync(q0, v=v_prev)
    r = ctrl.step(dt=dt)

    # The same QP by hand: minimize sum of 1/2 |W_i (J_i v + g_i e_i / dt)|^2
    # + 1/2 |c (v - v_prev)|^2 (velocity units).
    J_f = frame.compute_jacobian(cfg)
    e_f = frame.compute_error(cfg)
    w_f = np.concatenate([np.full(3, 1.0), np.full(3, 0.5)])
    e_p = posture.compute_error(cfg)
    w_p = np.full(model.nv, 0.1)
    H = (w_f[:, None] * J_f).T @ (w_f[:, None] * J_f) + np.diag(w_p**2) + np.diag(cost**2)
    g = (w_f**2 * e_f / dt) @ J_f + w_p**2 * e_p / dt - cost**2 * v_prev
    v = np.linalg.solve(H, -g)
    np.testing.assert_allclose(r.velocity, v, rtol=0, atol=1e-10)


def test_acceleration_task_scalar_cost_and_closed_form() -> None:
    """Posture (cost w) + AccelerationTask (cost c) on one joint: v = (w^2 v_p + c^2
    v_prev) / (w^2 + c^2), with v_p the posture's dead-beat velocity."""
    model = _hinge(range_deg=170.0)
    posture = qpik.PostureTask(model, cost=2.0)
    posture.set_target(np.array([0.3]))
    ctrl = qpik.Controller(
        model, tasks=[posture, qpik.AccelerationTask(1.5)], limits=[], damping=0.0
    )
    dt = 0.1
    ctrl.sync(np.zeros(1), v=np.array([-1.0]))
    v = ctrl.step(dt=dt).velocity[0]
    expected = (4.0 * 3.0 + 2.25 * -1.0) / (4.0 + 2.25)
    assert v == pytest.approx(expected, abs=1e-10)


@pytest.mark.parametrize(
    ("cost", "message"),
    [(-1.0, "must be finite and >= 0"), (np.nan, "must be finite and >= 0"), ("a", "numeric")],
)
def test_acceleration_task_bad_cost(cost, message) -> None:
    with pytest.raises(qpik.InvalidInput, match=message):
        qpik.AccelerationTask(cost)


def test_acceleration_task_wrong_size_raises_at_controller_construction() -> None:
    model = _hinge()
    with pytest.raises(qpik.InvalidInput, match=r"expected \(nv=1,\)"):
        qpik.Controller(model, tasks=[qpik.AccelerationTask(np.ones(3))], limits=[])


@settings(max_examples=20, deadline=None)
@given(
    arm=st.integers(0, 40),
    seed=st.integers(0, 2**16),
    dt=st.sampled_from([0.002, 0.005, 0.01, 0.02]),
    a_range=st.tuples(st.floats(0.5, 10.0), st.floats(1.0, 8.0)),
    sync_every=st.integers(7, 60),
    v_scale=st.floats(0.0, 2.5),
    with_velocity_limit=st.booleans(),
)
def test_property_random_targets_syncs_and_limits(
    arm: int,
    seed: int,
    dt: float,
    a_range: tuple[float, float],
    sync_every: int,
    v_scale: float,
    with_velocity_limit: bool,
) -> None:
    """Random arm, random per-joint acceleration limits, control period and limit set, a
    moving target and random syncs (q anywhere inside the range, v up to ``v_scale`` times
    the velocity limit): every tick's command is finite; a moving tick keeps q in range
    and |v| within the velocity limit; an OK (or STUCK) tick also keeps |v - v_prev| <=
    a dt; a tick that does not keep it says so (RELAXED, right after a sync); a tick that
    does not move commands zero."""
    rng = np.random.default_rng(seed)
    sc = random_arm(arm)
    model = sc.model
    lo_a, span = a_range
    acc = qpik.AccelerationLimit(model, rng.uniform(lo_a, lo_a * (1.0 + span), model.nv))
    limits = [*sc.limits, acc] if with_velocity_limit else [sc.limits[0], acc]
    vmax = np.full(model.nv, np.inf)
    if with_velocity_limit:
        vel = sc.limits[1]
        vmax[np.asarray(vel.indices)] = vel.limit
    ctrl = qpik.Controller(model, tasks=sc.tasks, limits=limits, q0=sc.q0)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    v_prev = np.zeros(model.nv)
    synced = False
    for k in range(160):
        sc.move(k * dt)
        if k % sync_every == sync_every - 1:
            q = rng.uniform(lo, hi)
            v_prev = rng.uniform(-v_scale, v_scale, model.nv) * np.where(
                np.isfinite(vmax), vmax, 1.0
            )
            ctrl.sync(q, v=v_prev)
            synced = True
        r = ctrl.step(dt=dt)
        assert np.isfinite(r.velocity).all()
        if r.status.moves:
            assert (np.abs(r.velocity) <= vmax + TOL).all()
            assert (r.q >= lo - TOL).all()
            assert (r.q <= hi + TOL).all()
            if r.status in (Status.OK, Status.STUCK):
                step = np.abs(r.velocity - v_prev) - acc.max_acceleration * dt
                assert step.max() <= TOL, (k, r.status, step.max())
            else:
                assert r.status is Status.RELAXED, (k, r.status, r.message)
                assert synced, (k, r.message)
        else:
            assert np.all(r.velocity == 0.0), (k, r.status)
        synced = False
        v_prev = np.asarray(r.velocity).copy()

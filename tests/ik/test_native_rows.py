"""The constraint rows the tick kernel writes (contacts, support polygon, acceleration
bounds) against the Python they replaced, tick by tick in closed loop, and the
controllers that use them run in one native call."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

import qpik
from qpik import Status
from qpik.ik.problem.support import convex_hull
from qpik.ik.qp.native_rows import CommandBounds
from scenarios import shipped_arm

DT = 0.005


def _reference_rows(ctrl: qpik.Controller, dt: float) -> tuple[np.ndarray, ...]:
    """The contacts' ``A``, ``b`` (``Contact.compute_jacobian``/``compute_error``) and
    the support polygon's ``G``, ``h`` (``compute_qp_inequalities``, velocity units) at
    the controller's current configuration, as the Python path computed them."""
    cfg = ctrl.configuration
    qp = ctrl._binding.qp
    A, b = [], []
    for term, _ in qp._eq_terms:
        c = term.task
        A.append(c.compute_jacobian(cfg))
        b.append(c.compute_error(cfg) * (-c.gain / dt))
    G = h = np.zeros(0)
    if qp._support is not None:
        con = qp._support.compute_qp_inequalities(cfg, dt)
        if con.G is not None:
            G, h = con.G, con.h / dt
    return np.concatenate(A), np.concatenate(b), G, h


@pytest.mark.parametrize("spec", ["humanoid_single_leg", "humanoid_reach"])
def test_contact_and_support_rows_equal_the_python_ones(spec: str) -> None:
    exp = qpik.Experiment(spec)
    ctrl = exp.controller
    n_sup_checked = 0
    for i in range(exp.n_ticks()):
        if i % 7 == 0 and ctrl._binding.qp._contact_rows is not None:
            # The rows of the tick about to run, at the state it starts from.
            ctrl._binding.qp._contact_rows.sync_anchors()
            A_ref, b_ref, G_ref, h_ref = _reference_rows(ctrl, exp.dt)
            rec = exp.tick()
            qp = ctrl._binding.qp
            if qp.A is not None and qp.A.shape == A_ref.shape:
                np.testing.assert_allclose(qp.A, A_ref, rtol=0, atol=1e-12)
                np.testing.assert_allclose(qp.b, b_ref, rtol=0, atol=1e-10)
            if qp._support_rows is not None and len(G_ref):
                n = len(G_ref)
                rows = qp.workspace.G_fixed[-qp._support_rows._hull.shape[0] :]
                hs = qp.workspace.h_fixed[-qp._support_rows._hull.shape[0] :]
                np.testing.assert_allclose(rows[:n], G_ref, rtol=0, atol=1e-12)
                np.testing.assert_allclose(hs[:n], h_ref, rtol=1e-12, atol=1e-12)
                assert np.isinf(hs[n:]).all()
                n_sup_checked += 1
        else:
            rec = exp.tick()
        assert rec.result.status in (Status.OK, Status.STUCK), rec.result.message
    if "single_leg" in spec:
        assert n_sup_checked > 20


def test_contact_specs_run_in_one_native_call() -> None:
    """Contacts and the support polygon keep the controller on the one-call path, also
    after a contact is released and restored (the assembly is rebuilt and rebound)."""
    exp = qpik.Experiment("humanoid_single_leg")
    ctrl = exp.controller
    assert ctrl.one_call
    model = exp.model
    vel = next(lim for lim in ctrl.limits if isinstance(lim, mink.VelocityLimit))
    vmax = np.full(model.nv, np.inf)
    vmax[np.asarray(vel.indices)] = vel.limit
    seen = set()
    for _ in range(exp.n_ticks()):
        rec = exp.tick()
        seen.add(tuple(c.active for c in ctrl.constraints))
        assert ctrl.one_call
        # Releasing and restoring the left contact never commands beyond a limit.
        assert (np.abs(rec.result.velocity) <= vmax + 1e-9).all()
    assert (False, True) in seen
    assert (True, True) in seen


def test_support_polygon_state_follows_the_kernel() -> None:
    """``supported`` and ``vertices`` of the limit are the kernel's polygon, the same as
    :func:`convex_hull` of the active soles."""
    exp = qpik.Experiment("humanoid_single_leg")
    ctrl = exp.controller
    limit = ctrl._binding.qp._support
    assert limit is not None
    for i in range(exp.n_ticks()):
        exp.tick()
        if i % 50:
            continue
        cfg = ctrl.configuration
        # The polygon of the state the tick started from: recompute on the kinematics
        # before the step is not possible after it, so compare hull of soles now with
        # the kernel run on the current state.
        pts = [c.sole_points(cfg) for c in limit.contacts if c.active]
        ref = convex_hull(np.concatenate(pts))
        ctrl._binding.qp.assemble(exp.dt, ctrl.damping)
        np.testing.assert_allclose(limit.vertices, ref, rtol=0, atol=1e-12)
        assert limit.supported == (len(ref) >= 3)


def _panda_near_limits(a: float) -> tuple[qpik.Controller, qpik.Controller, qpik.AccelerationLimit]:
    def make() -> tuple[qpik.Controller, qpik.AccelerationLimit]:
        sc = shipped_arm("panda", amplitude=0.3)
        acc = qpik.AccelerationLimit(sc.robot, a)
        # A target behind the base drives joints into their limits.
        T0 = sc.tasks[0].transform_target_to_world
        sc.tasks[0].set_target(mink.SE3.from_translation(np.array([-0.8, 0.0, 0.0])) @ T0)
        ctrl = qpik.Controller(
            sc.robot,
            tasks=sc.tasks,
            limits=[
                mink.ConfigurationLimit(sc.model),
                mink.VelocityLimit(sc.model, {sc.model.joint(j).name: 2.0 for j in range(7)}),
                acc,
            ],
            q0=sc.q0,
        )
        return ctrl, acc

    native_ctrl, acc = make()
    python_ctrl, _ = make()
    python_ctrl._binding.one_call = False  # the general path: the Python bounds
    return native_ctrl, python_ctrl, acc


def test_acceleration_bounds_equal_the_python_ones() -> None:
    nat, ref, _acc = _panda_near_limits(8.0)
    assert nat.one_call
    assert nat._binding.qp._cmd is not None
    assert nat._binding.qp._cmd.native
    braked = relaxed = 0
    rng = np.random.default_rng(5)
    for i in range(600):
        if i in (150, 400):  # a sync with a measured velocity beyond the limits
            v = rng.uniform(-3.0, 3.0, nat.model.nv)
            nat.sync(nat.q, v=v)
            ref.sync(ref.q, v=v)
        r_nat, r_ref = nat.step(dt=DT), ref.step(dt=DT)
        np.testing.assert_allclose(nat._binding.qp.lb, ref._binding.qp.lb, rtol=0, atol=1e-12)
        np.testing.assert_allclose(nat._binding.qp.ub, ref._binding.qp.ub, rtol=0, atol=1e-12)
        assert r_nat.status is r_ref.status, (i, r_nat.message, r_ref.message)
        assert r_nat.message == r_ref.message
        np.testing.assert_allclose(r_nat.velocity, r_ref.velocity, rtol=0, atol=1e-9)
        relaxed += r_nat.status is Status.RELAXED
        q = nat.q[:7]
        lo, hi = nat.model.jnt_range[:7].T
        braked += bool(np.any(np.minimum(hi - q, q - lo) < 0.05))
    assert relaxed >= 2  # both syncs gave way somewhere
    assert braked > 50  # the braking bound was exercised


def test_command_bounds_python_is_unchanged_for_other_limits() -> None:
    """A limit with its own ``command_bounds`` that is not an AccelerationLimit keeps
    the Python bounds (and the general path)."""

    class Slew(qpik.AccelerationLimit):
        pass

    sc = shipped_arm("panda")
    ctrl = qpik.Controller(sc.robot, tasks=sc.tasks, limits=[Slew(sc.model, 5.0)], q0=sc.q0)
    cmd = ctrl._binding.qp._cmd
    assert isinstance(cmd, CommandBounds)
    assert not cmd.native
    assert not ctrl.one_call
    r = ctrl.step(dt=DT)
    assert np.abs(r.velocity).max() <= 5.0 * DT + 1e-9


def test_non_finite_contact_anchor_holds_with_a_message() -> None:
    exp = qpik.Experiment("humanoid_reach")
    ctrl = exp.controller
    exp.tick()
    contact = ctrl.constraints[0]
    bad = mink.SE3(np.array([1.0, 0.0, 0.0, 0.0, np.nan, 0.0, 0.0]))
    contact.set_anchor(bad)
    q = ctrl.q.copy()
    r = ctrl.step(dt=exp.dt)
    assert r.status is not Status.OK
    assert np.all(r.velocity == 0.0)
    np.testing.assert_array_equal(ctrl.q, q)


def test_tick_set_functions_check_their_arguments() -> None:
    from qpik import _native as native

    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/><site name='s'/></body>"
        "</worldbody></mujoco>"
    )
    d = mujoco.MjData(m)
    tick = native.Tick(m, d, int(mujoco.mjtObj.mjOBJ_SITE), np.zeros(0, dtype=np.intp), False)
    site = int(mujoco.mjtObj.mjOBJ_SITE)
    ids = np.array([0], dtype=np.intp)
    kinds = np.array([site], dtype=np.intp)
    ok = {
        "point": np.array([0], dtype=np.intp),
        "gain": np.ones(1),
        "anchors": np.zeros((1, 7)),
        "A": np.zeros((6, m.nv)),
        "b": np.zeros(6),
        "E": np.zeros(6),
    }
    tick.set_contacts(kinds, ids, **ok)
    with pytest.raises(ValueError, match="out of range"):
        tick.set_contacts(kinds, np.array([3], dtype=np.intp), **ok)
    with pytest.raises(ValueError, match="A has shape"):
        tick.set_contacts(kinds, ids, **{**ok, "A": np.zeros((5, m.nv))})
    with pytest.raises(ValueError, match="kind"):
        tick.set_contacts(np.array([99], dtype=np.intp), ids, **ok)
    with pytest.raises(ValueError, match="a has shape"):
        tick.set_acceleration(np.ones(m.nv + 1), np.zeros(m.nv), 1e-9)
    with pytest.raises(ValueError, match="G has shape"):
        tick.set_support(
            kinds,
            ids,
            np.ones((1, 2)),
            np.ones(1),
            np.zeros(3),
            np.zeros((3, m.nv)),
            np.zeros(4),
            np.zeros((4, 2)),
            np.zeros(2),
        )


def test_body_geom_and_point_contacts_equal_the_python_rows() -> None:
    """Contacts on a body, a geom and a point contact on a site (mixed kinds, 6 + 6 + 3
    rows) with a support polygon of a sole and a point: the kernel's rows equal
    ``Contact.compute_*`` and ``compute_qp_inequalities`` while the hands move."""
    robot = qpik.load_robot("humanoid")
    model = robot.model
    left = qpik.Contact("left_ankle_roll_link", frame_type="body", sole=(0.18, 0.07))
    right = qpik.Contact("right_foot", frame_type="geom", sole=(0.16, 0.06))
    hand = qpik.Contact("left_hand", frame_type="site", point=True, gain=0.5)
    support = qpik.SupportPolygonLimit([left, right, hand], margin=0.01)
    reach = qpik.FrameTask("right_hand", "site", position_cost=1.0, orientation_cost=0.0)
    posture = qpik.PostureTask(model, cost=1e-2)
    q0 = model.key("stand").qpos.copy()
    posture.set_target(q0)
    ctrl = qpik.Controller(
        robot,
        tasks=[reach, posture],
        constraints=[left, right, hand],
        limits=[*qpik.default_limits(model), support],
        q0=q0,
    )
    assert ctrl.one_call
    T0 = ctrl.configuration.get_transform_frame_to_world("right_hand", "site")
    for k in range(120):
        T = mink.SE3.from_translation(
            0.1 * np.array([np.sin(0.05 * k), 0.0, 0.5 * np.cos(0.03 * k)])
        )
        reach.set_target(T @ T0)
        ctrl._binding.qp._contact_rows.sync_anchors()
        A_ref, b_ref, G_ref, h_ref = _reference_rows(ctrl, DT)
        r = ctrl.step(dt=DT)
        assert r.status in (Status.OK, Status.STUCK), r.message
        qp = ctrl._binding.qp
        assert qp.A.shape == (15, model.nv)
        np.testing.assert_allclose(qp.A, A_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qp.b, b_ref, rtol=0, atol=1e-10)
        n = len(G_ref)
        assert n >= 3
        rows = qp._support_rows
        G = qp.workspace.G_fixed[-rows._hull.shape[0] :]
        h = qp.workspace.h_fixed[-rows._hull.shape[0] :]
        np.testing.assert_allclose(G[:n], G_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(h[:n], h_ref, rtol=1e-12, atol=1e-12)
    # The point contact held within the 0.1 mm (gain 0.5: half the drift of a
    # tick's linearization is closed the next tick).
    assert np.abs(qp.constraint_errors()[2]).max() < 1e-4


def test_contact_qps_take_the_range_space_step_and_agree_with_daqp() -> None:
    """The humanoid's contact QPs (two 6-D feet, nothing else active) are solved by
    DenseQP's range-space step alone, with daqp's answer (tight tolerances)."""
    from qpik import _native as native
    from qpik.ik.backends.registry import make_backend

    exp = qpik.Experiment("humanoid_reach")
    nv = exp.model.nv
    solver = native.DenseQP(nv)
    ref = make_backend("daqp", nv, settings={"primal_tol": 1e-12, "dual_tol": 1e-12})
    used = 0
    for k in range(200):
        exp.tick()
        if k % 10:
            continue
        qp = exp.controller._binding.qp
        qp.assemble(exp.dt, exp.controller.damping)
        H, c, lb, ub = (np.array(a) for a in (qp.H, qp.c, qp.lb, qp.ub))
        G = np.array(qp.G) if qp.G is not None else np.zeros((0, nv))
        h = np.array(qp.h) if qp.h is not None else np.zeros(0)
        A, b = np.array(qp.A), np.array(qp.b)
        x = np.zeros(nv)
        assert solver.solve(H, c, lb, ub, G, h, A, b, x) == 0
        used += solver.equality_step
        r = ref.solve(H, c, lb, ub, G if len(G) else None, h if len(h) else None, A, b)
        assert r.found
        assert r.x is not None
        np.testing.assert_allclose(x, r.x, rtol=0, atol=1e-8)
        np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-10)
    assert used == 20

"""The assembler against mink: the assembled QP (mink.build_ik) from the tick kernel, the
velocity box (mink's limits), and the paths of the assembler that run in Python next to
the tick kernel (mixed frame kinds, several posture and damping tasks)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpik
from qpik.ik.problem.problem import Problem
from qpik.ik.qp.assembler import Assembler
from scenarios import all_scenarios

SCENARIOS = all_scenarios()


@pytest.mark.parametrize("name", ["panda", "ur5e", "planar_3link", "humanoid"])
def test_assembled_qp_matches_mink_build_ik(name: str) -> None:
    """H equals mink's P, c * dt mink's q, and the velocity box times dt the tightest of
    mink's joint position and velocity rows, at random in-range configurations."""
    sc = SCENARIOS[name]()
    cfg = mink.Configuration(sc.model, sc.q0)
    qp = Assembler(Problem(cfg, sc.tasks, sc.limits))
    rng = np.random.default_rng(3)
    lo, hi = sc.model.jnt_range[:, 0], sc.model.jnt_range[:, 1]
    dt = 0.01
    for k in range(20):
        q = sc.q0.copy()
        for j in range(sc.model.njnt):
            if sc.model.jnt_limited[j] and sc.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                a = sc.model.jnt_qposadr[j]
                q[a] = rng.uniform(lo[j], hi[j])
        cfg.update(q)
        sc.move(0.1 * k)
        qp.assemble(dt, 1e-12)
        prob = mink.build_ik(cfg, sc.tasks, dt, damping=1e-12, limits=sc.limits)
        scale = max(1.0, float(np.abs(prob.P).max()))
        np.testing.assert_allclose(qp.H, prob.P, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(qp.c * dt, prob.q, rtol=0, atol=1e-12 * scale)
        # mink's joint position and velocity rows (+-1 on one dof) are the box; the
        # floating base's linear rows are qpik's rows.
        ub = np.full(sc.model.nv, np.inf)
        lb = np.full(sc.model.nv, -np.inf)
        for limit in sc.limits:
            con = limit.compute_qp_inequalities(cfg, dt)
            if isinstance(limit, mink.FreeJointVelocityLimit):
                # Its rows are [lin; ang; -lin; -ang]: the linear ones are qpik's rows.
                lin, ang = [0, 1, 2, 6, 7, 8], [3, 4, 5, 9, 10, 11]
                assert qp.G is not None
                assert qp.h is not None
                np.testing.assert_allclose(qp.G, con.G[lin], rtol=0, atol=1e-15)
                np.testing.assert_allclose(qp.h * dt, con.h[lin], rtol=0, atol=1e-12)
                rows = zip(con.G[ang], con.h[ang], strict=True)
            else:
                rows = zip(con.G, con.h, strict=True)
            for row, rhs in rows:
                (i,) = np.flatnonzero(row)
                if row[i] > 0:
                    ub[i] = min(ub[i], rhs / row[i])
                else:
                    lb[i] = max(lb[i], rhs / row[i])
        np.testing.assert_allclose(qp.ub * dt, ub, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qp.lb * dt, lb, rtol=0, atol=1e-12)


def test_non_finite_configuration_is_seen_on_a_floating_base() -> None:
    """A NaN in the floating base's quaternion (not a limited joint) still makes the
    assembly non-finite, so it never reaches a backend."""
    sc = SCENARIOS["humanoid"]()
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    ctrl.step(dt=0.01)
    ctrl.configuration.data.qpos[6] = np.nan  # what the docs forbid: not through sync()
    res = ctrl.step(dt=0.01)
    assert res.status is qpik.Status.INVALID_STATE, res
    assert np.isfinite(res.velocity).all()
    assert np.isfinite(ctrl.q).all()


def test_python_side_terms_match_mink() -> None:
    """Frames of two kinds (only one kind runs in the tick kernel), a CoM task, two
    posture tasks and a damping task (only the first posture's error is computed in the
    kernel) give mink's velocity."""
    robot = qpik.load_robot("humanoid")
    model = robot.model
    q0 = robot.keyframe("stand")
    cfg = mink.Configuration(model, q0)
    hand = mink.FrameTask(robot.end_effectors[0], "site", 1.0, 0.5, lm_damping=0.5)
    pelvis = mink.FrameTask(model.body(1).name, "body", 5.0, 5.0)
    com = mink.ComTask(cost=2.0)
    posture = mink.PostureTask(model, cost=1e-1)
    posture2 = mink.PostureTask(model, cost=3e-2, lm_damping=0.1)
    damping = mink.DampingTask(model, cost=1e-2)
    tasks = [hand, pelvis, com, posture, posture2, damping]
    for t in (hand, pelvis, com, posture):
        t.set_target_from_configuration(cfg)
    posture2.set_target(q0 + 0.0)
    T0 = hand.transform_target_to_world.copy()
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, robot.velocity_limits),
        mink.FreeJointVelocityLimit(model, max_linear_velocity=1.0, max_angular_velocity=3.0),
    ]
    ctrl = qpik.Controller(model, tasks=tasks, limits=limits, q0=q0, damping=1e-12)
    worst = 0.0
    for k in range(150):
        off = 0.1 * np.array([np.sin(0.05 * k), np.cos(0.05 * k) - 1.0, 0.5 * np.sin(0.1 * k)])
        hand.set_target(mink.SE3.from_translation(off) @ T0)
        cfg.update(np.array(ctrl.q))
        v_mink = mink.solve_ik(cfg, tasks, 0.01, "daqp", damping=1e-12, limits=limits)
        res = ctrl.step(dt=0.01)
        assert res.status is qpik.Status.OK, res.message
        worst = max(worst, float(np.abs(res.velocity - v_mink).max()))
    assert worst < 1e-10, worst  # the README: about 1e-11 rad/s


def test_task_errors_are_snapshots() -> None:
    """A result's task errors are those of its own tick (later ticks do not change them),
    read-only, and equal mink's errors at the tick's start configuration."""
    sc = SCENARIOS["humanoid"]()
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    cfg = mink.Configuration(sc.model)
    results = []
    refs = []
    for k in range(5):
        sc.move(0.2 * k)
        cfg.update(np.array(ctrl.q))
        refs.append([np.array(t.compute_error(cfg)) for t in sc.tasks])
        results.append(ctrl.step(dt=0.01))
    for res, ref in zip(results, refs, strict=True):
        assert len(res.task_errors) == len(sc.tasks)
        for e, r in zip(res.task_errors, ref, strict=True):
            assert not e.flags.writeable
            if e.shape == r.shape:
                np.testing.assert_allclose(e, r, rtol=0, atol=1e-12)
            else:  # posture: mink's error has nv entries with the base zeroed, as ours
                raise AssertionError((e.shape, r.shape))


@pytest.fixture(scope="module")
def humanoid_qp():
    sc = SCENARIOS["humanoid"]()
    cfg = mink.Configuration(sc.model, sc.q0)
    qp = Assembler(Problem(cfg, sc.tasks, sc.limits))
    return sc, cfg, qp


_costs = st.lists(st.sampled_from([0.0, 1e-3, 0.5, 1.0, 10.0, 250.0]), min_size=6, max_size=6)


@settings(max_examples=60, deadline=None, database=None)
@given(
    frame_costs=st.lists(_costs, min_size=4, max_size=4),
    gains=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6),
    lms=st.lists(st.sampled_from([0.0, 1e-3, 0.1, 1.0, 5.0]), min_size=6, max_size=6),
    com_cost=st.sampled_from([0.0, 1.0, 10.0]),
    posture_cost=st.sampled_from([0.0, 1e-2, 1.0]),
    dq=st.lists(st.floats(-0.3, 0.3), min_size=35, max_size=35),
    t=st.floats(0.0, 10.0),
    dt=st.sampled_from([1e-3, 5e-3, 0.02, 0.1]),
)
def test_kernel_qp_matches_mink_for_any_costs(
    humanoid_qp, frame_costs, gains, lms, com_cost, posture_cost, dq, t, dt
) -> None:
    """For any costs (zeros included), gains, LM dampings, period and configuration, the
    kernel's H and c * dt equal mink.build_ik's on the humanoid (4 frames, CoM,
    posture, floating base)."""
    sc, cfg, qp = humanoid_qp
    frames = [task for task in sc.tasks if isinstance(task, mink.FrameTask)]
    com = next(task for task in sc.tasks if isinstance(task, mink.ComTask))
    posture = next(task for task in sc.tasks if isinstance(task, mink.PostureTask))
    for task, cost, gain, lm in zip(frames, frame_costs, gains, lms, strict=False):
        task.set_position_cost(cost[:3])
        task.set_orientation_cost(cost[3:])
        task.gain, task.lm_damping = gain, lm
    com.set_cost(com_cost)
    com.gain, com.lm_damping = gains[4], lms[4]
    posture.set_cost(posture_cost)
    posture.gain, posture.lm_damping = gains[5], lms[5]
    q = sc.q0.copy()
    mujoco.mj_integratePos(sc.model, q, np.asarray(dq), 1.0)
    lo, hi = sc.model.jnt_range[1:, 0], sc.model.jnt_range[1:, 1]
    q[7:] = np.clip(q[7:], lo, hi)
    cfg.update(q)
    sc.move(t)
    qp.assemble(dt, 1e-12)
    prob = mink.build_ik(cfg, sc.tasks, dt, damping=1e-12, limits=sc.limits)
    scale = max(1.0, float(np.abs(prob.P).max()))
    np.testing.assert_allclose(qp.H, prob.P, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(qp.c * dt, prob.q, rtol=0, atol=1e-11 * scale)

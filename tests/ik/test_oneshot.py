"""qpik.solve_ik as a drop-in for mink.solve_ik: signature, meaning, exceptions, cache."""

from __future__ import annotations

import gc
import weakref

import mink
import numpy as np
import pytest

import qpik
from qpik.ik.solve import oneshot
from scenarios import shipped_arm, shipped_humanoid

BACKENDS = [b.value for b in qpik.available_backends()]
DT = 0.01


@pytest.fixture
def panda():
    sc = shipped_arm("panda")
    sc.move(0.3)
    return sc, mink.Configuration(sc.model, sc.q0)


def test_positional_call_as_in_mink(panda) -> None:
    sc, cfg = panda
    v = qpik.solve_ik(cfg, sc.tasks, DT, "daqp", 1e-3)
    v_mink = mink.solve_ik(cfg, sc.tasks, DT, "daqp", 1e-3)
    np.testing.assert_allclose(v, v_mink, rtol=0, atol=1e-10)


def test_keyword_call_and_solver_by_keyword(panda) -> None:
    sc, cfg = panda
    v = qpik.solve_ik(cfg, sc.tasks, DT, solver="daqp", damping=1e-12, limits=sc.limits)
    v_mink = mink.solve_ik(cfg, sc.tasks, DT, solver="daqp", damping=1e-12, limits=sc.limits)
    np.testing.assert_allclose(v, v_mink, rtol=0, atol=1e-10)


def test_limits_none_is_minks_configuration_limit() -> None:
    # A far target: only the position limit acts (mink's default), no velocity bound.
    sc = shipped_arm("panda")
    cfg = mink.Configuration(sc.model, sc.q0)
    sc.tasks[0].set_target(mink.SE3.from_translation(np.array([3.0, 2.0, 1.0])))
    v = qpik.solve_ik(cfg, sc.tasks, DT, "daqp")
    v_mink = mink.solve_ik(cfg, sc.tasks, DT, "daqp")
    assert np.abs(v_mink).max() > 10.0  # no velocity limit in mink's default
    np.testing.assert_allclose(v, v_mink, rtol=0, atol=1e-10 * max(1.0, np.abs(v_mink).max()))


@pytest.mark.parametrize("solver", BACKENDS)
def test_no_limits_on_every_backend(panda, solver: str) -> None:
    sc, cfg = panda
    v = qpik.solve_ik(cfg, sc.tasks, DT, solver, limits=[])
    v_ref = mink.solve_ik(cfg, sc.tasks, DT, "daqp", limits=[])
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-6)


@pytest.mark.parametrize("solver", BACKENDS)
def test_quadprog_and_others_without_any_constraint(solver: str) -> None:
    # Backend level: no bounds, no rows (quadprog used to raise IndexError).
    backend = qpik.make_backend(solver, 2)
    inf = np.full(2, np.inf)
    res = backend.solve(np.eye(2), np.array([1.0, -2.0]), -inf, inf)
    assert res.found
    np.testing.assert_allclose(res.x, [-1.0, 2.0], atol=1e-6)


def test_kwargs_are_backend_settings(panda) -> None:
    sc, cfg = panda
    v = qpik.solve_ik(cfg, sc.tasks, DT, "osqp", limits=sc.limits, eps_abs=1e-9, eps_rel=1e-9)
    v_ref = mink.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits)
    np.testing.assert_allclose(v, v_ref, atol=1e-5)
    # qpsolvers' own no-op arguments are accepted.
    qpik.solve_ik(cfg, sc.tasks, DT, "daqp", verbose=False, initvals=None)
    with pytest.raises(qpik.BackendConfigError, match=r"bogus.*Valid settings: .*eps_abs"):
        qpik.solve_ik(cfg, sc.tasks, DT, "osqp", bogus=3)


def test_empty_tasks_give_zero_velocity(panda) -> None:
    _, cfg = panda
    v = qpik.solve_ik(cfg, [], DT, "daqp")
    np.testing.assert_array_equal(v, mink.solve_ik(cfg, [], DT, "daqp"))
    assert np.abs(v).max() == 0.0


def _outside(sc) -> mink.Configuration:
    q = sc.q0.copy()
    q[0] = sc.model.jnt_range[0, 1] + 0.05
    return mink.Configuration(sc.model, q)


def test_safety_break_raises_qpik_and_mink_exception() -> None:
    sc = shipped_arm("panda")
    cfg = _outside(sc)
    with pytest.raises(mink.NotWithinConfigurationLimits):
        qpik.solve_ik(cfg, sc.tasks, DT, "daqp", safety_break=True)
    with pytest.raises(qpik.NotWithinLimits, match="joint1"):
        qpik.solve_ik(cfg, sc.tasks, DT, "daqp", 1e-12, True)
    # Without it, the position limit brings the joint back, as in mink.
    v = qpik.solve_ik(cfg, sc.tasks, DT, "daqp", safety_break=False)
    v_mink = mink.solve_ik(cfg, sc.tasks, DT, "daqp", safety_break=False)
    np.testing.assert_allclose(v, v_mink, rtol=0, atol=1e-9)
    assert v[0] < 0.0


class _Impossible(mink.Limit):
    """Rows no velocity satisfies: v_0 <= -1 and -v_0 <= -1."""

    def __init__(self, nv: int) -> None:
        self.nv = nv

    def compute_qp_inequalities(self, configuration, dt):
        G = np.zeros((2, self.nv))
        G[0, 0], G[1, 0] = 1.0, -1.0
        return mink.limits.Constraint(G=G, h=np.array([-dt, -dt]))


def test_failure_is_caught_as_mink_no_solution_found() -> None:
    sc = shipped_arm("panda")
    cfg = mink.Configuration(sc.model, sc.q0)
    limits = [mink.ConfigurationLimit(sc.model), _Impossible(sc.model.nv)]
    with pytest.raises(mink.NoSolutionFound):
        mink.solve_ik(cfg, sc.tasks, DT, "daqp", limits=limits)
    with pytest.raises(mink.NoSolutionFound, match="daqp") as info:
        qpik.solve_ik(cfg, sc.tasks, DT, "daqp", limits=limits)
    assert isinstance(info.value, qpik.StepFailed)
    assert isinstance(info.value, qpik.QpikError)


def test_exceptions_derive_from_minks() -> None:
    assert issubclass(qpik.StepFailed, mink.NoSolutionFound)
    assert issubclass(qpik.NotWithinLimits, mink.NotWithinConfigurationLimits)
    assert issubclass(qpik.InvalidTarget, mink.exceptions.InvalidTarget)
    assert issubclass(qpik.FrameNotFound, mink.InvalidFrame)
    assert issubclass(qpik.InvalidLimit, mink.exceptions.LimitDefinitionError)
    for cls in (qpik.StepFailed, qpik.NotWithinLimits, qpik.InvalidTarget, qpik.FrameNotFound):
        assert issubclass(cls, qpik.QpikError)
    err = qpik.StepFailed("boom", result=1)
    assert str(err) == "boom"
    assert err.result == 1


def test_free_joint_limits_and_equality_constraints_match_mink() -> None:
    sc = shipped_humanoid()
    cfg = mink.Configuration(sc.model, sc.q0)
    feet = [t for t in sc.tasks if isinstance(t, mink.FrameTask)][:2]
    others = [t for t in sc.tasks if t not in feet]
    for k in range(20):
        sc.move(k * DT)
        v = qpik.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits)
        v_mink = mink.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits)
        np.testing.assert_allclose(v, v_mink, rtol=0, atol=1e-10)
        v = qpik.solve_ik(cfg, others, DT, "daqp", limits=sc.limits, constraints=feet)
        v_mink = mink.solve_ik(cfg, others, DT, "daqp", limits=sc.limits, constraints=feet)
        np.testing.assert_allclose(v, v_mink, rtol=0, atol=1e-8)
        cfg.integrate_inplace(v_mink, DT)


def test_300_tick_loop_matches_mink_and_reuses_one_problem() -> None:
    sc = shipped_arm("panda")
    cfg = mink.Configuration(sc.model, sc.q0)
    worst = 0.0
    for k in range(300):
        sc.move(k * DT)
        v = qpik.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits)
        v_mink = mink.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits)
        worst = max(worst, float(np.abs(v - v_mink).max()))
        cfg.integrate_inplace(v_mink, DT)
    assert worst < 1e-10
    assert oneshot.cache_size(cfg) == 1


def test_changes_are_detected_and_rebuilt(panda) -> None:
    sc, cfg = panda
    ref = mink.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits)
    np.testing.assert_allclose(qpik.solve_ik(cfg, sc.tasks, DT, limits=sc.limits), ref, atol=1e-10)
    # Another damping, task list, limit set, solver: each its own problem, each right.
    for damping in (1e-3, 1.0):
        v = qpik.solve_ik(cfg, sc.tasks, DT, "daqp", damping, limits=sc.limits)
        v_mink = mink.solve_ik(cfg, sc.tasks, DT, "daqp", damping, limits=sc.limits)
        np.testing.assert_allclose(v, v_mink, atol=1e-10)
    v = qpik.solve_ik(cfg, sc.tasks[:1], DT, "daqp", limits=sc.limits[:1])
    np.testing.assert_allclose(
        v, mink.solve_ik(cfg, sc.tasks[:1], DT, "daqp", limits=sc.limits[:1]), atol=1e-10
    )
    assert oneshot.cache_size(cfg) == oneshot.CACHE_SIZE  # 4 distinct problems
    v = qpik.solve_ik(cfg, sc.tasks, DT, "quadprog", limits=sc.limits)
    np.testing.assert_allclose(v, ref, atol=1e-9)
    assert oneshot.cache_size(cfg) == oneshot.CACHE_SIZE  # bounded (LRU)
    # A new target on a cached task is read on the next call.
    sc.move(0.9)
    v = qpik.solve_ik(cfg, sc.tasks, DT, "quadprog", limits=sc.limits)
    np.testing.assert_allclose(
        v, mink.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits), atol=1e-9
    )


def test_no_leak_when_tasks_are_created_in_a_loop() -> None:
    sc = shipped_arm("panda")
    cfg = mink.Configuration(sc.model, sc.q0)
    refs = []
    for _ in range(30):
        task = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0)
        task.set_target_from_configuration(cfg)
        qpik.solve_ik(cfg, [task], DT, "daqp")
        refs.append(weakref.ref(task))
    del task
    gc.collect()
    alive = sum(r() is not None for r in refs)
    assert alive <= oneshot.CACHE_SIZE
    assert oneshot.cache_size(cfg) <= oneshot.CACHE_SIZE
    # Dropping the configuration drops its problems.
    cfg_ref = weakref.ref(cfg)
    del cfg
    gc.collect()
    assert cfg_ref() is None
    assert sum(r() is not None for r in refs) == 0


def test_the_configuration_is_not_modified(panda) -> None:
    sc, cfg = panda
    q = cfg.q.copy()
    xpos = cfg.data.site_xpos.copy()
    qpik.solve_ik(cfg, sc.tasks, DT, "daqp", limits=sc.limits)
    np.testing.assert_array_equal(cfg.q, q)
    np.testing.assert_array_equal(cfg.data.site_xpos, xpos)


def test_bad_arguments_raise_qpik_errors(panda) -> None:
    sc, cfg = panda
    with pytest.raises(qpik.InvalidInput, match="dt"):
        qpik.solve_ik(cfg, sc.tasks, 0.0, "daqp")
    with pytest.raises(qpik.InvalidInput, match="damping"):
        qpik.solve_ik(cfg, sc.tasks, DT, "daqp", -1.0)
    with pytest.raises(qpik.BackendUnavailable):
        qpik.solve_ik(cfg, sc.tasks, DT, "nope")


def test_controller_from_a_mink_configuration_starts_at_its_q() -> None:
    sc = shipped_arm("panda")
    q = sc.q0.copy()
    q[1] += 0.2
    cfg = mink.Configuration(sc.model, q)
    ctrl = qpik.Controller(cfg, tasks=sc.tasks, limits=sc.limits)
    np.testing.assert_array_equal(ctrl.q, q)
    assert ctrl.model is sc.model
    ctrl.step(dt=DT)
    np.testing.assert_array_equal(cfg.q, q)  # the given configuration is not written
    ctrl = qpik.Controller(cfg, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    np.testing.assert_array_equal(ctrl.q, sc.q0)  # q0 wins

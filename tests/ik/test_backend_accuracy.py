"""Every backend within 1e-6 rad/s of daqp on robots no default was tuned on.

Random serial arms from random DH tables (3 to 8 joints, revolute and prismatic, random
limits, link lengths, task costs and targets; MJCF written by ``dh_arms``), each run as a
closed loop where every backend solves the very same tick as daqp; and the exact
refinement of the iterative backends on its own, against the exact solution.
"""

from __future__ import annotations

import mink
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpik
from dh_arms import random_arm
from qpik.ik.backends.refine import refine

OTHERS = [b.value for b in qpik.available_backends() if b.value != "daqp"]
TOL = 1e-6  # [rad/s]


def _arm_loop(seed: int, ticks: int = 120) -> dict[str, float]:
    """Largest |v_backend - v_daqp| [rad/s] per backend over a closed loop on a random arm."""
    sc = random_arm(seed)
    kw = {"tasks": sc.tasks, "limits": sc.limits, "q0": sc.q0}
    ref = qpik.Controller(sc.model, solver="daqp", **kw)
    ctrls = {b: qpik.Controller(sc.model, solver=b, **kw) for b in OTHERS}
    worst = dict.fromkeys(OTHERS, 0.0)
    for k in range(ticks):
        sc.move(0.01 * k)
        q = np.array(ref.q)
        for ctrl in ctrls.values():
            ctrl.sync(q)
        expected = ref.step(dt=0.01)
        assert expected.status.moves, expected.message
        for name, ctrl in ctrls.items():
            got = ctrl.step(dt=0.01)
            assert got.status.moves, (name, got.message)
            worst[name] = max(worst[name], float(np.abs(got.velocity - expected.velocity).max()))
    return worst


@pytest.mark.parametrize("seed", [2, 3, 23, 27, 6101])
def test_backends_match_daqp_on_random_arms(seed: int) -> None:
    """Arms where, without the exact refinement (``settings={"refine": False}``), osqp
    missed by 4.5e-4 (seed 2) and 2.1e-6 (23) and proxqp by 1.0e-5 (2), 9.7e-6 (3) and
    1.5e-6 (27) rad/s over these 120 ticks; and where osqp stops at its iteration limit
    (6101, cond(H) 2e6), which qpik read as a failure until its status values were mapped
    by name (osqp 1.0 renumbered them) and the refinement ran on the last iterate."""
    worst = _arm_loop(seed)
    assert all(v <= TOL for v in worst.values()), worst


@pytest.mark.slow
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
def test_backends_match_daqp_on_random_arms_property(seed: int) -> None:
    worst = _arm_loop(seed, ticks=60)
    assert all(v <= TOL for v in worst.values()), (seed, worst)


@pytest.mark.parametrize("name", ["planar_2link", "planar_3link", "panda", "ur5e", "humanoid"])
def test_backends_match_daqp_on_shipped_robots(name: str) -> None:
    from scenarios import all_scenarios

    sc = all_scenarios()[name]()
    # The reference is daqp itself (the default solver is native, which is among OTHERS).
    ref = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0, solver="daqp")
    assert ref.solver == "daqp"
    ctrls = {
        b: qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0, solver=b)
        for b in OTHERS
    }
    worst = dict.fromkeys(OTHERS, 0.0)
    for k in range(150):
        sc.move(0.01 * k)
        q = np.array(ref.q)
        for ctrl in ctrls.values():
            ctrl.sync(q)
        expected = ref.step(dt=0.01)
        for b, ctrl in ctrls.items():
            got = ctrl.step(dt=0.01)
            worst[b] = max(worst[b], float(np.abs(got.velocity - expected.velocity).max()))
    assert all(v <= TOL for v in worst.values()), worst


# ----------------------------------------------------------------------- refine() alone


def _random_qp(rng: np.random.Generator, n: int, m: int, p: int) -> dict[str, np.ndarray]:
    M = rng.standard_normal((n + 3, n))
    H = M.T @ M + 1e-6 * np.eye(n)  # ill-conditioned on purpose (lambda_min ~ 1e-6)
    c = rng.standard_normal(n)
    lb, ub = -rng.uniform(0.05, 1.0, n), rng.uniform(0.05, 1.0, n)
    qp: dict[str, np.ndarray] = {"H": H, "c": c, "lb": lb, "ub": ub}
    if m:
        qp["G"], qp["h"] = rng.standard_normal((m, n)), rng.uniform(0.0, 0.5, m)
    if p:
        qp["A"], qp["b"] = rng.standard_normal((p, n)), np.zeros(p)
    return qp


def _exact(qp: dict[str, np.ndarray]) -> np.ndarray:
    backend = qpik.make_backend("quadprog", qp["c"].shape[0])
    res = backend.solve(
        qp["H"], qp["c"], qp["lb"], qp["ub"], qp.get("G"), qp.get("h"), qp.get("A"), qp.get("b")
    )
    assert res.found
    assert res.x is not None
    return res.x


def _refine(qp: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray | None:
    return refine(
        qp["H"], qp["c"], qp["lb"], qp["ub"], qp.get("G"), qp.get("h"), qp.get("A"), qp.get("b"), x
    )


@pytest.mark.parametrize(("m", "p"), [(0, 0), (4, 0), (0, 2), (5, 2)])
def test_refine_recovers_the_exact_solution_from_a_loose_one(m: int, p: int) -> None:
    """From the exact solution perturbed by 1e-7 (a loose iterative answer), refine gives
    the exact one; from a perturbation of 1e-3 (a wrong active-set guess) it either gives
    the exact one or gives up, never a wrong answer."""
    rng = np.random.default_rng(m * 10 + p)
    confirmed = 0
    for _ in range(60):
        n = int(rng.integers(2, 20))
        qp = _random_qp(rng, n, m, p)
        x_star = _exact(qp)
        x = _refine(qp, x_star + 1e-7 * rng.standard_normal(n))
        assert x is not None
        np.testing.assert_allclose(x, x_star, atol=1e-9)
        x = _refine(qp, x_star + 1e-3 * rng.standard_normal(n))
        if x is not None:
            confirmed += 1
            np.testing.assert_allclose(x, x_star, atol=1e-9)
    assert confirmed >= 30  # the active-set corrections work, not just the first guess


def test_refine_gives_up_on_non_finite_or_singular_input() -> None:
    qp = _random_qp(np.random.default_rng(0), 4, 0, 0)
    assert _refine(qp, np.full(4, np.nan)) is None
    singular = dict(qp, H=np.zeros((4, 4)), c=np.zeros(4))
    assert _refine(singular, np.zeros(4)) is None


@pytest.mark.parametrize("solver", [b.value for b in qpik.available_backends()])
def test_step_result_reports_the_backends_residuals(solver: str) -> None:
    """osqp and proxqp report their own primal and dual residuals (and whether the answer
    was refined); the active-set backends have none to report."""
    robot = qpik.load_robot("panda")
    task = qpik.FrameTask("tcp", "site", 1.0, 1.0)
    posture = qpik.PostureTask(robot.model, cost=1e-2)
    ctrl = qpik.Controller(robot, tasks=[task, posture], q0=robot.keyframe("home"), solver=solver)
    posture.set_target_from_configuration(ctrl.configuration)
    T = ctrl.configuration.get_transform_frame_to_world("tcp", "site")
    task.set_target(mink.SE3.from_translation(np.array([0.05, 0.02, -0.03])) @ T)
    res = ctrl.step(dt=0.01)
    assert res.status is qpik.Status.OK
    if solver in ("osqp", "proxqp"):
        assert res.primal_residual is not None
        assert res.dual_residual is not None
        assert 0.0 <= res.primal_residual < 1e-6
        assert 0.0 <= res.dual_residual < 1e-6
        assert res.backend_info["refined"] is True
    else:
        assert res.primal_residual is None
        assert res.dual_residual is None

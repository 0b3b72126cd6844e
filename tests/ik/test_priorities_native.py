"""Strict priority levels in one native call (``qpik._native.Levels``,
``src/native/hierarchy.cpp``): against the numpy reference of the same lexicographic QPs
on random problems, against the general path (``qpik.ik.control.hierarchy`` with the backend
chain) on shipped robots, the regression of a feasible level reported infeasible at a
degenerate vertex, and when the native call is used."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mink
import numpy as np
import pytest

import qpik
from qpik.ik.control.hierarchy import _row_basis

native = pytest.importorskip("qpik._native")

DT = 0.004
DATA = Path(__file__).parent / "data"


def _reference(
    W: np.ndarray,
    r: np.ndarray,
    levels: list[np.ndarray],
    D2: np.ndarray,
    CD: np.ndarray,
    mu: float,
    box: tuple[np.ndarray, np.ndarray],
    rows: tuple[np.ndarray, np.ndarray],
    eq: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, list[float]]:
    """The lexicographic solve written out in numpy (``H = F'F`` formed, the equality
    basis by SVD, ``DenseQP.solve`` per level), as ``qpik.ik.control.hierarchy`` does."""
    nv = W.shape[1]
    lb, ub = box
    G, h = rows
    A, b = eq
    qp = native.DenseQP(nv)
    stack = [A] if len(A) else []
    v = np.zeros(nv)
    F = [np.vstack([W[R], np.diag(np.sqrt(D2[k]))[D2[k] > 0]]) for k, R in enumerate(levels)]
    for k, R in enumerate(levels):
        H = W[R].T @ W[R] + np.diag(D2[k] + mu)
        c = r[R] @ W[R] + CD[k]
        Aeq, beq = A, b
        if k:
            stack.append(F[k - 1])
            Q = _row_basis(np.vstack(stack))
            if Q.shape[0] >= nv:
                break
            Aeq, beq = np.ascontiguousarray(Q), Q @ v
        x = np.zeros(nv)
        assert qp.solve(H, c, lb, ub, G, h, Aeq, beq, x) == 0
        v = np.clip(x, lb, ub)
    res = []
    for k, R in enumerate(levels):
        on = D2[k] > 0
        e = np.concatenate(
            [W[R] @ v + r[R], np.sqrt(D2[k][on]) * v[on] + CD[k][on] / np.sqrt(D2[k][on])]
        )
        res.append(float(np.linalg.norm(e)))
    return v, res


@pytest.mark.parametrize("seed", range(40))
def test_native_levels_match_the_numpy_reference(seed: int) -> None:
    """Random problems (1-4 levels, rows shared out at random, a diagonal term on some
    levels, velocity bounds that bind, inequality rows, equality rows): the native call's
    command and residuals equal the numpy reference to 1e-8."""
    rng = np.random.default_rng(seed)
    nv = int(rng.integers(3, 14))
    L = int(rng.integers(1, 5))
    k = int(rng.integers(1, 2 * nv))
    W = rng.standard_normal((k, nv)) * (rng.random((k, nv)) < 0.7)
    r = 3.0 * rng.standard_normal(k)
    level_of = rng.integers(0, L, k)
    levels = [np.flatnonzero(level_of == j).astype(np.int64) for j in range(L)]
    D2, CD = np.zeros((L, nv)), np.zeros((L, nv))
    for j in range(L):
        if rng.random() < 0.4:
            D2[j] = rng.uniform(0.1, 1.0, nv) * (rng.random(nv) < 0.8)
            CD[j] = rng.standard_normal(nv) * (D2[j] > 0)
    lb, ub = -rng.uniform(0.5, 2.0, nv), rng.uniform(0.5, 2.0, nv)
    m = int(rng.integers(0, 3))
    G = rng.standard_normal((m, nv))
    h = rng.uniform(0.5, 2.0, m)
    p = int(rng.integers(0, min(3, nv - 1)))
    A = rng.standard_normal((p, nv))
    b = A @ rng.uniform(0.2 * lb, 0.2 * ub) if p else np.zeros(0)
    if p and (G @ np.linalg.lstsq(A, b, rcond=None)[0] > h).any():
        G, h = np.zeros((0, nv)), np.zeros(0)  # keep the problem feasible
    mu = 1e-3
    v_ref, res_ref = _reference(W, r, levels, D2, CD, mu, (lb, ub), (G, h), (A, b))

    lv = native.Levels(nv, L)
    v, res = np.zeros(nv), np.zeros(L)
    rows = np.concatenate(levels).astype(np.int64)
    offsets = np.cumsum([0, *(len(x) for x in levels)]).astype(np.int64)
    lv.bind(
        W, r, rows, offsets, list(D2), list(CD), lb, ub, G, h, np.ascontiguousarray(A), b, v, res
    )
    code, level, *_ = lv.run(mu, 0, 1e-6)
    assert (code, level) == (0, -1)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(res, res_ref, rtol=0, atol=1e-8)
    assert np.all(v >= lb)
    assert np.all(v <= ub)
    # From level 1 with level 0's command given: the same lower levels.
    if L > 1:
        v0, _ = _reference(W, r, levels[:1], D2[:1], CD[:1], mu, (lb, ub), (G, h), (A, b))
        v[:] = v0
        assert lv.run(mu, 1, 1e-6)[0] == 0
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-8)


def test_levels_binding_checks_its_arrays() -> None:
    """Shapes, row indices and the order of operations are checked before native code
    reads anything; arrays are taken without conversion."""
    lv = native.Levels(3, 2)
    z3, z0 = np.zeros(3), np.zeros((0, 3))
    good: dict[str, Any] = {
        "W": np.zeros((2, 3)),
        "r": np.zeros(2),
        "rows": np.array([0, 1], dtype=np.int64),
        "offsets": np.array([0, 1, 2], dtype=np.int64),
        "D2": [z3, z3],
        "CD": [z3, z3],
        "lb": -np.ones(3),
        "ub": np.ones(3),
        "G": z0,
        "h": np.zeros(0),
        "A": z0,
        "b": np.zeros(0),
        "v": np.zeros(3),
        "residuals": np.zeros(2),
    }
    with pytest.raises(ValueError, match=r"before Levels\.bind"):
        lv.run(1e-9, 0, 1e-6)
    for key, bad, err in [
        ("rows", np.array([0, 5], dtype=np.int64), ValueError),
        ("offsets", np.array([0, 2, 1], dtype=np.int64), ValueError),
        ("D2", [z3], ValueError),
        ("CD", [z3, np.zeros(3, dtype=np.float32)], TypeError),
        ("lb", np.zeros(4), ValueError),
        ("W", np.zeros((2, 3), dtype=np.float32), TypeError),
    ]:
        with pytest.raises(err):
            lv.bind(**{**good, key: bad})
    lv.bind(**good)
    with pytest.raises(ValueError, match="start"):
        lv.run(1e-9, 2, 1e-6)
    assert lv.run(1e-9, 0, 1e-6)[0] == 0


def _ctl_pair(make: Any) -> tuple[qpik.Controller, qpik.Controller]:
    """Two identical controllers: the native levels call and the general path."""
    a, b = make(), make()
    assert a._binding.hierarchy is not None
    assert a._binding.hierarchy.native
    b._binding.hierarchy._native = None
    return a, b


@pytest.mark.parametrize(("name", "seed"), [("panda", 1), ("panda", 2), ("ur5e", 3)])
def test_native_and_general_paths_agree_on_arms(name: str, seed: int) -> None:
    """Position at 0, orientation at 1, posture at 2 with the default limits, from random
    configurations towards moving targets: both paths command the same velocities
    (1e-8 rad/s) and report the same residuals, tick after tick."""
    robot = qpik.load_robot(name)
    m = robot.model
    rng = np.random.default_rng(seed)
    lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
    q0 = lo + (0.2 + 0.6 * rng.random(m.nq)) * (hi - lo)
    frame = "tcp" if name == "panda" else robot.end_effectors[0]
    turn = mink.SO3.exp(0.05 * rng.standard_normal(3))
    q_post = q0 + 0.05 * rng.standard_normal(m.nq)
    tasks: list[Any] = []

    def make() -> qpik.Controller:
        pos = qpik.FrameTask(frame, "site", position_cost=1.0, orientation_cost=0.0)
        ori = qpik.FrameTask(frame, "site", position_cost=0.0, orientation_cost=1.0)
        post = qpik.PostureTask(m, cost=0.5)
        ctl = qpik.Controller(robot, tasks=[[pos], [ori], [post]], q0=q0)
        T = ctl.configuration.get_transform_frame_to_world(frame, "site")
        ori.set_target(mink.SE3.from_rotation(turn @ T.rotation()))
        post.set_target(q_post)
        tasks.append((pos, T))
        return ctl

    a, b = _ctl_pair(make)
    (pos_a, T), (pos_b, _) = tasks
    for i in range(60):
        d = 0.1 * np.array([np.cos(0.05 * i) - 1.0, np.sin(0.05 * i), 0.02 * i])
        for pos in (pos_a, pos_b):
            pos.set_target(mink.SE3.from_translation(T.translation() + d))
        b.sync(a.q)  # the same state: each tick compared, no drift between the two
        ra, rb = a.step(dt=DT), b.step(dt=DT)
        assert ra.status is rb.status is qpik.Status.OK, (ra.message, rb.message)
        np.testing.assert_allclose(ra.velocity, rb.velocity, rtol=0, atol=1e-8)
        np.testing.assert_allclose(ra.level_residuals, rb.level_residuals, rtol=1e-9, atol=1e-8)


def test_native_and_general_paths_agree_on_the_humanoid() -> None:
    """Feet exact, CoM at 0, hands on circles at 1, posture at 2 (the tasks' default
    Levenberg-Marquardt damping): both paths agree to 1e-8 (relative) on 100 ticks."""
    robot = qpik.load_robot("humanoid")
    m = robot.model
    q0 = m.key("stand").qpos.copy()
    hands: list[list[Any]] = []

    def make() -> qpik.Controller:
        feet = [
            qpik.FrameTask(f, "site", position_cost=1.0, orientation_cost=1.0)
            for f in ("left_foot", "right_foot")
        ]
        com = qpik.ComTask(cost=np.array([10.0, 10.0, 1.0]))
        hs = [
            qpik.FrameTask(h, "site", position_cost=1.0, orientation_cost=0.0)
            for h in ("left_hand", "right_hand")
        ]
        post = qpik.PostureTask(m, cost=0.1, gain=0.1)
        ctl = qpik.Controller(robot, tasks=[[com], hs, [post]], constraints=feet, q0=q0)
        cfg = ctl.configuration
        for f in feet:
            f.set_target_from_configuration(cfg)
        com.set_target(cfg.data.subtree_com[1].copy())
        post.set_target(q0)
        hands.append([(h, cfg.get_transform_frame_to_world(h.frame_name, "site")) for h in hs])
        return ctl

    a, b = _ctl_pair(make)
    for i in range(100):
        d = 0.1 * np.array([np.cos(0.05 * i) - 1.0, np.sin(0.05 * i), 0.0])
        for hs in hands:
            for (h, T), s in zip(hs, (1.0, -1.0), strict=True):
                h.set_target(mink.SE3.from_translation(T.translation() + s * d))
        b.sync(a.q)  # the same state: each tick compared, no drift between the two
        ra, rb = a.step(dt=DT), b.step(dt=DT)
        assert ra.status is rb.status is qpik.Status.OK, (ra.message, rb.message)
        # Joints on bounds of up to 20 rad/s: 1e-8 relative (the general path forms F'F,
        # whose rounding is the larger part of the difference).
        np.testing.assert_allclose(ra.velocity, rb.velocity, rtol=1e-8, atol=1e-8)


def test_degenerate_vertex_is_not_infeasible() -> None:
    """Regression (docs/priorities.md): a humanoid level-2 QP recorded when the native
    solver reported it infeasible (a dead-beat posture below the CoM and the hands). Its
    feasible set is the vertex the level above stopped at (21 equality rows and 14
    velocity bounds fix all 35 dofs); reaching it leaves a further, dependent bound
    violated by 4e-12, above the feasibility tolerance, and Goldfarb-Idnani took that
    row, which no step can reduce, for proof of infeasibility. Such a row is now set
    aside when its violation is below ``dep_tol``."""
    d = np.load(DATA / "degenerate_level.npz")
    nv = d["c"].size
    qp = native.DenseQP(nv)
    x = np.zeros(nv)
    args = [d[k] for k in ("H", "c", "lb", "ub", "G", "h", "A", "b")]
    qp.dep_tol = 0.0  # the former rule
    assert qp.solve(*args, x) == int(native.QPStatus.INFEASIBLE)
    assert 0.0 < qp.violation < 1e-10
    qp.dep_tol = 1e-9  # the default
    assert qp.solve(*args, x) == 0
    np.testing.assert_allclose(x, d["vprev"], rtol=0, atol=1e-9)  # the one feasible point
    assert np.all(x >= d["lb"] - 1e-10)
    assert np.all(x <= d["ub"] + 1e-10)


@pytest.mark.slow
def test_dead_beat_posture_below_the_humanoid_never_falls_back() -> None:
    """The benchmark's humanoid (feet exact; CoM, hands, posture) with the posture at gain
    1: 2500 ticks on the native call, all OK (7 of 3000 were FALLBACK before the
    degenerate-vertex rule; ticks 1917, 1965 and 1989 among them)."""
    import sys

    sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
    import bench_priorities

    ctl, targets = bench_priorities._humanoid(3, "native")
    for t in ctl.tasks:
        if isinstance(t, mink.PostureTask):
            t.gain = 1.0
    assert ctl._binding.hierarchy is not None
    assert ctl._binding.hierarchy.native
    for i in range(2500):
        targets(i * bench_priorities.DT)
        res = ctl.step(dt=bench_priorities.DT)
        assert res.status is qpik.Status.OK, (i, res.message)


def test_the_native_call_is_the_default_with_the_native_solver() -> None:
    """Levels run natively with the ``native`` solver (the default), on the general path
    with another backend or with a task the native call does not take (dense terms)."""
    robot = qpik.load_robot("panda")
    m = robot.model

    def hierarchy(**kw: Any) -> Any:
        pos = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.0)
        extra = kw.pop("extra", [])
        post = qpik.PostureTask(m, cost=1.0)
        ctl = qpik.Controller(robot, tasks=[[pos], [post, *extra]], **kw)
        return ctl._binding.hierarchy

    assert hierarchy().native
    assert hierarchy(solver_settings={"feas_tol": 1e-11}).native
    assert not hierarchy(solver="daqp").native
    assert not hierarchy(solver_settings={"iter_limit": 50}).native
    assert not hierarchy(extra=[mink.KineticEnergyRegularizationTask(cost=1e-3)]).native


def test_a_stalled_level_zero_is_stuck_an_unmet_lower_level_is_not() -> None:
    """Stall detection with strict levels is judged on level 0's rows against
    ``stuck_error`` (``docs/priorities.md``): the tool point held and the flange asked 30
    cm away in the same level 0 (a compromise no lower level can change) stalls and reads
    STUCK, with a posture below it; the flange one level down (the hierarchy's converged
    answer, level 0 met) reads OK. The compromise is reached slowly under the frame tasks'
    default lm_damping 2.0 (its ``2 |e|^2`` at residuals of 15 cm; docs/smoothness.md,
    mechanism 4), hence 1500 ticks."""
    robot = qpik.load_robot("panda")
    m = robot.model
    q0 = m.key("home").qpos.copy()

    def statuses(flange_level: int) -> set[qpik.Status]:
        tcp = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.0)
        flange = qpik.FrameTask("flange", "site", position_cost=1.0, orientation_cost=0.0)
        post = qpik.PostureTask(m, cost=1e-3)
        levels = [[tcp, flange], [post]] if flange_level == 0 else [[tcp], [flange]]
        ctl = qpik.Controller(robot, tasks=levels, q0=q0, stuck_ticks=20, stuck_speed=5e-3)
        cfg = ctl.configuration
        post.set_target(q0)
        tcp.set_target(cfg.get_transform_frame_to_world("tcp", "site"))
        T = cfg.get_transform_frame_to_world("flange", "site")
        flange.set_target(mink.SE3.from_translation(T.translation() + np.array([0.0, 0.3, 0.0])))
        return {ctl.step(dt=0.01).status for _ in range(1500)}

    assert qpik.Status.STUCK in statuses(0)
    assert statuses(1) == {qpik.Status.OK}

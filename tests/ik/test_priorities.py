"""Strict priority levels (``Controller(tasks=[[...], [...]])``, ``qpik.ik.control.hierarchy``):
the lexicographic solve against numpy references (the textbook null-space projection and
the regularized null-space solve), strictness with active velocity limits and a joint at
its limit, weighted against strict, the per-tick fallback, and the input errors."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import mink
import numpy as np
import pytest

import qpik
from qpik.ik.backends.base import Backend
from qpik.ik.control.hierarchy import _row_basis

DT = 0.01


def _arm(name: str, seed: int) -> tuple[Any, np.ndarray]:
    """A shipped arm's robot and a random configuration inside its joint ranges."""
    robot = qpik.load_robot(name)
    m = robot.model
    rng = np.random.default_rng(seed)
    lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
    q = lo + (0.2 + 0.6 * rng.random(m.nq)) * (hi - lo)
    return robot, q


def _targets(ctl: qpik.Controller, frame: str, shift: np.ndarray, rot: np.ndarray) -> mink.SE3:
    T = ctl.configuration.get_transform_frame_to_world(frame, "site")
    R = mink.SO3.exp(rot) @ T.rotation()
    return mink.SE3.from_rotation_and_translation(R, T.translation() + shift)


def test_textbook_two_levels_planar_3link() -> None:
    """planar_3link, no limit: tip velocity at level 0 and a joint-velocity preference
    q0dot at level 1 give ``J+ xdot + (I - J+ J) q0dot`` to 1e-8."""
    robot = qpik.load_robot("planar_3link")
    m = robot.model
    q0 = np.array([0.3, 0.6, -0.4])
    tip = qpik.FrameTask("ee", "site", position_cost=1.0, orientation_cost=0.0, lm_damping=0.0)
    post = qpik.PostureTask(m, cost=1.0)
    ctl = qpik.Controller(robot, tasks=[[tip], [post]], limits=[], damping=1e-12, q0=q0)
    assert not ctl.one_call
    assert ctl.priorities == (0, 1)
    T = ctl.configuration.get_transform_frame_to_world("ee", "site")
    tip.set_target(mink.SE3.from_translation(T.translation() + np.array([0.01, -0.005, 0.0])))
    qdot0 = np.array([0.3, -0.2, 0.5])
    post.set_target(q0 + qdot0 * DT)  # the posture's preferred velocity is qdot0
    res = ctl.step(dt=DT)
    assert res.status is qpik.Status.OK
    cfg = mink.Configuration(m, q0)
    J = tip.compute_jacobian(cfg)[:3]
    xdot = -tip.compute_error(cfg)[:3] / DT
    Jp = np.linalg.pinv(J)
    ref = Jp @ xdot + (np.eye(3) - Jp @ J) @ qdot0
    np.testing.assert_allclose(res.velocity, ref, rtol=0, atol=1e-8)
    assert len(res.level_residuals) == 2
    assert res.level_residuals[0] < 1e-8
    assert [len(e) for e in res.level_errors] == [1, 1]


def _reference(cfg: mink.Configuration, levels: list[list[Any]], mu: float) -> np.ndarray:
    """The lexicographic solution in numpy with no inequality, from mink alone: each
    level's objective (``mink.build_ik`` on that level's tasks, in velocity units, plus
    the controller's damping ``mu`` on the diagonal) minimized in the null space of every
    higher level's task Jacobians (their rows of non-zero cost)."""
    nv = cfg.model.nv
    v = np.zeros(nv)
    N = np.eye(nv)
    rows: list[np.ndarray] = []
    for tasks in levels:
        prob = mink.build_ik(cfg, tasks, DT, damping=0.0, limits=[])
        H = np.asarray(prob.P) + mu * np.eye(nv)
        c = np.asarray(prob.q) / DT
        if N.shape[1]:
            z = -np.linalg.solve(N.T @ H @ N, N.T @ (H @ v + c))
            v = v + N @ z
        for task in tasks:
            J = task.compute_jacobian(cfg)
            cost = np.broadcast_to(np.asarray(task.cost, dtype=float), (J.shape[0],))
            rows.append(J[cost != 0.0])
        Q = _row_basis(np.vstack(rows))
        N = np.linalg.svd(Q, full_matrices=True)[2][Q.shape[0] :].T if Q.shape[0] else np.eye(nv)
    return v


@pytest.mark.parametrize(("name", "seed"), [("panda", 1), ("panda", 2), ("ur5e", 3)])
def test_three_levels_match_the_null_space_reference(name: str, seed: int) -> None:
    """Position at 0, orientation at 1, posture at 2, no limits: the solve equals the
    numpy null-space reference to 1e-8."""
    robot, q0 = _arm(name, seed)
    frame = "tcp" if name == "panda" else robot.end_effectors[0]
    pos = qpik.FrameTask(frame, "site", position_cost=1.0, orientation_cost=0.0, lm_damping=0.0)
    ori = qpik.FrameTask(frame, "site", position_cost=0.0, orientation_cost=1.0, lm_damping=0.0)
    post = qpik.PostureTask(robot.model, cost=0.1)
    ctl = qpik.Controller(robot, tasks=[[pos], [ori], [post]], limits=[], damping=1e-9, q0=q0)
    rng = np.random.default_rng(seed)
    T = _targets(ctl, frame, 0.01 * rng.standard_normal(3), 0.05 * rng.standard_normal(3))
    pos.set_target(T)
    ori.set_target(T)
    post.set_target(q0 + 0.01 * rng.standard_normal(robot.model.nq))
    ref = _reference(mink.Configuration(robot.model, np.array(ctl.q)), [[pos], [ori], [post]], 1e-9)
    res = ctl.step(dt=DT)
    assert res.status is qpik.Status.OK
    np.testing.assert_allclose(res.velocity, ref, rtol=0, atol=1e-8)


def _panda_reach(**kw: Any) -> tuple[qpik.Controller, list[Any], np.ndarray]:
    """Panda at home, a tcp position target 30 cm away (the velocity limits bind at
    DT), a posture pulling against it."""
    robot = qpik.load_robot("panda")
    m = robot.model
    q0 = m.key("home").qpos.copy()
    reach = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.0, lm_damping=0.0)
    post = qpik.PostureTask(m, cost=kw.pop("posture_cost", 1.0))
    return robot, [reach, post], q0


def _step(robot: Any, levels: Any, q0: np.ndarray, shift: np.ndarray, q_post: Any = None) -> Any:
    ctl = qpik.Controller(robot, tasks=levels, damping=1e-9, q0=q0)
    tasks = [t for lv in levels for t in lv] if isinstance(levels[0], list) else list(levels)
    T = ctl.configuration.get_transform_frame_to_world("tcp", "site")
    for t in tasks:
        if isinstance(t, mink.FrameTask):
            t.set_target(mink.SE3.from_translation(T.translation() + shift))
        elif isinstance(t, mink.PostureTask):
            t.set_target(q0 if q_post is None else q_post)
    return ctl, ctl.step(dt=DT)


@pytest.mark.parametrize("reach_m", [0.008, 0.03])
def test_velocity_limits_active_lower_level_does_not_disturb(reach_m: float) -> None:
    """With velocity limits binding (8 mm in one tick: the reach is met with a joint on
    its limit; 3 cm: it cannot be met), the reach's residual is the same with and without
    a conflicting posture below it (1e-9), and every bound holds."""
    robot, (reach, post), q0 = _panda_reach()
    shift = reach_m * np.array([1.0, 0.7, -0.7])
    q_post = q0 + np.array([0.8, -0.5, 0.6, -0.4, 0.9, 0.5, -0.7, 0.0, 0.0])[: q0.size]
    _ctl1, alone = _step(robot, [[reach]], q0, shift)
    _ctl2, both = _step(robot, [[reach], [post]], q0, shift, q_post)
    assert alone.status is qpik.Status.OK
    assert both.status is qpik.Status.OK
    assert len(alone.active_bounds) > 0  # the limits bind
    assert abs(both.level_residuals[0] - alone.level_residuals[0]) <= 1e-9
    if reach_m < 0.01:  # the posture used the freedom the reach leaves
        assert np.abs(both.velocity - alone.velocity).max() > 1e-1
    else:  # the reach cannot be met: it is far off, and nothing is left to the posture
        assert alone.level_residuals[0] > 1.0
    m = robot.model
    vmax = np.array([robot.velocity_limits[m.joint(int(m.dof_jntid[d])).name] for d in range(m.nv)])
    assert np.all(np.abs(both.velocity) <= vmax + 1e-9)


def test_weighted_disturbs_the_primary_strict_does_not() -> None:
    """The same reach and posture: weighted (one level) moves the reach's residual
    measurably away from what it achieves alone; strict (two levels) does not."""
    robot, (reach, post), q0 = _panda_reach()
    shift = np.array([0.05, 0.03, -0.02])
    q_post = q0 + 0.5
    _, alone = _step(robot, [reach], q0, shift)
    _, weighted = _step(robot, [reach, post], q0, shift, q_post)
    _, strict = _step(robot, [[reach], [post]], q0, shift, q_post)
    cfg_res = [r.level_residuals[0] for r in (alone, weighted, strict)]
    assert cfg_res[1] - cfg_res[0] > 1e-2  # weighted: the posture pulls the reach off
    assert abs(cfg_res[2] - cfg_res[0]) <= 1e-9


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_strictness_on_random_arms(seed: int) -> None:
    """Adding, removing or re-weighting the lower level changes the higher levels'
    residuals by at most 1e-6; in weighted mode the same change moves them."""
    name = "panda" if seed % 2 else "ur5e"
    robot, q0 = _arm(name, seed)
    frame = "tcp" if name == "panda" else robot.end_effectors[0]
    rng = np.random.default_rng(seed)
    shift, rot = 0.05 * rng.standard_normal(3), 0.2 * rng.standard_normal(3)
    q_post = q0 + 0.3 * rng.standard_normal(robot.model.nq)

    def run(strict: bool, lower_cost: float | None) -> tuple[float, ...]:
        pos = qpik.FrameTask(frame, "site", position_cost=1.0, orientation_cost=0.0)
        ori = qpik.FrameTask(frame, "site", position_cost=0.0, orientation_cost=0.5)
        levels: list[list[Any]] = [[pos], [ori]]
        if lower_cost is not None:
            post = qpik.PostureTask(robot.model, cost=lower_cost)
            post.set_target(q_post)
            levels.append([post])
        tasks: Any = levels if strict else [t for lv in levels for t in lv]
        ctl = qpik.Controller(robot, tasks=tasks, q0=q0)
        T = _targets(ctl, frame, shift, rot)
        pos.set_target(T)
        ori.set_target(T)
        res = ctl.step(dt=DT)
        assert res.status is qpik.Status.OK
        F0 = np.vstack(list(res.level_errors[0])) if strict else res.task_errors[0]
        assert np.isfinite(F0).all()
        if strict:
            return res.level_residuals[:2]
        # Weighted: the residual of the position and orientation rows after the command.
        qp = ctl._binding.qp
        W, r = qp.W[: qp.task_rows], qp.r[: qp.task_rows]
        return (float(np.linalg.norm(W @ res.velocity + r)),)

    base = run(True, None)
    for cost in (1e-2, 1.0, 10.0):
        np.testing.assert_allclose(run(True, cost), base, rtol=0, atol=1e-6)
    w_base = run(False, None)
    assert abs(run(False, 1.0)[0] - w_base[0]) > 1e-4


def test_limits_at_every_level_joint_at_its_limit() -> None:
    """One joint at its upper limit, the reach pulling it further and a posture below
    pulling it further still: no level's answer violates a bound, and the reach is as
    good as alone under the same limits."""
    robot, (reach, post), q0 = _panda_reach()
    m = robot.model
    q0 = q0.copy()
    q0[3] = m.jnt_range[3, 1]  # joint 4 at its upper limit
    shift = np.array([0.0, 0.0, 0.1])
    q_post = q0.copy()
    q_post[3] += 1.0
    _ctl1, alone = _step(robot, [[reach]], q0, shift)
    _ctl2, both = _step(robot, [[reach], [post]], q0, shift, q_post)
    assert both.status is qpik.Status.OK
    assert both.velocity[3] <= 1e-9
    assert both.q[3] <= m.jnt_range[3, 1] + 1e-9
    assert abs(both.level_residuals[0] - alone.level_residuals[0]) <= 1e-9


class _Broken(Backend):
    """A backend whose every solve raises (for the lower level's fallback)."""

    name = "broken"
    package = "none"

    @classmethod
    def _setting_rules(cls) -> dict[str, Any]:
        return {}

    def reset(self) -> None:
        pass

    def _probe_settings(self) -> None:
        pass

    def _solve(self, qp: Any, warm_start: Any) -> Any:
        raise RuntimeError("boom")


class _NativeFailsAt:
    """The native levels call, made to stop at its first level when that is at most
    ``level`` (as a failed QP does), leaving the command of the level above."""

    def __init__(self, real: Any, level: int) -> None:
        self.real, self.level, self.v = real, level, real.v

    def ready(self, qp: Any) -> bool:
        return bool(self.real.ready(qp))

    def solve(self, qp: Any, start: int, dt: float = 0.0) -> Any:
        from qpik.ik.control.hierarchy import _NativeRun
        from qpik.ik.control.recovery import Attempt

        if start > self.level:
            return self.real.solve(qp, start, dt)
        name = f"level {start}: native"
        attempt = Attempt(name, qpik.Status.INFEASIBLE, f"{name}: no solution (infeasible)")
        return _NativeRun(start, attempt, (), 0.0, 0)


@pytest.mark.parametrize("path", ["general", "native"])
def test_a_failing_lower_level_keeps_the_higher_command(path: str) -> None:
    """The lower level's chain fails: the tick reports FALLBACK and commands level 0's
    answer (finite, within limits), naming the level; with a second backend in the
    level's chain that one answers (FALLBACK too); the next tick is clean again. On the
    general path the level's backend raises; in the native call (the default with the
    ``native`` solver) level 0 fails first (its general path answers) and then level 1
    (its chain's first backend is that call: only the rest of the chain runs)."""
    robot, (reach, post), q0 = _panda_reach()
    shift = np.array([0.05, 0.0, 0.0])
    ctl, _ = _step(robot, [[reach], [post]], q0, shift, q0 + 0.3)
    _ctl2, alone = _step(robot, [[reach]], ctl.q.copy(), shift)
    hierarchy = ctl._binding.hierarchy
    assert hierarchy is not None
    assert hierarchy.native
    chain = hierarchy._chains[0]
    good, real = chain.backends, hierarchy._native
    if path == "general":
        hierarchy._native = None
        chain.backends = [_Broken(robot.model.nv)]
        reason = "boom"
    else:
        hierarchy._native = _NativeFailsAt(real, 1)
        reason = "native: no solution (infeasible)"
    res = ctl.step(dt=DT)
    assert res.status is qpik.Status.FALLBACK
    assert "priority level 1 could not be solved" in res.message
    assert reason in res.message
    assert np.isfinite(res.velocity).all()
    assert res.level_residuals[0] == pytest.approx(alone.level_residuals[0], abs=1e-9)
    chain.backends = [chain.backends[0], qpik.make_backend("daqp", robot.model.nv)]
    res = ctl.step(dt=DT)  # the level's fallback answers: FALLBACK, as on level 0
    assert res.status is qpik.Status.FALLBACK
    assert "priority level 1 solved by daqp after" in res.message
    assert reason in res.message
    assert [a.backend for a in res.attempts][-1].startswith("level 1: ")
    assert all(np.isfinite(res.level_residuals))
    chain.backends, hierarchy._native = good, real
    assert ctl.step(dt=DT).status is qpik.Status.OK


def test_flat_list_and_one_level_stay_the_weighted_controller() -> None:
    """A flat list and a single level are today's controller (one native call)."""
    robot, (reach, post), q0 = _panda_reach()
    for tasks in ([reach, post], [[reach, post]]):
        ctl = qpik.Controller(robot, tasks=tasks, q0=q0)
        assert ctl.one_call
        assert ctl.priorities == (0, 0)


@pytest.mark.parametrize(
    ("tasks", "message"),
    [
        ("empty", "priority level 1 (tasks[1]) is empty"),
        ("mixed", "tasks mixes tasks and levels"),
        ("twice", "is in two levels"),
        ("not_task", "tasks[0][0] must be a mink task"),
        ("quadprog", "quadprog needs a positive-definite Hessian and strict priority levels"),
    ],
)
def test_bad_levels_raise_at_construction(tasks: str, message: str) -> None:
    robot, (reach, post), q0 = _panda_reach()
    given: Any = {
        "empty": [[reach], [], [post]],
        "mixed": [reach, [post]],
        "twice": [[reach], [reach, post]],
        "not_task": [[1.0], [post]],
        "quadprog": [[reach], [post]],
    }[tasks]
    extra: dict[str, Any] = {"solver": "quadprog", "damping": 0.0} if tasks == "quadprog" else {}
    with pytest.raises(qpik.InvalidInput, match=re.escape(message)):
        qpik.Controller(robot, tasks=given, q0=q0, **extra)


def test_strictness_on_the_humanoid_with_exact_feet() -> None:
    """Humanoid, feet exact (constraints), CoM at 0, hands at 1, posture at 2: the
    posture's cost changes the CoM's and the hands' residuals by at most 1e-6 and keeps
    the feet; weighted, the same change moves them."""
    robot = qpik.load_robot("humanoid")
    m = robot.model
    q0 = m.key("stand").qpos.copy()

    def run(strict: bool, posture_cost: float) -> tuple[float, ...]:
        feet = [
            qpik.FrameTask(f, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=0.0)
            for f in ("left_foot", "right_foot")
        ]
        com = qpik.ComTask(cost=np.array([10.0, 10.0, 1.0]))
        hands = [
            qpik.FrameTask(h, "site", position_cost=1.0, orientation_cost=0.0, lm_damping=0.0)
            for h in ("left_hand", "right_hand")
        ]
        post = qpik.PostureTask(m, cost=posture_cost)
        levels: list[list[Any]] = [[com], hands, [post]]
        ctl = qpik.Controller(
            robot,
            tasks=levels if strict else [t for lv in levels for t in lv],
            constraints=feet,
            q0=q0,
        )
        cfg = ctl.configuration
        for f in feet:
            f.set_target_from_configuration(cfg)
        com.set_target(cfg.data.subtree_com[1] + np.array([0.02, 0.01, -0.03]))
        for h, d in zip(hands, ([0.1, 0.05, 0.2], [0.15, -0.1, -0.05]), strict=True):
            T = cfg.get_transform_frame_to_world(h.frame_name, "site")
            h.set_target(mink.SE3.from_translation(T.translation() + np.array(d)))
        q_post = q0.copy()
        q_post[7:] += 0.2 * np.sin(np.arange(m.nq - 7))  # the joints; the base as it is
        post.set_target(q_post)
        res = ctl.step(dt=DT)
        assert res.status is qpik.Status.OK, res.message
        for e in res.constraint_errors:
            assert np.isfinite(e).all()
        qp = ctl._binding.qp
        assert qp.A is not None
        assert qp.b is not None
        np.testing.assert_allclose(qp.A @ res.velocity, qp.b, rtol=0, atol=1e-6)  # feet exact
        if strict:
            return res.level_residuals[:2]
        return (float(np.linalg.norm(qp.W[: qp.task_rows] @ res.velocity + qp.r[: qp.task_rows])),)

    base = run(True, 1e-3)
    for cost in (1e-1, 1.0):
        np.testing.assert_allclose(run(True, cost), base, rtol=0, atol=1e-6)
    assert abs(run(False, 1.0)[0] - run(False, 1e-3)[0]) > 1e-4


def test_an_unmet_lower_level_is_not_stuck() -> None:
    """A second point of the hand (the flange) asked to be 30 cm from where the held tool
    point allows: the strict controller converges with that level unmet, which is the
    hierarchy's answer, not a stall (no STUCK); weighted, the same tasks read STUCK once
    the compromise is reached (tick 1250 under the default lm_damping 2.0, whose
    ``2 |e|^2`` slows the approach to a compromise of large residuals; 167 at 0.1:
    docs/smoothness.md, mechanism 4)."""
    robot, _, q0 = _panda_reach()

    def statuses(strict: bool, ticks: int = 300) -> set[qpik.Status]:
        tcp = qpik.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.0)
        flange = qpik.FrameTask("flange", "site", position_cost=1.0, orientation_cost=0.0)
        tasks: Any = [[tcp], [flange]] if strict else [tcp, flange]
        ctl = qpik.Controller(robot, tasks=tasks, q0=q0, stuck_ticks=20)
        cfg = ctl.configuration
        tcp.set_target(cfg.get_transform_frame_to_world("tcp", "site"))
        T = cfg.get_transform_frame_to_world("flange", "site")
        flange.set_target(mink.SE3.from_translation(T.translation() + np.array([0.0, 0.3, 0.0])))
        return {ctl.step(dt=DT).status for _ in range(ticks)}

    assert statuses(True) == {qpik.Status.OK}
    assert qpik.Status.STUCK in statuses(False, ticks=1500)


# ------------------------------------------------------------------ specs


def _spec_run(text: str) -> tuple[Any, dict[str, Any]]:
    from qpik.experiment.experiment import Experiment
    from qpik.experiment.loop import run_loop
    from qpik.experiment.report import compute_metrics

    spec = qpik.loads_spec(text, source="tasks/x.toml")
    exp = Experiment(spec)
    ts = run_loop(exp, exp.n_ticks())
    return ts, compute_metrics(ts, spec.criteria(exp.mode))


def test_shipped_priorities_spec_passes_and_beats_weights() -> None:
    """``panda_priorities``: its acceptance passes with metrics per level; the same tasks
    weighted (every priority 0) pull the tool point off by centimetres."""
    from qpik.experiment.report import RunResult, summary_table
    from qpik.experiment.specfile import shipped_specs

    text = shipped_specs()["panda_priorities"].read_text()
    ts, strict = _spec_run(text)
    assert strict["acceptance"]["passed"], strict["acceptance"]
    levels = strict["levels"]
    assert [lv["level"] for lv in levels] == [0, 1, 2]
    assert list(levels[0]["channels"]) == ["tcp.position"]
    assert levels[0]["residual"]["max"] is not None
    table = summary_table(RunResult(out=Path("."), metrics=strict, timeseries=ts))
    cells = " ".join(str(c) for col in table.columns for c in col._cells)
    assert "level 0 (tcp.position) residual" in cells
    assert "level 2 (posture.joints) residual" in cells
    _, weighted = _spec_run(re.sub(r"priority = \d", "", text))
    assert "levels" not in weighted
    e_strict = strict["errors"]["tcp.position"]["max_after_settling"]
    e_weighted = weighted["errors"]["tcp.position"]["max_after_settling"]
    assert e_weighted > 10 * e_strict
    assert e_weighted > 1e-2


def test_shipped_humanoid_priorities_spec_passes() -> None:
    """``humanoid_priorities``: feet exact, CoM at 0, hands at 1, pelvis and posture at 2;
    its acceptance passes (the CoM within 1e-4 m) with metrics for the three levels."""
    from qpik.experiment.specfile import shipped_specs

    _, metrics = _spec_run(shipped_specs()["humanoid_priorities"].read_text())
    assert metrics["acceptance"]["passed"], metrics["acceptance"]
    assert [list(lv["channels"]) for lv in metrics["levels"]] == [
        ["com.position"],
        ["left_hand.position", "right_hand.position"],
        ["pelvis.orientation", "posture.joints"],
    ]


SPEC_HEAD = """model = "panda"
keyframe = "home"
[run]
rate = 100.0
duration = 0.05
"""


def test_spec_priority_errors() -> None:
    """A priority on an exact constraint and a gap in the levels are spec errors that
    name the key; a negative priority is out of range."""
    bad_constraint = SPEC_HEAD + (
        '[[tasks]]\ntype = "position"\nframe = "tcp"\n'
        '[[tasks]]\ntype = "posture"\nconstraint = true\npriority = 1\n'
    )
    with pytest.raises(qpik.SpecError, match=r"tasks\[1\]\.priority: an exact constraint"):
        qpik.loads_spec(bad_constraint)
    negative = SPEC_HEAD + '[[tasks]]\ntype = "position"\nframe = "tcp"\npriority = -1\n'
    with pytest.raises(qpik.SpecError, match=r"tasks\[0\]\.priority"):
        qpik.loads_spec(negative)
    gap = SPEC_HEAD + (
        '[[tasks]]\ntype = "position"\nframe = "tcp"\n[[tasks]]\ntype = "posture"\npriority = 2\n'
    )
    with pytest.raises(qpik.SpecError, match="priority 1 has no task"):
        qpik.Experiment(qpik.loads_spec(gap))
    non_integer = SPEC_HEAD + '[[tasks]]\ntype = "position"\nframe = "tcp"\npriority = 0.5\n'
    with pytest.raises(qpik.SpecError, match=r"tasks\[0\]\.priority"):
        qpik.loads_spec(non_integer)

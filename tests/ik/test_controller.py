"""The controller against mink: same velocities, Jacobians by finite differences, any mink
task or limit, and clear errors for bad input at construction."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

import qpik
from paths import require_menagerie
from qpik.ik.backends.registry import available_backends
from qpik.ik.problem.problem import Problem
from qpik.ik.qp.assembler import Assembler
from scenarios import all_scenarios

BACKENDS = [b.value for b in available_backends()]
SCENARIOS = all_scenarios()
TOL = {"daqp": 1e-10, "quadprog": 1e-10, "osqp": 1e-6, "proxqp": 1e-6, "native": 1e-10}
"""The largest |v_qpik - v_mink| [rad/s] each backend is held to: the README's "about
1e-11 rad/s" for the exact ones (asserted at 1e-10), docs/backends.md's 1e-6 for the
iterative ones (osqp, proxqp)."""
EXACT = TOL["daqp"]


def _needs_menagerie(name: str) -> None:
    if name.startswith("menagerie"):
        require_menagerie()


def _closed_loop_against_mink(name: str, solver: str, ticks: int) -> tuple[float, int, int]:
    """Run qpik's controller closed loop; at every tick solve the identical problem with
    mink.solve_ik and return the largest velocity difference [rad/s]."""
    sc = SCENARIOS[name]()
    ctrl = qpik.Controller(
        sc.model, tasks=sc.tasks, limits=sc.limits, solver=solver, q0=sc.q0, damping=1e-12
    )
    cfg = mink.Configuration(sc.model)
    dt = 0.01
    worst = 0.0
    bound_ticks = 0
    for k in range(ticks):
        sc.move(k * dt)
        cfg.update(np.array(ctrl.q))
        v_mink = mink.solve_ik(cfg, sc.tasks, dt, "daqp", damping=1e-12, limits=sc.limits)
        res = ctrl.step(dt=dt)
        assert res.status is qpik.Status.OK, (k, res.status, res.message)
        assert np.isfinite(res.velocity).all()
        worst = max(worst, float(np.abs(res.velocity - v_mink).max()))
        bound_ticks += len(res.active_bounds) > 0
    return worst, bound_ticks, ticks


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_same_velocity_as_mink_daqp(name: str) -> None:
    _needs_menagerie(name)
    worst, _, _ = _closed_loop_against_mink(name, "daqp", 500)
    assert worst <= EXACT, f"{name}: max |v_qpik - v_mink| = {worst:.3g} rad/s"


@pytest.mark.parametrize("solver", [b for b in BACKENDS if b != "daqp"])
@pytest.mark.parametrize("name", ["planar_3link", "panda", "humanoid", "menagerie_g1"])
def test_same_velocity_as_mink_other_backends(name: str, solver: str) -> None:
    _needs_menagerie(name)
    ticks = 200 if "humanoid" in name or "g1" in name else 500
    worst, _, _ = _closed_loop_against_mink(name, solver, ticks)
    assert worst <= TOL[solver], f"{name}/{solver}: max |dv| = {worst:.3g} rad/s"


def test_limits_bind_in_the_comparison() -> None:
    """The comparison must cover ticks where bounds are active, not only free motion."""
    sc = SCENARIOS["panda"]()
    # A far target drives the arm into its velocity limits.
    ctrl = qpik.Controller(sc.model, tasks=sc.tasks, limits=sc.limits, q0=sc.q0)
    cfg = mink.Configuration(sc.model)
    T = sc.tasks[0].transform_target_to_world
    sc.tasks[0].set_target(mink.SE3.from_translation(np.array([0.0, 0.4, -0.2])) @ T)
    active = 0
    for _ in range(100):
        cfg.update(np.array(ctrl.q))
        v_mink = mink.solve_ik(cfg, sc.tasks, 0.01, "daqp", damping=1e-12, limits=sc.limits)
        res = ctrl.step(dt=0.01)
        active += len(res.active_bounds) > 0
        np.testing.assert_allclose(res.velocity, v_mink, atol=EXACT)
    assert active >= 10


# ----------------------------------------------------------------- finite differences


def _fd_check(
    model: mujoco.MjModel, data: mujoco.MjData, q0: np.ndarray, term, eps: float = 1e-6
) -> float:
    """max |J_analytic - J_fd| for a compiled task term, perturbing q on the manifold."""
    data.qpos[:] = q0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    J, _ = term.jacobian_error()
    J = J.copy()
    J_fd = np.zeros_like(J)
    for i in range(model.nv):
        errs = []
        for sign in (1.0, -1.0):
            q = q0.copy()
            dq = np.zeros(model.nv)
            dq[i] = sign * eps
            mujoco.mj_integratePos(model, q, dq, 1.0)
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            errs.append(np.array(term.jacobian_error()[1]))
        J_fd[:, i] = (errs[0] - errs[1]) / (2 * eps)
    data.qpos[:] = q0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return float(np.abs(J - J_fd).max())


def _random_q(model: mujoco.MjModel, rng: np.random.Generator, q0: np.ndarray) -> np.ndarray:
    q = q0.copy()
    dq = rng.uniform(-0.3, 0.3, model.nv)
    mujoco.mj_integratePos(model, q, dq, 1.0)
    lim = model.jnt_limited.astype(bool) & (model.jnt_type >= 2)
    for j in np.flatnonzero(lim):
        a = model.jnt_qposadr[j]
        q[a] = np.clip(q[a], *model.jnt_range[j])
    return q


@pytest.mark.parametrize("name", ["panda", "ur5e", "planar_3link", "humanoid"])
def test_fd_jacobians(name: str) -> None:
    robot = qpik.load_robot(name)
    model = robot.model
    rng = np.random.default_rng(0)
    q0 = robot.keyframe(robot.default_keyframe or "home")
    cfg = mink.Configuration(model, q0)
    ee = robot.end_effectors[0]
    tasks: list = [
        mink.FrameTask(ee, "site", position_cost=1.0, orientation_cost=1.0),
        mink.ComTask(cost=1.0),
        mink.PostureTask(model, cost=1.0),
    ]
    roots = [s for s in robot.sites if s != ee]
    root = roots[0] if roots else None
    if root is None:
        root = model.body(1).name
        tasks.append(mink.RelativeFrameTask(ee, "site", root, "body", 1.0, 1.0))
    else:
        tasks.append(mink.RelativeFrameTask(ee, "site", root, "site", 1.0, 1.0))
    for t in tasks:
        t.set_target_from_configuration(cfg)
    # Targets away from the current pose so the error (and jlog) is not trivial.
    q_far = _random_q(model, rng, q0)
    cfg.update(q_far)
    tasks[0].set_target_from_configuration(cfg)
    tasks[3].set_target_from_configuration(cfg)
    tasks[1].set_target(cfg.data.subtree_com[1] + 0.05)
    ctrl = qpik.Controller(model, tasks=tasks, limits=[], q0=q0)
    for _ in range(3):
        q = _random_q(model, rng, q0)
        for term in ctrl._binding.qp._terms:
            err = _fd_check(model, ctrl._data, q, term)
            assert err < 5e-6, f"{name}: {type(term.task).__name__} FD mismatch {err:.2e}"


# ------------------------------------------------ tasks and limits without a fast path


def _compare_generic(model, q0, tasks, limits, ticks=100, move=None, dt=0.01):
    ctrl = qpik.Controller(model, tasks=tasks, limits=limits, q0=q0)
    cfg = mink.Configuration(model)
    worst = 0.0
    for k in range(ticks):
        if move is not None:
            move(k * dt)
        cfg.update(np.array(ctrl.q))
        v_mink = mink.solve_ik(cfg, tasks, dt, "daqp", damping=1e-12, limits=limits)
        res = ctrl.step(dt=dt)
        assert res.status.moves, res.message
        worst = max(worst, float(np.abs(res.velocity - v_mink).max()))
    return worst


def test_look_at_and_kinetic_energy_tasks_match_mink() -> None:
    robot = qpik.load_robot("panda")
    model = robot.model
    q0 = robot.keyframe("home")
    cfg = mink.Configuration(model, q0)
    look = mink.LookAtTask("tcp", "site", cost=1.0)
    look.set_target(np.array([0.6, 0.3, 0.2]))
    ke = mink.KineticEnergyRegularizationTask(cost=1e-3)
    ke.set_dt(0.01)
    pos = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.0)
    pos.set_target_from_configuration(cfg)
    posture = mink.PostureTask(model, cost=1e-2)
    posture.set_target(q0)
    tasks = [look, ke, pos, posture]
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, robot.velocity_limits)]
    worst = _compare_generic(model, q0, tasks, limits)
    assert worst <= EXACT


def test_collision_avoidance_limit_matches_mink() -> None:
    xml = """
    <mujoco>
      <compiler angle="radian"/>
      <worldbody>
        <geom name="wall" type="box" size="0.05 0.5 0.5" pos="0.40 0 0.5"/>
        <body name="b1" pos="0 0 0.5">
          <joint name="j1" type="hinge" axis="0 0 1" range="-2 2"/>
          <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.03"/>
          <body name="b2" pos="0.2 0 0">
            <joint name="j2" type="hinge" axis="0 0 1" range="-2 2"/>
            <geom name="tip" type="sphere" pos="0.2 0 0" size="0.03"/>
            <site name="ee" pos="0.2 0 0"/>
          </body>
        </body>
      </worldbody>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    q0 = np.array([1.2, -0.3])
    task = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=0.0)
    task.set_target(mink.SE3.from_translation(np.array([0.6, 0.0, 0.5])))
    collide = mink.CollisionAvoidanceLimit(
        model,
        geom_pairs=[(["tip"], ["wall"])],
        minimum_distance_from_collisions=0.02,
        collision_detection_distance=0.2,
    )
    # First-order collision rows need bounded steps (mink's caveat): add velocity limits.
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, {"j1": 1.0, "j2": 1.0})]
    limits.append(collide)
    worst = _compare_generic(model, q0, [task], limits, ticks=150)
    assert worst <= EXACT
    # The limit holds: the tip never comes closer to the wall than the margin.
    ctrl = qpik.Controller(model, tasks=[task], limits=limits, q0=q0)
    for _ in range(150):
        ctrl.step(dt=0.01)
    d = ctrl._data
    tip = d.geom_xpos[model.geom("tip").id]
    assert tip[0] + 0.03 <= 0.35 - 0.02 + 1e-3


def test_equality_constraint_is_exact() -> None:
    sc = SCENARIOS["humanoid"]()
    feet = sc.tasks[:2]
    others = sc.tasks[2:]
    ctrl = qpik.Controller(sc.model, tasks=others, constraints=feet, limits=sc.limits, q0=sc.q0)
    cfg = mink.Configuration(sc.model)
    for k in range(100):
        sc.move(k * 0.01)
        cfg.update(np.array(ctrl.q))
        v_mink = mink.solve_ik(
            cfg, others, 0.01, "daqp", damping=1e-12, limits=sc.limits, constraints=feet
        )
        qp = ctrl._binding.qp
        res = ctrl.step(dt=0.01)
        assert res.status is qpik.Status.OK
        np.testing.assert_allclose(res.velocity, v_mink, atol=EXACT)
        # The linearized constraint holds exactly; the feet drift only at second order.
        assert np.abs(qp.A @ res.velocity - qp.b).max() < 1e-8
        for e in res.constraint_errors:
            assert np.abs(e).max() < 1e-3


def test_solve_ik_function_matches_mink() -> None:
    sc = SCENARIOS["ur5e"]()
    sc.move(0.3)
    cfg = mink.Configuration(sc.model, sc.q0)
    v = qpik.solve_ik(cfg, sc.tasks, 0.01, limits=sc.limits)
    v_mink = mink.solve_ik(cfg, sc.tasks, 0.01, "daqp", damping=1e-12, limits=sc.limits)
    np.testing.assert_allclose(v, v_mink, atol=EXACT)


# ------------------------------------------------------------------ construction errors


def _panda_tasks():
    robot = qpik.load_robot("panda")
    return robot, [mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0)]


def test_missing_frame_lists_names() -> None:
    robot = qpik.load_robot("panda")
    task = mink.FrameTask("tpc", "site", position_cost=1.0, orientation_cost=1.0)
    with pytest.raises(qpik.FrameNotFound, match=r"'tpc'.*did you mean 'tcp'.*'flange'"):
        qpik.Controller(robot, tasks=[task])


def test_task_or_limit_for_another_model() -> None:
    robot, tasks = _panda_tasks()
    other = qpik.load_model("ur5e")
    with pytest.raises(qpik.ModelMismatch):
        qpik.Controller(robot, tasks=[*tasks, mink.PostureTask(other, cost=1.0)])
    with pytest.raises(qpik.ModelMismatch):
        qpik.Controller(robot, tasks=tasks, limits=[mink.ConfigurationLimit(other)])
    with pytest.raises(qpik.ModelMismatch):
        qpik.Controller(
            robot,
            tasks=tasks,
            limits=[mink.VelocityLimit(other, {"shoulder_pan_joint": 1.0})],
        )


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf"), "x"])
def test_bad_dt(dt) -> None:
    robot, tasks = _panda_tasks()
    ctrl = qpik.Controller(robot, tasks=tasks)
    tasks[0].set_target_from_configuration(ctrl.configuration)
    with pytest.raises(qpik.InvalidInput, match="dt"):
        ctrl.step(dt=dt)


@pytest.mark.parametrize("damping", [-1.0, float("nan")])
def test_bad_damping(damping: float) -> None:
    robot, tasks = _panda_tasks()
    with pytest.raises(qpik.InvalidInput, match="damping"):
        qpik.Controller(robot, tasks=tasks, damping=damping)


def test_unknown_backend_lists_installed() -> None:
    robot, tasks = _panda_tasks()
    with pytest.raises(qpik.BackendUnavailable, match="daqp"):
        qpik.Controller(robot, tasks=tasks, solver="dapq")


def test_empty_or_wrong_tasks() -> None:
    robot, _ = _panda_tasks()
    with pytest.raises(qpik.InvalidInput):
        qpik.Controller(robot, tasks=[])
    with pytest.raises(qpik.InvalidInput):
        qpik.Controller(robot, tasks=["frame"])  # type: ignore[list-item]


def test_default_limits_include_velocity_and_free_joint() -> None:
    robot = qpik.load_robot("humanoid")
    kinds = {
        type(lim)
        for lim in qpik.default_limits(
            robot.model,
            velocity_limits=robot.velocity_limits,
            free_joint_velocity_limit=robot.free_joint_velocity_limit,
        )
    }
    assert kinds == {mink.ConfigurationLimit, mink.VelocityLimit, mink.FreeJointVelocityLimit}


def test_bounds_are_boxes_not_rows() -> None:
    """Position and velocity limits become variable bounds; only the floating base's linear
    bound (rotated into the base frame) stays as rows."""
    sc = SCENARIOS["humanoid"]()
    cfg = mink.Configuration(sc.model, sc.q0)
    qp = Assembler(Problem(cfg, sc.tasks, sc.limits))
    qp.assemble(0.01, 1e-12)
    assert qp.G is not None
    assert qp.G.shape == (6, sc.model.nv)
    assert np.isfinite(qp.ub[6:]).all()


def test_q_is_read_only_and_sync_validates() -> None:
    robot, tasks = _panda_tasks()
    ctrl = qpik.Controller(robot, tasks=tasks)
    with pytest.raises(ValueError):
        ctrl.q[0] = 1.0
    with pytest.raises(qpik.InvalidInput, match=r"shape \(6,\).*nq=7"):
        ctrl.sync(np.zeros(6))
    with pytest.raises(qpik.InvalidState):
        ctrl.sync(np.full(7, np.nan))

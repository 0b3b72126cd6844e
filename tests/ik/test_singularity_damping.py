"""The frame tasks' singularity-robust damping (``Controller(singularity_damping=...)``).

Checked against references computed apart: sigma_min against numpy's SVD of mink's frame
Jacobian (``Configuration.get_frame_jacobian``), lambda^2 against the formula of
``qpik.kinematics.singularity_damping``, and the assembled Hessian with and without it.
"""

from __future__ import annotations

import dataclasses

import mink
import mujoco
import numpy as np
import pytest

import qpik
from paths import REPO
from qpik.kinematics import singularity_damping as damping_formula

LAM, EPS = 0.2, 0.04


def _sigma_ref(task: mink.FrameTask, cfg: mink.Configuration) -> float:
    """sigma_min of the frame's geometric Jacobian in its own frame (mink's
    ``Configuration.get_frame_jacobian``) over the rows of non-zero cost that some joint
    moves (a planar arm's out-of-plane row is identically zero)."""
    J = cfg.get_frame_jacobian(task.frame_name, task.frame_type)
    cost = np.asarray(task.cost, dtype=float)
    rows = [i for i in range(6) if cost[i] > 0 and np.abs(J[i]).max() > 0]
    return float(np.linalg.svd(J[rows], compute_uv=False)[-1])


def _controller(model, tasks, q, **kw):
    ctrl = qpik.Controller(model, tasks=tasks, limits=[], q0=q, **kw)
    ctrl._binding.qp.assemble(0.01, ctrl.damping)
    return ctrl


@pytest.mark.parametrize(
    ("robot", "site", "position_cost", "orientation_cost"),
    [
        ("panda", "tcp", 1.0, 0.5),
        ("panda", "tcp", 2.0, 0.0),  # position only
        ("ur5e", "tool", 1.0, 1.0),
        ("planar_2link", "ee", 1.0, 0.0),  # the z row: no joint moves it
    ],
)
def test_sigma_and_lambda_match_the_references(
    robot: str, site: str, position_cost: float, orientation_cost: float
) -> None:
    model = qpik.load_robot(robot).model
    rng = np.random.default_rng(3)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    near = 0
    for i in range(40):
        q = rng.uniform(np.maximum(lo, -3.0), np.minimum(hi, 3.0))
        if i % 2:  # toward the stretched boundary: the elbow (the second joint) near 0
            q[1 if robot == "planar_2link" else (3 if robot == "panda" else 2)] *= 1e-3
        cfg = mink.Configuration(model, q)
        task = mink.FrameTask(site, "site", position_cost=position_cost,
                              orientation_cost=orientation_cost)  # fmt: skip
        # A target near the frame, as in tracking (jlog near identity).
        task.set_target(cfg.get_transform_frame_to_world(site, "site") @ mink.SE3.exp(
            rng.normal(scale=0.05, size=6)))  # fmt: skip
        ctrl = _controller(model, [task], q, singularity_damping=(LAM, EPS))
        srd = ctrl._binding.qp.workspace.frame_srd[0]
        sigma = _sigma_ref(task, cfg)
        if sigma >= EPS:  # decided by a Cholesky factorization, not computed
            assert np.isnan(srd[2]), (srd[2], sigma)
            assert srd[3] == 0.0
            continue
        assert abs(srd[2] - sigma) <= 1e-7, (srd[2], sigma)
        near += 1
        assert srd[3] == pytest.approx(damping_formula(srd[2], lambda_max=LAM, epsilon=EPS),
                                       abs=1e-15)  # fmt: skip
    assert near >= 1 or robot == "panda"  # the Panda's elbow offset keeps it off 0


def _stretched_ur5e() -> tuple[mujoco.MjModel, np.ndarray]:
    """The UR5e with its elbow straight (joint 3 at 0): the stretched-arm singularity."""
    model = qpik.load_robot("ur5e").model
    q = model.key("home").qpos.copy()
    q[2] = 0.0
    return model, q


def test_hessian_gets_lambda2_times_cost2_only_below_epsilon() -> None:
    model, q_str = _stretched_ur5e()
    q_home = model.key("home").qpos.copy()
    for q, singular in ((q_home, False), (q_str, True)):
        cfg = mink.Configuration(model, q)
        task = mink.FrameTask("tool", "site", position_cost=2.0, orientation_cost=0.5)
        task.set_target(cfg.get_transform_frame_to_world("tool", "site"))
        posture = mink.PostureTask(model, cost=1e-2)
        posture.set_target(q)
        on = _controller(model, [task, posture], q, singularity_damping=(LAM, EPS))
        off = _controller(model, [task, posture], q, singularity_damping=None)
        sigma, lam2 = on._binding.qp.workspace.frame_srd[0, 2:]
        assert bool(sigma < EPS) == singular, sigma
        dH = on._binding.qp.H - off._binding.qp.H
        expected = lam2 * 2.0**2  # the task's largest row cost, squared
        np.testing.assert_allclose(dH, expected * np.eye(model.nv), atol=1e-12)
        np.testing.assert_array_equal(on._binding.qp.c, off._binding.qp.c)
        if not singular:
            assert lam2 == 0.0
            np.testing.assert_array_equal(on._binding.qp.H, off._binding.qp.H)


def test_every_frame_batch_is_damped() -> None:
    """A site task (the kernel's batch) and a body task (assembled in Python) with the
    elbow straight: both frames damped, each by its own sigma."""
    model, q = _stretched_ur5e()
    cfg = mink.Configuration(model, q)
    tcp = mink.FrameTask("tool", "site", position_cost=1.0, orientation_cost=1.0)
    tcp.set_target(cfg.get_transform_frame_to_world("tool", "site"))
    hand = mink.FrameTask("wrist_3_link", "body", position_cost=1.0, orientation_cost=1.0)
    hand.set_target(cfg.get_transform_frame_to_world("wrist_3_link", "body"))
    on = _controller(model, [tcp, hand], q, singularity_damping=(LAM, EPS))
    off = _controller(model, [tcp, hand], q, singularity_damping=None)
    batches = on._binding.qp._frame_batches
    assert len(batches) == 2
    lam2 = [float(b.srd[0, 3]) for b in batches]
    sigmas = sorted(float(b.srd[0, 2]) for b in batches)
    refs = sorted([_sigma_ref(tcp, cfg), _sigma_ref(hand, cfg)])
    # At an exact singularity the Gram matrix's eigenvalue (sigma^2 ~ 1e-33) is below its
    # rounding (1e-16 sigma_max^2): sigma comes out ~1e-9 instead of ~1e-17, far below eps.
    np.testing.assert_allclose(sigmas, refs, rtol=1e-9, atol=1e-7)
    assert all(x > 0.0 for x in lam2)
    np.testing.assert_allclose(
        on._binding.qp.H - off._binding.qp.H, sum(lam2) * np.eye(model.nv), atol=1e-12
    )


def test_closed_loop_through_the_boundary_stops_the_reversal() -> None:
    """The Panda driven out of reach: without the damping the command reverses sign at
    most ticks; with it, seldom (the spec's measured run is in benchmarks/RESULTS.md)."""
    from qpik.experiment.experiment import Experiment
    from qpik.experiment.loop import run_loop
    from qpik.experiment.specfile.reader import load_spec

    spec = dataclasses.replace(load_spec(REPO / "tasks" / "panda_singularity.toml"), duration=2.5)
    # mink's QP otherwise (mink's damping, not the specs' floor; no acceleration bound; the
    # frame task's former lm_damping 0.1, not the default 2.0, which alone damps the
    # out-of-reach reversal: docs/smoothness.md, mechanism 4): the singularity damping
    # alone is compared.
    limits = dataclasses.replace(spec.limits, acceleration=None)
    spec = dataclasses.replace(spec, damping=1e-12, limits=limits, tasks=_lm(spec, 0.1))
    flips = {}
    for d in (spec.singularity_damping, None):
        exp = Experiment(dataclasses.replace(spec, singularity_damping=d))
        v = run_loop(exp, exp.n_ticks()).velocity
        sign = np.sign(np.where(np.abs(v) > 1e-3, v, 0.0))
        flips[d is not None] = int((np.diff(sign, axis=0) != 0).sum(axis=0).max())
    assert flips[False] > 100, flips
    assert flips[True] < 10, flips


def _lm(spec, lm: float) -> tuple:
    """The spec's tasks with the frame tasks' ``lm_damping`` set to ``lm``."""
    return tuple(
        dataclasses.replace(t, lm_damping=lm) if t.type.value == "frame" else t for t in spec.tasks
    )


@pytest.mark.parametrize(
    "bad", [(-1.0, 0.04), (0.2, 0.0), (0.2, float("nan")), (0.2,), "x", (0.2, float("inf"))]
)
def test_bad_parameters_raise(bad: object) -> None:
    model = qpik.load_robot("panda").model
    task = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0)
    with pytest.raises(qpik.InvalidInput, match="singularity_damping"):
        qpik.Controller(model, tasks=[task], singularity_damping=bad)  # type: ignore[arg-type]


def test_spec_key(tmp_path) -> None:
    from qpik.experiment.specfile.reader import loads_spec

    base = (REPO / "tasks" / "panda_singularity.toml").read_text()
    assert loads_spec(base).singularity_damping == (0.2, 0.04)
    off = base.replace("singularity_damping = { lambda_max = 0.2, epsilon = 0.04 }",
                       "singularity_damping = false")  # fmt: skip
    assert loads_spec(off).singularity_damping is None
    with pytest.raises(qpik.SpecError, match=r"solver\.singularity_damping\.epsilon"):
        loads_spec(base.replace("epsilon = 0.04", "epsilon = 0.0"))
    with pytest.raises(qpik.SpecError, match="did you mean 'lambda_max'"):
        loads_spec(base.replace("lambda_max = 0.2", "lambda_mx = 0.2"))


def test_chatter_criterion_fails_without_the_damping(tmp_path) -> None:
    """The specs' ``max_sign_changes_per_s`` acceptance: met with the damping, failed
    without it (2.5 s: out to the boundary and into the out-of-reach hold)."""
    from qpik.experiment.loop import run
    from qpik.experiment.specfile.reader import load_spec

    spec = load_spec(REPO / "tasks" / "panda_singularity.toml")
    spec = dataclasses.replace(spec, tasks=_lm(spec, 0.1))  # as above: the former default
    assert spec.acceptance.max_sign_changes_per_s == 5.0
    for damping, passes in ((spec.singularity_damping, True), (None, False)):
        result = run(
            dataclasses.replace(spec, singularity_damping=damping),
            out=tmp_path / str(passes),
            duration=2.5,
            plots=False,
        )
        check = {c.name: c for c in result.criteria}["max_sign_changes_per_s"]
        assert check.passed is passes, (damping, check)

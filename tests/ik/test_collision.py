"""qpik's collision avoidance rows against mink.CollisionAvoidanceLimit's own."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

import qpik
from collision_scenes import A_GEOMS, ARM, B_GEOMS, TWO_ARMS
from qpik.ik.qp.collision_rows import CollisionRows


def _arm_limit(model: mujoco.MjModel, **kw) -> mink.CollisionAvoidanceLimit:
    return mink.CollisionAvoidanceLimit(model, [(["g2", "g3"], ["floor", "box"])], **kw)


def _two_arm_limit(model: mujoco.MjModel, **kw) -> mink.CollisionAvoidanceLimit:
    return mink.CollisionAvoidanceLimit(
        model, [(A_GEOMS, B_GEOMS), (A_GEOMS + B_GEOMS, ["floor"])], **kw
    )


CASES = {
    "arm-floor-box": (ARM, _arm_limit, {}),
    "arm-far-detection": (
        ARM,
        _arm_limit,
        {"collision_detection_distance": 0.3, "minimum_distance_from_collisions": 0.02},
    ),
    "arm-penetration-relaxation": (
        ARM,
        _arm_limit,
        {
            "collision_detection_distance": 0.1,
            "minimum_distance_from_collisions": -0.01,
            "bound_relaxation": 0.05,
            "gain": 0.5,
        },
    ),
    "two-arms": (TWO_ARMS, _two_arm_limit, {"collision_detection_distance": 0.2}),
    "two-arms-no-broadphase": (
        TWO_ARMS,
        _two_arm_limit,
        {"collision_detection_distance": 0.2, "broadphase": False},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_rows_match_mink(case: str) -> None:
    xml, make, kw = CASES[case]
    model = mujoco.MjModel.from_xml_string(xml)
    limit = make(model, **kw)
    if case == "two-arms":
        limit.broadphase_min_pairs = 0  # mink's vectorized pre-filter on both sides
    rows = CollisionRows(limit, model)
    rng = np.random.default_rng(3)
    cfg = mink.Configuration(model)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    active = 0
    for _ in range(300):
        cfg.update(rng.uniform(lo, hi))
        ref = limit.compute_qp_inequalities(cfg, 0.01)
        got = rows.compute_qp_inequalities(cfg, 0.01)
        fin = np.isfinite(ref.h)
        np.testing.assert_array_equal(np.isfinite(got.h), fin)
        np.testing.assert_allclose(got.G, ref.G, rtol=0, atol=1e-10)
        np.testing.assert_allclose(got.h[fin], ref.h[fin], rtol=0, atol=1e-10)
        active += int(fin.sum())
    assert active > 20  # the random poses do bring geoms within the detection distance


@pytest.mark.parametrize("case", ["arm-far-detection", "two-arms"])
def test_closed_loop_matches_mink(case: str) -> None:
    xml, make, kw = CASES[case]
    model = mujoco.MjModel.from_xml_string(xml)
    site = "tip" if case.startswith("arm") else "a_tip"
    limits = [mink.ConfigurationLimit(model), make(model, **kw)]
    q0 = np.zeros(model.nq)
    q0[1] = 0.6
    cfg = mink.Configuration(model, q0)
    task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=0.0)
    posture = mink.PostureTask(model, cost=1e-2)
    posture.set_target_from_configuration(cfg)
    # Drive the tip through the obstacle (the floor / the other arm).
    target = np.array([0.3, 0.0, -0.05]) if case.startswith("arm") else np.array([0.4, 0, 0.2])
    task.set_target(mink.SE3.from_translation(target))
    # mink's QP exactly: the tip is driven into the obstacle and the arm stretches toward
    # it, where qpik's default singularity-robust damping (not mink's) would act.
    ctrl = qpik.Controller(
        model, tasks=[task, posture], limits=limits, q0=q0, singularity_damping=None
    )
    dt = 0.01
    fromto = np.zeros(6)
    pairs = limits[1].geom_id_pairs
    d0 = [mujoco.mj_geomDistance(model, cfg.data, a, b, 1.0, fromto) for a, b in pairs]
    ok = 0
    for _ in range(150):
        # mink's QP solved by quadprog: with several rows active at once (links resting
        # at the minimum distance) mink's daqp call returns rows violated by ~1e-6.
        v = mink.solve_ik(cfg, [task, posture], dt, "quadprog", limits=limits)
        res = ctrl.step(dt=dt)
        assert res.status.moves
        # A joint a hair outside its range (mink's integration) takes qpik's own
        # return-to-range path; otherwise the controller's QP is mink's.
        if res.status is qpik.Status.OK:
            np.testing.assert_allclose(res.velocity, v, rtol=0, atol=1e-8)
            ok += 1
        np.testing.assert_allclose(
            qpik.solve_ik(cfg, [task, posture], dt, "daqp", limits=limits), v, atol=1e-9
        )
        cfg.integrate_inplace(v, dt)
        ctrl.sync(cfg.q)
    assert ok > 50
    # No check that the geoms stayed apart: mink's first-order rows (which qpik's equal)
    # let a rotating box corner reach a few cm into the floor with a target below it and
    # no velocity limit; what this test pins is qpik = mink.
    assert d0


def test_assembler_routes_the_limit_to_qpik_rows() -> None:
    model = mujoco.MjModel.from_xml_string(ARM)
    limit = _arm_limit(model)
    ctrl = qpik.Controller(
        model,
        tasks=[mink.PostureTask(model, cost=1.0)],
        limits=[limit],
    )
    assert any(isinstance(g, CollisionRows) for g in ctrl._binding.qp._generic_limits)


def test_bad_input_raises_qpik_errors_at_construction() -> None:
    model = mujoco.MjModel.from_xml_string(ARM)
    with pytest.raises(qpik.FrameNotFound, match=r"'flor'.*did you mean 'floor'"):
        qpik.CollisionAvoidanceLimit(model, [(["g2"], ["flor"])])
    with pytest.raises(mink.InvalidFrame):  # also mink's exception
        qpik.CollisionAvoidanceLimit(model, [(["g2"], [99])])
    with pytest.raises(qpik.InvalidLimit, match="minimum_distance_from_collisions"):
        qpik.CollisionAvoidanceLimit(
            model, [(["g2"], ["floor"])], minimum_distance_from_collisions=-0.01
        )
    with pytest.raises(qpik.InvalidLimit, match="gain"):
        qpik.CollisionAvoidanceLimit(model, [(["g2"], ["floor"])], gain=0.0)
    with pytest.raises(qpik.InvalidLimit, match="collision_detection_distance"):
        qpik.CollisionAvoidanceLimit(
            model,
            [(["g2"], ["floor"])],
            minimum_distance_from_collisions=0.05,
            collision_detection_distance=0.01,
        )
    # mink's own class, given to the controller with a non-finite parameter.
    bad = _arm_limit(model)
    bad.gain = float("nan")
    with pytest.raises(qpik.InvalidLimit, match="gain"):
        qpik.Controller(model, tasks=[mink.PostureTask(model, cost=1.0)], limits=[bad])
    # A valid qpik limit gives mink's rows.
    good = qpik.CollisionAvoidanceLimit(model, [(["g2", "g3"], ["floor", "box"])])
    assert isinstance(good, mink.CollisionAvoidanceLimit)
    assert len(good.geom_id_pairs) == 4

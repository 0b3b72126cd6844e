"""Physics walking (issue 28): the measured centre of pressure and the DCM feedback.

- The CoP from ``mj_contactForce`` on the floor contacts (``qpik.experiment.sim.cop``)
  against the one from MuJoCo's own per-body contact wrenches (``cfrc_ext`` after
  ``mj_rnePostConstraint``, summed over the robot), and its normal force against m g.
- A physics run records it per tick and writes its inside fraction to ``metrics.json``.
- A walk in physics runs its IK on its reference state with the DCM feedback on the CoM
  target (``experiment/walking/stabilizer.py``), checked against the formula.
- Under ``-m physics``: the issue's bar on the shipped humanoid: it walks the 10 steps with
  the CoP inside; the slip bar is not met (xfail).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import qpik
from paths import REPO
from qpik.experiment.sim.cop import MeasuredCop
from qpik.experiment.sim.plant import PhysicsPlant
from qpik.experiment.walking.stabilizer import GRAVITY, ZMP_MARGIN, dcm, inside
from qpik.walk import polygon_margin

WALK_PHYSICS = REPO / "benchmarks" / "walking" / "humanoid_walk_physics.toml"


def _cop_from_body_wrenches(m: mujoco.MjModel, d: mujoco.MjData, h: float) -> np.ndarray:
    """The CoP on the plane ``z = h`` from the contact wrenches MuJoCo accumulates per body
    (``cfrc_ext``: torque then force, about the body's subtree root CoM)."""
    mujoco.mj_rnePostConstraint(m, d)
    torque, force = np.zeros(3), np.zeros(3)
    for b in range(1, m.nbody):
        o = d.subtree_com[m.body_rootid[b]]
        t, f = d.cfrc_ext[b, :3], d.cfrc_ext[b, 3:]
        torque += t + np.cross(o, f)  # about the world origin
        force += f
    # Moment about p = (x, y, h): T - p x F; its horizontal part vanishes at the CoP.
    px = (-torque[1] + h * force[0]) / force[2]
    py = (torque[0] + h * force[1]) / force[2]
    return np.array([px, py])


def test_measured_cop_matches_mujoco_s_body_wrenches_and_carries_the_weight() -> None:
    exp = qpik.Experiment("humanoid_squat", mode="physics")
    plant = exp.plant
    assert isinstance(plant, PhysicsPlant)
    meter = MeasuredCop(plant.model)
    weight = float(plant.model.body_subtreemass[1]) * -float(plant.model.opt.gravity[2])
    forces = []
    for k in range(80):
        # The tick records the CoP of the state it measured, the one before it.
        p, fz = meter.measure(plant.data)
        ref = _cop_from_body_wrenches(plant.model, plant.data, p[2]) if k else None
        record = exp.tick()
        assert record.balance is not None
        assert record.balance.cop is not None
        if k < 20:
            continue  # the first contacts settle
        np.testing.assert_allclose(record.balance.cop, [p[0], p[1], fz], atol=1e-12)
        np.testing.assert_allclose(p[:2], ref, atol=1e-6)
        assert record.balance.cop_margin > 0.03  # inside both soles, well off the edges
        forces.append(fz)
    assert abs(np.mean(forces) / weight - 1.0) < 0.02


def test_off_the_floor_has_no_cop() -> None:
    exp = qpik.Experiment("humanoid_squat", mode="physics")
    data = exp.plant.data
    data.qpos[2] += 0.5  # lift the robot off the floor
    mujoco.mj_forward(exp.plant.model, data)
    p, fz = MeasuredCop(exp.plant.model).measure(data)
    assert fz == 0.0
    assert np.isnan(p).all()


def test_a_physics_run_reports_the_cop_inside_fraction(tmp_path: Path) -> None:
    result = qpik.run("humanoid_squat", mode="physics", out=tmp_path, progress=False)
    cop = result.metrics["balance"]["measured_cop"]
    assert cop["inside_fraction"] == 1.0
    assert cop["off_floor_ticks"] == 0
    assert cop["margin_min"] > 0.0
    series = result.timeseries.balance
    assert series is not None
    assert series.cop is not None
    assert series.cop_margin is not None
    assert series.cop.shape == (len(result.timeseries.t), 3)
    # Read back from timeseries.npz.
    again = qpik.RunResult.load(tmp_path).timeseries.balance
    assert again is not None
    assert again.cop is not None
    np.testing.assert_array_equal(again.cop, series.cop)


def test_kinematic_runs_have_no_measured_cop(tmp_path: Path) -> None:
    result = qpik.run("humanoid_squat", mode="kinematic", out=tmp_path, progress=False)
    assert result.metrics["balance"]["measured_cop"] is None


def test_a_physics_walk_runs_its_ik_open_loop_with_dcm_feedback() -> None:
    exp = qpik.Experiment(WALK_PHYSICS, mode="physics")
    walk, plant = exp.walk, exp.plant
    assert walk is not None
    assert walk.stabilizer is not None
    assert isinstance(plant, PhysicsPlant)
    assert not plant.closed_loop  # the IK integrates its own reference state
    stab = walk.stabilizer
    assert (stab.gain, stab.zmp_gain, stab.feedforward) == (2.0, 2.0, 1.5)
    assert stab.omega == pytest.approx(math.sqrt(GRAVITY / walk.com_height))
    support = plant.support_compensation
    assert support is not None
    assert stab.support is support
    for _ in range(500):  # into the shift onto the first support foot
        exp.tick()
    k = exp.tick_count
    m, d = plant.model, plant.data
    mujoco.mj_subtreeVel(m, d)
    body = stab.body
    c, v = d.subtree_com[body][:2].copy(), d.subtree_linvel[body][:2].copy()
    pat = walk.pattern
    ref, vref, zref = pat.com.position[k], pat.com.velocity[k], pat.com.zmp[k]
    w = stab.omega
    error = (c + v / w) - (ref + vref / w)
    walk.update(k)
    # The CoM target: the plan plus k (xi_ref - xi_measured).
    np.testing.assert_allclose(
        np.asarray(walk.com.reference)[:2], ref - stab.gain * error, atol=1e-12
    )
    # The desired ZMP (inside the polygon here) and the supports' frame acceleration.
    zmp = zref + (1.0 + stab.zmp_gain / w) * error
    poly = pat.support_polygon(k)
    assert polygon_margin(zmp, poly) > ZMP_MARGIN
    np.testing.assert_allclose(stab.zmp, zmp, atol=1e-12)
    np.testing.assert_allclose(support.acceleration[:2], 1.5 * w * w * (c - zmp), atol=1e-9)
    assert support.acceleration[2] == 0.0
    np.testing.assert_allclose(dcm([1.0, 2.0], [0.5, -1.0], 2.0), [1.25, 1.5])


def test_the_desired_zmp_is_kept_inside_the_polygon() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    p = inside(np.array([0.5, 0.5]), np.array([2.5, 0.5]), square, 0.1)
    np.testing.assert_allclose(p, [0.9, 0.5], atol=1e-8)
    np.testing.assert_array_equal(
        inside(np.array([0.5, 0.5]), np.array([0.6, 0.5]), square, 0.1), [0.6, 0.5]
    )


def test_the_wrench_feedforward_is_the_bias_of_the_accelerated_frame() -> None:
    """The supports' compensation with ``acceleration = a`` is the quasi-static one of the
    gravity ``g - a``: on one foot, the sole's wrench then carries ``-m a`` too."""
    exp = qpik.Experiment(WALK_PHYSICS, mode="physics")
    plant = exp.plant
    assert isinstance(plant, PhysicsPlant)
    support = plant.support_compensation
    assert support is not None
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    a = np.array([0.8, -1.2, 0.0])
    support.acceleration[:] = a
    moved = support.forces(d)
    support.acceleration[:] = 0.0
    g0 = np.array(m.opt.gravity)
    m.opt.gravity[:] = g0 - a
    try:
        mujoco.mj_forward(m, d)
        expected = support.forces(d)
    finally:
        m.opt.gravity[:] = g0
        mujoco.mj_forward(m, d)
    np.testing.assert_allclose(moved, expected, atol=1e-9)
    assert not np.allclose(moved, support.forces(d))


@pytest.fixture(scope="module")
def walked(tmp_path_factory: pytest.TempPathFactory) -> qpik.RunResult:
    out = tmp_path_factory.mktemp("walk_physics")
    return qpik.run(WALK_PHYSICS, mode="physics", out=out, progress=False)


@pytest.mark.physics
def test_the_humanoid_walks_10_steps_in_physics(walked: qpik.RunResult) -> None:
    """Issue 28's bar, the parts met: 10 steps of 15 cm without falling (the pelvis within
    5 cm of its standing height, 1.4 m forward), the measured CoP inside the support
    polygon on at least 99% of the ticks, no instability, every tick OK."""
    m = walked.metrics
    b = m["balance"]
    start = b["pelvis_height"]["initial"]
    assert start - b["pelvis_height"]["min"] <= 0.05
    assert m["walk"]["progress"] >= 1.4
    assert len(m["walk"]["steps"]) == 11  # 10 steps and the closing one
    assert b["measured_cop"]["inside_fraction"] >= 0.99
    assert b["measured_cop"]["off_floor_ticks"] == 0
    assert m["sanity"]["instability_warnings"]["total"] == 0
    assert m["non_ok_ticks"] == 0
    print(
        f"\nhumanoid physics walk: pelvis min {b['pelvis_height']['min']:.4f} m (start "
        f"{start:.4f}), progress {m['walk']['progress']:.3f} m, CoP inside "
        f"{b['measured_cop']['inside_fraction']:.4f}, slip {b['foot_slip']['max'] * 1e3:.1f} mm"
    )


@pytest.mark.physics
@pytest.mark.xfail(
    strict=True,
    reason="issue 28 not met: a held foot moves up to 2.8 cm (bar 1 cm); each foot lands "
    "pitched and rotates flat during its stance",
)
def test_the_humanoid_s_feet_slip_at_most_1_cm_per_step(walked: qpik.RunResult) -> None:
    assert walked.passed, [c.name for c in walked.failures]
    assert walked.metrics["balance"]["foot_slip"]["max"] <= 0.01

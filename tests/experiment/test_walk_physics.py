"""Physics walking (issue 28): the measured centre of pressure and the DCM feedback.

- The CoP from ``mj_contactForce`` on the floor contacts (``qpik.experiment.sim.cop``)
  against the one from MuJoCo's own per-body contact wrenches (``cfrc_ext`` after
  ``mj_rnePostConstraint``, summed over the robot), and its normal force against m g.
- A physics run records it per tick and writes its inside fraction to ``metrics.json``.
- A walk in physics runs its IK on its reference state with the DCM feedback on the CoM
  target (``experiment/walking/stabilizer.py``), checked against the formula.
- Under ``-m physics``: the issue's bar on the shipped humanoid (not met: xfail).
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
from qpik.experiment.walking.stabilizer import GRAVITY, dcm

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
    assert not plant.closed_loop  # the IK integrates its own reference state
    stab = walk.stabilizer
    assert stab.gain == 2.0
    assert stab.omega == pytest.approx(math.sqrt(GRAVITY / walk.com_height))
    com_binding = walk.com
    for _ in range(30):
        exp.tick()
    # The CoM target of the next tick: the plan plus k (xi_ref - xi_measured).
    k = exp.tick_count
    m, d = plant.model, plant.data  # type: ignore[attr-defined]
    mujoco.mj_subtreeVel(m, d)
    body = stab.body
    c, v = d.subtree_com[body][:2].copy(), d.subtree_linvel[body][:2].copy()
    ref, vref = walk.pattern.com.position[k], walk.pattern.com.velocity[k]
    expected = ref + stab.gain * ((ref + vref / stab.omega) - (c + v / stab.omega))
    walk.update(k)
    np.testing.assert_allclose(np.asarray(com_binding.reference)[:2], expected, atol=1e-12)
    np.testing.assert_allclose(dcm([1.0, 2.0], [0.5, -1.0], 2.0), [1.25, 1.5])


@pytest.mark.physics
@pytest.mark.xfail(
    strict=True,
    reason="issue 28 not met: the shipped humanoid falls during the second step in physics "
    "(pelvis below its band at about 4.5 s; the stance ankle-roll servo sags and the "
    "lateral sway overshoots to the stance foot's outer edge)",
)
def test_the_humanoid_walks_10_steps_in_physics(tmp_path: Path) -> None:
    result = qpik.run(WALK_PHYSICS, mode="physics", out=tmp_path, progress=False)
    assert result.passed, [c.name for c in result.failures]

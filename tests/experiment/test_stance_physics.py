"""humanoid_single_leg in physics (issue 28): a stance balanced as a walk is.

- The limbs' inertia feedforward (``experiment/walking/inertia.py``): with a reference
  acceleration the support compensation is MuJoCo's ``M qdd + qfrc_bias`` (``mj_mulM``);
  the supports' chains are the legs' joints; the stance runs the IK on its reference.
- The stance reference's ZMP is the linear inverted pendulum's ``c - c_ddot / omega^2``.
- Under ``-m physics``: the shipped spec passes its physics acceptance (it stands on one
  leg, the lifted foot lands back within 1 cm, the CoP inside on 99% of the ticks).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import qpik
from qpik.experiment.sim.plant import PhysicsPlant
from qpik.experiment.walking.inertia import LimbInertia, support_chain
from qpik.experiment.walking.stance import StanceStabilizer


def _single_leg() -> qpik.Experiment:
    return qpik.Experiment("humanoid_single_leg", mode="physics")


def test_a_released_contact_balances_on_the_measured_dcm_with_the_limbs_inertia() -> None:
    exp = _single_leg()
    plant = exp.plant
    assert isinstance(plant, PhysicsPlant)
    assert not plant.closed_loop  # the IK runs on its reference
    assert isinstance(exp.stance, StanceStabilizer)
    assert isinstance(exp.inertia, LimbInertia)
    assert qpik.Experiment("humanoid_single_leg", mode="kinematic").stance is None
    assert qpik.Experiment("humanoid_squat", mode="physics").stance is None  # no release


def test_the_supports_chains_are_the_legs() -> None:
    exp = _single_leg()
    plant = exp.plant
    assert isinstance(plant, PhysicsPlant)
    m = plant.model
    support = plant.support_compensation
    assert support is not None
    for contact in support.contacts:
        side = contact.frame_name.split("_")[0]
        names = {
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.dof_jntid[d]))
            for d in support_chain(m, contact)
        }
        assert len(names) == 6, names  # hip (3), knee, ankle (2)
        assert all(n.startswith(side + "_") for n in names), names


def test_the_inertia_feedforward_is_m_qdd_plus_the_bias() -> None:
    """No support active: the compensation is the plain inverse dynamics of ``qdd``:
    MuJoCo's recursive Newton-Euler (``mj_rne`` with accelerations) plus the dofs'
    armature ``a_i qdd_i`` (which ``mj_rne`` leaves out)."""
    exp = _single_leg()
    plant = exp.plant
    assert isinstance(plant, PhysicsPlant)
    support = plant.support_compensation
    assert support is not None
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    for c in support.contacts:
        c.active = False
    qdd = np.random.default_rng(0).normal(size=m.nv)
    qdd[support.base_dofs] = 0.0
    support.joint_acceleration = qdd
    got = support.forces(d)
    expected = np.zeros(m.nv)
    qacc = np.array(d.qacc)
    d.qacc[:] = qdd
    mujoco.mj_rne(m, d, 1, expected)
    d.qacc[:] = qacc
    expected += m.dof_armature * qdd
    base = support.base_dofs
    np.testing.assert_allclose(got[base.stop :], expected[base.stop :], atol=1e-9)
    support.joint_acceleration = None
    np.testing.assert_allclose(support.forces(d)[base.stop :], d.qfrc_bias[base.stop :])


def test_the_stance_reference_zmp_is_the_pendulum_s() -> None:
    exp = _single_leg()
    stance = exp.stance
    assert isinstance(stance, StanceStabilizer)
    traj = stance.com.trajectory
    assert traj is not None
    w2 = stance.dcm.omega**2
    for t in (1.0, 1.3, 6.2, 7.0):
        c, v, zmp = stance.reference(t)
        h = 1e-4
        acc = (np.asarray(traj.at(t + h)) - 2 * c + np.asarray(traj.at(t - h))) / h**2
        vel = (np.asarray(traj.at(t + h)) - np.asarray(traj.at(t - h))) / (2 * h)
        np.testing.assert_allclose(v, vel, atol=2e-3)
        np.testing.assert_allclose(zmp, c[:2] - acc[:2] / w2, atol=2e-3)


@pytest.mark.physics
def test_humanoid_single_leg_passes_in_physics(tmp_path: Path) -> None:
    result = qpik.run("humanoid_single_leg", mode="physics", out=tmp_path, progress=False)
    assert result.passed, [c.name for c in result.failures]
    m = result.metrics
    b = m["balance"]
    assert b["measured_cop"]["inside_fraction"] >= 0.99
    assert b["pelvis_height"]["initial"] - b["pelvis_height"]["min"] <= 0.05
    left = b["contacts"]["left_foot"]
    print(
        f"\nhumanoid_single_leg physics: pelvis min {b['pelvis_height']['min']:.4f} m "
        f"(start {b['pelvis_height']['initial']:.4f}), CoP inside "
        f"{b['measured_cop']['inside_fraction']:.4f} (margin min "
        f"{b['measured_cop']['margin_min'] * 1e3:.1f} mm), landed foot drift "
        f"{left['drift_position'] * 1e3:.1f} mm / {left['drift_orientation'] * 1e3:.1f} mrad, "
        f"slip {b['foot_slip']['max'] * 1e3:.1f} mm"
    )

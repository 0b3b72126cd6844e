"""Gravity compensation on supports (experiment/balance.py) and the balance figures
(report/balance.py)."""

from __future__ import annotations

import mujoco
import numpy as np

import qpik
from qpik.experiment.report.balance import BalanceSeries, contact_slip
from qpik.experiment.sim.gravity import SupportedGravityCompensation
from qpik.experiment.sim.plant import robot_scene

SOLE = (0.18, 0.07)


def _standing() -> tuple[mujoco.MjModel, mujoco.MjData, list[qpik.Contact]]:
    robot = qpik.load_robot("humanoid")
    scene = robot_scene(robot)
    data = mujoco.MjData(scene)
    data.qpos[:] = scene.key("stand").qpos
    mujoco.mj_forward(scene, data)
    return (
        scene,
        data,
        [qpik.Contact("left_foot", sole=SOLE), qpik.Contact("right_foot", sole=SOLE)],
    )


def _jac(model: mujoco.MjModel, data: mujoco.MjData, site: str) -> np.ndarray:
    jac = np.zeros((6, model.nv))
    mujoco.mj_jacSite(model, data, jac[:3], jac[3:], model.site(site).id)
    return jac


def test_the_feet_carry_the_robot() -> None:
    """The feedforward is ``qfrc_bias - J_c^T f`` with wrenches ``f`` that hold the base:
    zero on the base, and a stance knee pushes the robot up (the plain ``qfrc_bias``,
    a pelvis held fixed, has the legs hold only themselves)."""
    model, data, feet = _standing()
    comp = SupportedGravityCompensation(model, feet)
    tau = comp.forces(data)
    assert np.all(tau[:6] == 0.0)
    J = np.vstack([_jac(model, data, f) for f in ("left_foot", "right_foot")])
    # tau = bias - J^T f for some f with J_base^T f = bias_base: solve for f, check.
    f = np.linalg.lstsq(J.T, data.qfrc_bias - tau, rcond=None)[0]
    assert np.allclose(J.T @ f, data.qfrc_bias - tau, atol=1e-6)
    assert np.allclose(J[:, :6].T @ f, data.qfrc_bias[:6], atol=1e-6)
    knee = model.joint("left_knee_joint").dofadr[0]
    assert abs(tau[knee]) > 5.0 * abs(data.qfrc_bias[knee])
    # A nearly symmetric stance: each foot carries about half the weight (by force).
    weight = float(np.sum(model.body_mass)) * 9.81
    assert abs(f[2] - f[8]) < 2e-3 * weight
    assert abs(f[2] + f[8] - weight) < 1e-3 * weight


def test_released_supports_and_the_air() -> None:
    """A released foot carries nothing; with no support the joints get the plain bias."""
    model, data, feet = _standing()
    comp = SupportedGravityCompensation(model, feet)
    both = comp.forces(data)
    feet[0].active = False
    one = comp.forces(data)
    left_ankle = model.joint("left_ankle_pitch_joint").dofadr[0]
    right_knee = model.joint("right_knee_joint").dofadr[0]
    assert abs(one[right_knee]) > 1.5 * abs(both[right_knee])  # carries it all
    assert one[left_ankle] == np.float64(data.qfrc_bias[left_ankle])  # a hanging leg
    feet[1].active = False
    air = comp.forces(data)
    assert np.array_equal(air[6:], data.qfrc_bias[6:])


def test_contact_slip_restarts_when_a_contact_is_set_down() -> None:
    """Slip is the horizontal slide since the contact last became active."""
    active = np.array([[1], [1], [0], [1], [1]], dtype=bool)
    x = np.array([0.0, 0.004, 0.5, 0.5, 0.502])
    pos = np.zeros((5, 1, 3))
    pos[:, 0, 0] = x
    pos[:, 0, 2] = [0.0, 0.1, 0.2, 0.0, 0.3]  # height does not count
    series = BalanceSeries(
        contact_names=("foot",),
        active=active,
        position=pos,
        support_margin=np.zeros(5),
        target_margin=np.full(5, np.nan),
        base_height=np.full(5, np.nan),
    )
    assert contact_slip(series) == np.float64(0.004)


def test_the_floor_only_pushes() -> None:
    """Legs rolled so that the CoM lies beyond the right foot (away from the left): the
    least-norm split would pull the left foot down, so it is dropped; the right foot
    carries the robot and the left leg gets its plain bias (it hangs)."""
    model, data, feet = _standing()
    for joint, angle in (("hip_roll", 0.35), ("ankle_roll", -0.35)):
        for side in ("left", "right"):
            data.qpos[model.joint(f"{side}_{joint}_joint").qposadr[0]] = angle
    mujoco.mj_forward(model, data)
    com_y = data.subtree_com[1][1]
    assert com_y < data.site_xpos[model.site("right_foot").id][1]
    tau = SupportedGravityCompensation(model, feet).forces(data)
    left_knee = model.joint("left_knee_joint").dofadr[0]
    assert tau[left_knee] == data.qfrc_bias[left_knee]
    feet[0].active = False  # the same as releasing the left contact
    assert np.array_equal(SupportedGravityCompensation(model, feet).forces(data), tau)

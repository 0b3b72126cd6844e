"""The geometric Jacobian of a DH chain against MuJoCo (mj_jacSite, mj_jacBody) and
finite differences; the velocity and force mappings."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from textbook_arms import TABLES, random_q, set_q

import qpik
from paths import MODELS
from qpik.kinematics import (
    dh_jacobian,
    dh_model,
    frame_jacobian,
    frame_velocity,
    joint_torques,
    load_dh_table,
)


def mj_site_jacobian(model: mujoco.MjModel, data: mujoco.MjData, site: str) -> np.ndarray:
    J = np.zeros((6, model.nv))
    mujoco.mj_jacSite(model, data, J[:3], J[3:], model.site(site).id)
    return J


@pytest.mark.parametrize("name", sorted(TABLES))
def test_jacobian_equals_mj_jac_site(name: str) -> None:
    table = TABLES[name]()
    model = dh_model(table)
    data = mujoco.MjData(model)
    q = random_q(table, np.random.default_rng(10), 100)
    worst = 0.0
    frames = [*range(table.n + 1), "tool"]
    batch = {f: dh_jacobian(table, q, frame=f) for f in frames}
    local = {f: dh_jacobian(table, q, frame=f, local=True) for f in frames}
    for k in range(len(q)):
        set_q(model, data, q[k])
        for f in frames:
            site = f if f == "tool" else f"frame{f}"
            J = mj_site_jacobian(model, data, site)
            worst = max(worst, float(np.abs(batch[f][k] - J).max()))
            Jl = frame_jacobian(model, data, site, kind="site", local=True)
            worst = max(worst, float(np.abs(local[f][k] - Jl).max()))
    assert worst < 1e-12, worst


def test_jacobian_equals_mj_jac_body_on_the_shipped_panda() -> None:
    table = load_dh_table(MODELS / "panda" / "dh.toml")
    model = qpik.load_model("panda")
    data = mujoco.MjData(model)
    worst = 0.0
    for q in random_q(table, np.random.default_rng(11), 100):
        set_q(model, data, q)
        for i in range(table.n + 1):
            J = np.zeros((6, model.nv))
            mujoco.mj_jacBody(model, data, J[:3], J[3:], model.body(f"link{i}").id)
            worst = max(worst, float(np.abs(dh_jacobian(table, q, frame=i) - J).max()))
            Jb = frame_jacobian(model, data, f"link{i}", kind="body")
            worst = max(worst, float(np.abs(Jb - J).max()))
    assert worst < 1e-12, worst


def _vee(W: np.ndarray) -> np.ndarray:
    return 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])


@pytest.mark.parametrize("name", sorted(TABLES))
def test_jacobian_equals_finite_differences(name: str) -> None:
    table = TABLES[name]()
    h = 1e-6
    worst = 0.0
    for q in random_q(table, np.random.default_rng(12), 20):
        for local in (False, True):
            J = dh_jacobian(table, q, local=local)
            T = table.fk(q)
            for i in range(table.n):
                dq = np.zeros(table.n)
                dq[i] = h
                Tp, Tm = table.fk(q + dq), table.fk(q - dq)
                v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
                w = _vee((Tp[:3, :3] - Tm[:3, :3]) @ T[:3, :3].T) / (2 * h)
                if local:
                    v, w = T[:3, :3].T @ v, T[:3, :3].T @ w
                worst = max(worst, float(np.abs(J[:, i] - np.concatenate([v, w])).max()))
    assert worst < 1e-6, worst


def test_outboard_joints_have_zero_columns_and_shapes() -> None:
    table = TABLES["stanford-standard"]()
    q = random_q(table, np.random.default_rng(13), 5)
    J = dh_jacobian(table, q, frame=3)
    assert J.shape == (5, 6, 6)
    assert not J[:, :, 3:].any()
    assert dh_jacobian(table, q[0]).shape == (6, 6)
    # the prismatic joint 3 moves the tool along its axis and does not rotate it
    Jt = dh_jacobian(table, q[0])
    assert not Jt[3:, 2].any()
    np.testing.assert_allclose(np.linalg.norm(Jt[:3, 2]), 1.0, atol=1e-15)


def test_velocity_and_force_mappings() -> None:
    table = TABLES["puma560-standard"]()
    rng = np.random.default_rng(14)
    q = random_q(table, rng, 1)[0]
    qdot = rng.normal(size=table.n)
    J = dh_jacobian(table, q)
    xdot = frame_velocity(J, qdot)
    h = 1e-6
    Tp, Tm = table.fk(q + h * qdot), table.fk(q - h * qdot)
    np.testing.assert_allclose(xdot[:3], (Tp[:3, 3] - Tm[:3, 3]) / (2 * h), atol=1e-7)
    wrench = rng.normal(size=6)
    tau = joint_torques(J, wrench)
    np.testing.assert_allclose(tau, J.T @ wrench, rtol=0, atol=1e-15)
    # power balance: F . xdot = tau . qdot
    assert float(wrench @ xdot) == pytest.approx(float(tau @ qdot), rel=1e-12)
    # batches
    Jb = dh_jacobian(table, np.stack([q, q]))
    np.testing.assert_allclose(frame_velocity(Jb, np.stack([qdot, qdot]))[1], xdot, atol=1e-15)
    assert joint_torques(Jb, np.stack([wrench, wrench])).shape == (2, table.n)
    with pytest.raises(qpik.InvalidInput, match=r"qdot has shape \(5,\)"):
        frame_velocity(J, qdot[:5])
    with pytest.raises(qpik.InvalidInput, match="not finite"):
        joint_torques(J, np.full(6, np.nan))


def test_frame_not_in_the_model() -> None:
    model = qpik.load_model("panda")
    data = mujoco.MjData(model)
    with pytest.raises(qpik.FrameNotFound, match=r"site 'tcpp' not found.*did you mean 'tcp'"):
        frame_jacobian(model, data, "tcpp")
    with pytest.raises(qpik.FrameNotFound, match="frame type 'joint'"):
        frame_jacobian(model, data, "joint1", kind="joint")


@pytest.mark.parametrize("name", ["puma560-modified", "stanford-modified"])
def test_jacobian_equals_mj_jac_body_on_the_generated_model(name: str) -> None:
    """In the modified convention body ``link<i>`` of the generated MJCF is DH frame i."""
    table = TABLES[name]()
    model = dh_model(table)
    data = mujoco.MjData(model)
    worst = 0.0
    for q in random_q(table, np.random.default_rng(15), 100):
        set_q(model, data, q)
        for i in range(1, table.n + 1):
            Jb = np.zeros((6, model.nv))
            mujoco.mj_jacBody(model, data, Jb[:3], Jb[3:], model.body(f"link{i}").id)
            J = dh_jacobian(table, q, frame=i)
            worst = max(worst, float(np.abs(J - Jb).max()))
    assert worst < 1e-12, worst

"""Singularity and manipulability analysis; the adaptive-damping formula."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from textbook_arms import planar_2link_lengths

import qpik
from paths import MODELS
from qpik.kinematics import (
    DHLink,
    DHTable,
    DirectionKind,
    TaskLayout,
    analyze_dh,
    analyze_frame,
    analyze_jacobian,
    dh_jacobian,
    load_dh_table,
    manipulability,
    singularity_damping,
)


def planar_2link_table() -> DHTable:
    l1, l2 = planar_2link_lengths()
    return DHTable((DHLink(a=l1, alpha=0.0, d=0.0), DHLink(a=l2, alpha=0.0, d=0.0)))


@pytest.mark.parametrize("q1", [0.0, 0.7, -2.0])
def test_stretched_two_link_rank_one_w_zero_lost_along_the_arm(q1: float) -> None:
    along = np.array([math.cos(q1), math.sin(q1)])
    a = analyze_dh(planar_2link_table(), [q1, 0.0], rows=slice(0, 2))
    assert a.layout is TaskLayout.LINEAR
    assert a.rank == 1
    assert a.singular
    assert a.manipulability == pytest.approx(0.0, abs=1e-15)
    assert a.sigma_min == pytest.approx(0.0, abs=1e-15)
    assert a.condition_number > 1e15
    (lost,) = a.lost_directions
    assert abs(float(lost.vector @ along)) == pytest.approx(1.0, abs=1e-12)
    assert lost.kind is DirectionKind.TRANSLATION
    # the same from MuJoCo's Jacobian of the shipped model
    model = qpik.load_model("planar_2link")
    b = analyze_frame(model, [q1, 0.0], "ee", rows=slice(0, 2))
    assert (b.rank, len(b.lost_directions)) == (1, 1)
    assert abs(float(b.lost_directions[0].vector @ along)) == pytest.approx(1.0, abs=1e-12)
    assert b.manipulability == pytest.approx(0.0, abs=1e-15)


def test_stretched_two_link_full_twist_classification() -> None:
    model = qpik.load_model("planar_2link")
    a = analyze_frame(model, [0.0, 0.0], "ee")
    # 6 x 2: y and yaw remain; x (along the arm), z, roll and pitch are lost
    assert a.rank == 2
    assert len(a.lost_directions) == 4
    assert (a.lost_translations, a.lost_rotations) == (2, 2)
    lost_t = np.array(
        [d.vector[:3] for d in a.lost_directions if d.kind is DirectionKind.TRANSLATION]
    )
    # x lies in the span of the lost translations
    x = np.array([1.0, 0.0, 0.0])
    assert np.linalg.norm(lost_t.T @ (lost_t @ x)) == pytest.approx(1.0, abs=1e-12)
    # away from it only the out-of-plane directions are lost
    bent = analyze_frame(model, [0.0, 1.0], "ee")
    assert bent.rank == 2
    assert bent.lost_translations == 1
    assert bent.lost_rotations == 2


def test_panda_ready_pose_matches_an_independent_svd() -> None:
    robot = qpik.load_robot("panda")
    q = robot.keyframe("home")  # Franka's "ready" pose
    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    J = np.zeros((6, model.nv))
    mujoco.mj_jacSite(model, data, J[:3], J[3:], model.site("tcp").id)
    s = np.linalg.svd(J, compute_uv=False)
    w = math.sqrt(np.linalg.det(J @ J.T))
    a = analyze_frame(model, q, "tcp")
    assert a.sigma_min == pytest.approx(s[-1], rel=1e-12)
    assert a.sigma_max == pytest.approx(s[0], rel=1e-12)
    assert a.manipulability == pytest.approx(w, rel=1e-9)
    assert a.manipulability == pytest.approx(float(np.prod(s)), rel=1e-12)
    assert a.rank == 6
    assert not a.lost_directions
    # the DH table gives the same at its tool (the flange) as MuJoCo's flange site
    table = load_dh_table(MODELS / "panda" / "dh.toml")
    d = analyze_dh(table, q)
    f = analyze_frame(model, q, "flange")
    np.testing.assert_allclose(d.singular_values, f.singular_values, rtol=1e-12)
    # the ellipsoid: J J^T = U diag(sigma^2) U^T
    U, r = a.ellipsoid_axes, a.ellipsoid_radii
    np.testing.assert_allclose(U @ np.diag(r**2) @ U.T, J @ J.T, atol=1e-12)


def test_ur5e_wrist_and_elbow_singularities() -> None:
    table = load_dh_table(MODELS / "ur5e" / "dh.toml")
    q = np.array([0.3, -1.0, 1.2, -0.8, 0.0, 0.4])  # wrist: q5 = 0, joints 4 and 6 parallel
    a = analyze_dh(table, q)
    assert a.rank == 5
    assert len(a.lost_directions) == 1
    J = dh_jacobian(table, q)
    u = a.lost_directions[0].vector
    assert np.abs(J.T @ u).max() < 1e-12  # no joint velocity produces it
    q_elbow = np.array([0.3, -1.0, 0.0, -0.8, 1.0, 0.4])  # elbow: forearm in line with the arm
    e = analyze_dh(table, q_elbow)
    assert e.rank == 5
    assert np.abs(dh_jacobian(table, q_elbow).T @ e.lost_directions[0].vector).max() < 1e-12
    home = analyze_dh(table, qpik.load_robot("ur5e").keyframe("home"))
    assert home.rank == 6
    assert home.sigma_min == pytest.approx(0.22, abs=0.01)


def test_analysis_options_and_bad_input() -> None:
    J = np.array([[1.0, 0.0], [0.0, 1e-8]])
    assert analyze_jacobian(J).rank == 2
    assert analyze_jacobian(J, tol=1e-6).rank == 1
    assert analyze_jacobian(np.zeros((3, 3))).condition_number == math.inf
    wide = analyze_jacobian(np.ones((3, 1)))
    assert (wide.sigma_min, wide.manipulability, wide.rank) == (0.0, 0.0, 1)
    np.testing.assert_allclose(manipulability(np.stack([J, 2 * J])), [1e-8, 4e-8], rtol=1e-12)
    assert manipulability(np.ones((3, 1))) == 0.0
    with pytest.raises(qpik.InvalidInput, match="not finite"):
        analyze_jacobian([[np.nan, 0.0]])
    with pytest.raises(qpik.InvalidInput, match=r"J has shape \(3,\)"):
        analyze_jacobian(np.ones(3))
    with pytest.raises(qpik.InvalidInput, match="a twist layout needs 6 rows"):
        analyze_jacobian(np.ones((3, 3)), layout="twist")
    with pytest.raises(qpik.InvalidInput, match="unknown task layout 'twists'"):
        analyze_jacobian(np.ones((3, 3)), layout="twists")
    with pytest.raises(qpik.InvalidInput, match="tol must be finite"):
        analyze_jacobian(J, tol=-1.0)
    table = planar_2link_table()
    with pytest.raises(qpik.InvalidInput, match="mix linear and angular rows"):
        analyze_dh(table, [0.0, 0.0], rows=slice(2, 4))
    model = qpik.load_model("planar_2link")
    with pytest.raises(qpik.FrameNotFound, match="site 'tool' not found"):
        analyze_frame(model, [0.0, 0.0], "tool")
    with pytest.raises(qpik.InvalidInput, match=r"q has shape \(3,\), expected \(nq=2,\)"):
        analyze_frame(model, [0.0, 0.0, 0.0], "ee")


def test_singularity_damping_formula() -> None:
    lam, eps = 0.2, 0.05
    assert singularity_damping(0.0, lambda_max=lam, epsilon=eps) == pytest.approx(lam**2)
    assert singularity_damping(eps / 2, lambda_max=lam, epsilon=eps) == pytest.approx(0.75 * lam**2)
    assert singularity_damping(eps, lambda_max=lam, epsilon=eps) == 0.0
    assert singularity_damping(1.0, lambda_max=lam, epsilon=eps) == 0.0
    s = np.linspace(0.0, 2 * eps, 201)
    lam2 = singularity_damping(s, lambda_max=lam, epsilon=eps)
    assert lam2.shape == s.shape
    assert (np.diff(lam2) <= 0).all()  # grows as sigma_min falls
    np.testing.assert_allclose(lam2, np.where(s < eps, lam**2 * (1 - (s / eps) ** 2), 0.0))
    # continuous at epsilon
    assert singularity_damping(eps * (1 - 1e-9), lambda_max=lam, epsilon=eps) < 1e-9
    for kwargs, fragment in (
        ({"lambda_max": -1.0, "epsilon": eps}, "lambda_max must be finite and >= 0"),
        ({"lambda_max": lam, "epsilon": 0.0}, "epsilon must be finite and > 0"),
        ({"lambda_max": math.nan, "epsilon": eps}, "lambda_max"),
    ):
        with pytest.raises(qpik.InvalidInput, match=fragment):
            singularity_damping(0.01, **kwargs)
    with pytest.raises(qpik.InvalidInput, match="sigma_min must be finite and >= 0"):
        singularity_damping(-0.1, lambda_max=lam, epsilon=eps)

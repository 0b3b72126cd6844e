"""Closed-form IK: the planar 2-link arm and the UR family (on the shipped ur5e)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from textbook_arms import pose, set_q

import qpik
from paths import MODELS
from qpik.kinematics import (
    DHLink,
    DHTable,
    check_ur_family,
    load_dh_table,
    planar_2link_ik,
    ur_ik,
)

L1, L2 = 0.5, 0.4  # planar_2link's links (read from the model in the workspace test)


def fk2(q: np.ndarray, l1: float = L1, l2: float = L2) -> np.ndarray:
    return np.array(
        [
            l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
            l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1]),
        ]
    )


def test_two_link_round_trip_over_the_whole_annulus() -> None:
    rng = np.random.default_rng(20)
    inner, outer = abs(L1 - L2), L1 + L2
    radii = np.concatenate([rng.uniform(inner, outer, 2000), [inner + 1e-9, outer - 1e-9]])
    worst = 0.0
    for r in radii:
        phi = rng.uniform(-math.pi, math.pi)
        target = r * np.array([math.cos(phi), math.sin(phi)])
        sols = planar_2link_ik(target, l1=L1, l2=L2)
        assert len(sols) == 2
        assert sols.reason == ""
        assert sols.q[0, 1] == pytest.approx(-sols.q[1, 1])  # elbow one way and the other
        for q in sols:
            worst = max(worst, float(np.abs(fk2(q) - target).max()))
    assert worst < 1e-12, worst


@pytest.mark.parametrize(("l1", "l2"), [(0.5, 0.4), (0.3, 0.3), (0.2, 0.7)])
def test_two_link_boundary_is_one_solution(l1: float, l2: float) -> None:
    for r, q2 in ((l1 + l2, 0.0), (abs(l1 - l2), math.pi)):
        if r == 0:
            continue
        target = r * np.array([math.cos(0.7), math.sin(0.7)])
        sols = planar_2link_ik(target, l1=l1, l2=l2)
        assert len(sols) == 1, sols
        assert abs(sols.q[0, 1]) == pytest.approx(q2, abs=1e-12)
        np.testing.assert_allclose(fk2(sols.q[0], l1, l2), target, atol=1e-12)


def test_two_link_unreachable_targets_give_a_reason() -> None:
    far = planar_2link_ik([1.0, 0.2], l1=L1, l2=L2)
    assert not far
    assert far.q.shape == (0, 2)
    assert "beyond the reach 0.9 m" in far.reason
    near = planar_2link_ik([0.05, 0.0], l1=L1, l2=L2)
    assert not near
    assert "inside the inner radius 0.1 m" in near.reason
    with pytest.raises(qpik.InvalidInput, match="finite"):
        planar_2link_ik([math.nan, 0.0], l1=L1, l2=L2)
    with pytest.raises(qpik.InvalidInput, match="non-zero"):
        planar_2link_ik([0.1, 0.0], l1=0.0, l2=L2)


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.angle(np.exp(1j * (a - b))))


def _pose_error(T: np.ndarray, T_ref: np.ndarray) -> tuple[float, float]:
    """(position error [m], rotation angle between the two [rad])."""
    dR = T[:3, :3].T @ T_ref[:3, :3]
    skew = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    angle = math.atan2(float(np.linalg.norm(skew)), (np.trace(dR) - 1) / 2)
    return float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3])), angle


def test_ur_ik_on_the_shipped_ur5e() -> None:
    table = load_dh_table(MODELS / "ur5e" / "dh.toml")
    check_ur_family(table)
    model = qpik.load_model("ur5e")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(21)
    worst_p = worst_r = 0.0
    counts = []
    for _ in range(300):
        q = rng.uniform(-math.pi, math.pi, 6)
        T = table.fk(q)
        sols = ur_ik(table, T)
        counts.append(len(sols))
        assert 1 <= len(sols) <= 8
        # the configuration that generated the pose is among the solutions (modulo 2 pi)
        assert _angle_diff(sols.q, q).max(axis=1).min() < 1e-7
        for s in sols:
            for T_s in (table.fk(s), _mujoco_tool(model, data, s)):
                p, r = _pose_error(T_s, T)
                worst_p, worst_r = max(worst_p, p), max(worst_r, r)
    assert worst_p < 1e-9, worst_p
    assert worst_r < 1e-9, worst_r
    assert max(counts) == 8


def _mujoco_tool(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    set_q(model, data, q)
    return pose(data.site("tool").xpos, data.site("tool").xmat)


def test_ur_ik_home_pose_has_eight_distinct_solutions() -> None:
    table = load_dh_table(MODELS / "ur5e" / "dh.toml")
    home = qpik.load_robot("ur5e").keyframe("home")
    sols = ur_ik(table, table.fk(home))
    assert len(sols) == 8
    assert len({tuple(np.round(s, 6)) for s in sols}) == 8


def test_ur_ik_joint_limit_filter_and_references() -> None:
    base = load_dh_table(MODELS / "ur5e" / "dh.toml")
    q = np.array([0.3, -1.2, 1.5, -1.6, -1.4, 0.2])
    T = base.fk(q)
    # UR5e ranges are +-2 pi: each solution moved nearest to q_ref
    ref = q + 2 * math.pi * np.array([-1, 0, 0, 0, 1, 0])
    sols = ur_ik(base, T, within_limits=True, q_ref=ref)
    assert np.abs(sols.q - ref).max(axis=1).min() < 1e-7
    # tight limits around q keep exactly the generating solution
    tight = DHTable(
        tuple(
            DHLink(lk.a, lk.alpha, lk.d, lk.theta, lk.joint_type, lk.name, v - 0.1, v + 0.1)
            for lk, v in zip(base.links, q, strict=True)
        ),
        base.convention,
    )
    kept = ur_ik(tight, T, within_limits=True)
    assert len(kept) == 1
    np.testing.assert_allclose(kept.q[0], q, atol=1e-7)
    none = ur_ik(tight, base.fk(q + 0.5), within_limits=True)
    assert not none
    assert none.reason == "no solution within the joint limits"


def test_ur_ik_with_base_tool_and_offsets() -> None:
    base = load_dh_table(MODELS / "ur5e" / "dh.toml")
    from qpik.kinematics import transform_from_xyz_rpy

    table = DHTable(
        tuple(
            DHLink(lk.a, lk.alpha, lk.d, 0.1 * (i + 1), lk.joint_type, lk.name)
            for i, lk in enumerate(base.links)
        ),
        base.convention,
        transform_from_xyz_rpy([0.2, 0.1, 0.5], [0.1, 0.2, 0.3]),
        transform_from_xyz_rpy([0.0, 0.0, 0.12], [0.0, 0.0, 0.5]),
    )
    rng = np.random.default_rng(22)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 6)
        T = table.fk(q)
        sols = ur_ik(table, T)
        assert _angle_diff(sols.q, q).max(axis=1).min() < 1e-7
        for s in sols:
            assert np.abs(table.fk(s) - T).max() < 1e-9


def test_ur_ik_unreachable_and_wrong_tables() -> None:
    table = load_dh_table(MODELS / "ur5e" / "dh.toml")
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.0]
    sols = ur_ik(table, far)
    assert not sols
    assert sols.reason.startswith("unreachable: ")
    on_axis = np.eye(4)
    on_axis[:3, 3] = [0.0, 0.0, 0.5]
    on_axis[:3, :3] = np.diag([1.0, -1.0, -1.0])
    sols = ur_ik(table, on_axis)  # wrist centre on the base axis, closer than d4
    assert not sols
    assert "closer than d4" in sols.reason
    panda = load_dh_table(MODELS / "panda" / "dh.toml")
    with pytest.raises(qpik.InvalidInput, match="not a UR-family DH table: convention"):
        ur_ik(panda, np.eye(4))
    with pytest.raises(qpik.InvalidInput, match="T_world_tool rotation is not a rotation"):
        ur_ik(table, np.ones((4, 4)))


# Universal Robots, "DH parameters for calculations of kinematics and dynamics":
# (d1, a2, a3, d4, d5, d6) [m]; the twists are the family's (pi/2, 0, 0, pi/2, -pi/2, 0).
UR_FAMILY = {
    "UR3": (0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819),
    "UR5": (0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823),
    "UR10": (0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
    "UR3e": (0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
    "UR10e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
    "UR16e": (0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
}


@pytest.mark.parametrize("arm", sorted(UR_FAMILY))
def test_ur_ik_on_the_whole_family(arm: str) -> None:
    d1, a2, a3, d4, d5, d6 = UR_FAMILY[arm]
    pi2 = math.pi / 2
    rows = [
        (d1, 0.0, pi2),
        (0.0, a2, 0.0),
        (0.0, a3, 0.0),
        (d4, 0.0, pi2),
        (d5, 0.0, -pi2),
        (d6, 0.0, 0.0),
    ]
    table = DHTable(tuple(DHLink(a=a, alpha=al, d=d) for d, a, al in rows), name=arm)
    rng = np.random.default_rng(23)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 6)
        T = table.fk(q)
        sols = ur_ik(table, T)
        assert _angle_diff(sols.q, q).max(axis=1).min() < 1e-7
        for s in sols:
            p, r = _pose_error(table.fk(s), T)
            assert p < 1e-9
            assert r < 1e-9

"""Contacts and the support polygon limit (issue 10)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import pytest

import qpik
from qpik.ik.problem.support import convex_hull, hull_halfplanes

SOLE = (0.18, 0.07)  # [m]


@dataclass
class _Rig:
    robot: qpik.Robot
    ctl: qpik.Controller
    left: qpik.Contact
    right: qpik.Contact
    hands: list[qpik.FrameTask]
    starts: list[mink.SE3]
    support: qpik.SupportPolygonLimit


def _humanoid(
    *, margin: float = 0.02, com_target: np.ndarray | None = None, com_lm: float = 1.0
) -> _Rig:
    """The humanoid on two contacts, hands held, pelvis upright, a light posture, the
    support polygon limit, and optionally a CoM task (with its target)."""
    robot = qpik.load_robot("humanoid")
    m = robot.model
    q0 = m.key("stand").qpos.copy()
    left = qpik.Contact("left_foot", sole=SOLE)
    right = qpik.Contact("right_foot", sole=SOLE)
    hands = [
        qpik.FrameTask(
            h, "site", position_cost=1.0, orientation_cost=0.0, gain=0.5, lm_damping=1e-3
        )
        for h in ("left_hand", "right_hand")
    ]
    posture = qpik.PostureTask(m, cost=1e-2)
    pelvis = qpik.FrameTask("pelvis", "site", position_cost=0.0, orientation_cost=1.0, gain=0.5)
    tasks: list = [*hands, posture, pelvis]
    com = None
    if com_target is not None:
        com = qpik.ComTask(cost=[10.0, 10.0, 1.0], gain=0.5, lm_damping=com_lm)
        tasks.append(com)
    support = qpik.SupportPolygonLimit([left, right], margin=margin)
    limits = [
        *qpik.default_limits(
            m,
            velocity_limits=robot.velocity_limits,
            free_joint_velocity_limit=robot.free_joint_velocity_limit,
        ),
        support,
    ]
    ctl = qpik.Controller(robot, tasks=tasks, limits=limits, constraints=[left, right], q0=q0)
    cfg = ctl.configuration
    posture.set_target(q0)
    pelvis.set_target(cfg.get_transform_frame_to_world("pelvis", "site"))
    starts = [cfg.get_transform_frame_to_world(h.frame_name, "site") for h in hands]
    for h, T in zip(hands, starts, strict=True):
        h.set_target(T)
    if com is not None:
        com.set_target(com_target)
    return _Rig(robot, ctl, left, right, hands, starts, support)


def _pose(cfg: mink.Configuration, frame: str) -> mink.SE3:
    return cfg.get_transform_frame_to_world(frame, "site")


def test_contacts_hold_exactly_while_the_hands_move() -> None:
    """Held to the linearization error of one tick, O((v dt)^2): about 1e-7 m for hands
    on 3 cm circles at 0.1 m/s (1.9e-6 m on 5 cm circles at 0.16 m/s)."""
    rig = _humanoid()
    ctl, hands, starts = rig.ctl, rig.hands, rig.starts
    cfg = ctl.configuration
    feet0 = [_pose(cfg, "left_foot"), _pose(cfg, "right_foot")]
    drift = 0.0
    dt = 0.005
    for i in range(300):
        t = i * dt
        s = min(1.0, t / 0.5)  # ramp the circles in
        for k, (h, T) in enumerate(zip(hands, starts, strict=True)):
            off = 0.03 * s * np.array([0.0, np.cos(np.pi * t) - 1.0, (-1) ** k * np.sin(np.pi * t)])
            h.set_target(mink.SE3.from_translation(T.translation() + off))
        r = ctl.step(dt=dt)
        assert r.status is qpik.Status.OK, r.message
        for f, T0 in zip(("left_foot", "right_foot"), feet0, strict=True):
            T = _pose(cfg, f)
            drift = max(drift, float(np.linalg.norm(T.translation() - T0.translation())))
            drift = max(drift, float(np.linalg.norm((T0.inverse() @ T).log()[3:])))
    assert drift < 1e-6, drift
    # The hands did move.
    assert np.linalg.norm(_pose(cfg, "left_hand").translation() - starts[0].translation()) > 0.01


def test_release_and_activation_stay_within_the_velocity_limits() -> None:
    rig = _humanoid()
    robot, ctl, left, right = rig.robot, rig.ctl, rig.left, rig.right
    m = robot.model
    swing = qpik.FrameTask("left_foot", "site", position_cost=10.0, orientation_cost=10.0, gain=0.5)
    # A second controller with a swing task on the left foot.
    ctl = qpik.Controller(
        robot,
        tasks=[*ctl.tasks, swing],
        limits=ctl.limits,
        constraints=[left, right],
        q0=ctl.q.copy(),
    )
    cfg = ctl.configuration
    T0 = _pose(cfg, "left_foot")
    swing.set_target(T0)
    vmax = np.array([robot.velocity_limits[m.joint(int(j)).name] for j in m.dof_jntid[6:]])
    dt = 0.005
    foot_prev = T0.translation().copy()
    foot_v_prev = np.zeros(3)
    steps = []
    for i in range(240):
        t = i * dt
        if i == 40:
            left.active = False
        if i == 200:
            left.active = True
        lift = 0.02 * np.sin(np.pi * min(1.0, max(0.0, (t - 0.2) / 0.8))) ** 2
        swing.set_target(
            mink.SE3.from_rotation_and_translation(
                T0.rotation(), T0.translation() + np.array([0.0, 0.0, lift])
            )
        )
        r = ctl.step(dt=dt)
        assert r.status is qpik.Status.OK, r.message
        v = np.asarray(r.velocity)
        assert np.all(np.abs(v[6:]) <= vmax * (1 + 1e-6))
        foot = _pose(cfg, "left_foot").translation()
        foot_v = (foot - foot_prev) / dt
        steps.append(float(np.linalg.norm(foot_v - foot_v_prev)))
        foot_prev, foot_v_prev = foot.copy(), foot_v
    assert max(_pose(cfg, "left_foot").translation()[2] - T0.translation()[2], 0.0) < 1e-3
    # The lifted foot's velocity changes smoothly across the release and re-activation
    # (no step: [m/s] per tick, far below what the velocity limits would allow).
    assert max(steps) < 0.02, max(steps)
    # Held again after the activation: anchored where it touched down.
    assert left.anchor is not None


def _reference_halfplanes(points: np.ndarray) -> set[tuple[float, float, float]]:
    """Brute force: every pair of points whose line has all points on one side."""
    out = set()
    for a, b in itertools.combinations(points, 2):
        e = b - a
        n = np.array([e[1], -e[0]]) / np.linalg.norm(e)
        side = (points - a) @ n
        for sign in (1.0, -1.0):
            if np.all(sign * side <= 1e-12):
                nn = sign * n
                out.add((round(nn[0], 9), round(nn[1], 9), round(float(nn @ a), 9)))
    return out


@pytest.mark.parametrize("seed", range(5))
def test_hull_matches_a_brute_force_reference(seed: int) -> None:
    pts = np.random.default_rng(seed).uniform(-1, 1, (12, 2))
    n, d = hull_halfplanes(convex_hull(pts))
    mine = {(round(a, 9), round(b, 9), round(c, 9)) for (a, b), c in zip(n, d, strict=True)}
    assert mine == _reference_halfplanes(pts)


def test_support_rows_match_a_numpy_reference() -> None:
    rig = _humanoid()
    left, right, support = rig.left, rig.right, rig.support
    cfg, m = rig.ctl.configuration, rig.robot.model
    dt = 0.005
    con = support.compute_qp_inequalities(cfg, dt)
    corners = np.concatenate([left.sole_points(cfg), right.sole_points(cfg)])
    ref = _reference_halfplanes(corners)
    assert len(ref) == con.G.shape[0] == 4  # two aligned feet: a rectangle
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, cfg.data, jac, 1)
    com = cfg.data.subtree_com[1][:2]
    rows = []
    for nx, ny, d in ref:
        nrm = np.array([nx, ny])
        rows.append((nrm @ jac[:2], support.gain * (d - support.margin - nrm @ com)))
    for G_row, h_val in zip(con.G, con.h, strict=True):
        match = [k for k, (g, h) in enumerate(rows) if np.allclose(g, G_row, atol=1e-9)]
        assert len(match) == 1
        assert h_val == pytest.approx(rows[match[0]][1], abs=1e-9)


def test_com_target_outside_the_polygon_is_cut_and_one_foot_moves_the_polygon() -> None:
    # [m] far outside both soles. The CoM task's Levenberg-Marquardt damping keeps its
    # demand bounded: undamped, the arms swing at their velocity limits (37 rad/s) and the
    # first-order rows then hold only to about 1 mm.
    far = np.array([0.5, -0.4, 0.6])
    rig = _humanoid(com_target=far)
    ctl, left, support = rig.ctl, rig.left, rig.support
    cfg = ctl.configuration
    poly_two = support.polygon(cfg)
    for _ in range(120):
        r = ctl.step(dt=0.005)
        assert r.status in (qpik.Status.OK, qpik.Status.STUCK), r.message
        assert support.support_margin(cfg) >= support.margin - 1e-4
    com = cfg.data.subtree_com[1][:2]
    assert np.linalg.norm(com - far[:2]) > 0.2  # the target was cut
    # One foot: the polygon is the right sole alone.
    left.active = False
    poly_one = support.polygon(cfg)
    assert len(poly_one) == 4
    assert poly_one[:, 1].max() < poly_two[:, 1].max() - 0.1
    for _ in range(200):
        r = ctl.step(dt=0.005)
        assert r.status in (qpik.Status.OK, qpik.Status.STUCK), r.message
    assert support.support_margin(cfg) >= support.margin - 1e-4


def test_no_active_contact_is_unsupported_not_an_error() -> None:
    rig = _humanoid()
    ctl, support = rig.ctl, rig.support
    rig.left.active = rig.right.active = False
    r = ctl.step(dt=0.005)
    assert r.status in (qpik.Status.OK, qpik.Status.STUCK)
    assert support.supported is False


def test_bad_input_is_refused_at_construction() -> None:
    robot = qpik.load_robot("humanoid")
    with pytest.raises(qpik.FrameNotFound, match="left_foot"):
        qpik.Controller(
            robot,
            tasks=[qpik.PostureTask(robot.model, cost=1.0)],
            constraints=[qpik.Contact("left_fooot", sole=SOLE)],
        )
    for sole in [(0.0, 0.07), (-0.1, 0.07), (np.nan, 0.07)]:
        with pytest.raises(qpik.InvalidInput, match="sole"):
            qpik.Contact("left_foot", sole=sole)
    with pytest.raises(qpik.InvalidInput, match="point contact has no sole"):
        qpik.Contact("left_foot", sole=SOLE, point=True)
    with pytest.raises(qpik.InvalidInput, match="half its smallest side"):
        qpik.SupportPolygonLimit([qpik.Contact("left_foot", sole=SOLE)], margin=0.04)
    with pytest.raises(qpik.InvalidInput, match="at least one contact"):
        qpik.SupportPolygonLimit([], margin=0.01)
    with pytest.raises(qpik.InvalidInput, match=">= 0"):
        qpik.SupportPolygonLimit([qpik.Contact("left_foot", sole=SOLE)], margin=-0.01)


def test_point_contact_holds_position_only() -> None:
    robot = qpik.load_robot("humanoid")
    m = robot.model
    q0 = m.key("stand").qpos.copy()
    hand = qpik.Contact("left_hand", point=True)
    post = qpik.PostureTask(m, cost=1.0)
    ctl = qpik.Controller(robot, tasks=[post], constraints=[hand], q0=q0)
    target = q0.copy()
    target[7:] += 0.05
    post.set_target(target)
    p0 = _pose(ctl.configuration, "left_hand").translation().copy()
    for _ in range(50):
        assert ctl.step(dt=0.005).status is qpik.Status.OK
    assert hand.k == 3
    assert np.linalg.norm(_pose(ctl.configuration, "left_hand").translation() - p0) < 1e-6


@pytest.mark.parametrize("seed", range(20))
def test_hull_of_two_aligned_soles_with_rounding_noise(seed: int) -> None:
    # Two feet side by side: the left edge is three points whose x differ by rounding
    # noise; a tolerance in the turn test used to drop the extreme corner.
    rng = np.random.default_rng(seed)
    x0, x1, y = -0.05119462, 0.12880214, (0.1535, 0.0835, -0.0835, -0.1535)
    pts = np.array([[x, yy] for x in (x0, x1) for yy in y])
    pts = pts + rng.normal(0.0, 1e-9, pts.shape)
    hull = convex_hull(pts)
    assert len(hull) == 4
    for corner in ([x0, 0.1535], [x0, -0.1535], [x1, 0.1535], [x1, -0.1535]):
        assert np.min(np.linalg.norm(hull - corner, axis=1)) < 1e-8
    n, d = hull_halfplanes(hull)
    assert np.all(n @ pts.T <= d[:, None] + 1e-8)


def test_holds_and_support_polygon_of_the_active_contacts() -> None:
    """``support_polygon`` is the active contacts' hull; ``holds`` says whether the
    limit can hold a CoM at a point (at least ``margin`` inside): a CoM target for which
    it is False is cut."""
    from qpik.ik.problem.support import signed_margin, support_polygon

    rig = _humanoid(margin=0.02)
    cfg, support = rig.ctl.configuration, rig.support
    both = support_polygon([rig.left, rig.right], cfg)
    assert np.array_equal(both, support.polygon(cfg))
    centre = both.mean(axis=0)
    assert support.holds(centre, cfg)
    assert not support.holds(centre + np.array([0.0, 0.3]), cfg)
    edge = both[np.argmax(both[:, 1])]  # a corner: inside by 0 < margin
    assert signed_margin(edge, both) == pytest.approx(0.0, abs=1e-12)
    assert not support.holds(edge, cfg)
    rig.left.active = False
    assert len(support_polygon([rig.left, rig.right], cfg)) == 4  # the right sole
    rig.right.active = False
    assert support_polygon([rig.left, rig.right], cfg).shape == (0, 2)
    assert not support.holds(centre, cfg)

"""Footsteps, schedule, swing feet and the walk pattern: geometry and the ZMP margin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qpik import InvalidInput
from qpik.walk import (
    SwingTrajectory,
    WalkPattern,
    convex_hull,
    plan_footsteps,
    plan_schedule,
    plan_walk,
    polygon_margin,
    sole_corners,
)

DT = 0.005  # [s]
SOLE = (0.18, 0.07)  # [m], the shipped humanoid's
WIDTH = 0.237  # [m], its feet apart
COM_HEIGHT = 0.6875  # [m], its CoM standing

COMMANDS = {
    "straight": {"step_length": 0.15},
    "turning": {"step_length": 0.10, "turn": math.radians(9.0)},
    "turning_right": {"step_length": 0.05, "turn": math.radians(-12.0)},
    "sideways": {"step_length": 0.0, "lateral": 0.05},
    "sideways_right": {"step_length": 0.0, "lateral": -0.04},
}


def _pattern(command: dict[str, float], steps: int = 10) -> WalkPattern:
    plan = plan_footsteps(steps=steps, width=WIDTH, **command, max_reach=0.4, min_width=0.1)
    schedule = plan_schedule(plan, single_support=0.6, double_support=0.2, dt=DT)
    return plan_walk(schedule, com_height=COM_HEIGHT, step_height=0.05, sole=SOLE)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_planned_zmp_tracks_and_stays_inside_the_support_polygon(name: str) -> None:
    pattern = _pattern(COMMANDS[name])
    x = pattern.com.position
    # The ZMP of the CoM itself, x - z_c / g * x_ddot with x_ddot from the positions.
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / DT**2
    zmp = x[1:-1] - COM_HEIGHT / 9.81 * acc
    assert np.max(np.abs(zmp - pattern.com.zmp[1:-1])) < 2e-4  # [m]
    assert np.max(np.abs(pattern.com.zmp - pattern.zmp_ref)) < 2e-3  # [m]
    margin = pattern.zmp_margin()
    assert margin.shape == pattern.time.shape
    assert margin.min() >= 0.01, f"ZMP {margin.min():.4f} m inside at tick {margin.argmin()}"
    for k in range(1, pattern.time.shape[0] - 1):  # the finite-difference ZMP too
        assert polygon_margin(zmp[k - 1], pattern.support_polygon(k)) >= 0.01
    # The walk ends at rest between the final feet.
    final = pattern.plan.final()
    middle = 0.5 * (final["left"].position + final["right"].position)
    np.testing.assert_allclose(x[-1], middle, atol=1e-3)
    assert np.max(np.abs(pattern.com.velocity[-1])) < 1e-3  # [m/s]


def test_straight_walk_geometry() -> None:
    plan = plan_footsteps(steps=10, step_length=0.15, width=WIDTH)
    assert [s.side for s in plan.steps] == ["left", "right"] * 5 + ["left"]
    for i, s in enumerate(plan.steps[:10]):
        np.testing.assert_allclose(s.position, [0.15 * (i + 1), WIDTH / 2 * (1 - 2 * (i % 2))])
    final = plan.final()
    np.testing.assert_allclose(final["left"].position, [1.5, WIDTH / 2], atol=1e-15)
    np.testing.assert_allclose(final["right"].position, [1.5, -WIDTH / 2], atol=1e-15)
    assert plan.heading() == 0.0


@pytest.mark.parametrize(("steps", "turn_deg"), [(10, 9.0), (8, -15.0), (24, 20.0)])
def test_turning_walk_heading_and_arc(steps: int, turn_deg: float) -> None:
    turn = math.radians(turn_deg)
    plan = plan_footsteps(steps=steps, step_length=0.1, width=WIDTH, turn=turn)
    assert plan.heading() == pytest.approx(steps * turn, abs=1e-12)
    final = plan.final()
    assert final["left"].yaw == pytest.approx(math.remainder(steps * turn, 2 * math.pi))
    # The walking frame moves on a circle: chord 0.1 m per step, radius 0.05 / sin(turn / 2),
    # so after n steps its centre is at R (sin(n turn), 1 - cos(n turn)).
    radius = 0.05 / math.sin(turn / 2)
    centre = 0.5 * (final["left"].position + final["right"].position)
    expected = radius * np.array([math.sin(steps * turn), 1 - math.cos(steps * turn)])
    np.testing.assert_allclose(centre, expected, atol=1e-12)
    # Feet side by side at the end, width apart across the heading.
    rel, dyaw = final["left"].in_frame_of(final["right"])
    np.testing.assert_allclose(rel, [0.0, WIDTH], atol=1e-12)
    assert dyaw == pytest.approx(0.0, abs=1e-12)
    assert plan.first_side == ("left" if turn > 0 else "right")


def test_sideways_walk_never_crosses_the_feet() -> None:
    for lateral in (0.05, -0.05):
        plan = plan_footsteps(steps=6, step_length=0.0, width=WIDTH, lateral=lateral)
        assert plan.first_side == ("left" if lateral > 0 else "right")
        for i, s in enumerate(plan.steps):
            rel, _ = s.in_frame_of(plan.stance(i))
            assert (rel[1] if s.side == "left" else -rel[1]) >= WIDTH - abs(lateral) - 1e-12
        final = plan.final()
        assert final["left"].position[1] == pytest.approx(WIDTH / 2 + 6 * lateral)


def test_impossible_plans_raise_clear_errors() -> None:
    reach = r"step 1 \(left foot\) lands 0.5533 m .* beyond the reach of 0.5000 m"
    with pytest.raises(InvalidInput, match=reach):
        plan_footsteps(steps=4, step_length=0.5, width=WIDTH, max_reach=0.5)
    with pytest.raises(InvalidInput, match="feet would cross"):
        plan_footsteps(
            steps=4, step_length=0.0, width=WIDTH, lateral=-0.2, first="left", min_width=0.1
        )
    with pytest.raises(InvalidInput, match="steps must be an integer >= 1"):
        plan_footsteps(steps=0, step_length=0.1, width=WIDTH)
    with pytest.raises(InvalidInput, match="width must be > 0"):
        plan_footsteps(steps=2, step_length=0.1, width=0.0)
    plan = plan_footsteps(steps=2, step_length=0.1, width=WIDTH)
    with pytest.raises(InvalidInput, match=r"single_support = 0.603 s is not a whole number"):
        plan_schedule(plan, single_support=0.603, double_support=0.2, dt=DT)
    with pytest.raises(InvalidInput, match="double_support must be > 0"):
        plan_schedule(plan, single_support=0.6, double_support=0.0, dt=DT)


def test_schedule_phases_cover_the_walk() -> None:
    plan = plan_footsteps(steps=3, step_length=0.1, width=WIDTH)
    sch = plan_schedule(
        plan,
        single_support=0.5,
        double_support=0.1,
        dt=0.01,
        initial_double_support=2.0,
        final_double_support=1.0,
    )
    kinds = [p.kind for p in sch.phases]
    assert kinds == ["double"] + ["single", "double"] * 4
    assert all(a.end == b.start for a, b in zip(sch.phases, sch.phases[1:], strict=False))
    assert sch.duration == pytest.approx(2.0 + 4 * 0.5 + 3 * 0.1 + 1.0)
    assert sch.release_intervals("left") == [(2.0, 2.5), pytest.approx((3.2, 3.7))]
    assert not sch.in_contact("left", 200)
    assert sch.in_contact("left", 250)
    assert sch.in_contact("right", 200)


def test_swing_is_c1_with_its_apex_and_a_level_rest_at_touch_down() -> None:
    swing = SwingTrajectory(
        start=np.array([0.0, 0.1, 0.0]),
        end=np.array([0.3, 0.12, 0.0]),
        start_yaw=0.0,
        end_yaw=0.3,
        height=0.05,
        t0=1.0,
        duration=0.6,
    )
    t = np.linspace(0.9, 1.7, 8001)
    p = np.array([swing.position(s) for s in t])
    v = np.array([swing.velocity(s) for s in t])
    h = t[1] - t[0]
    np.testing.assert_allclose((p[2:] - p[:-2]) / (2 * h), v[1:-1], atol=1e-5)  # v = dp/dt
    assert np.max(np.abs(np.diff(v, axis=0))) < 1e-3  # v continuous: no jump beyond 1 step
    np.testing.assert_allclose(swing.position(1.0), [0.0, 0.1, 0.0])
    np.testing.assert_allclose(swing.position(1.6), [0.3, 0.12, 0.0])
    np.testing.assert_array_equal(swing.velocity(1.6), np.zeros(3))
    assert swing.position(1.3)[2] == pytest.approx(0.05)
    assert p[:, 2].max() == pytest.approx(0.05)
    assert swing.yaw(1.6) == pytest.approx(0.3)
    assert swing.yaw_rate(1.6) == 0.0
    yaw = np.array([swing.yaw(s) for s in t])
    rate = np.array([swing.yaw_rate(s) for s in t])
    np.testing.assert_allclose((yaw[2:] - yaw[:-2]) / (2 * h), rate[1:-1], atol=1e-5)
    # Touch-down at rest: the blend and the bump are cubic in the time left, so the last
    # 5 ms moved the foot by at most 10 tau^3 |travel| + 64 tau^3 height (tau = 5 ms / 0.6 s).
    tau = 0.005 / 0.6
    bound = 10 * tau**3 * np.hypot(0.3, 0.02) + 64 * tau**3 * 0.05
    assert np.linalg.norm(swing.position(1.6) - swing.position(1.595)) <= bound


def test_pattern_feet_follow_the_plan_and_are_continuous() -> None:
    pattern = _pattern(COMMANDS["turning"])
    plan = pattern.plan
    for side, track in pattern.feet.items():
        step = np.diff(track.position, axis=0)
        assert np.max(np.linalg.norm(step, axis=1)) < 1.0 * DT  # [m] per tick: below 1 m/s
        vel = step / DT
        assert np.max(np.linalg.norm(np.diff(vel, axis=0), axis=1)) < 10.0 * DT  # < 10 m/s^2
        assert np.all(track.position[track.contact, 2] == 0.0)  # on the ground when held
        landed = [s for s in plan.steps if s.side == side]
        np.testing.assert_allclose(track.position[-1, :2], landed[-1].position, atol=1e-15)
    np.testing.assert_allclose(pattern.pelvis_yaw[-1], plan.heading(), atol=1e-12)
    # Exactly one foot swings at a time.
    assert not np.any(~pattern.feet["left"].contact & ~pattern.feet["right"].contact)


def test_polygon_margin_against_brute_force() -> None:
    rng = np.random.default_rng(1)
    hull = convex_hull(
        np.vstack(
            [sole_corners([0, 0.1], 0.2, sole=SOLE), sole_corners([0.15, -0.1], -0.1, sole=SOLE)]
        )
    )
    edges = list(zip(hull, np.roll(hull, -1, axis=0), strict=True))
    for p in rng.uniform(-0.2, 0.3, size=(200, 2)):
        d = min(_segment_distance(p, a, b) for a, b in edges)
        m = polygon_margin(p, hull)
        inside = all((b - a)[0] * (p - a)[1] - (b - a)[1] * (p - a)[0] > 0 for a, b in edges)
        if inside:
            assert m == pytest.approx(d, abs=1e-12)
        else:
            assert 0 > m >= -d - 1e-12


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * (b - a))))

"""Target trajectories: each one starts where the task is and moves as documented."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np
import pytest

from qpik.experiment.targets import (
    Circle,
    ComShift,
    Keyframe,
    Line,
    Offset,
    Static,
    Waypoint,
    Waypoints,
    min_jerk,
    plane_axes,
    rpy_matrix,
)

# A free-floating body with one hinge: exercises quaternion blending of postures.
_MJCF = """
<mujoco>
  <worldbody>
    <body name="base">
      <freejoint name="root"/>
      <geom type="box" size=".1 .1 .1" mass="1"/>
      <body name="arm" pos=".2 0 0">
        <joint name="hinge" axis="0 0 1" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 .3 0 0" size=".02" mass=".3"/>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="turned" qpos="1 2 3 0.7071067811865476 0 0 0.7071067811865476 1.5"/>
  </keyframe>
</mujoco>
"""


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(_MJCF)


def _start() -> mink.SE3:
    R = rpy_matrix((10.0, -20.0, 30.0))
    return mink.SE3.from_rotation_and_translation(
        mink.SO3.from_matrix(R), np.array([0.4, -0.1, 0.6])
    )


def _angle(a: mink.SE3, b: mink.SE3) -> float:
    return float(np.linalg.norm(a.rotation().inverse().multiply(b.rotation()).log()))


def test_min_jerk_boundary_conditions() -> None:
    assert min_jerk(0.0) == 0.0
    assert min_jerk(1.0) == pytest.approx(1.0)
    assert min_jerk(-1.0) == 0.0
    assert min_jerk(2.0) == 1.0
    h = 1e-4
    for tau in (0.0, 1.0):
        # zero velocity and acceleration at both ends (central differences around the end)
        v = (min_jerk(tau + h) - min_jerk(tau - h)) / (2 * h)
        a = (min_jerk(tau + h) - 2 * min_jerk(tau) + min_jerk(tau - h)) / h**2
        assert abs(v) < 1e-6
        assert abs(a) < 1e-2
    assert min_jerk(0.5) == pytest.approx(0.5)


def test_plane_axes_are_orthonormal_and_right_handed() -> None:
    for n in ((0, 0, 1), (1, 0, 0), (0.3, -2, 0.5)):
        u, v = plane_axes(n)
        nn = np.asarray(n, float) / np.linalg.norm(n)
        assert abs(u @ v) < 1e-12
        assert abs(u @ nn) < 1e-12
        np.testing.assert_allclose(np.cross(u, v), nn, atol=1e-12)


def test_circle_starts_at_the_start_and_stays_on_the_circle(model: mujoco.MjModel) -> None:
    start = _start()
    c = Circle(radius=0.1, period=2.0, normal=(0.0, 0.0, 1.0), ramp=0.5)
    traj = c.bind(start, model=model)
    p0 = start.translation()
    np.testing.assert_allclose(traj.at(0.0).translation(), p0, atol=1e-12)
    u, _ = plane_axes((0.0, 0.0, 1.0))
    centre = p0 - 0.1 * u
    for t in np.linspace(0.0, 5.0, 101):
        T = traj.at(float(t))
        assert np.linalg.norm(T.translation() - centre) == pytest.approx(0.1, abs=1e-12)
        assert T.translation()[2] == pytest.approx(p0[2], abs=1e-12)
        assert _angle(T, start) < 1e-9  # orientation held
    # After the ramp the speed is 2πr/period; the ramp starts from zero speed.
    h = 1e-5
    speed = lambda t: np.linalg.norm(traj.at(t + h).translation() - traj.at(t).translation()) / h  # noqa: E731
    assert speed(0.0) < 1e-3
    assert speed(1.5) == pytest.approx(2 * math.pi * 0.1 / 2.0, rel=1e-3)


def test_circle_on_a_point_target(model: mujoco.MjModel) -> None:
    traj = Circle(radius=0.05, period=1.0, normal=(1.0, 0.0, 0.0)).bind(
        np.array([0.0, 0.0, 1.0]), model=model
    )
    np.testing.assert_allclose(traj.at(0.0), [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(traj.at(1.0), [0.0, 0.0, 1.0], atol=1e-9)  # one full turn
    assert all(abs(traj.at(t)[0]) < 1e-12 for t in np.linspace(0, 1, 11))  # in the y-z plane


def test_line_goes_back_and_forth(model: mujoco.MjModel) -> None:
    start = _start()
    traj = Line(offset=(0.0, 0.2, 0.0), period=2.0).bind(start, model=model)
    p0 = start.translation()
    np.testing.assert_allclose(traj.at(0.0).translation(), p0, atol=1e-12)
    np.testing.assert_allclose(traj.at(1.0).translation(), p0 + np.array([0, 0.2, 0]), atol=1e-12)
    np.testing.assert_allclose(traj.at(2.0).translation(), p0, atol=1e-12)
    assert _angle(traj.at(0.7), start) < 1e-9


def test_waypoints_pass_through_each_waypoint_at_rest(model: mujoco.MjModel) -> None:
    start = _start()
    wps = Waypoints(
        points=(
            Waypoint(time=1.0, position=(0.1, 0.0, 0.0)),
            Waypoint(time=2.0, position=(0.1, 0.1, 0.0), rpy_deg=(0.0, 0.0, 45.0)),
            Waypoint(time=3.0, rpy_deg=(0.0, 0.0, 0.0)),
        )
    )
    traj = wps.bind(start, model=model)
    p0 = start.translation()
    R0 = start.rotation().as_matrix()
    expected = {
        1.0: (p0 + np.array([0.1, 0, 0]), R0),
        2.0: (p0 + np.array([0.1, 0.1, 0]), R0 @ rpy_matrix((0, 0, 45))),
        3.0: (p0 + np.array([0.1, 0.1, 0]), R0),
    }
    for t, (p, R) in expected.items():
        T = traj.at(t)
        np.testing.assert_allclose(T.translation(), p, atol=1e-12)
        np.testing.assert_allclose(T.rotation().as_matrix(), R, atol=1e-9)
        h = 1e-4
        dv = traj.at(t + h).translation() - traj.at(t - h).translation()
        assert np.linalg.norm(dv) / (2 * h) < 1e-5  # at rest at each waypoint
    # Holds the last waypoint afterwards.
    np.testing.assert_allclose(traj.at(10.0).translation(), expected[3.0][0], atol=1e-12)
    # The rotation between waypoints 1 and 2 is about the frame's own z axis by 45 deg.
    mid = traj.at(1.5).rotation().as_matrix()
    assert math.degrees(_angle(traj.at(1.5), traj.at(1.0))) == pytest.approx(22.5, abs=1e-6)
    np.testing.assert_allclose((R0.T @ mid)[:, 2], [0, 0, 1], atol=1e-9)


def test_absolute_waypoints(model: mujoco.MjModel) -> None:
    traj = Waypoints(points=(Waypoint(time=1.0, position=(1.0, 2.0, 3.0)),), relative=False).bind(
        np.zeros(3), model=model
    )
    np.testing.assert_allclose(traj.at(1.0), [1, 2, 3])
    np.testing.assert_allclose(traj.at(0.5), [0.5, 1.0, 1.5], atol=1e-12)  # min-jerk midpoint


def test_offset_blends_position_and_local_rotation(model: mujoco.MjModel) -> None:
    start = _start()
    off = Offset(position=(0.0, 0.0, -0.1), rpy_deg=(90.0, 0.0, 0.0), duration=1.0, start_time=0.5)
    traj = off.bind(start, model=model)
    np.testing.assert_allclose(traj.at(0.4).translation(), start.translation(), atol=1e-12)
    end = traj.at(1.5)
    expected = start.translation() + np.array([0, 0, -0.1])
    np.testing.assert_allclose(end.translation(), expected, atol=1e-12)
    R0 = start.rotation().as_matrix()
    np.testing.assert_allclose(
        end.rotation().as_matrix(), R0 @ rpy_matrix((90.0, 0.0, 0.0)), atol=1e-9
    )
    jump = Offset(position=(0.1, 0, 0)).bind(np.zeros(3), model=model)
    np.testing.assert_allclose(jump.at(0.0), [0.1, 0, 0])


def test_com_shift(model: mujoco.MjModel) -> None:
    traj = ComShift(position=(0.0, 0.03, 0.0), duration=2.0).bind(
        np.array([0.0, 0.0, 0.7]), model=model
    )
    np.testing.assert_allclose(traj.at(2.0), [0, 0.03, 0.7])
    np.testing.assert_allclose(traj.at(1.0), [0, 0.015, 0.7], atol=1e-12)


def test_static_targets_keep_unspecified_parts(model: mujoco.MjModel) -> None:
    start = _start()
    T = Static(position=(1.0, 2.0, 3.0)).bind(start, model=model).at(5.0)
    np.testing.assert_allclose(T.translation(), [1, 2, 3])
    assert _angle(T, start) < 1e-12
    T = Static(wxyz=(2.0, 0.0, 0.0, 0.0)).bind(start, model=model).at(0.0)  # normalized
    np.testing.assert_allclose(T.rotation().wxyz, [1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(T.translation(), start.translation())
    q0 = model.qpos0.copy()
    q = Static(joints={"hinge": 0.5}).bind(q0, model=model).at(0.0)
    assert q[7] == 0.5
    assert np.array_equal(q[:7], q0[:7])
    d = Static(direction=(0.0, 0.0, 2.0)).bind(np.array([1.0, 0, 0]), model=model).at(0.0)
    np.testing.assert_allclose(d, [0, 0, 1])


def test_keyframe_blend_stays_on_the_manifold(model: mujoco.MjModel) -> None:
    q0 = model.qpos0.copy()
    traj = Keyframe(keyframe="turned", duration=2.0).bind(q0, model=model)
    np.testing.assert_allclose(traj.at(0.0), q0, atol=1e-12)
    np.testing.assert_allclose(traj.at(2.0), model.key("turned").qpos, atol=1e-9)
    mid = traj.at(1.0)
    assert np.linalg.norm(mid[3:7]) == pytest.approx(1.0, abs=1e-12)
    # Half way in time is half way in angle (45 of 90 deg about z) thanks to min-jerk symmetry.
    assert 2 * math.degrees(math.acos(mid[3])) == pytest.approx(45.0, abs=1e-6)
    jump = Keyframe(keyframe="turned").bind(q0, model=model)
    np.testing.assert_allclose(jump.at(0.0), model.key("turned").qpos)

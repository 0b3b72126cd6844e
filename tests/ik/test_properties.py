"""Property tests (hypothesis): whatever the configuration, target and period, a tick
returns a finite command within the limits, and a tick that holds leaves q untouched.

Configurations are drawn inside the joint ranges of shipped arms; targets include far
ones (up to 1 km), near-identity and antipodal quaternions, rotations by almost pi, and
the current pose itself; dt ranges from 1 us to 10 s (beyond ``max_dt``, clamped).
Controllers are built once per (model, backend) and reset for every example.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import mink
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import qpik
from conftest import BACKENDS
from qpik import Status

ARMS = ["planar_2link", "planar_3link", "panda", "ur5e"]
SETTINGS = settings(
    max_examples=100,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@cache
def _setup(name: str, backend: str) -> tuple[qpik.Robot, qpik.Controller, Any, Any]:
    robot = qpik.load_robot(name)
    planar = name.startswith("planar")
    ft = qpik.FrameTask(robot.end_effectors[0], "site", 1.0, 0.0 if planar else 0.5)
    pt = qpik.PostureTask(robot.model, cost=1e-2)
    ctrl = qpik.Controller(robot, tasks=[ft, pt], solver=backend)
    return robot, ctrl, ft, pt


def _limits(robot: qpik.Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = robot.model
    lo, hi = m.jnt_range[:, 0].copy(), m.jnt_range[:, 1].copy()
    vmax = np.array([robot.velocity_limits[m.joint(j).name] for j in range(m.njnt)])
    return lo, hi, vmax


unit = st.floats(0.0, 1.0, allow_nan=False)
angle = st.one_of(
    st.floats(-math.pi, math.pi),
    st.sampled_from([0.0, 1e-12, -1e-9, 1e-6, math.pi - 1e-9, -math.pi + 1e-12, math.pi]),
)
axis = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda a: np.linalg.norm(a) > 1e-3)
distance = st.one_of(st.floats(0.0, 0.3), st.floats(0.3, 3.0), st.sampled_from([0.0, 1e3]))
period = st.one_of(st.floats(1e-6, 0.1), st.sampled_from([1e-6, 1e-3, 0.005, 0.1, 0.2, 2.0, 10.0]))


@st.composite
def problems(draw: Any) -> dict[str, Any]:
    return {
        "q": [draw(unit) for _ in range(7)],
        "direction": draw(axis),
        "distance": draw(distance),
        "axis": draw(axis),
        "angle": draw(angle),
        "antipodal": draw(st.booleans()),
        "scale": draw(st.sampled_from([1.0, 1.0, 0.5, 3.0])),
        "dt": draw(period),
    }


def _apply(name: str, backend: str, p: dict[str, Any]) -> tuple[Any, ...]:
    robot, ctrl, ft, pt = _setup(name, backend)
    lo, hi, vmax = _limits(robot)
    u = np.asarray(p["q"][: robot.model.nq])
    q = lo + u * (hi - lo)
    ctrl.reset(q)
    pt.set_target(robot.keyframe("home"))
    here = mink.Configuration(robot.model, q).get_transform_frame_to_world(
        robot.end_effectors[0], "site"
    )
    d = np.asarray(p["direction"])
    position = here.translation() + p["distance"] * d / np.linalg.norm(d)
    a = np.asarray(p["axis"])
    rot = mink.SO3.exp(p["angle"] * a / np.linalg.norm(a))
    wxyz = (here.rotation() @ rot).wxyz * (-1.0 if p["antipodal"] else 1.0) * p["scale"]
    ft.set_target(position=position, wxyz=wxyz)
    return robot, ctrl, lo, hi, vmax


def _check(ctrl: qpik.Controller, res: qpik.StepResult, q_before: np.ndarray, lo, hi, vmax):
    assert np.isfinite(res.velocity).all(), res
    assert np.isfinite(res.q).all(), res
    assert 0.0 < res.dt <= ctrl.max_dt
    if res.status.moves:
        assert np.all(np.abs(res.velocity) <= vmax + 1e-9), (res.velocity, vmax)
        assert np.all(res.q >= lo - 1e-9), (res.q, lo)
        assert np.all(res.q <= hi + 1e-9), (res.q, hi)
        for e in res.task_errors:
            assert np.isfinite(e).all()
    else:
        assert ctrl.q.tobytes() == q_before.tobytes(), res.status
        assert not res.velocity.any()


@pytest.mark.parametrize("name", ARMS)
@SETTINGS
@given(p=problems())
def test_random_tick_is_finite_and_within_limits(name: str, p: dict[str, Any]) -> None:
    _robot, ctrl, lo, hi, vmax = _apply(name, "daqp", p)
    q_before = ctrl.q.copy()
    res = ctrl.step(dt=p["dt"])
    _check(ctrl, res, q_before, lo, hi, vmax)
    # Everything here is feasible (in range, velocity limits, no constraints).
    assert res.status in (Status.OK, Status.STUCK), (res.status, res.message)


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "daqp"])
@SETTINGS
@given(p=problems())
def test_random_tick_other_backends(backend: str, p: dict[str, Any]) -> None:
    """The safety properties, and every feasible tick solved, as with daqp; the one
    documented exception: proxqp can stop at its iteration limit on a far target from a
    joint-range corner (the tick then holds with SOLVER_ERROR, docs/backends.md)."""
    _robot, ctrl, lo, hi, vmax = _apply("panda", backend, p)
    q_before = ctrl.q.copy()
    res = ctrl.step(dt=p["dt"])
    _check(ctrl, res, q_before, lo, hi, vmax)
    if backend != "proxqp":
        assert res.status in (Status.OK, Status.STUCK), (res.status, res.message)
    elif not res.status.moves:
        assert res.status is Status.SOLVER_ERROR, (res.status, res.message)
        assert "no backend ran" not in res.message


@pytest.mark.parametrize("name", ["planar_3link", "panda"])
@SETTINGS
@given(p=problems(), n=st.integers(2, 30))
def test_random_runs_stay_within_limits(name: str, p: dict[str, Any], n: int) -> None:
    """A few ticks toward the drawn target: every tick within the limits."""
    _robot, ctrl, lo, hi, vmax = _apply(name, "daqp", p)
    for _ in range(n):
        q_before = ctrl.q.copy()
        res = ctrl.step(dt=p["dt"])
        _check(ctrl, res, q_before, lo, hi, vmax)


@SETTINGS
@given(p=problems())
def test_antipodal_quaternions_command_the_same(p: dict[str, Any]) -> None:
    """q and -q are the same rotation: the same command (mink's SE(3) log handles the
    double cover)."""
    assume(abs(abs(p["angle"]) - math.pi) > 1e-6)  # at pi the direction is a tie
    out = []
    for antipodal in (False, True):
        _robot, ctrl, _lo, _hi, _vmax = _apply("panda", "daqp", {**p, "antipodal": antipodal})
        out.append(ctrl.step(dt=p["dt"]).velocity)
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-9)


@SETTINGS
@given(p=problems(), bad=st.sampled_from([math.nan, math.inf, -math.inf]), i=st.integers(0, 6))
def test_non_finite_target_is_rejected_and_nothing_changes(
    p: dict[str, Any], bad: float, i: int
) -> None:
    _robot, ctrl, lo, hi, vmax = _apply("panda", "daqp", p)
    ft = ctrl.tasks[0]
    before = ft.transform_target_to_world.wxyz_xyz.copy()
    target = before.copy()
    target[i] = bad
    with pytest.raises(qpik.InvalidTarget, match=rf"wxyz_xyz\[{i}\]"):
        ft.set_target(target)
    np.testing.assert_array_equal(ft.transform_target_to_world.wxyz_xyz, before)
    q_before = ctrl.q.copy()
    _check(ctrl, ctrl.step(dt=p["dt"]), q_before, lo, hi, vmax)

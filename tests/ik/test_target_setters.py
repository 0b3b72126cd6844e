"""FrameTask's fast validated setters: set_target(SE3), set_target_matrix(T) and
set_target_position(p) store what the full check stores (mink's and numpy's arithmetic as
the reference) and refuse what it refuses, keeping the previous target (I4)."""

from __future__ import annotations

import logging

import mink
import numpy as np
import pytest

import qpik


def _task(**kw: object) -> qpik.FrameTask:
    return qpik.FrameTask("ee", "site", 1.0, 1.0, **kw)  # type: ignore[arg-type]


def _pose(seed: int = 0) -> mink.SE3:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return mink.SE3(wxyz_xyz=np.concatenate([q, rng.normal(size=3)]))


def _reference(wxyz_xyz: np.ndarray) -> np.ndarray:
    """The full check's stored value: the quaternion over its numpy norm."""
    out = np.array(wxyz_xyz, dtype=float)
    out[:4] /= np.linalg.norm(out[:4])
    return out


@pytest.mark.parametrize("seed", range(5))
def test_set_target_se3_stores_a_private_normalized_copy(seed: int) -> None:
    task = _task()
    T = _pose(seed)
    task.set_target(T)
    stored = task.transform_target_to_world
    assert isinstance(stored, mink.SE3)
    np.testing.assert_array_equal(stored.wxyz_xyz, _reference(T.wxyz_xyz))
    # Bit for bit the full check of the same pose given as a vector.
    other = _task()
    other.set_target(np.array(T.wxyz_xyz))
    np.testing.assert_array_equal(stored.wxyz_xyz, other.transform_target_to_world.wxyz_xyz)
    # A private copy: the caller's array is not the task's.
    assert stored.wxyz_xyz is not T.wxyz_xyz
    T.wxyz_xyz[4] += 1.0
    assert stored.wxyz_xyz[4] != T.wxyz_xyz[4]
    # mink's own arithmetic on it works (an SE3 like any other).
    np.testing.assert_allclose(stored.as_matrix(), mink.SE3(wxyz_xyz=stored.wxyz_xyz).as_matrix())


def test_set_target_se3_repeated_is_the_full_check_bit_for_bit() -> None:
    """Repeated targets on one task (the native setter writes the task's own target in
    place when no one else holds it): each stored value is the full check's, also for
    quaternions off unit norm by up to the tolerance."""
    rng = np.random.default_rng(7)
    task, other = _task(), _task()
    for _ in range(2000):
        w = _pose(int(rng.integers(1 << 30))).wxyz_xyz.copy()
        w[:4] *= 1.0 + rng.uniform(-9e-4, 9e-4) * rng.choice([0.0, 1e-12, 1e-6, 1.0])
        task.set_target(mink.SE3(wxyz_xyz=w))
        other.set_target(np.array(w))  # the full check of the same pose as a vector
        np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz, _reference(w))
        np.testing.assert_array_equal(
            task.transform_target_to_world.wxyz_xyz, other.transform_target_to_world.wxyz_xyz
        )


def test_set_target_se3_never_changes_a_target_someone_holds() -> None:
    task = _task()
    task.set_target(_pose(0))
    held = task.transform_target_to_world
    before = held.wxyz_xyz.copy()
    task.set_target(_pose(1))
    np.testing.assert_array_equal(held.wxyz_xyz, before)  # a new target, the old one kept
    assert task.transform_target_to_world is not held
    view = task.transform_target_to_world.wxyz_xyz[:4]
    kept = view.copy()
    task.set_target(_pose(2))
    np.testing.assert_array_equal(view, kept)
    np.testing.assert_array_equal(
        task.transform_target_to_world.wxyz_xyz, _reference(_pose(2).wxyz_xyz)
    )
    T = _pose(3)
    task.set_target(T)
    task.set_target(task.transform_target_to_world)  # itself: unchanged
    np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz, _reference(T.wxyz_xyz))
    # Held by no one, the task's target is written in place (the same object).
    ident = id(task.transform_target_to_world)
    task.set_target(_pose(4))
    np.testing.assert_array_equal(
        task.transform_target_to_world.wxyz_xyz, _reference(_pose(4).wxyz_xyz)
    )
    from qpik.ik.problem.pose_setters import native_set_pose

    if native_set_pose is not None:
        assert id(task.transform_target_to_world) == ident


def test_set_target_se3_slightly_off_unit_is_normalized_silently(
    caplog: pytest.LogCaptureFixture,
) -> None:
    task = _task()
    w = _pose(1).wxyz_xyz.copy()
    w[:4] *= 1.0 + 5e-4  # within QUAT_UNIT_TOL
    with caplog.at_level(logging.WARNING, logger="qpik"):
        task.set_target(mink.SE3(wxyz_xyz=w))
    assert not caplog.records
    np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz, _reference(w))
    assert abs(np.linalg.norm(task.transform_target_to_world.wxyz_xyz[:4]) - 1.0) < 1e-15


def test_set_target_se3_far_from_unit_warns_once_and_strict_raises(
    caplog: pytest.LogCaptureFixture,
) -> None:
    task = _task()
    w = _pose(2).wxyz_xyz.copy()
    w[:4] *= 5.0
    with caplog.at_level(logging.WARNING, logger="qpik"):
        task.set_target(mink.SE3(wxyz_xyz=w))
        task.set_target(mink.SE3(wxyz_xyz=w))
    assert len([r for r in caplog.records if "normalized" in r.getMessage()]) == 1
    np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz, _reference(w))
    strict = _task(strict=True)
    strict.set_target(_pose(3))
    before = strict.transform_target_to_world.wxyz_xyz.copy()
    with pytest.raises(qpik.InvalidTarget, match="strict"):
        strict.set_target(mink.SE3(wxyz_xyz=w))
    np.testing.assert_array_equal(strict.transform_target_to_world.wxyz_xyz, before)


@pytest.mark.parametrize(
    ("index", "value", "label"),
    [(0, np.nan, "qw"), (2, np.inf, "qy"), (4, np.nan, "x"), (6, -np.inf, "z")],
)
def test_set_target_se3_non_finite_refused_previous_kept(
    index: int, value: float, label: str
) -> None:
    task = _task()
    task.set_target(_pose(4))
    before = task.transform_target_to_world
    w = _pose(5).wxyz_xyz.copy()
    w[index] = value
    with pytest.raises(qpik.InvalidTarget, match=rf"wxyz_xyz\[{index}\] \({label}\)"):
        task.set_target(mink.SE3(wxyz_xyz=w))
    assert task.transform_target_to_world is before


def test_set_target_se3_zero_quaternion_refused() -> None:
    task = _task()
    task.set_target(_pose(6))
    before = task.transform_target_to_world
    with pytest.raises(qpik.InvalidTarget, match=r"norm 0\.0"):
        task.set_target(mink.SE3(wxyz_xyz=np.array([0.0, 0, 0, 0, 1, 2, 3])))
    assert task.transform_target_to_world is before


@pytest.mark.parametrize("seed", range(5))
def test_set_target_matrix_matches_mink_and_the_full_check(seed: int) -> None:
    T = _pose(seed)
    M = T.as_matrix()
    task = _task()
    task.set_target_matrix(M)
    stored = task.transform_target_to_world.wxyz_xyz
    ref = mink.SE3.from_matrix(M).wxyz_xyz
    if np.dot(stored[:4], ref[:4]) < 0:  # q and -q are the same rotation
        ref = np.concatenate([-ref[:4], ref[4:]])
    np.testing.assert_allclose(stored, ref, atol=1e-12)
    full = _task()
    full.set_target(M.tolist())  # the full check of a matrix
    np.testing.assert_array_equal(full.transform_target_to_world.wxyz_xyz, stored)
    np.testing.assert_allclose(task.transform_target_to_world.as_matrix(), M, atol=1e-12)
    # A list or a float32 array goes through the full check, with the same result.
    listed = _task()
    listed.set_target_matrix(M.tolist())
    np.testing.assert_array_equal(listed.transform_target_to_world.wxyz_xyz, stored)


def _refuses_matrix(M: object, match: str) -> None:
    task = _task()
    task.set_target(_pose(7))
    before = task.transform_target_to_world
    with pytest.raises(qpik.InvalidTarget, match=match):
        task.set_target_matrix(M)  # type: ignore[arg-type]
    assert task.transform_target_to_world is before


def test_set_target_matrix_refuses_nan_with_its_index() -> None:
    M = _pose(8).as_matrix()
    M[1, 2] = np.nan
    _refuses_matrix(M, r"matrix\[1, 2\] = nan")
    M = _pose(8).as_matrix()
    M[0, 3] = np.inf
    _refuses_matrix(M, r"matrix\[0, 3\] = inf")


def test_set_target_matrix_refuses_wrong_shapes() -> None:
    _refuses_matrix(np.eye(3), r"\(4, 4\).*\(3, 3\)")
    _refuses_matrix(_pose(9).wxyz_xyz, r"\(4, 4\).*\(7,\)")
    _refuses_matrix(np.eye(4)[None], r"\(1, 4, 4\)")


def test_set_target_matrix_refuses_non_rotations() -> None:
    M = np.eye(4)
    M[:3, :3] = np.ones((3, 3))
    _refuses_matrix(M, "not a rotation")
    R = np.diag([1.0, 1.0, -1.0, 1.0])  # a reflection
    _refuses_matrix(R, "reflection")
    M = np.eye(4)
    M[:3, :3] *= 1.0 + 1e-3  # scaled: not orthonormal
    _refuses_matrix(M, "orthonormality error")
    M = np.eye(4)
    M[3, 0] = 0.5
    _refuses_matrix(M, r"\[0, 0, 0, 1\]")


def test_set_target_position_keeps_the_orientation() -> None:
    task = _task()
    task.set_target_position(np.array([0.1, 0.2, 0.3]))  # no target yet: identity
    np.testing.assert_array_equal(
        task.transform_target_to_world.wxyz_xyz, [1.0, 0, 0, 0, 0.1, 0.2, 0.3]
    )
    T = _pose(10)
    task.set_target(T)
    q = task.transform_target_to_world.wxyz_xyz[:4].copy()
    p = np.array([-0.4, 0.5, 0.6])
    task.set_target_position(p)
    stored = task.transform_target_to_world.wxyz_xyz
    np.testing.assert_allclose(stored[:4], q, atol=1e-15)
    np.testing.assert_array_equal(stored[4:], p)
    # The same as set_target(position=...), the full check.
    full = _task()
    full.set_target(T)
    full.set_target(position=p)
    np.testing.assert_array_equal(full.transform_target_to_world.wxyz_xyz, stored)
    p[0] = 9.0  # a private copy
    assert stored[4] == -0.4
    task.set_target_position([1.0, 2.0, 3.0])  # a list goes through the full check
    np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz[4:], [1, 2, 3])


@pytest.mark.parametrize(
    ("p", "match"),
    [
        (np.array([np.nan, 0.0, 0.0]), r"position\[0\] = nan"),
        (np.array([0.0, 0.0, np.inf]), r"position\[2\] = inf"),
        (np.zeros(2), r"position has shape \(2,\)"),
        (np.zeros((3, 1)), r"position has shape \(3, 1\)"),
        (np.zeros(7), r"position has shape \(7,\)"),
    ],
)
def test_set_target_position_refusals_keep_the_target(p: np.ndarray, match: str) -> None:
    task = _task()
    task.set_target(_pose(11))
    before = task.transform_target_to_world
    with pytest.raises(qpik.InvalidTarget, match=match):
        task.set_target_position(p)
    assert task.transform_target_to_world is before


def test_fast_setters_drive_a_controller_as_set_target_does() -> None:
    """A controller whose target is moved with set_target_matrix follows the same path
    as one moved with set_target(SE3) (the same stored targets: the same velocities)."""
    robot = qpik.load_robot("panda")
    site = robot.end_effectors[0]
    q0 = robot.keyframe(robot.default_keyframe or "home")
    a_task, b_task = (qpik.FrameTask(site, "site", 1.0, 1.0) for _ in range(2))
    ctrls = []
    for task in (a_task, b_task):
        ctrl = qpik.Controller(robot, tasks=[task, qpik.PostureTask(robot.model, cost=1e-2)], q0=q0)
        task.set_target_from_configuration(ctrl.configuration)
        ctrl.tasks[1].set_target_from_configuration(ctrl.configuration)
        ctrls.append(ctrl)
    T0 = a_task.transform_target_to_world
    for k in range(50):
        off = mink.SE3.from_translation(np.array([0.0, 0.05 * np.sin(0.1 * k), 0.0]))
        T = off @ T0
        a_task.set_target(T)
        b_task.set_target_matrix(T.as_matrix())
        ra, rb = ctrls[0].step(dt=0.01), ctrls[1].step(dt=0.01)
        assert ra.status is qpik.Status.OK
        assert rb.status is qpik.Status.OK
        np.testing.assert_allclose(ra.velocity, rb.velocity, atol=1e-9)

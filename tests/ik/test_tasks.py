"""qpik's validating task classes (``qpik.ik.problem.tasks``): the same math as mink's, targets and
costs checked in their setters, safe defaults. (How the controller reacts to bad targets
is the fault checklist's, ``tests/test_faults.py`` F01-F05, F09, F41.)"""

from __future__ import annotations

import mink
import numpy as np
import pytest

import qpik
from qpik.ik.problem.tasks import DEFAULT_COM_LM_DAMPING, DEFAULT_LM_DAMPING


@pytest.fixture(scope="module")
def panda() -> qpik.Robot:
    return qpik.load_robot("panda")


@pytest.fixture
def cfg(panda: qpik.Robot) -> mink.Configuration:
    return mink.Configuration(panda.model, panda.keyframe("home"))


def _far_pose(cfg: mink.Configuration) -> mink.SE3:
    T = cfg.get_transform_frame_to_world("tcp", "site")
    twist = mink.SE3.exp(np.array([0.1, -0.05, 0.2, 0.3, -0.2, 0.5]))
    return T @ twist


def test_frame_task_error_and_jacobian_equal_minks(cfg: mink.Configuration) -> None:
    ours = qpik.FrameTask("tcp", "site", position_cost=[1, 2, 3], orientation_cost=0.5)
    theirs = mink.FrameTask("tcp", "site", position_cost=[1, 2, 3], orientation_cost=0.5)
    T = _far_pose(cfg)
    ours.set_target(T)
    theirs.set_target(T)
    np.testing.assert_array_equal(ours.compute_error(cfg), theirs.compute_error(cfg))
    np.testing.assert_array_equal(ours.compute_jacobian(cfg), theirs.compute_jacobian(cfg))


def test_relative_com_posture_damping_equal_minks(
    panda: qpik.Robot, cfg: mink.Configuration
) -> None:
    model = panda.model
    pairs = [
        (qpik.ComTask(cost=1.0), mink.ComTask(cost=1.0), np.array([0.3, 0.1, 0.4])),
        (qpik.PostureTask(model, cost=0.1), mink.PostureTask(model, cost=0.1), cfg.q + 0.1),
        (
            qpik.RelativeFrameTask("tcp", "site", "link0", "body", 1.0, 1.0),
            mink.RelativeFrameTask("tcp", "site", "link0", "body", 1.0, 1.0),
            mink.SE3.from_translation(np.array([0.4, 0.0, 0.5])),
        ),
    ]
    for ours, theirs, target in pairs:
        ours.set_target(target)
        theirs.set_target(target)
        np.testing.assert_array_equal(ours.compute_error(cfg), theirs.compute_error(cfg))
        np.testing.assert_array_equal(ours.compute_jacobian(cfg), theirs.compute_jacobian(cfg))
    ours_d, theirs_d = qpik.DampingTask(model, cost=0.2), mink.DampingTask(model, cost=0.2)
    np.testing.assert_array_equal(ours_d.compute_jacobian(cfg), theirs_d.compute_jacobian(cfg))


def test_frame_task_defaults_to_a_safe_lm_damping() -> None:
    task = qpik.FrameTask("tcp", "site", 1.0, 1.0)
    assert task.lm_damping == DEFAULT_LM_DAMPING == 2.0
    assert mink.FrameTask("tcp", "site", 1.0, 1.0).lm_damping == 0.0  # mink's
    assert qpik.ComTask(cost=1.0).lm_damping == DEFAULT_COM_LM_DAMPING == 1.5
    assert mink.ComTask(cost=1.0).lm_damping == 0.0  # mink's


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"position": [np.nan, 0.0, 0.0]}, r"not finite"),
        ({"position": [0.0, np.inf, 0.0]}, r"not finite"),
        ({"wxyz": [0.0, 0.0, 0.0, 0.0]}, r"quaternion"),
        ({"rotation": np.diag([1.0, 1.0, -1.0])}, r"det|orthonormal|reflection"),
        ({"position": [0.0, 0.0]}, r"shape"),
    ],
)
def test_bad_targets_raise_and_keep_the_previous_one(
    cfg: mink.Configuration, kwargs: dict, match: str
) -> None:
    task = qpik.FrameTask("tcp", "site", 1.0, 1.0)
    T = _far_pose(cfg)
    task.set_target(T)
    with pytest.raises(qpik.InvalidTarget, match=match):
        task.set_target(**kwargs)
    assert task.transform_target_to_world is not None
    np.testing.assert_array_equal(task.transform_target_to_world.wxyz_xyz, T.wxyz_xyz)


def test_non_unit_quaternion_is_normalized_or_refused_when_strict() -> None:
    task = qpik.FrameTask("tcp", "site", 1.0, 1.0)
    task.set_target(wxyz=[2.0, 0.0, 0.0, 0.0], position=[0.1, 0.2, 0.3])
    assert task.transform_target_to_world is not None
    np.testing.assert_allclose(task.transform_target_to_world.wxyz_xyz[:4], [1, 0, 0, 0])
    strict = qpik.FrameTask("tcp", "site", 1.0, 1.0, strict=True)
    with pytest.raises(qpik.InvalidTarget):
        strict.set_target(wxyz=[2.0, 0.0, 0.0, 0.0], position=[0.1, 0.2, 0.3])


def test_bad_parameters_raise_at_construction(panda: qpik.Robot) -> None:
    with pytest.raises(qpik.FrameNotFound, match="frame type"):
        qpik.FrameTask("tcp", "sight", 1.0, 1.0)
    with pytest.raises(qpik.InvalidInput):
        qpik.FrameTask("tcp", "site", -1.0, 1.0)
    with pytest.raises(qpik.InvalidInput):
        qpik.FrameTask("tcp", "site", 1.0, 1.0, gain=2.0)
    with pytest.raises(qpik.InvalidInput):
        qpik.PostureTask(panda.model, cost=np.nan)
    with pytest.raises(qpik.InvalidInput):
        qpik.ComTask(cost=[1.0, -1.0, 1.0])


def test_posture_and_com_targets_checked(panda: qpik.Robot) -> None:
    posture = qpik.PostureTask(panda.model, cost=0.1)
    with pytest.raises(qpik.InvalidTarget):
        posture.set_target(np.full(panda.model.nq, np.nan))
    with pytest.raises(qpik.InvalidTarget):
        posture.set_target(np.zeros(3))
    com = qpik.ComTask(cost=1.0)
    with pytest.raises(qpik.InvalidTarget):
        com.set_target([0.0, np.nan, 0.0])

"""Building a spec's tasks and limits: one table from task type to task, qpik's validating
tasks with their defaults, and qpik's default limit set as the base of a spec's limits."""

from __future__ import annotations

import mink
import numpy as np
import pytest

import qpik
from qpik.experiment.build import TASK_BUILDERS, build_limits, velocity_limits
from qpik.experiment.specfile import TaskType, check_against_model, load_spec_robot
from qpik.ik.problem.tasks import DEFAULT_LM_DAMPING

SPEC = """\
model = "panda"
keyframe = "home"

[run]
duration = 0.1

[[tasks]]
type = "frame"
frame = "tcp"
{frame_extra}

[[tasks]]
type = "posture"
cost = 1e-2
{limits}
"""


def _spec(frame_extra: str = "", limits: str = "") -> qpik.Spec:
    return qpik.loads_spec(SPEC.format(frame_extra=frame_extra, limits=limits))


def test_every_task_type_has_one_builder() -> None:
    assert set(TASK_BUILDERS) == set(TaskType)


def test_specs_build_qpik_s_validating_tasks_with_their_defaults() -> None:
    exp = qpik.Experiment(_spec())
    frame, posture = exp.tasks
    assert isinstance(frame, qpik.FrameTask)
    assert isinstance(posture, qpik.PostureTask)
    assert frame.lm_damping == DEFAULT_LM_DAMPING == 2.0
    assert posture.lm_damping == 0.0


def test_a_spec_s_lm_damping_overrides_the_default() -> None:
    exp = qpik.Experiment(_spec("lm_damping = 0.0"))
    assert exp.tasks[0].lm_damping == 0.0


def test_tasks_without_a_qpik_class_stay_mink_s() -> None:
    spec = qpik.loads_spec(
        SPEC.format(frame_extra="", limits="")
        + '\n[[tasks]]\nname = "tool_axis"\ntype = "axis_align"\nframe = "tcp"\ncost = 0.1\n'
    )
    exp = qpik.Experiment(spec)
    assert type(exp.tasks[2]) is mink.AxisAlignTask


def _limit_data(limits: list[mink.Limit]) -> list[tuple[str, list[np.ndarray]]]:
    """Type and numeric state of each limit (to compare two limit lists)."""
    out = []
    for lim in limits:
        # Public settings only (the underscored arrays include scratch buffers).
        arrays = [
            np.asarray(v)
            for k, v in vars(lim).items()
            if not k.startswith("_") and isinstance(v, (np.ndarray, float, int))
        ]
        out.append((type(lim).__name__, arrays))
    return out


def _assert_same(a: list[mink.Limit], b: list[mink.Limit]) -> None:
    da, db = _limit_data(a), _limit_data(b)
    assert [n for n, _ in da] == [n for n, _ in db]
    for (_, xa), (_, xb) in zip(da, db, strict=True):
        assert len(xa) == len(xb)
        for u, v in zip(xa, xb, strict=True):
            np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("model", ["panda", "humanoid"])
def test_default_spec_limits_are_qpik_s_default_set(model: str) -> None:
    spec = qpik.loads_spec(
        f'model = "{model}"\n[run]\nduration = 0.1\n[[tasks]]\ntype = "posture"\n',
        check_model=False,
    )
    robot = load_spec_robot(spec)
    spec = check_against_model(spec, robot.model)
    built = build_limits(spec, robot, velocity_limits(spec, robot))
    expected = qpik.default_limits(
        robot.model,
        velocity_limits=robot.velocity_limits,
        free_joint_velocity_limit=robot.free_joint_velocity_limit,
    )
    _assert_same(built, expected)


def test_spec_limits_change_only_what_they_name() -> None:
    spec = _spec(
        limits="[limits]\nconfiguration = { gain = 0.5 }\nvelocity = { scale = 0.5 }\n"
        "collision = { pairs = [[['link7'], ['link0']]] }\n"
    )
    robot = load_spec_robot(spec)
    built = build_limits(spec, robot, velocity_limits(spec, robot))
    kinds = [type(x) for x in built]
    assert kinds == [mink.ConfigurationLimit, mink.VelocityLimit, mink.CollisionAvoidanceLimit]
    assert built[0].gain == 0.5
    robot_vel = qpik.default_limits(robot.model, velocity_limits=robot.velocity_limits)[1]
    np.testing.assert_allclose(built[1].limit, 0.5 * robot_vel.limit)


def test_limits_turned_off_are_left_out() -> None:
    spec = _spec(limits="[limits]\nvelocity = false\n")
    robot = load_spec_robot(spec)
    vmax = velocity_limits(spec, robot)
    assert vmax == {}
    assert [type(x) for x in build_limits(spec, robot, vmax)] == [mink.ConfigurationLimit]


def test_a_held_target_stays_until_resumed_and_a_bad_one_is_refused() -> None:
    """``TaskBinding.hold`` / ``resume``: the viewer's override of a trajectory."""
    exp = qpik.Experiment(qpik.load_spec("panda_circle"))
    tcp = exp.bindings[0]
    assert tcp.trajectory is not None
    exp.tick()
    held = mink.SE3.from_translation(np.array([0.4, 0.1, 0.5]))
    tcp.hold(held)
    for _ in range(50):
        exp.tick()
    assert tcp.held
    np.testing.assert_array_equal(tcp.task.transform_target_to_world.wxyz_xyz, held.wxyz_xyz)
    with pytest.raises(qpik.InvalidTarget):
        tcp.hold(mink.SE3.from_translation(np.array([np.nan, 0.0, 0.5])))
    np.testing.assert_array_equal(tcp.task.transform_target_to_world.wxyz_xyz, held.wxyz_xyz)
    tcp.resume(exp.time)
    assert not tcp.held
    expected = tcp.trajectory.at(exp.time).wxyz_xyz
    np.testing.assert_array_equal(tcp.task.transform_target_to_world.wxyz_xyz, expected)
    exp.tick()  # the tick resume's time was for
    exp.tick()  # and the trajectory drives it again
    assert not np.array_equal(tcp.task.transform_target_to_world.wxyz_xyz, expected)

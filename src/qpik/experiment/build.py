"""Building a spec's tasks and limits: the experiment side's one dispatch on task type.

:data:`TASK_BUILDERS` maps every :class:`~.spec.TaskType` to the function that builds its
task; it is the one place a new task kind is added on the experiment side (the QP terms
of a task are the ik layer's business). Tasks with a qpik class (frame, relative frame,
CoM, posture, damping) are built from it, so they validate what they are given and keep
its safe defaults (a frame task's ``lm_damping`` is 0.1 unless the spec sets one); the
others are mink's.

:func:`build_limits` starts from qpik's default limit set (:func:`qpik.default_limits`)
and changes only what the spec's ``[limits]`` table asks for.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, cast

import mink
import mujoco
import numpy as np
from mink.tasks.task import BaseTask

from .._errors import InvalidInput, QpikError
from ..ik.problem.acceleration import AccelerationLimit, AccelerationTask
from ..ik.problem.contacts import Contact
from ..ik.problem.limits import (
    DEFAULT_FREE_JOINT_VELOCITY,
    default_limits,
    joint_velocity_limits,
    robot_limit_facts,
)
from ..ik.problem.support import SupportPolygonLimit
from ..ik.problem.tasks import ComTask, DampingTask, FrameTask, PostureTask, RelativeFrameTask
from ..model.robot import Robot
from .specfile import Spec, TaskSpec, TaskType, spec_error
from .targets import Static, Trajectory, ValueKind

# ----------------------------------------------------------------------------------------
# Tasks
# ----------------------------------------------------------------------------------------

TaskBuilder = Callable[[TaskSpec, mujoco.MjModel, float], BaseTask]
"""``builder(task_spec, model, dt) -> task`` (targets are set by :class:`TaskBinding`)."""


def _cost(c: float | tuple[float, ...]) -> Any:
    return c if isinstance(c, float) else np.asarray(c, dtype=float)


def _frame(spec: TaskSpec) -> tuple[str, str]:
    # The checks against the model fill both for frame-like tasks (frame_type resolved).
    return spec.frame or "", spec.frame_type or "site"


def _root(spec: TaskSpec) -> tuple[str, str]:
    return spec.root or "", spec.root_type or "site"


def _damping(spec: TaskSpec) -> dict[str, Any]:
    """``lm_damping`` when the spec sets it; else nothing (the task class's default)."""
    return {} if spec.lm_damping is None else {"lm_damping": spec.lm_damping}


def _frame_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return FrameTask(
        *_frame(spec),
        position_cost=_cost(spec.position_cost),
        orientation_cost=_cost(spec.orientation_cost),
        gain=spec.gain,
        **_damping(spec),
    )


def _relative_frame_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return RelativeFrameTask(
        *_frame(spec),
        *_root(spec),
        position_cost=_cost(spec.position_cost),
        orientation_cost=_cost(spec.orientation_cost),
        gain=spec.gain,
        **_damping(spec),
    )


def _com_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return ComTask(cost=_cost(spec.cost), gain=spec.gain, **_damping(spec))


def _posture_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return PostureTask(model, cost=_cost(spec.cost), gain=spec.gain, **_damping(spec))


def _damping_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return DampingTask(model, cost=_cost(spec.cost))


def _kinetic_energy_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    task = mink.KineticEnergyRegularizationTask(cost=float(np.max(spec.cost)))
    task.set_dt(dt)
    return task


def _axis_task(cls: type[mink.LookAtTask] | type[mink.AxisAlignTask]) -> TaskBuilder:
    def build(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
        return cls(
            *_frame(spec),
            axis=spec.axis,
            cost=_cost(spec.cost),
            gain=spec.gain,
            lm_damping=spec.lm_damping or 0.0,
        )

    return build


def _equality_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return mink.EqualityConstraintTask(
        model,
        cost=_cost(spec.cost),
        equalities=list(spec.equalities) if spec.equalities is not None else None,
        gain=spec.gain,
        lm_damping=spec.lm_damping or 0.0,
    )


def _dof_freezing_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    dofs = [int(model.jnt_dofadr[model.joint(j).id]) for j in spec.joints]
    return mink.DofFreezingTask(model, dof_indices=dofs, gain=spec.gain)


def _low_acceleration_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return AccelerationTask(cost=_cost(spec.cost))


def _contact_task(spec: TaskSpec, model: mujoco.MjModel, dt: float) -> BaseTask:
    return Contact(
        *_frame(spec)[:1],
        frame_type=_frame(spec)[1],
        sole=spec.sole,
        point=spec.point,
        gain=spec.gain,
        active=not spec.released_at(0.0),
    )


TASK_BUILDERS: Mapping[TaskType, TaskBuilder] = {
    TaskType.FRAME: _frame_task,
    TaskType.POSITION: _frame_task,  # orientation_cost = 0 (set by the reader)
    TaskType.ORIENTATION: _frame_task,  # position_cost = 0 (set by the reader)
    TaskType.RELATIVE_FRAME: _relative_frame_task,
    TaskType.COM: _com_task,
    TaskType.POSTURE: _posture_task,
    TaskType.DAMPING: _damping_task,
    TaskType.KINETIC_ENERGY: _kinetic_energy_task,
    TaskType.LOOK_AT: _axis_task(mink.LookAtTask),
    TaskType.AXIS_ALIGN: _axis_task(mink.AxisAlignTask),
    TaskType.EQUALITY: _equality_task,
    TaskType.DOF_FREEZING: _dof_freezing_task,
    TaskType.LOW_ACCELERATION: _low_acceleration_task,
    TaskType.CONTACT: _contact_task,
}
"""Task type -> the builder of its task: the one dispatch from a spec to a task."""


def build_task(spec: TaskSpec, model: mujoco.MjModel, *, dt: float) -> BaseTask:
    """The task a :class:`TaskSpec` describes (its target is set by :class:`TaskBinding`).

    Args:
        spec: The task's spec (checked against ``model``).
        model: The controlled model.
        dt: Control period [s] (the kinetic-energy task needs it).
    """
    return TASK_BUILDERS[spec.type](spec, model, dt)


class TaskBinding:
    """One spec task with its built task, its trajectory and its error measurement.

    Args:
        spec: The task's spec.
        task: The task built from it.
        config: A configuration at the initial state (the trajectory starts there).
    """

    def __init__(self, spec: TaskSpec, task: BaseTask, config: mink.Configuration) -> None:
        self.spec = spec
        self.task = task
        self.trajectory: Trajectory | None = None
        self.static = True
        self.reference: Any = None
        self.held = False
        """The target is held at a value given by :meth:`hold` (the trajectory paused)."""
        model = config.model
        # Posture error: over the dofs the posture task regulates (not the floating base,
        # as in mink's PostureTask, nor dofs given a zero cost).
        self._posture_dofs = np.ones(model.nv, dtype=bool)
        for j in range(model.njnt):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                a = model.jnt_dofadr[j]
                self._posture_dofs[a : a + 6] = False
        if isinstance(spec.cost, tuple) and len(spec.cost) == model.nv:
            self._posture_dofs &= np.asarray(spec.cost) > 0
        if spec.type.value_kind is None:
            return
        target = spec.target or Static()
        self.trajectory = target.bind(self._start_value(config), model=model)
        self.static = isinstance(target, Static)

    def _pose(self, config: mink.Configuration) -> mink.SE3:
        s = self.spec
        if s.type is TaskType.RELATIVE_FRAME:
            return config.get_transform(*_frame(s), *_root(s))
        return config.get_transform_frame_to_world(*_frame(s))

    def _axis_world(self, config: mink.Configuration) -> np.ndarray:
        R = config.get_transform_frame_to_world(*_frame(self.spec)).rotation().as_matrix()
        a = np.asarray(self.spec.axis, dtype=float)
        return R @ (a / np.linalg.norm(a))

    def _start_value(self, config: mink.Configuration) -> Any:
        s = self.spec
        kind = s.type.value_kind
        if kind is ValueKind.POSE:
            return self._pose(config)
        if s.type is TaskType.COM:
            return np.array(config.data.subtree_com[1])
        if kind is ValueKind.POSTURE:
            return np.array(config.q)
        if kind is ValueKind.DIRECTION:
            return self._axis_world(config)
        # Look-at: a moving target moves the gaze point, which starts where the frame
        # looks (LOOK_AT_DISTANCE along its axis); a static target is an absolute point.
        T = config.get_transform_frame_to_world(*_frame(s))
        return T.translation() + LOOK_AT_DISTANCE * self._axis_world(config)

    def update(self, t: float, *, first: bool) -> None:
        """Set the task's target to the trajectory's reference at time ``t`` [s] (a
        contact: hold or release it by its schedule)."""
        if isinstance(self.task, Contact) and self.spec.release:
            self.task.active = not self.spec.released_at(t)
        if self.trajectory is None or self.held or (self.static and not first):
            return
        self.reference = self.trajectory.at(t)
        cast(Any, self.task).set_target(self.reference)

    def hold(self, value: Any) -> None:
        """Set the task's target to ``value`` (a pose or point, as the trajectory gives)
        and keep it there: :meth:`update` leaves it until :meth:`resume`.

        The value goes through the task's own ``set_target``, so a qpik task refuses a
        non-finite one (:class:`qpik.InvalidTarget`) and keeps its previous target.

        Raises:
            InvalidInput: The task has no trajectory (no target to hold).
        """
        if self.trajectory is None:
            raise InvalidInput(f"task {self.spec.name!r} has no target to hold")
        cast(Any, self.task).set_target(value)
        self.reference = value
        self.held = True

    def resume(self, t: float) -> None:
        """Put the task back on its trajectory at time ``t`` [s] (after :meth:`hold`)."""
        self.held = False
        if self.trajectory is not None:
            self.reference = self.trajectory.at(t)
            cast(Any, self.task).set_target(self.reference)

    def errors(self, config: mink.Configuration) -> list[float]:
        """Scalar errors of the channels of this task at ``config`` (kinematics updated)."""
        s = self.spec
        if not s.type.channels:
            return []
        ref = self.reference
        if isinstance(self.task, Contact):
            return _contact_drift(self.task, config)
        if s.type.value_kind is ValueKind.POSE:
            T = self._pose(config)
            out = []
            if "position" in s.type.channels:
                out.append(float(np.linalg.norm(T.translation() - ref.translation())))
            if "orientation" in s.type.channels:
                R_err = ref.rotation().inverse().multiply(T.rotation())
                out.append(float(np.linalg.norm(R_err.log())))
            return out
        if s.type is TaskType.COM:
            return [float(np.linalg.norm(config.data.subtree_com[1] - ref))]
        if s.type is TaskType.POSTURE:
            dq = np.zeros(config.model.nv)
            mujoco.mj_differentiatePos(config.model, dq, 1.0, ref, config.q)
            return [float(np.linalg.norm(dq[self._posture_dofs]))]
        axis_world = self._axis_world(config)
        # Look-at aims at a point (direction from the frame); axis-align at a direction.
        if s.type is TaskType.LOOK_AT:
            d = np.asarray(ref) - config.get_transform_frame_to_world(*_frame(s)).translation()
        else:
            d = np.asarray(ref)
        n = float(np.linalg.norm(d))
        if n < 1e-12:
            return [0.0]
        return [float(math.acos(max(-1.0, min(1.0, float(axis_world @ d) / n))))]


LOOK_AT_DISTANCE = 1.0
"""[m] A look-at task's moving target starts this far along the frame's axis (the point
it looks at when the run starts); its offsets, circles and waypoints move that point."""


def _contact_drift(contact: Contact, config: mink.Configuration) -> list[float]:
    """(position [m], orientation [rad]) drift of an active contact from its anchor."""
    anchor = contact.anchor
    if not contact.active or anchor is None:
        return [0.0, 0.0]
    T = config.get_transform_frame_to_world(contact.frame_name, contact.frame_type)
    rot = float(np.linalg.norm(anchor.rotation().inverse().multiply(T.rotation()).log()))
    return [float(np.linalg.norm(T.translation() - anchor.translation())), rot]


def build_support_limit(spec: Spec, tasks: list[BaseTask]) -> list[mink.Limit]:
    """The spec's ``[limits] support_polygon`` over its contacts (empty when off).

    Raises:
        SpecError: The spec has no contacts, or the margin does not fit a sole (on key
            ``limits.support_polygon``).
    """
    sp = spec.limits.support_polygon
    if sp is None:
        return []
    contacts = [t for t in tasks if isinstance(t, Contact)]
    try:
        return [SupportPolygonLimit(contacts, margin=sp.margin, gain=sp.gain)]
    except QpikError as err:
        raise spec_error(spec, "limits.support_polygon", str(err)) from None


def build_tasks(spec: Spec, config: mink.Configuration, *, dt: float) -> list[TaskBinding]:
    """The tasks of ``spec`` bound to their trajectories, targets set for time 0.

    Raises:
        SpecError: A task cannot be built (on key ``tasks``).
    """
    model = config.model
    try:
        tasks = [build_task(t, model, dt=dt) for t in spec.tasks]
    except (mink.MinkError, ValueError) as err:
        raise spec_error(spec, "tasks", str(err)) from None
    bindings = [TaskBinding(ts, task, config) for ts, task in zip(spec.tasks, tasks, strict=True)]
    for b in bindings:
        b.update(0.0, first=True)
    return bindings


# ----------------------------------------------------------------------------------------
# Limits
# ----------------------------------------------------------------------------------------


def velocity_limits(spec: Spec, robot: Robot) -> dict[str, float]:
    """Joint name -> the velocity limit [rad/s] or [m/s] the controller enforces on each
    hinge and slide joint (empty when the spec turns velocity limits off): the robot's
    (:func:`qpik.ik.problem.limits.joint_velocity_limits`) times ``limits.velocity.scale``, with
    ``limits.velocity.joints`` overriding.

    Raises:
        SpecError: The robot's velocity limits do not fit its model (on key ``model``).
    """
    lim = spec.limits.velocity
    if lim is None:
        return {}
    given, _ = robot_limit_facts(robot)
    try:
        base = joint_velocity_limits(robot.model, given)
    except QpikError as err:
        raise spec_error(spec, "model", str(err)) from None
    out = {k: v * lim.scale for k, v in base.items()}
    out.update(lim.joints)
    return out


def build_limits(spec: Spec, robot: Robot, velocity: Mapping[str, float]) -> list[mink.Limit]:
    """The limits of ``spec``: qpik's default set (:func:`qpik.default_limits` from the
    robot's facts), with the changes the spec's ``[limits]`` table asks for.

    With no ``[limits]`` changes this is exactly the set the controller builds for
    ``limits=None``.

    Args:
        spec: The spec.
        robot: The controlled robot.
        velocity: The joint velocity limits of :func:`velocity_limits`.
    """
    model = robot.model
    lim = spec.limits
    given, robot_free = robot_limit_facts(robot)
    if lim.default:
        return default_limits(model, velocity_limits=given, free_joint_velocity_limit=robot_free)
    free = robot_free
    if lim.free_joint is not None:
        lin, ang = robot_free or DEFAULT_FREE_JOINT_VELOCITY
        free = (
            lim.free_joint.max_linear_velocity or lin,
            lim.free_joint.max_angular_velocity or ang,
        )
    out: list[mink.Limit] = []
    for limit in default_limits(
        model, velocity_limits=dict(velocity) or given, free_joint_velocity_limit=free
    ):
        if isinstance(limit, mink.ConfigurationLimit):
            conf = lim.configuration
            if conf is None:
                continue
            limit = mink.ConfigurationLimit(
                model, gain=conf.gain, min_distance_from_limits=conf.min_distance
            )
        elif isinstance(limit, mink.VelocityLimit):
            if lim.velocity is None or not velocity:
                continue
        elif isinstance(limit, mink.FreeJointVelocityLimit) and lim.free_joint is None:
            continue
        out.append(limit)
    acc = acceleration_limit(spec, robot)
    if acc is not None:
        out.append(acc)
    if lim.collision is not None:
        c = lim.collision
        out.append(
            mink.CollisionAvoidanceLimit(
                model,
                geom_pairs=[(list(a), list(b)) for a, b in c.pairs],
                gain=c.gain,
                minimum_distance_from_collisions=c.min_distance,
                collision_detection_distance=c.detection_distance,
            )
        )
    return out


def acceleration_limit(spec: Spec, robot: Robot) -> AccelerationLimit | None:
    """The ``qpik.AccelerationLimit`` of ``[limits] acceleration`` (None when off):
    ``max`` for every hinge and slide joint, else the robot's metadata, with ``joints``
    overriding.

    Raises:
        SpecError: Neither ``max`` nor metadata limits, or a bound the limit refuses (on
            key ``limits.acceleration``).
    """
    acc = spec.limits.acceleration
    if acc is None:
        return None
    model = robot.model
    if acc.max is not None:
        base: dict[str, float] = {
            model.joint(j).name: acc.max
            for j in range(model.njnt)
            if int(model.jnt_type[j])
            in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
            and model.joint(j).name
        }
    else:
        base = dict(robot.metadata.acceleration_limits)
        if not base and not acc.joints:
            raise spec_error(
                spec,
                "limits.acceleration",
                f"the robot {spec.model!r} has no acceleration_limits in its metadata; give "
                "max = ... [rad/s^2] (or joints = { name = value })",
            )
    base.update(acc.joints)
    try:
        return AccelerationLimit(model, base)
    except QpikError as err:
        raise spec_error(spec, "limits.acceleration", str(err)) from None

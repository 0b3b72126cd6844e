"""The one headless runner: a spec becomes an :class:`Experiment`, which :func:`run` ticks.

Both modes share one loop (:func:`run_loop`); only the *plant* differs:

- :class:`KinematicPlant`: the controller integrates its own velocity (pure IK); the
  "measurement" is the controller's own configuration.
- :class:`PhysicsPlant`: a MuJoCo simulation of the robot's ``scene.xml`` stepped with
  ``mj_step`` at the model's time step. Every control tick the controller is synced from
  the *measured* configuration (closed loop), and its integrated ``q`` is sent to the
  position actuators; between two ticks the simulation runs
  ``decimation = round(1 / (rate * timestep))`` steps.

Each tick: measure -> (sync) -> update the task targets for time ``t`` -> record the task
errors of the measured state against those targets -> ``controller.step`` -> command the
plant.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, cast

import mink
import mujoco
import numpy as np
from mink.tasks.task import BaseTask

from .._errors import QpikError, SpecError
from .._status import Status
from ..ik.limits import DEFAULT_FREE_JOINT_VELOCITY, joint_velocity_limits, robot_limit_facts
from ..ik.qp import kernels as _kernels
from .report import (
    METRICS_FILE,
    TIMESERIES_FILE,
    JointTable,
    RunResult,
    TimeSeries,
    compute_metrics,
    summary_table,
    write_metrics,
    write_plots,
)
from .spec import (
    Mode,
    Spec,
    TaskSpec,
    TaskType,
    check_against_model,
    load_spec,
    load_spec_robot,
    spec_error,
)
from .targets import Static, Trajectory, ValueKind

_STATUS_CODE = {s: i for i, s in enumerate(Status)}


# ----------------------------------------------------------------------------------------
# Robot adapters (qpik.Robot facts the runner needs, in one place)
# ----------------------------------------------------------------------------------------


def _robot_model(robot: Any) -> mujoco.MjModel:
    return robot if isinstance(robot, mujoco.MjModel) else robot.model


def _robot_scene(robot: Any) -> mujoco.MjModel:
    """A fresh simulation model of ``robot``: its ``scene.xml`` (robot plus floor) when the
    robot has one, else a fresh copy of its own MJCF (never the controller's instance,
    since physics settings are changed on it)."""
    from ..model.robot import load_model

    meta = getattr(robot, "metadata", None)
    path = getattr(robot, "path", None)
    if path is None:
        raise QpikError("the robot has no file to build a simulation from")
    scene = getattr(meta, "scene", None)
    if scene:
        return load_model(Path(path).parent / scene)
    return load_model(path)


def _robot_joint_actuators(robot: Any, scene: mujoco.MjModel) -> dict[str, int]:
    """Joint name -> id in ``scene`` of the position actuator driving that joint.

    ``Robot.joint_actuators`` gives ids in the robot's own model; they are matched to the
    scene by actuator name (a scene may add actuators of its own).
    """
    model = _robot_model(robot)
    declared = dict(getattr(robot, "joint_actuators", None) or {})
    out: dict[str, int] = {}
    for joint, aid in declared.items():
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(aid))
        sid = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_ACTUATOR, name) if name else -1
        if sid < 0:
            sid = int(aid) if int(aid) < scene.nu else -1
        if sid >= 0:
            out[str(joint)] = sid
    return out


# ----------------------------------------------------------------------------------------
# Plants
# ----------------------------------------------------------------------------------------


class Plant(Protocol):
    """What the loop drives: it is measured, then commanded, once per control tick."""

    closed_loop: bool
    """Sync the controller from :meth:`measure` every tick."""

    def measure(self) -> np.ndarray:
        """The current configuration, (nq,) of the controlled model."""
        ...

    def measured_velocity(self) -> np.ndarray | None:
        """The current velocity (nv,), or None when the plant has no dynamics."""
        ...

    def command(self, q: np.ndarray, velocity: np.ndarray) -> None:
        """Apply the controller's output and advance by one control period."""
        ...

    def render_data(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """A model and data (with kinematics up to date) to render the current state."""
        ...


class KinematicPlant:
    """Pure IK: the controller's integrated configuration is the robot's state.

    Args:
        controller: The controller whose configuration is the state.
        scene: Model used for rendering (the robot's scene), or None.
    """

    closed_loop = False

    def __init__(self, controller: Any, *, scene: mujoco.MjModel | None = None) -> None:
        self._controller = controller
        self._scene = scene
        self._scene_data: mujoco.MjData | None = None
        self._qmap: np.ndarray | None = None

    def measure(self) -> np.ndarray:
        return np.array(self._controller.q, dtype=float)

    def measured_velocity(self) -> np.ndarray | None:
        return None

    def command(self, q: np.ndarray, velocity: np.ndarray) -> None:
        # The controller already integrated its own velocity: nothing to do.
        return None

    def render_data(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = self._controller.configuration.model if self._scene is None else self._scene
        if self._scene_data is None:
            self._scene_data = mujoco.MjData(model)
            self._qmap = _qpos_map(self._controller.configuration.model, model)
        assert self._qmap is not None
        self._scene_data.qpos[self._qmap] = self._controller.q
        mujoco.mj_kinematics(model, self._scene_data)
        return model, self._scene_data


class PhysicsPlant:
    """MuJoCo simulation driven through position actuators (closed loop).

    Each control tick sets ``ctrl`` of every actuated joint to the controller's integrated
    ``q`` and runs ``decimation`` physics steps.

    Args:
        robot_model: The controlled model (the controller's).
        scene: The simulated model (the robot plus a floor); its joints must include every
            joint of ``robot_model`` by name. Not shared with the controller.
        q0: Initial configuration of ``robot_model``, (nq,).
        dt: Control period [s].
        joint_actuators: Joint name -> position actuator id in ``scene``.
        gravity_compensation: Add the bias forces (gravity, Coriolis) of the actuated
            joints as a feedforward force.
        velocity_feedforward: Lead each position command by ``(kv / kp) v`` so that the
            actuator's force becomes ``kp (q_cmd - q) - kv (qdot - v)``: its damping then
            acts on the error to the commanded velocity ``v`` instead of braking all
            motion. It goes through the actuator, so its force range still applies.
    """

    closed_loop = True

    def __init__(
        self,
        robot_model: mujoco.MjModel,
        scene: mujoco.MjModel,
        q0: np.ndarray,
        *,
        dt: float,
        joint_actuators: Mapping[str, int],
        gravity_compensation: bool = False,
        velocity_feedforward: bool = False,
    ) -> None:
        self.model = scene
        self.data = mujoco.MjData(scene)
        self._qmap = _qpos_map(robot_model, scene)
        self._vmap = _dof_map(robot_model, scene)
        self.decimation = max(1, round(dt / scene.opt.timestep))
        acts, qadr, vadr, sdofs = [], [], [], []
        for joint, aid in joint_actuators.items():
            jid = mujoco.mj_name2id(robot_model, mujoco.mjtObj.mjOBJ_JOINT, joint)
            sj = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_JOINT, joint)
            if jid < 0 or sj < 0:
                continue
            acts.append(aid)
            qadr.append(int(robot_model.jnt_qposadr[jid]))
            vadr.append(int(robot_model.jnt_dofadr[jid]))
            sdofs.append(int(scene.jnt_dofadr[sj]))
        self._act = np.asarray(acts, dtype=int)
        self._act_qadr = np.asarray(qadr, dtype=int)
        self._act_vadr = np.asarray(vadr, dtype=int)
        self._act_dofs = np.asarray(sdofs, dtype=int)
        # Position actuators: force = kp (ctrl - q) - kv qdot, with gainprm[0] = kp and
        # biasprm = (0, -kp, -kv).
        kp = np.asarray(scene.actuator_gainprm[self._act, 0], dtype=float)
        kv = -np.asarray(scene.actuator_biasprm[self._act, 2], dtype=float)
        self._lead = np.divide(kv, kp, out=np.zeros_like(kv), where=kp > 0)
        self.gravity_compensation = gravity_compensation
        self.velocity_feedforward = velocity_feedforward
        self.data.qpos[self._qmap] = q0
        self.data.ctrl[self._act] = q0[self._act_qadr]
        mujoco.mj_forward(scene, self.data)

    @property
    def actuated_qadr(self) -> np.ndarray:
        """Indices in ``q`` of the joints the actuators drive."""
        return self._act_qadr

    def measure(self) -> np.ndarray:
        return np.array(self.data.qpos[self._qmap], dtype=float)

    def measured_velocity(self) -> np.ndarray | None:
        return np.array(self.data.qvel[self._vmap], dtype=float)

    def command(self, q: np.ndarray, velocity: np.ndarray) -> None:
        d = self.data
        ctrl = q[self._act_qadr]
        if self.velocity_feedforward:
            ctrl = ctrl + self._lead * velocity[self._act_vadr]
        d.ctrl[self._act] = ctrl
        for _ in range(self.decimation):
            if self.gravity_compensation:
                # qfrc_bias is from the start of the previous physics step: one step of lag.
                d.qfrc_applied[self._act_dofs] = d.qfrc_bias[self._act_dofs]
            mujoco.mj_step(self.model, d)

    def render_data(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        return self.model, self.data


def _qpos_map(src: mujoco.MjModel, dst: mujoco.MjModel) -> np.ndarray:
    """Indices into ``dst.qpos`` of each entry of ``src.qpos`` (joints matched by name)."""
    return _joint_map(src, dst, qpos=True)


def _dof_map(src: mujoco.MjModel, dst: mujoco.MjModel) -> np.ndarray:
    return _joint_map(src, dst, qpos=False)


def _joint_map(src: mujoco.MjModel, dst: mujoco.MjModel, *, qpos: bool) -> np.ndarray:
    n = src.nq if qpos else src.nv
    out = np.empty(n, dtype=int)
    widths = {0: (7, 6), 1: (4, 3), 2: (1, 1), 3: (1, 1)}  # free, ball, slide, hinge
    for j in range(src.njnt):
        name = mujoco.mj_id2name(src, mujoco.mjtObj.mjOBJ_JOINT, j)
        k = mujoco.mj_name2id(dst, mujoco.mjtObj.mjOBJ_JOINT, name) if name else -1
        if k < 0 or dst.jnt_type[k] != src.jnt_type[j]:
            raise QpikError(f"joint {name or j!r} of the robot is missing from its scene")
        w = widths[int(src.jnt_type[j])][0 if qpos else 1]
        a = src.jnt_qposadr[j] if qpos else src.jnt_dofadr[j]
        b = dst.jnt_qposadr[k] if qpos else dst.jnt_dofadr[k]
        out[a : a + w] = np.arange(b, b + w)
    return out


# ----------------------------------------------------------------------------------------
# Tasks: build mink tasks from the spec, apply targets, measure errors
# ----------------------------------------------------------------------------------------


def _cost(c: float | tuple[float, ...]) -> Any:
    return c if isinstance(c, float) else np.asarray(c, dtype=float)


def _frame(spec: TaskSpec) -> tuple[str, str]:
    # The loader fills both for frame-like tasks (check_against_model resolves the type).
    return spec.frame or "", spec.frame_type or "site"


def _root(spec: TaskSpec) -> tuple[str, str]:
    return spec.root or "", spec.root_type or "site"


def build_task(spec: TaskSpec, model: mujoco.MjModel, *, dt: float) -> BaseTask:
    """The mink task a :class:`TaskSpec` describes (targets are set by the runner)."""
    t = spec.type
    if t in (TaskType.FRAME, TaskType.POSITION, TaskType.ORIENTATION):
        return mink.FrameTask(
            *_frame(spec),
            position_cost=_cost(spec.position_cost),
            orientation_cost=_cost(spec.orientation_cost),
            gain=spec.gain,
            lm_damping=spec.lm_damping,
        )
    if t is TaskType.RELATIVE_FRAME:
        return mink.RelativeFrameTask(
            *_frame(spec),
            *_root(spec),
            position_cost=_cost(spec.position_cost),
            orientation_cost=_cost(spec.orientation_cost),
            gain=spec.gain,
            lm_damping=spec.lm_damping,
        )
    if t is TaskType.COM:
        return mink.ComTask(cost=_cost(spec.cost), gain=spec.gain, lm_damping=spec.lm_damping)
    if t is TaskType.POSTURE:
        return mink.PostureTask(
            model, cost=_cost(spec.cost), gain=spec.gain, lm_damping=spec.lm_damping
        )
    if t is TaskType.DAMPING:
        return mink.DampingTask(model, cost=_cost(spec.cost))
    if t is TaskType.KINETIC_ENERGY:
        task = mink.KineticEnergyRegularizationTask(cost=float(np.max(spec.cost)))
        task.set_dt(dt)
        return task
    if t in (TaskType.LOOK_AT, TaskType.AXIS_ALIGN):
        axis_task = mink.LookAtTask if t is TaskType.LOOK_AT else mink.AxisAlignTask
        return axis_task(
            *_frame(spec),
            axis=spec.axis,
            cost=_cost(spec.cost),
            gain=spec.gain,
            lm_damping=spec.lm_damping,
        )
    if t is TaskType.EQUALITY:
        return mink.EqualityConstraintTask(
            model,
            cost=_cost(spec.cost),
            equalities=list(spec.equalities) if spec.equalities is not None else None,
            gain=spec.gain,
            lm_damping=spec.lm_damping,
        )
    if t is TaskType.DOF_FREEZING:
        dofs = [int(model.jnt_dofadr[model.joint(j).id]) for j in spec.joints]
        return mink.DofFreezingTask(model, dof_indices=dofs, gain=spec.gain)
    raise AssertionError(f"unhandled task type {t}")  # every TaskType is handled above


class _Binding:
    """One spec task with its mink task, trajectory and error measurement."""

    def __init__(
        self,
        spec: TaskSpec,
        task: BaseTask,
        config: mink.Configuration,
    ) -> None:
        self.spec = spec
        self.task = task
        self.trajectory: Trajectory | None = None
        self.static = True
        self.reference: Any = None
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
        kind = spec.type.value_kind
        if kind is None:
            return
        start = self._value(config)
        target = spec.target or Static()
        self.trajectory = target.bind(start, model=model)
        self.static = isinstance(target, Static)

    def _value(self, config: mink.Configuration) -> Any:
        s = self.spec
        kind = s.type.value_kind
        if s.type is TaskType.RELATIVE_FRAME:
            return config.get_transform(*_frame(s), *_root(s))
        if kind is ValueKind.POSE:
            return config.get_transform_frame_to_world(*_frame(s))
        if s.type is TaskType.COM:
            return np.array(config.data.subtree_com[1])
        if kind is ValueKind.POSTURE:
            return np.array(config.q)
        if kind is ValueKind.DIRECTION:
            R = config.get_transform_frame_to_world(*_frame(s)).rotation().as_matrix()
            a = np.asarray(s.axis, dtype=float)
            return R @ (a / np.linalg.norm(a))
        return np.zeros(3)  # look-at: the target is always given explicitly

    def update(self, t: float, *, first: bool) -> None:
        if self.trajectory is None or (self.static and not first):
            return
        self.reference = self.trajectory.at(t)
        cast(Any, self.task).set_target(self.reference)

    def errors(self, config: mink.Configuration) -> list[float]:
        """Scalar errors of the channels of this task at ``config`` (kinematics updated)."""
        s = self.spec
        if not s.type.channels:
            return []
        ref = self.reference
        if s.type.value_kind is ValueKind.POSE:
            if s.type is TaskType.RELATIVE_FRAME:
                T = config.get_transform(*_frame(s), *_root(s))
            else:
                T = config.get_transform_frame_to_world(*_frame(s))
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
        T = config.get_transform_frame_to_world(*_frame(s))
        a = np.asarray(s.axis, dtype=float)
        axis_world = T.rotation().as_matrix() @ (a / np.linalg.norm(a))
        # Look-at aims at a point (direction from the frame); axis-align at a direction.
        d = np.asarray(ref) - T.translation() if s.type is TaskType.LOOK_AT else np.asarray(ref)
        n = float(np.linalg.norm(d))
        if n < 1e-12:
            return [0.0]
        return [float(math.acos(max(-1.0, min(1.0, float(axis_world @ d) / n))))]


# ----------------------------------------------------------------------------------------
# The experiment
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TickRecord:
    """What one tick of an :class:`Experiment` measured and did.

    Attributes:
        t: Time of the tick [s].
        q: Configuration measured at the start of the tick, (nq,).
        errors: Task errors at ``q`` against the targets of time ``t``, (C,).
        result: The controller's :class:`qpik.StepResult`.
        qvel: Measured velocity (physics) or None, (nv,).
    """

    t: float
    q: np.ndarray
    errors: np.ndarray
    result: Any
    qvel: np.ndarray | None


class Experiment:
    """A spec made live: robot, mink tasks with their trajectories, controller and plant.

    ``Experiment`` is what :func:`run` ticks; use it directly to step a spec by hand (for
    example to perturb the simulation between ticks)::

        exp = qpik.Experiment(qpik.load_spec("panda_circle"), mode="physics")
        record = exp.tick()
        exp.plant.data.qpos[0] += 0.05   # push the simulated arm
        exp.tick()                       # the controller has synced to the pushed state

    Args:
        spec: A validated spec (or a path or shipped name, loaded with :func:`load_spec`).
        mode: ``"kinematic"`` or ``"physics"``; None uses the spec's mode.
        solver: QP backend overriding the spec's.

    Raises:
        SpecError: When the spec cannot be built (missing frames, a solver setting the
            backend rejects, a mode the spec does not allow...).
    """

    def __init__(
        self,
        spec: Spec | str | Path,
        *,
        mode: Mode | str | None = None,
        solver: str | None = None,
    ) -> None:
        from ..ik.controller import Controller

        if not isinstance(spec, Spec):
            spec = load_spec(spec)
        self.mode = _mode(spec, mode)
        if solver is not None:
            spec = _with_solver(spec, solver)
        self.robot = load_spec_robot(spec)
        model = _robot_model(self.robot)
        self.spec = spec = check_against_model(spec, model)
        self.model = model
        q0 = np.array(model.key(spec.keyframe).qpos if spec.keyframe else model.qpos0, dtype=float)
        self.q0 = q0
        self.scene: mujoco.MjModel | None = None
        if self.mode is Mode.PHYSICS:
            self.scene = self._physics_scene()
            self.dt = self.scene.opt.timestep * max(1, round(spec.dt / self.scene.opt.timestep))
        else:
            self.dt = spec.dt
        config = mink.Configuration(model, q0)
        self._config = config
        try:
            tasks = [build_task(t, model, dt=self.dt) for t in spec.tasks]
        except (mink.MinkError, ValueError) as err:
            raise spec_error(spec, "tasks", str(err)) from None
        self._bindings = [
            _Binding(ts, task, config) for ts, task in zip(spec.tasks, tasks, strict=True)
        ]
        for b in self._bindings:
            b.update(0.0, first=True)
        objectives = [b.task for b in self._bindings if not b.spec.constraint]
        constraints = [cast(mink.Task, b.task) for b in self._bindings if b.spec.constraint]
        self.vmax = self._velocity_limits()
        try:
            self.controller = Controller(
                self.robot,
                tasks=objectives,
                limits=None if spec.limits.default else self._limits(),
                constraints=constraints,
                solver=spec.solver,
                solver_settings=dict(spec.solver_settings) or None,
                damping=spec.damping,
                q0=q0,
            )
        except QpikError as err:
            raise spec_error(spec, _error_key(err), str(err)) from None
        self.joints = JointTable.from_model(model, self.vmax)
        self.channels = spec.channels
        if self.mode is Mode.PHYSICS:
            assert self.scene is not None
            self.plant: Plant = PhysicsPlant(
                model,
                self.scene,
                q0,
                dt=self.dt,
                joint_actuators=_robot_joint_actuators(self.robot, self.scene),
                gravity_compensation=spec.physics.gravity_compensation,
                velocity_feedforward=spec.physics.velocity_feedforward,
            )
        else:
            try:
                scene = _robot_scene(self.robot)
            except (QpikError, ValueError):
                scene = None
            self.plant = KinematicPlant(self.controller, scene=scene)
        self.tick_count = 0

    @property
    def time(self) -> float:
        """Time of the next tick [s]."""
        return self.tick_count * self.dt

    @property
    def tasks(self) -> list[BaseTask]:
        """The mink tasks, in spec order (objectives and constraints)."""
        return [b.task for b in self._bindings]

    def n_ticks(self, duration: float | None = None) -> int:
        """Ticks in ``duration`` [s] (default: the spec's)."""
        d = self.spec.duration if duration is None else duration
        return max(1, round(d / self.dt))

    def tick(self) -> TickRecord:
        """Run one control tick: measure, sync, set targets, record errors, step, command."""
        t = self.time
        q = self.plant.measure()
        if self.plant.closed_loop:
            self.controller.sync(q)
        first = self.tick_count == 0
        for b in self._bindings:
            b.update(t, first=first)
        self._config.update(q)
        errors = np.asarray([e for b in self._bindings for e in b.errors(self._config)], float)
        result = self.controller.step(dt=self.dt)
        self.plant.command(np.asarray(result.q), np.asarray(result.velocity))
        self.tick_count += 1
        return TickRecord(t, q, errors, result, self.plant.measured_velocity())

    # -- construction helpers --------------------------------------------------------

    def _physics_scene(self) -> mujoco.MjModel:
        spec = self.spec
        try:
            scene = _robot_scene(self.robot)
        except (QpikError, ValueError) as err:
            raise spec_error(spec, "model", f"cannot load the robot's scene: {err}") from None
        if spec.physics.timestep is not None:
            scene.opt.timestep = spec.physics.timestep
        if spec.dt < scene.opt.timestep * 0.5:
            raise spec_error(
                spec,
                "run.rate",
                f"control period {spec.dt:g} s is shorter than the physics time step "
                f"{scene.opt.timestep:g} s",
            )
        acts = _robot_joint_actuators(self.robot, scene)
        if not acts:
            raise spec_error(
                spec, "run.mode", "physics mode needs position actuators; the model has none"
            )
        return scene

    def _velocity_limits(self) -> dict[str, float]:
        """Joint name -> the velocity limit the controller enforces (empty when off)."""
        lim = self.spec.limits
        if lim.velocity is None:
            return {}
        given, _ = robot_limit_facts(self.robot)
        try:
            base = joint_velocity_limits(self.model, given)
        except QpikError as err:
            raise spec_error(self.spec, "model", str(err)) from None
        out = {k: v * lim.velocity.scale for k, v in base.items()}
        out.update(lim.velocity.joints)
        return out

    def _limits(self) -> list[Any]:
        model = self.model
        lim = self.spec.limits
        out: list[Any] = []
        if lim.configuration is not None:
            out.append(
                mink.ConfigurationLimit(
                    model,
                    gain=lim.configuration.gain,
                    min_distance_from_limits=lim.configuration.min_distance,
                )
            )
        if lim.velocity is not None and self.vmax:
            out.append(mink.VelocityLimit(model, dict(self.vmax)))
        has_free = any(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for j in range(model.njnt))
        if lim.free_joint is not None and has_free:
            fj = lim.free_joint
            _, robot_free = robot_limit_facts(self.robot)
            lin, ang = robot_free or DEFAULT_FREE_JOINT_VELOCITY
            out.append(
                mink.FreeJointVelocityLimit(
                    model,
                    max_linear_velocity=fj.max_linear_velocity or lin,
                    max_angular_velocity=fj.max_angular_velocity or ang,
                )
            )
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


def _error_key(err: Exception) -> str:
    name = type(err).__name__
    if name == "BackendUnavailable":
        return "solver.name"
    if name == "BackendConfigError":
        return "solver.settings"
    return ""


def _mode(spec: Spec, mode: Mode | str | None) -> Mode:
    if mode is None:
        return spec.mode
    if isinstance(mode, str):
        names = [m.value for m in Mode]
        if mode not in names:
            from .._errors import did_you_mean

            raise SpecError(
                f"unknown mode {mode!r}{did_you_mean(mode, names)} (choose from {', '.join(names)})"
            )
        mode = Mode(mode)
    return mode


def _with_solver(spec: Spec, solver: str) -> Spec:
    from .spec import SOLVERS

    if solver not in SOLVERS:
        from .._errors import did_you_mean

        raise SpecError(
            f"unknown solver {solver!r}{did_you_mean(solver, SOLVERS)} "
            f"(choose from {', '.join(SOLVERS)})"
        )
    if solver != spec.solver:
        # Settings belong to the spec's backend; another backend starts from its defaults.
        spec = dataclasses.replace(spec, solver=solver, solver_settings={})
    return spec


# ----------------------------------------------------------------------------------------
# The loop and run()
# ----------------------------------------------------------------------------------------


class _Recorder:
    """Preallocated per-tick arrays (no growth in the loop)."""

    def __init__(self, exp: Experiment, n: int) -> None:
        m = exp.model
        self.n = 0
        self.t = np.zeros(n)
        self.q = np.zeros((n, m.nq))
        self.velocity = np.zeros((n, m.nv))
        self.qvel = np.zeros((n, m.nv))
        self.errors = np.zeros((n, len(exp.channels)))
        self.status = np.zeros(n, dtype=np.int8)
        self.solve_time = np.zeros(n)
        self.tick_time = np.zeros(n)
        self.sigma_min = np.full(n, np.nan)
        self.iterations = np.zeros(n, dtype=np.int32)

    def add(self, rec: TickRecord) -> None:
        i = self.n
        r = rec.result
        self.t[i] = rec.t
        self.q[i] = rec.q
        self.velocity[i] = r.velocity
        self.qvel[i] = r.velocity if rec.qvel is None else rec.qvel
        self.errors[i] = rec.errors
        self.status[i] = _STATUS_CODE[r.status]
        self.solve_time[i] = r.solve_time
        self.tick_time[i] = r.tick_time
        sigma = getattr(r, "sigma_min", None)
        self.sigma_min[i] = np.nan if sigma is None else sigma
        self.iterations[i] = getattr(r, "iterations", 0) or 0
        self.n += 1

    def series(self, exp: Experiment) -> TimeSeries:
        n = self.n
        return TimeSeries(
            t=self.t[:n],
            q=self.q[:n],
            velocity=self.velocity[:n],
            qvel=self.qvel[:n],
            errors=self.errors[:n],
            error_names=tuple(exp.channels),
            status=self.status[:n],
            solve_time=self.solve_time[:n],
            tick_time=self.tick_time[:n],
            sigma_min=self.sigma_min[:n],
            iterations=self.iterations[:n],
            joints=exp.joints,
        )


def run_loop(
    exp: Experiment,
    n_ticks: int,
    *,
    on_tick: Callable[[TickRecord], None] | None = None,
    progress: Callable[[int], None] | None = None,
) -> TimeSeries:
    """Tick ``exp`` ``n_ticks`` times and return the recorded time series.

    This is the one control loop of qpik (both modes; the plant makes the difference).

    Args:
        exp: The experiment to tick.
        n_ticks: Number of control ticks.
        on_tick: Called with every :class:`TickRecord` (video capture, custom logging).
        progress: Called with the number of ticks done, every few ticks.
    """
    rec = _Recorder(exp, n_ticks)
    every = max(1, n_ticks // 200)
    for k in range(n_ticks):
        record = exp.tick()
        rec.add(record)
        if on_tick is not None:
            on_tick(record)
        if progress is not None and (k + 1) % every == 0:
            progress(k + 1)
    if progress is not None:
        progress(n_ticks)
    return rec.series(exp)


def run(
    spec: Spec | str | Path,
    *,
    out: str | Path | None = None,
    mode: Mode | str | None = None,
    solver: str | None = None,
    duration: float | None = None,
    video: bool = False,
    progress: bool = True,
    viewer: bool = False,
) -> RunResult:
    """Run a spec headless and write its outputs.

    Writes into ``out``: ``metrics.json``, ``timeseries.npz``, the PNG plots of
    :data:`qpik.experiment.report.PLOTS`, a copy of the spec (``spec.toml``) and, with ``video``,
    ``video.mp4``.

    Args:
        spec: A :class:`Spec`, a spec file, or the name of a shipped spec.
        out: Run directory; default ``runs/<spec name>`` relative to the working directory.
        mode: ``"kinematic"`` or ``"physics"``; default the spec's mode.
        solver: QP backend overriding the spec's (``daqp``, ``osqp``, ``proxqp``,
            ``quadprog``).
        duration: Run length [s] overriding the spec's.
        video: Also render an MP4 offscreen.
        progress: Show a progress bar and the summary table (rich, on stderr).
        viewer: Show the run in MuJoCo's passive viewer (needs a display).

    Returns:
        The :class:`RunResult` (metrics, time series, acceptance, files).

    Raises:
        SpecError: The spec is malformed or cannot be built.
    """
    from rich.console import Console

    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    if duration is not None:
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise SpecError(f"duration must be a positive number of seconds, got {duration!r}")
        spec = dataclasses.replace(spec, duration=float(duration))
    console = Console(stderr=True)
    if progress:
        # Building the controller compiles qpik's kernels on first use (then cached).
        with console.status("preparing qpik's compiled kernels (first use only: about 10 s)"):
            _kernels.warm_up()
    exp = Experiment(spec, mode=mode, solver=solver)
    spec = exp.spec
    if exp.mode not in spec.modes:
        raise spec_error(
            spec,
            "run.modes",
            f"this spec does not support {exp.mode.value!r} mode "
            f"(supported: {', '.join(m.value for m in spec.modes)})",
        )
    out_dir = Path(out) if out is not None else Path("runs") / spec.name
    out_dir.mkdir(parents=True, exist_ok=True)
    n = exp.n_ticks()
    if abs(exp.dt - spec.dt) > 1e-9 * spec.dt:
        # Physics runs a whole number of simulation steps per control tick.
        console.print(
            f"[yellow]{spec.name}: control rate {spec.rate:g} Hz is not a divisor of the "
            f"physics rate; running at {1.0 / exp.dt:g} Hz[/yellow]"
        )
    on_tick, finish_video = _capture(exp, out_dir, video=video, viewer=viewer, console=console)
    started = time.perf_counter()
    if progress:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        with Progress(
            TextColumn(f"[bold]{spec.name}[/bold] {exp.mode.value}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("ticks"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=console,
        ) as bar:
            job = bar.add_task("run", total=n)
            ts = run_loop(exp, n, on_tick=on_tick, progress=lambda k: bar.update(job, completed=k))
    else:
        ts = run_loop(exp, n, on_tick=on_tick)
    wall = time.perf_counter() - started
    files: dict[str, Path] = {}
    video_path = finish_video()
    info = {
        "spec": spec.name,
        "source": str(spec.source) if spec.source else None,
        "description": spec.description,
        "model": spec.model,
        "mode": exp.mode.value,
        "solver": spec.solver,
        "rate": 1.0 / exp.dt,
        "requested_rate": spec.rate,
        "dt": exp.dt,
        "duration": spec.duration,
        "wall_time": wall,
        "real_time_factor": (n * exp.dt) / wall if wall > 0 else None,
    }
    if isinstance(exp.plant, PhysicsPlant):
        info["physics"] = {
            "timestep": exp.plant.model.opt.timestep,
            "decimation": exp.plant.decimation,
            "gravity_compensation": spec.physics.gravity_compensation,
            "velocity_feedforward": spec.physics.velocity_feedforward,
        }
    metrics = compute_metrics(ts, spec.criteria(exp.mode), info=info)
    if video_path is not None:
        metrics["video"] = video_path.name
    ts.save(out_dir / TIMESERIES_FILE)
    write_metrics(metrics, out_dir / METRICS_FILE)
    files["metrics"] = out_dir / METRICS_FILE
    files["timeseries"] = out_dir / TIMESERIES_FILE
    files.update(write_plots(ts, out_dir, title=f"{spec.name} ({exp.mode.value})"))
    if spec.source is not None and spec.source.is_file():
        shutil.copyfile(spec.source, out_dir / "spec.toml")
        files["spec"] = out_dir / "spec.toml"
    if video_path is not None:
        files["video"] = video_path
    result = RunResult(out=out_dir, metrics=metrics, timeseries=ts, files=files, spec=spec)
    if progress:
        console.print(summary_table(result))
        console.print(f"outputs in {out_dir}")
    return result


def _capture(
    exp: Experiment, out: Path, *, video: bool, viewer: bool, console: Any
) -> tuple[Callable[[TickRecord], None] | None, Callable[[], Path | None]]:
    """Per-tick hooks for the video and the viewer, and a finisher returning the video."""
    hooks: list[Callable[[TickRecord], None]] = []
    finishers: list[Callable[[], Path | None]] = []
    if video:
        from .media import VideoWriter

        writer = VideoWriter.open(exp, out / "video.mp4", console=console)
        if writer is not None:
            hooks.append(writer.on_tick)
            finishers.append(writer.close)
    if viewer:
        from .media import open_viewer

        view = open_viewer(exp, console=console)
        if view is not None:
            hooks.append(view.on_tick)
            finishers.append(view.close)

    def on_tick(rec: TickRecord) -> None:
        for h in hooks:
            h(rec)

    def finish() -> Path | None:
        path = None
        for f in finishers:
            p = f()
            path = p if p is not None else path
        return path

    return (on_tick if hooks else None), finish


def validate(spec: str | Path | Spec, *, modes: Sequence[Mode] | None = None) -> Spec:
    """Check a spec completely without ticking: schema, model names, and that the
    controller (and, for physics, the simulation) can be built in each of its modes.

    Raises:
        SpecError: The first problem, with the file and key path.
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    checked = spec
    for m in modes or spec.modes:
        checked = Experiment(spec, mode=m).spec
    return checked

"""A spec made live (:class:`Experiment`): robot, tasks with their trajectories, limits,
controller and plant, ticked one control period at a time (:class:`TickRecord`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import mink
import mujoco
import numpy as np
from mink.tasks.task import BaseTask

from .._errors import (
    BackendConfigError,
    BackendUnavailable,
    QpikError,
    SpecError,
    did_you_mean,
)
from ..ik.control.controller import Controller
from ..ik.problem.acceleration import AccelerationLimit
from ..ik.problem.contacts import Contact
from ..ik.problem.support import SupportPolygonLimit
from ..model.robot import Robot, load_model
from .build import (
    TaskBinding,
    build_limits,
    build_support_limit,
    build_tasks,
    velocity_limits,
)
from .report import (
    JointTable,
)
from .sim.actuators import classify_actuators
from .sim.cop import MeasuredCop
from .sim.plant import KinematicPlant, PhysicsPlant, Plant, robot_scene
from .sim.probe import BalanceProbe, BalanceSample
from .sim.scene import floor_geoms, has_free_joint, has_ground, lowest_point, with_floor
from .specfile import (
    Mode,
    Spec,
    TaskType,
    check_against_model,
    load_spec,
    load_spec_robot,
    resolve_solver,
    spec_error,
)
from .specfile.schema import substeps_problem
from .walking.driver import WalkDriver
from .walking.inertia import limb_inertia
from .walking.stabilizer import DcmStabilizer
from .walking.stance import stance_stabilizer


@dataclass(frozen=True)
class TickRecord:
    """What one tick of an :class:`Experiment` measured and did.

    Attributes:
        t: Time of the tick [s].
        q: Configuration measured at the start of the tick, (nq,).
        errors: Task errors at ``q`` against the targets of time ``t``, (C,).
        result: The controller's :class:`qpik.StepResult`.
        qvel: Measured velocity (physics) or None, (nv,).
        balance: Balance figures at ``q`` (a spec with contacts), or None.
    """

    t: float
    q: np.ndarray
    errors: np.ndarray
    result: Any
    qvel: np.ndarray | None
    balance: BalanceSample | None = None


class Experiment:
    """A spec made live: robot, tasks with their trajectories, limits, controller and plant.

    ``Experiment`` is what :func:`run` ticks; use it directly to step a spec by hand (for
    example to perturb the simulation between ticks)::

        exp = qpik.Experiment(qpik.load_spec("panda_circle"), mode="physics")
        record = exp.tick()
        exp.plant.data.qpos[0] += 0.05   # push the simulated arm
        exp.tick()                       # the controller has synced to the pushed state

    The robot's MJCF is compiled once: the checks of the spec against the model, the
    tasks, the limits and the controller share that model. Physics mode compiles the
    robot's scene (``scene.xml``: the robot plus a floor, another file) once more for the
    simulation; kinematic mode compiles the scene only if something renders it.

    Args:
        spec: A spec (or a path or shipped name, read with :func:`load_spec`).
        mode: ``"kinematic"`` or ``"physics"``; None uses the spec's mode.
        solver: QP backend overriding the spec's (any registered backend name).
        robot: The spec's robot, already loaded (to share one compiled model between
            experiments); default: loaded from ``spec.model``.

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
        robot: Robot | None = None,
    ) -> None:
        if not isinstance(spec, Spec):
            # Checked against the model below, on the one compiled robot.
            spec = load_spec(spec, check_model=False)
        self.mode = resolve_mode(spec, mode)
        if solver is not None:
            spec = with_solver(spec, solver)
        self.robot = robot if robot is not None else load_spec_robot(spec)
        model = self.robot.model
        self.model = model
        self.spec = spec = check_against_model(spec, model)
        # No keyframe in the spec: the robot's default keyframe (``qpik models`` marks it
        # with *), else the model's qpos0.
        if spec.keyframe is not None:
            q0 = np.array(model.key(spec.keyframe).qpos, dtype=float)
        elif self.robot.default_keyframe is not None:
            q0 = self.robot.keyframe()
        else:
            q0 = np.array(model.qpos0, dtype=float)
        self.q0 = q0
        self.scene: mujoco.MjModel | None = None
        if self.mode is Mode.PHYSICS:
            self.scene = self._physics_scene()
            self.dt = self.scene.opt.timestep * max(1, round(spec.dt / self.scene.opt.timestep))
        else:
            self.dt = spec.dt
        self._config = mink.Configuration(model, q0)
        self._bindings = build_tasks(spec, self._config, dt=self.dt)
        objectives: Any = [b.task for b in self._bindings if not b.spec.constraint]
        priorities = [b.spec.priority for b in self._bindings if not b.spec.constraint]
        if any(priorities):
            objectives = _levels(spec, objectives, priorities)
        constraints = [cast(mink.Task, b.task) for b in self._bindings if b.spec.constraint]
        self.vmax = velocity_limits(spec, self.robot)
        try:
            self.controller = Controller(
                self.robot,
                tasks=objectives,
                limits=[
                    *build_limits(spec, self.robot, self.vmax),
                    *build_support_limit(spec, [b.task for b in self._bindings]),
                ],
                constraints=constraints,
                solver=spec.solver,
                solver_settings=dict(spec.solver_settings) or None,
                damping=spec.damping,
                singularity_damping=spec.singularity_damping,
                q0=q0,
            )
        except QpikError as err:
            raise spec_error(spec, _error_key(err), str(err)) from None
        acc = [lim for lim in self.controller.limits if isinstance(lim, AccelerationLimit)]
        self.joints = JointTable.from_model(model, self.vmax, amax=acc[0].joints if acc else None)
        self.channels = spec.channels
        self.channel_levels: tuple[int, ...] = tuple(
            -1 if t.constraint else t.priority for t in spec.tasks for _ in t.channels
        )
        """Priority level of each error channel's task (-1: an exact constraint)."""
        if self.scene is not None:
            self.plant: Plant = self._physics_plant()
        else:
            self.plant = KinematicPlant(self.controller, scene=self._render_scene)
        self.probe = _balance_probe(self)
        """Balance figures per tick (a spec with contacts), or None."""
        self.walk = _walk_driver(self)
        """The walk driver of a spec with a ``[walk]`` table, or None."""
        self.stance = stance_stabilizer(self)
        """Physics balance of a spec that releases a contact (no ``[walk]``), or None."""
        self.inertia = limb_inertia(self)
        """A physics stance: the limbs' inertia feedforward, or None."""
        self.tick_count = 0

    @property
    def base_qadr(self) -> int | None:
        """Index in ``q`` of the floating base's free joint, or None (a fixed base)."""
        free = np.flatnonzero(self.model.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE))
        return int(self.model.jnt_qposadr[free[0]]) if free.size else None

    @property
    def ground_height(self) -> float:
        """[m] The lowest point of the robot's collision geoms at the start configuration
        (the reference of the base height's sanity check); 0 without such geoms."""
        feet = [
            (str(t.frame), str(t.frame_type))
            for t in self.spec.tasks
            if t.type is TaskType.CONTACT and t.frame
        ]
        by_bits, paired = floor_geoms(self.model, feet)
        geoms = by_bits + paired
        if not geoms:
            return 0.0
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.q0
        mujoco.mj_kinematics(self.model, data)
        return lowest_point(self.model, data, geoms)

    @property
    def n_levels(self) -> int:
        """Number of strict priority levels of the controller (1: one weighted level)."""
        return max(self.controller.priorities, default=0) + 1

    @property
    def time(self) -> float:
        """Time of the next tick [s]."""
        return self.tick_count * self.dt

    @property
    def bindings(self) -> list[TaskBinding]:
        """The tasks with their trajectories, in spec order (``hold`` / ``resume`` a target)."""
        return self._bindings

    @property
    def tasks(self) -> list[BaseTask]:
        """The tasks, in spec order (objectives and constraints)."""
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
        if self.walk is not None:
            self.walk.update(self.tick_count, self._config)
        if self.stance is not None:
            self.stance.update(t)
        errors = np.asarray([e for b in self._bindings for e in b.errors(self._config)], float)
        result = self.controller.step(dt=self.dt)
        # After the step, which computed the support polygon at q (the probe reuses it).
        balance = None if self.probe is None else self.probe.sample(self._config)
        if self.inertia is not None:
            self.inertia.update(np.asarray(result.velocity))
        self.plant.command(np.asarray(result.q), np.asarray(result.velocity))
        self.tick_count += 1
        return TickRecord(t, q, errors, result, self.plant.measured_velocity(), balance)

    # -- construction helpers --------------------------------------------------------

    def _render_scene(self) -> mujoco.MjModel | None:
        """The robot's scene for rendering a kinematic run (None: render the robot)."""
        try:
            return robot_scene(self.robot)
        except (QpikError, ValueError):
            return None

    def _physics_plant(self) -> PhysicsPlant:
        spec, phys = self.spec, self.spec.physics
        assert self.scene is not None
        gains: dict[str, Any] = {}
        if phys.bandwidth is not None:
            gains["bandwidth"] = phys.bandwidth
        if phys.damping_ratio is not None:
            gains["damping_ratio"] = phys.damping_ratio
        try:
            return PhysicsPlant.from_robot(
                self.robot,
                self.q0,
                dt=self.dt,
                scene=self.scene,
                gravity_compensation=phys.gravity_compensation,
                velocity_feedforward=phys.velocity_feedforward,
                supports=[t for t in self.tasks if isinstance(t, Contact)],
                kp=phys.kp,
                kd=phys.kd,
                **gains,
            )
        except QpikError as err:
            message = str(err)
            key = message.split(":", 1)[0] if message.startswith("physics.") else "physics"
            raise spec_error(spec, key, message.removeprefix(f"{key}: ")) from None

    def _physics_scene(self) -> mujoco.MjModel:
        spec, phys = self.spec, self.spec.physics
        try:
            if phys.scene is not None:
                base = spec.source.parent if spec.source is not None else Path.cwd()
                scene = load_model(base / phys.scene)
            elif phys.floor:
                if self.robot.path is None:
                    raise QpikError("the robot was not loaded from a file")
                feet = [(t.frame, t.frame_type) for t in spec.tasks if t.type is TaskType.CONTACT]
                scene, _ = with_floor(
                    Path(self.robot.path),
                    self.model,
                    self.q0,
                    [(str(f), str(k)) for f, k in feet if f is not None],
                )
            else:
                scene = robot_scene(self.robot)
        except (QpikError, ValueError) as err:
            key = "physics.scene" if phys.scene else "physics.floor" if phys.floor else "model"
            raise spec_error(spec, key, f"cannot load the robot's scene: {err}") from None
        if has_free_joint(scene) and not has_ground(scene):
            raise spec_error(
                spec,
                "physics",
                "the robot has a floating base and nothing to stand on in physics mode: set "
                '[physics] floor = true or [physics] scene = "file.xml" (a scene with a floor)',
            )
        if phys.timestep is not None:
            scene.opt.timestep = phys.timestep
        problem = substeps_problem(spec.dt, scene.opt.timestep)
        if problem is not None:
            if phys.timestep is not None:
                raise spec_error(spec, "physics.timestep", problem)
            raise spec_error(spec, "run.rate", f"{problem} (the model's own time step)")
        if spec.dt < scene.opt.timestep * 0.5:
            raise spec_error(
                spec,
                "run.rate",
                f"control period {spec.dt:g} s is shorter than the physics time step "
                f"{scene.opt.timestep:g} s",
            )
        try:
            actuators = classify_actuators(scene)
        except QpikError as err:
            raise spec_error(spec, "run.mode", str(err)) from None
        if not actuators:
            raise spec_error(spec, "run.mode", "physics mode needs actuators; the model has none")
        return scene


def _balance_probe(exp: Experiment) -> BalanceProbe | None:
    """The balance probe of an experiment with contacts (None without)."""
    pairs = [(b.spec.name, b.task) for b in exp._bindings if isinstance(b.task, Contact)]
    if not pairs:
        return None
    support = next(
        (lim for lim in exp.controller.limits if isinstance(lim, SupportPolygonLimit)), None
    )
    com = [b for b in exp._bindings if b.spec.type is TaskType.COM]
    cop = None
    if isinstance(exp.plant, PhysicsPlant):
        plant, meter = exp.plant, MeasuredCop(exp.plant.model)

        def cop() -> tuple[np.ndarray, float]:
            return meter.measure(plant.data)

    return BalanceProbe(
        exp.model,
        [n for n, _ in pairs],
        [c for _, c in pairs],
        support=support,
        com_target=(lambda: com[0].reference) if com else None,
        com_channels=[f"{b.spec.name}.{ch}" for b in com for ch in b.spec.type.channels],
        cop=cop,
    )


def _walk_driver(exp: Experiment) -> WalkDriver | None:
    """The walk driver of a spec with a ``[walk]`` table. In physics mode the IK runs on
    its own reference state and the DCM feedback closes the loop on balance
    (:mod:`.walking.stabilizer`)."""
    if exp.spec.walk is None:
        return None
    driver = WalkDriver(exp.spec, exp._bindings, exp._config, dt=exp.dt)
    plant = exp.plant
    if isinstance(plant, PhysicsPlant):
        plant.closed_loop = False
        base = exp.probe.base_body if exp.probe is not None else ""
        body = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, base) if base else 1
        driver.stabilizer = DcmStabilizer(
            plant.model,
            plant.data,
            max(body, 1),
            com_height=driver.com_height,
            gain=exp.spec.walk.dcm_gain,
            zmp_gain=exp.spec.walk.zmp_gain,
            feedforward=exp.spec.walk.feedforward,
            support=plant.support_compensation,
        )
    return driver


def _levels(spec: Spec, tasks: list[Any], priorities: list[int]) -> list[list[Any]]:
    """The objectives as strict levels (``priority`` 0 first), gaps refused."""
    top = max(priorities)
    levels: list[list[Any]] = [[] for _ in range(top + 1)]
    for task, p in zip(tasks, priorities, strict=True):
        levels[p].append(task)
    for k, level in enumerate(levels):
        if not level:
            raise spec_error(
                spec,
                "tasks",
                f"priority {k} has no task but priority {top} has: number the levels 0, 1, "
                f"... without gaps",
            )
    return levels


def _error_key(err: Exception) -> str:
    """The spec key a controller construction error is about."""
    if isinstance(err, BackendUnavailable):
        return "solver.name"
    if isinstance(err, BackendConfigError):
        return "solver.settings"
    return ""


def resolve_mode(spec: Spec, mode: Mode | str | None) -> Mode:
    if mode is None:
        return spec.mode
    if isinstance(mode, str):
        names = [m.value for m in Mode]
        if mode not in names:
            raise SpecError(
                f"unknown mode {mode!r}{did_you_mean(mode, names)} (choose from {', '.join(names)})"
            )
        mode = Mode(mode)
    return mode


def with_solver(spec: Spec, solver: str) -> Spec:
    name = resolve_solver(solver)
    if name != spec.solver:
        # Settings belong to the spec's backend; another backend starts from its defaults.
        spec = dataclasses.replace(spec, solver=name, solver_settings={})
    return spec

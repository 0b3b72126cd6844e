"""The schema of an experiment spec (``tasks/*.toml``): modes, task types and the frozen
dataclasses a spec is read into.

The reader (:mod:`.reader`) builds these from TOML; the checks (:mod:`.checks`) resolve
them against a model. Users read the same schema in ``tasks/README.md``.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..._errors import SpecError
from ..targets import Target, ValueKind

Vec3 = tuple[float, float, float]
Cost = float | tuple[float, ...]


class Mode(enum.Enum):
    """How the runner closes the loop."""

    KINEMATIC = "kinematic"
    """The controller integrates its own velocity (pure IK)."""
    PHYSICS = "physics"
    """A MuJoCo simulation with position actuators; the controller reads the measured state."""


class TaskType(enum.Enum):
    """Task types a spec can use (each one maps to a qpik or mink task: see
    :data:`qpik.experiment.build.TASK_BUILDERS`)."""

    FRAME = "frame"
    """``qpik.FrameTask``: position and orientation of a frame."""
    POSITION = "position"
    """``qpik.FrameTask`` with ``orientation_cost = 0``."""
    ORIENTATION = "orientation"
    """``qpik.FrameTask`` with ``position_cost = 0``."""
    RELATIVE_FRAME = "relative_frame"
    """``qpik.RelativeFrameTask``: pose of a frame in another frame."""
    COM = "com"
    """``qpik.ComTask``: the whole-body centre of mass."""
    POSTURE = "posture"
    """``qpik.PostureTask``: a joint configuration (regularizer / null-space task)."""
    DAMPING = "damping"
    """``qpik.DampingTask``: penalize joint velocity."""
    KINETIC_ENERGY = "kinetic_energy"
    """``mink.KineticEnergyRegularizationTask``: penalize kinetic energy."""
    LOOK_AT = "look_at"
    """``mink.LookAtTask``: point a frame axis at a world point."""
    AXIS_ALIGN = "axis_align"
    """``mink.AxisAlignTask``: align a frame axis with a world direction."""
    EQUALITY = "equality"
    """``mink.EqualityConstraintTask``: the model's equality constraints."""
    DOF_FREEZING = "dof_freezing"
    """``mink.DofFreezingTask``: hold some joints still (an exact constraint by default)."""

    @property
    def value_kind(self) -> ValueKind | None:
        """What the task's target is, or None for tasks without a target."""
        return _VALUE_KIND.get(self)

    @property
    def channels(self) -> tuple[str, ...]:
        """Names of the scalar error channels the runner reports for this task type."""
        return _CHANNELS[self]


_VALUE_KIND = {
    TaskType.FRAME: ValueKind.POSE,
    TaskType.POSITION: ValueKind.POSE,
    TaskType.ORIENTATION: ValueKind.POSE,
    TaskType.RELATIVE_FRAME: ValueKind.POSE,
    TaskType.COM: ValueKind.POINT,
    TaskType.LOOK_AT: ValueKind.POINT,
    TaskType.POSTURE: ValueKind.POSTURE,
    TaskType.AXIS_ALIGN: ValueKind.DIRECTION,
}

_CHANNELS: dict[TaskType, tuple[str, ...]] = {
    TaskType.FRAME: ("position", "orientation"),
    TaskType.POSITION: ("position",),
    TaskType.ORIENTATION: ("orientation",),
    TaskType.RELATIVE_FRAME: ("position", "orientation"),
    TaskType.COM: ("position",),
    TaskType.POSTURE: ("joints",),
    TaskType.LOOK_AT: ("angle",),
    TaskType.AXIS_ALIGN: ("angle",),
    TaskType.DAMPING: (),
    TaskType.KINETIC_ENERGY: (),
    TaskType.EQUALITY: (),
    TaskType.DOF_FREEZING: (),
}

CHANNEL_UNITS = {"position": "m", "orientation": "rad", "joints": "rad", "angle": "rad"}
"""Unit of each error channel."""


# ----------------------------------------------------------------------------------------
# The spec data model
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskSpec:
    """One task of a spec.

    Attributes:
        name: Unique name, used for error channels and acceptance criteria.
        type: The task type.
        path: Key path in the spec file (``tasks[2]``), for messages.
        frame: Frame name (frame-like tasks), else None.
        frame_type: ``site``, ``body`` or ``geom`` (resolved against the model).
        root: Root frame of a relative frame task, else None.
        root_type: Type of ``root``.
        position_cost: Position cost [cost]/[m], scalar or (3,).
        orientation_cost: Orientation cost [cost]/[rad], scalar or (3,).
        cost: Cost of the other task types: scalar, (3,) for CoM or (nv,) for posture and
            damping.
        gain: Task gain in [0, 1].
        lm_damping: Levenberg-Marquardt damping (>= 0); None keeps the task class's
            default (0.1 for qpik's frame and relative-frame tasks, 0 for the others).
        priority: Priority level; reserved: only 0 is accepted today.
        constraint: Enforce the task exactly (passed to ``Controller(constraints=...)``).
        axis: Frame axis of look-at and axis-align tasks, in the frame's coordinates.
        joints: Joint names of a dof-freezing task.
        equalities: Equality names of an equality task (None: all of the model's).
        target: How the reference moves; None holds the start value.
    """

    name: str
    type: TaskType
    path: str
    frame: str | None = None
    frame_type: str | None = None
    root: str | None = None
    root_type: str | None = None
    position_cost: Cost = 1.0
    orientation_cost: Cost = 1.0
    cost: Cost = 1.0
    gain: float = 1.0
    lm_damping: float | None = None
    priority: int = 0
    constraint: bool = False
    axis: Vec3 = (0.0, 0.0, 1.0)
    joints: tuple[str, ...] = ()
    equalities: tuple[str, ...] | None = None
    target: Target | None = None

    @property
    def channels(self) -> tuple[str, ...]:
        """Error channel names of this task, ``"<name>.<channel>"``."""
        return tuple(f"{self.name}.{c}" for c in self.type.channels)


@dataclass(frozen=True)
class ConfigurationLimitSpec:
    """``mink.ConfigurationLimit`` settings.

    Attributes:
        gain: Fraction of the distance to a limit a joint may close per tick, in (0, 1].
        min_distance: Margin kept from the joint ranges [rad] or [m].
    """

    gain: float = 0.95
    min_distance: float = 0.0


@dataclass(frozen=True)
class VelocityLimitSpec:
    """Joint velocity limits.

    Attributes:
        scale: Factor on the robot's velocity limits (> 0).
        joints: Joint name -> maximum speed [rad/s] or [m/s], overriding the robot's.
    """

    scale: float = 1.0
    joints: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FreeJointLimitSpec:
    """``mink.FreeJointVelocityLimit`` settings (None leaves a part free).

    Attributes:
        max_linear_velocity: Base linear speed [m/s].
        max_angular_velocity: Base angular speed [rad/s].
    """

    max_linear_velocity: float | None = None
    max_angular_velocity: float | None = None


@dataclass(frozen=True)
class CollisionLimitSpec:
    """``mink.CollisionAvoidanceLimit`` settings.

    Attributes:
        pairs: Pairs of geom-name groups to keep apart.
        min_distance: Minimum distance between geoms [m].
        detection_distance: Distance at which the limit becomes active [m].
        gain: Approach gain in (0, 1].
    """

    pairs: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = ()
    min_distance: float = 0.005
    detection_distance: float = 0.01
    gain: float = 0.85


@dataclass(frozen=True)
class LimitsSpec:
    """The limits of a run. ``None`` turns a limit off; every default is on.

    ``default`` is True when nothing was overridden: the run then uses exactly qpik's
    default set (:func:`qpik.default_limits` with the robot's facts).
    """

    configuration: ConfigurationLimitSpec | None = ConfigurationLimitSpec()
    velocity: VelocityLimitSpec | None = VelocityLimitSpec()
    free_joint: FreeJointLimitSpec | None = FreeJointLimitSpec()
    collision: CollisionLimitSpec | None = None
    default: bool = True


@dataclass(frozen=True)
class Criteria:
    """Acceptance criteria of a run (None: not checked).

    Attributes:
        settling_time: Errors before this time [s] are ignored by the error criteria.
        max_error: Error channel -> maximum error after settling [m] or [rad].
        rms_error: Error channel -> maximum RMS error after settling.
        final_error: Error channel -> maximum error at the last tick.
        max_joint_limit_violations: Maximum number of (tick, joint) position violations.
        max_velocity_limit_violations: Maximum number of (tick, joint) velocity violations.
        max_non_ok_ticks: Maximum number of ticks whose status is not OK.
    """

    settling_time: float = 0.0
    max_error: Mapping[str, float] = field(default_factory=dict)
    rms_error: Mapping[str, float] = field(default_factory=dict)
    final_error: Mapping[str, float] = field(default_factory=dict)
    max_joint_limit_violations: int | None = None
    max_velocity_limit_violations: int | None = None
    max_non_ok_ticks: int | None = None


@dataclass(frozen=True)
class PhysicsSpec:
    """Settings of physics mode.

    Attributes:
        timestep: Simulation time step [s]; None keeps the model's.
        gravity_compensation: Add the gravity and Coriolis forces (``qfrc_bias``) of the
            actuated joints as a feedforward joint force, as a real arm's joint controller
            does.
        velocity_feedforward: Lead each position command by ``(kv / kp) v`` (the
            actuator's damping over stiffness times the commanded velocity), so the
            position actuator's damping acts on the velocity *error* instead of braking
            every motion. Without it a damped servo (time constant ``kv / kp``, 0.1 s on
            the shipped arms) cannot follow a controller that re-reads the measured state
            every tick.
    """

    timestep: float | None = None
    gravity_compensation: bool = False
    velocity_feedforward: bool = True


@dataclass(frozen=True)
class VideoSpec:
    """Video settings: frame rate [Hz] and image size [px]."""

    fps: float = 30.0
    width: int = 640
    height: int = 480


@dataclass(frozen=True)
class Spec:
    """A validated experiment spec (see the module docstring and ``tasks/README.md``).

    Attributes:
        source: The file it was read from (None for specs built in code).
        name: Short name (the file's stem).
        description: One-line description.
        model: Shipped robot name, or a path to an MJCF file.
        keyframe: Initial keyframe name, or None for the model's ``qpos0``.
        rate: Control rate [Hz].
        duration: Run length [s].
        mode: Default mode.
        modes: Modes the spec supports (its acceptance criteria hold in each).
        solver: QP backend name.
        solver_settings: Backend settings merged over qpik's defaults.
        damping: Global Levenberg-Marquardt damping of the controller.
        tasks: The tasks, in order.
        limits: The limits.
        physics: Physics-mode settings.
        acceptance: Criteria of every mode.
        acceptance_by_mode: Per-mode criteria overriding ``acceptance``.
        video: Video settings.
    """

    source: Path | None
    name: str
    description: str
    model: str
    keyframe: str | None
    rate: float
    duration: float
    mode: Mode
    modes: tuple[Mode, ...]
    solver: str
    solver_settings: Mapping[str, Any]
    damping: float
    tasks: tuple[TaskSpec, ...]
    limits: LimitsSpec
    physics: PhysicsSpec
    acceptance: Criteria
    acceptance_by_mode: Mapping[Mode, Criteria]
    video: VideoSpec

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate

    @property
    def channels(self) -> tuple[str, ...]:
        """Every error channel of the spec's tasks, in task order."""
        return tuple(c for t in self.tasks for c in t.channels)

    def criteria(self, mode: Mode) -> Criteria:
        """The acceptance criteria that apply in ``mode``."""
        return self.acceptance_by_mode.get(mode, self.acceptance)

    def display_name(self) -> str:
        """The file as given by the user (for messages), or the spec's name."""
        return str(self.source) if self.source is not None else self.name


def spec_error(spec: Spec, key: str, message: str) -> SpecError:
    """A one-line :class:`SpecError` about ``key`` of ``spec`` (``key`` may be empty)."""
    where = f"{key}: " if key else ""
    return SpecError(f"{spec.display_name()}: {where}{one_line(message)}")


def one_line(message: str) -> str:
    """``message`` with every run of whitespace (newlines included) made one space."""
    return " ".join(str(message).split())

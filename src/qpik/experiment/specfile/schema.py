"""The schema of an experiment spec (``tasks/*.toml``): modes, task types and the frozen
dataclasses a spec is read into.

The reader (:mod:`.reader`) builds these from TOML; the checks (:mod:`.checks`) resolve
them against a model. Users read the same schema in ``tasks/README.md``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..._errors import SpecError, shorten, shown
from ..targets import Target, ValueKind
from .walk_schema import WalkSpec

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
    LOW_ACCELERATION = "low_acceleration"
    """``qpik.AccelerationTask``: penalize the change of command ``v - v_prev``."""
    CONTACT = "contact"
    """``qpik.Contact``: a frame held where it touches the world (an exact constraint by
    default), released during its ``release`` intervals."""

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
    TaskType.LOW_ACCELERATION: (),
    TaskType.CONTACT: ("position", "orientation"),  # drift from the anchor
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
        priority: Strict priority level of an objective (0 highest; tasks of one level are
            weighted against each other by their costs; ``docs/priorities.md``).
        constraint: Enforce the task exactly (passed to ``Controller(constraints=...)``).
        axis: Frame axis of look-at and axis-align tasks, in the frame's coordinates.
        joints: Joint names of a dof-freezing task.
        equalities: Equality names of an equality task (None: all of the model's).
        target: How the reference moves; None holds the start value.
        sole: Contact sole (length, width) [m], centred on the frame in its x-y plane.
        point: A point contact (position held, orientation free).
        release: Contact release intervals ``((t0, t1), ...)`` [s]: released for
            ``t0 <= t < t1``, held otherwise.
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
    sole: tuple[float, float] | None = None
    point: bool = False
    release: tuple[tuple[float, float], ...] = ()

    def released_at(self, t: float) -> bool:
        """A contact is released at time ``t`` [s] (inside one of its intervals)."""
        return any(t0 <= t < t1 for t0, t1 in self.release)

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
class AccelerationLimitSpec:
    """``qpik.AccelerationLimit`` settings (``[limits] acceleration``).

    Attributes:
        max: Bound of every hinge and slide joint [rad/s^2 or m/s^2]; None: the robot's
            metadata (``acceleration_limits``).
        joints: Joint name -> bound, overriding ``max`` (or the metadata).
    """

    max: float | None = None
    joints: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SupportPolygonSpec:
    """``qpik.SupportPolygonLimit`` over the spec's contacts.

    Attributes:
        margin: Distance [m] the CoM projection keeps inside the polygon's edges.
        gain: Fraction of the distance to an edge closed per tick, in (0, 1].
    """

    margin: float = 0.0
    gain: float = 0.95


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
    acceleration: AccelerationLimitSpec | None = None
    support_polygon: SupportPolygonSpec | None = None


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
        max_acceleration_limit_violations: Maximum number of (tick, joint) commands whose
            change ``|v - v_prev| / dt`` exceeds the acceleration limit (the first tick
            from rest included).
        max_sign_changes_per_s: Largest number of sign changes per second of any joint's
            commanded velocity (chatter; below 1e-3 rad/s a velocity has no sign).
        pelvis_height: ``(low, high)`` [m]: the measured height of the floating base
            stays in this band on every tick (a humanoid that falls leaves it).
        max_foot_slip: Largest horizontal slide [m] of a held contact's frame from where
            it was when the contact became active.
        min_support_margin: Smallest signed distance [m] of the CoM's horizontal
            projection inside the support polygon (no margin), on every tick.
        max_peak_acceleration: Largest command acceleration ``|v_k - v_{k-1}| / dt``
            [rad/s^2 or m/s^2] of any joint on any tick (the first tick from rest
            included).
        max_instability_warnings: Largest number of MuJoCo's instability warnings
            (``data.warning``: bad qpos, qvel, qacc or ctrl; physics only).
        max_nonfinite_ticks: Largest number of ticks with a non-finite measured state.
        min_base_height_ratio: The floating base's height above the robot's lowest point
            at the start stays at least this fraction of its start value.
        max_base_tilt: [deg] Largest tilt of the floating base's z axis from its start.
        max_non_ok_fraction: Largest fraction of ticks whose status is not OK.
        min_cop_inside_fraction: Physics: the measured centre of pressure inside the
            support polygon on at least this fraction of the ticks.
    """

    settling_time: float = 0.0
    max_error: Mapping[str, float] = field(default_factory=dict)
    rms_error: Mapping[str, float] = field(default_factory=dict)
    final_error: Mapping[str, float] = field(default_factory=dict)
    max_joint_limit_violations: int | None = None
    max_velocity_limit_violations: int | None = None
    max_non_ok_ticks: int | None = None
    max_acceleration_limit_violations: int | None = None
    max_sign_changes_per_s: float | None = None
    pelvis_height: tuple[float, float] | None = None
    max_foot_slip: float | None = None
    min_support_margin: float | None = None
    max_peak_acceleration: float | None = None
    max_instability_warnings: int | None = None
    max_nonfinite_ticks: int | None = None
    min_base_height_ratio: float | None = None
    max_base_tilt: float | None = None
    max_non_ok_fraction: float | None = None
    min_cop_inside_fraction: float | None = None


SANITY_DEFAULTS: Mapping[str, float] = {
    "max_instability_warnings": 0,
    "max_nonfinite_ticks": 0,
    "min_base_height_ratio": 0.5,
    "max_base_tilt": 60.0,
    "max_non_ok_fraction": 0.05,
}
"""The sanity checks every physics run has unless its ``[acceptance]`` sets them."""


def with_sanity_defaults(criteria: Criteria) -> Criteria:
    """``criteria`` with :data:`SANITY_DEFAULTS` for the sanity checks it leaves unset."""
    unset = {k: v for k, v in SANITY_DEFAULTS.items() if getattr(criteria, k) is None}
    return dataclasses.replace(criteria, **unset)  # type: ignore[arg-type]


@dataclass(frozen=True)
class PhysicsSpec:
    """Settings of physics mode.

    Attributes:
        timestep: Simulation time step [s]; None keeps the model's.
        gravity_compensation: Add the gravity and Coriolis forces (``qfrc_bias``) of the
            driven joints as a feedforward joint force, as a real arm's joint controller
            does. A floating base with contacts gets the forces that hold it on its active
            contacts instead (``qpik.experiment.sim.gravity``). None (the default): on for
            motor-driven joints (the PD's ``tau_ff``), off for servo-driven ones.
        velocity_feedforward: Lead each position command by ``(kv / kp) v`` (the
            actuator's damping over stiffness times the commanded velocity), so the
            position actuator's damping acts on the velocity *error* instead of braking
            every motion. Without it a damped servo (time constant ``kv / kp``, 0.1 s on
            the shipped arms) cannot follow a controller that re-reads the measured state
            every tick.
        scene: A scene file to simulate instead of the robot's own scene (relative to the
            spec's folder); it must contain the robot's joints by name.
        floor: Add a floor plane under the lowest collision geom of the start
            configuration (``qpik.experiment.sim.scene``).
        kp: PD stiffness of motor-driven joints [N m/rad or N/m]: one number, a table
            joint -> number (others keep the default), or None (the model-derived default).
        kd: PD damping [N m s/rad or N s/m], as ``kp``.
        bandwidth: [rad/s] bandwidth of the default PD gains (None: the plant's default).
        damping_ratio: Damping ratio of the default PD gains (None: the plant's default).
    """

    timestep: float | None = None
    gravity_compensation: bool | None = None
    velocity_feedforward: bool = True
    scene: str | None = None
    floor: bool = False
    kp: float | Mapping[str, float] | None = None
    kd: float | Mapping[str, float] | None = None
    bandwidth: float | None = None
    damping_ratio: float | None = None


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
        keyframe: Initial keyframe name, or None for the robot's default keyframe
            (``default_keyframe`` of its ``robot.toml``), else the model's ``qpos0``.
        rate: Control rate [Hz].
        duration: Run length [s].
        mode: Default mode.
        modes: Modes the spec supports (its acceptance criteria hold in each).
        solver: QP backend name.
        solver_settings: Backend settings merged over qpik's defaults.
        damping: Global Levenberg-Marquardt damping of the controller (None: qpik's
            relative floor, ``qpik.Controller``'s default).
        singularity_damping: The frame tasks' singularity-robust damping ``(lambda_max,
            epsilon)`` (``qpik.Controller``'s argument), None when off.
        tasks: The tasks, in order.
        limits: The limits.
        physics: Physics-mode settings.
        acceptance: Criteria of every mode.
        acceptance_by_mode: Per-mode criteria overriding ``acceptance``.
        video: Video settings.
        walk: The ``[walk]`` table, or None (read by ``.walk_table``).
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
    damping: float | None
    singularity_damping: tuple[float, float] | None
    tasks: tuple[TaskSpec, ...]
    limits: LimitsSpec
    physics: PhysicsSpec
    acceptance: Criteria
    acceptance_by_mode: Mapping[Mode, Criteria]
    video: VideoSpec
    walk: WalkSpec | None = None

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
    where = f"{shorten(key, 120)}: " if key else ""
    return SpecError(f"{shorten(spec.display_name(), 120)}: {where}{one_line(message)}")


def one_line(message: str) -> str:
    """``message`` with every run of whitespace (newlines included) made one space."""
    return " ".join(str(message).split())


# ----------------------------------------------------------------------------------------
# Numeric ranges: the one check of every number a spec holds
# ----------------------------------------------------------------------------------------

DAY = 86_400.0
"""Longest run, trajectory time or settling time a spec may ask for: one day [s] of
simulated time."""

MAX_TICKS = 10_000_000
"""Most control ticks one run may take (``duration * rate``): a day at about 115 Hz. The
recorder grows in chunks, so memory follows the ticks actually run, not this bound."""

MAX_SUBSTEPS = 1_000
"""Most physics steps per control tick (control period / physics time step)."""


@dataclass(frozen=True)
class Range:
    """The allowed values of one numeric spec key: finite, within ``[lo, hi]`` (ends open
    when ``lo_open`` / ``hi_open``), integral when ``integer``.

    Attributes:
        lo: Lower bound.
        hi: Upper bound.
        unit: Unit, for messages (``"s"``, ``"Hz"``...).
        lo_open: Exclude ``lo``.
        hi_open: Exclude ``hi``.
        integer: Only integers are accepted.
        why: What the bound means, for messages (``"1 day of simulated time"``).
    """

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    why: str = ""

    def problem(self, value: Any) -> str | None:
        """What is wrong with ``value`` (one line), or None when it is allowed."""
        if self.integer:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"expected an integer, got {describe(value)}"
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"expected a number, got {describe(value)}"
        # Python compares ints and floats exactly: no float() of a 4000-digit integer.
        if isinstance(value, float) and not math.isfinite(value):
            return f"must be finite, got {value}"
        unit = f" {self.unit}" if self.unit else ""
        why = f" ({self.why})" if self.why else ""
        got = _num(value) if abs(value) < 1e300 else shown(value)
        if (value <= self.lo) if self.lo_open else (value < self.lo):
            op = ">" if self.lo_open else ">="
            return f"must be {op} {self.lo:g}{unit}{why}, got {got}"
        if (value >= self.hi) if self.hi_open else (value > self.hi):
            op = "<" if self.hi_open else "<="
            return f"must be {op} {self.hi:g}{unit}{why}, got {got}"
        return None


def _num(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def describe(value: Any) -> str:
    """A short description of a TOML value for messages (``a string ('x')``)."""
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, (int, float)):
        return f"a number ({shown(value)})"
    if isinstance(value, str):
        return f"a string ({shown(value)})"
    if isinstance(value, list):
        return f"an array of length {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


_INT32 = 2**31 - 1
_POSITION = Range(-1e3, 1e3, "m")
_ANGLE_DEG = Range(-1e4, 1e4, "deg")
_JOINT = Range(-1e3, 1e3, "rad or m")
_DIRECTION = Range(-1e3, 1e3)
_TIME = Range(0.0, DAY, "s", why="1 day of simulated time")
_PERIOD = Range(1e-3, DAY, "s", why="1 day of simulated time")
_COST = Range(0.0, 1e9)
_GAIN = Range(0.0, 1.0, lo_open=True)
_ERROR_BOUND = Range(0.0, 1e3, "m or rad", lo_open=True)
_COUNT = Range(0, _INT32, integer=True)
_DAMPING = Range(0.0, 1e6)
_SPEED = Range(0.0, 1e4, "rad/s or m/s", lo_open=True)

RANGES: dict[str, Range] = {
    "run.rate": Range(1.0, 10_000.0, "Hz"),
    "run.duration": Range(0.0, DAY, "s", lo_open=True, why="1 day of simulated time"),
    "solver.damping": _DAMPING,
    "solver.singularity_damping.lambda_max": Range(0.0, 1e3),
    "solver.singularity_damping.epsilon": Range(0.0, 1e3, "m or rad", lo_open=True),
    "solver.settings.float": Range(-1e12, 1e12),
    "solver.settings.int": Range(-_INT32, _INT32, integer=True),
    "task.cost": _COST,
    "task.gain": Range(0.0, 1.0),
    "task.lm_damping": _DAMPING,
    "task.priority": _COUNT,
    "task.axis": _DIRECTION,
    "target.position": _POSITION,
    "target.wxyz": Range(-1e3, 1e3),
    "target.rpy_deg": _ANGLE_DEG,
    "target.joints": _JOINT,
    "target.direction": _DIRECTION,
    "target.duration": _TIME,
    "target.start_time": _TIME,
    "target.radius": Range(0.0, 1e3, "m", lo_open=True),
    "target.period": _PERIOD,
    "target.normal": _DIRECTION,
    "target.ramp": _TIME,
    "target.offset": _POSITION,
    "waypoint.time": Range(0.0, DAY, "s", lo_open=True, why="1 day of simulated time"),
    "limits.configuration.gain": _GAIN,
    "limits.configuration.min_distance": Range(0.0, 10.0, "rad or m"),
    "limits.velocity.scale": Range(0.0, 1e3, lo_open=True),
    "limits.velocity.joints": _SPEED,
    "limits.free_joint.max_linear_velocity": Range(0.0, 1e3, "m/s", lo_open=True),
    "limits.free_joint.max_angular_velocity": Range(0.0, 1e4, "rad/s", lo_open=True),
    "limits.collision.min_distance": Range(0.0, 10.0, "m"),
    "limits.collision.detection_distance": Range(0.0, 10.0, "m", lo_open=True),
    "limits.collision.gain": _GAIN,
    "limits.acceleration": Range(0.0, 1e6, "rad/s^2 or m/s^2", lo_open=True),
    "limits.support_polygon.margin": Range(0.0, 1.0, "m"),
    "limits.support_polygon.gain": _GAIN,
    "task.sole": Range(0.0, 10.0, "m", lo_open=True),
    "task.release": _TIME,
    "physics.timestep": Range(1e-6, 0.1, "s"),
    "physics.kp": Range(0.0, 1e9, "N m/rad or N/m"),
    "physics.kd": Range(0.0, 1e9, "N m s/rad or N s/m"),
    "physics.bandwidth": Range(0.0, 1e4, "rad/s", lo_open=True),
    "physics.damping_ratio": Range(0.0, 100.0),
    "acceptance.base_height_ratio": Range(0.0, 1.0),
    "acceptance.tilt_deg": Range(0.0, 180.0, "deg"),
    "acceptance.fraction": Range(0.0, 1.0),
    "video.fps": Range(0.0, 240.0, "Hz", lo_open=True),
    "video.size": Range(16, 4096, "px", integer=True),
    "acceptance.settling_time": _TIME,
    "acceptance.error": _ERROR_BOUND,
    "acceptance.count": _COUNT,
    "acceptance.sign_changes": Range(0.0, 1e4, "1/s"),
    "acceptance.peak_acceleration": Range(0.0, 1e9, "rad/s^2 or m/s^2", lo_open=True),
    "acceptance.height": Range(-1e3, 1e3, "m"),
    "acceptance.support_margin": Range(-10.0, 10.0, "m"),
    "walk.steps": Range(1, 1000, integer=True),
    "walk.step_length": Range(-1.0, 1.0, "m"),
    "walk.turn": Range(-45.0, 45.0, "deg"),
    "walk.lateral": Range(-0.5, 0.5, "m"),
    "walk.step_height": Range(0.0, 0.5, "m"),
    "walk.single_support": Range(0.0, 10.0, "s", lo_open=True),
    "walk.double_support": Range(0.0, 10.0, "s", lo_open=True),
    "walk.com_height": Range(0.0, 10.0, "m", lo_open=True),
    "walk.dcm_gain": Range(0.0, 100.0),
    "walk.zmp_gain": Range(0.0, 100.0, "1/s"),
    "walk.feedforward": Range(0.0, 10.0),
    "walk.acceptance.min_progress": Range(-1e3, 1e3, "m"),
    "walk.acceptance.max_placement_error": Range(0.0, 10.0, "m", lo_open=True),
    "walk.acceptance.max_stance_drift": Range(0.0, 10.0, "m", lo_open=True),
    "walk.acceptance.min_zmp_margin": Range(-10.0, 10.0, "m"),
    "walk.acceptance.max_heading_error": Range(0.0, 360.0, "deg", lo_open=True),
}
"""Every numeric key of a spec -> its :class:`Range` (the reader names the entry of each
key it reads; ``tasks/README.md`` and ``docs/reliability.md`` list them for users)."""


def check_number(entry: str, value: Any) -> str | None:
    """The one range check of a spec number: what is wrong with ``value`` for the key
    ``entry`` of :data:`RANGES`, or None when it is allowed."""
    return RANGES[entry].problem(value)


def run_length_problem(rate: float, duration: float) -> str | None:
    """What is wrong with a run of ``duration`` [s] at ``rate`` [Hz], or None."""
    problem = check_number("run.duration", duration)
    if problem is not None:
        return problem
    ticks = duration * rate
    if ticks > MAX_TICKS:
        return (
            f"{duration:g} s at {rate:g} Hz is {ticks:.3g} ticks; at most {MAX_TICKS:,} ticks "
            "per run"
        )
    return None


def substeps_problem(dt: float, timestep: float) -> str | None:
    """What is wrong with a control period ``dt`` [s] over a physics ``timestep`` [s]."""
    if not (math.isfinite(timestep) and timestep > 0):
        return f"physics time step must be a positive number, got {timestep!r}"
    steps = dt / timestep
    if steps > MAX_SUBSTEPS:
        return (
            f"control period {dt:g} s over physics time step {timestep:g} s is {steps:.3g} "
            f"physics steps per tick; at most {MAX_SUBSTEPS:,}"
        )
    return None

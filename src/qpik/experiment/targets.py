"""Target trajectories for the tasks of an experiment spec.

A *target* describes how the reference of one task moves over time: it holds still
(``static``), sits at an offset from where the task started (``offset``), traces a
``circle`` or a back-and-forth ``line``, passes through ``waypoints`` with minimum-jerk
interpolation, blends to a ``keyframe`` posture, or shifts the centre of mass
(``com_shift``).

Targets are plain frozen dataclasses (the spec loader builds them from TOML tables).
:meth:`Target.bind` turns one into a :class:`Trajectory` anchored at the task's start
value, and ``trajectory.at(t)`` gives the reference at time ``t`` [s]:

- ``Pose`` values (frame, position-only, orientation-only and relative-frame tasks) are
  :class:`mink.SE3` transforms (``T_world_target``, or ``T_root_target`` for a relative
  frame task);
- ``Point`` values (CoM and look-at tasks) are ``(3,)`` positions [m];
- ``Posture`` values (posture tasks) are ``(nq,)`` configurations;
- ``Direction`` values (axis-align tasks) are ``(3,)`` unit vectors.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import mink
import mujoco
import numpy as np

from .._errors import InvalidInput

Vec3 = tuple[float, float, float]


class ValueKind(enum.Enum):
    """What a task's reference is."""

    POSE = "pose"
    """A rigid transform (:class:`mink.SE3`)."""
    POINT = "point"
    """A position in [m], shape ``(3,)``."""
    POSTURE = "posture"
    """A configuration, shape ``(nq,)``."""
    DIRECTION = "direction"
    """A unit vector, shape ``(3,)``."""


class Trajectory(Protocol):
    """A task reference as a function of time."""

    def at(self, t: float) -> mink.SE3 | np.ndarray:
        """Return the reference at time ``t`` [s] since the start of the run."""
        ...


def min_jerk(tau: float) -> float:
    """Minimum-jerk time scaling ``s(τ) = 10τ³ - 15τ⁴ + 6τ⁵`` for ``τ`` clipped to [0, 1].

    It starts and ends with zero velocity and zero acceleration.
    """
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def rpy_matrix(rpy_deg: Vec3) -> np.ndarray:
    """Rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)`` from roll, pitch, yaw in [deg]."""
    r, p, y = (math.radians(a) for a in rpy_deg)
    return np.asarray(mink.SO3.from_rpy_radians(r, p, y).as_matrix())


def _so3_log(R: np.ndarray) -> np.ndarray:
    return np.asarray(mink.SO3.from_matrix(R).log())


def _so3_exp(w: np.ndarray) -> np.ndarray:
    return np.asarray(mink.SO3.exp(w).as_matrix())


def _pose(p: np.ndarray, R: np.ndarray) -> mink.SE3:
    return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), np.asarray(p, float))


def _split(start: mink.SE3) -> tuple[np.ndarray, np.ndarray]:
    return np.array(start.translation()), np.array(start.rotation().as_matrix())


def _unit(v: Vec3, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if not n > 1e-9:
        raise InvalidInput(f"{what} must be a non-zero vector, got {list(v)}")
    return a / n


def plane_axes(normal: Vec3) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal in-plane axes ``(u, v)`` with ``u × v = normal / |normal|``.

    ``u`` is the world x axis projected on the plane (the y axis if x is nearly normal).
    """
    n = _unit(normal, "normal")
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - n * float(n @ ref)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


# ----------------------------------------------------------------------------------------
# Target descriptions (what the spec says)
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """Base class of target descriptions."""

    kind: ClassVar[str] = ""
    supports: ClassVar[frozenset[ValueKind]] = frozenset()

    def bind(self, start: mink.SE3 | np.ndarray, *, model: mujoco.MjModel) -> Trajectory:
        """Anchor the target at the task's start value and return its trajectory.

        Args:
            start: The task's value at the initial configuration (a pose, point, posture
                or direction, per :class:`ValueKind`).
            model: The controlled model (needed to resolve joint names and keyframes).
        """
        raise NotImplementedError


@dataclass(frozen=True)
class Static(Target):
    """Hold a fixed reference. Parts left out keep their start value.

    Attributes:
        position: World position [m] (pose and point targets), or None.
        wxyz: World orientation quaternion (pose targets), or None.
        rpy_deg: World orientation as roll, pitch, yaw [deg] (instead of ``wxyz``).
        joints: Joint name -> position [rad] or [m] (posture targets).
        direction: Unit direction in the world frame (axis-align targets).
    """

    kind: ClassVar[str] = "static"
    supports: ClassVar[frozenset[ValueKind]] = frozenset(ValueKind)
    position: Vec3 | None = None
    wxyz: tuple[float, float, float, float] | None = None
    rpy_deg: Vec3 | None = None
    joints: Mapping[str, float] = field(default_factory=dict)
    direction: Vec3 | None = None

    def bind(self, start: mink.SE3 | np.ndarray, *, model: mujoco.MjModel) -> Trajectory:
        if isinstance(start, mink.SE3):
            p, R = _split(start)
            if self.position is not None:
                p = np.asarray(self.position, float)
            if self.wxyz is not None:
                q = np.asarray(self.wxyz, float)
                R = np.asarray(mink.SO3(q / np.linalg.norm(q)).as_matrix())
            elif self.rpy_deg is not None:
                R = rpy_matrix(self.rpy_deg)
            return _Constant(_pose(p, R))
        value = np.array(start, dtype=float)
        if self.joints:
            for name, qj in self.joints.items():
                value[_qpos_adr(model, name)] = qj
        elif self.direction is not None:
            value = _unit(self.direction, "direction")
        elif self.position is not None:
            value = np.asarray(self.position, float)
        return _Constant(value)


@dataclass(frozen=True)
class Offset(Target):
    """Move to the start value plus an offset, optionally blended with minimum jerk.

    Attributes:
        position: Translation added in the world frame [m].
        rpy_deg: Rotation applied in the frame's own axes [deg] (``R = R_start R(rpy)``).
        joints: Joint name -> offset [rad] or [m] (posture targets).
        duration: Minimum-jerk blend time [s]; 0 jumps at t = 0.
        start_time: When the blend starts [s].
    """

    kind: ClassVar[str] = "offset"
    supports: ClassVar[frozenset[ValueKind]] = frozenset(
        {ValueKind.POSE, ValueKind.POINT, ValueKind.POSTURE}
    )
    position: Vec3 = (0.0, 0.0, 0.0)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    joints: Mapping[str, float] = field(default_factory=dict)
    duration: float = 0.0
    start_time: float = 0.0

    def bind(self, start: mink.SE3 | np.ndarray, *, model: mujoco.MjModel) -> Trajectory:
        if isinstance(start, mink.SE3):
            p0, R0 = _split(start)
            p1 = p0 + np.asarray(self.position, float)
            R1 = R0 @ rpy_matrix(self.rpy_deg)
            return _PoseSegments(
                [0.0, self.start_time, self.start_time + self.duration],
                [(p0, R0), (p0, R0), (p1, R1)],
            )
        v0 = np.array(start, dtype=float)
        v1 = v0.copy()
        if self.joints:
            for name, dq in self.joints.items():
                v1[_qpos_adr(model, name)] += dq
        elif v0.shape == (3,):  # a point (CoM)
            v1 += np.asarray(self.position, float)
        elif any(self.position):
            # A posture is offset joint by joint; a 3-vector does not apply to it.
            raise InvalidInput(
                f"an offset target on a posture of shape {v0.shape} takes 'joints', "
                f"not a position offset {tuple(self.position)}"
            )
        return _VectorSegments(
            [0.0, self.start_time, self.start_time + self.duration], [v0, v0, v1]
        )


@dataclass(frozen=True)
class ComShift(Offset):
    """Shift the centre of mass by ``offset`` [m] with a minimum-jerk blend of ``duration``.

    Same as an :class:`Offset` target on a CoM task; the name says what it is for.
    """

    kind: ClassVar[str] = "com_shift"
    supports: ClassVar[frozenset[ValueKind]] = frozenset({ValueKind.POINT})


@dataclass(frozen=True)
class Circle(Target):
    """Trace a circle that passes through the start position; orientation is held.

    The centre is ``start - radius * u``, with ``u`` the first in-plane axis of
    :func:`plane_axes`, so the motion starts where the task is.

    Attributes:
        radius: Circle radius [m].
        period: Time for one turn [s].
        normal: Plane normal in the world frame; the motion is counter-clockwise about it.
        ramp: Time over which the angular speed ramps up linearly from 0 [s], so the
            reference starts without a velocity jump.
    """

    kind: ClassVar[str] = "circle"
    supports: ClassVar[frozenset[ValueKind]] = frozenset({ValueKind.POSE, ValueKind.POINT})
    radius: float = 0.1
    period: float = 4.0
    normal: Vec3 = (0.0, 0.0, 1.0)
    ramp: float = 0.0

    def angle(self, t: float) -> float:
        """Phase angle at time ``t`` [s] in [rad] (0 at the start)."""
        omega = 2.0 * math.pi / self.period
        t = max(t, 0.0)
        if t < self.ramp:
            return 0.5 * omega * t * t / self.ramp
        return omega * (t - 0.5 * self.ramp)

    def bind(self, start: mink.SE3 | np.ndarray, *, model: mujoco.MjModel) -> Trajectory:
        u, v = plane_axes(self.normal)
        if isinstance(start, mink.SE3):
            p0, R0 = _split(start)
            return _PoseFunction(lambda t: self._point(t, p0, u, v), R0)
        p0 = np.array(start, dtype=float)
        return _VectorFunction(lambda t: self._point(t, p0, u, v))

    def _point(self, t: float, p0: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        a = self.angle(t)
        centre = p0 - self.radius * u
        return np.asarray(centre + self.radius * (math.cos(a) * u + math.sin(a) * v))


@dataclass(frozen=True)
class Line(Target):
    """Go back and forth between the start and ``start + offset``; orientation is held.

    The profile is ``p(t) = start + offset (1 - cos(2π t / period)) / 2``: smooth, at the
    far end at ``period / 2`` and back at ``period``.

    Attributes:
        offset: Far end relative to the start, world frame [m].
        period: Time for one round trip [s].
    """

    kind: ClassVar[str] = "line"
    supports: ClassVar[frozenset[ValueKind]] = frozenset({ValueKind.POSE, ValueKind.POINT})
    offset: Vec3 = (0.1, 0.0, 0.0)
    period: float = 2.0

    def bind(self, start: mink.SE3 | np.ndarray, *, model: mujoco.MjModel) -> Trajectory:
        d = np.asarray(self.offset, float)
        w = 2.0 * math.pi / self.period
        if isinstance(start, mink.SE3):
            p0, R0 = _split(start)
            return _PoseFunction(lambda t: p0 + d * 0.5 * (1.0 - math.cos(w * t)), R0)
        v0 = np.array(start, dtype=float)
        return _VectorFunction(lambda t: v0 + d * 0.5 * (1.0 - math.cos(w * t)))


@dataclass(frozen=True)
class Waypoint:
    """One waypoint of a :class:`Waypoints` target.

    Attributes:
        time: Arrival time [s] since the start of the run.
        position: Position [m] (an offset from the start when the target is relative).
        rpy_deg: Orientation [deg]: applied in the frame's own axes when relative
            (``R = R_start R(rpy)``), absolute in the world frame otherwise. None keeps the
            previous waypoint's orientation.
    """

    time: float
    position: Vec3 | None = None
    rpy_deg: Vec3 | None = None


@dataclass(frozen=True)
class Waypoints(Target):
    """Pass through waypoints, minimum-jerk between consecutive ones, then hold.

    The motion starts from the start value at t = 0 and reaches waypoint ``i`` at its
    ``time`` with zero velocity and acceleration; orientation is interpolated along the
    geodesic with the same time scaling.

    Attributes:
        points: Waypoints with strictly increasing times.
        relative: Positions are offsets from the start, orientations relative to it.
    """

    kind: ClassVar[str] = "waypoints"
    supports: ClassVar[frozenset[ValueKind]] = frozenset({ValueKind.POSE, ValueKind.POINT})
    points: tuple[Waypoint, ...] = ()
    relative: bool = True

    def bind(self, start: mink.SE3 | np.ndarray, *, model: mujoco.MjModel) -> Trajectory:
        times = [0.0] + [w.time for w in self.points]
        if isinstance(start, mink.SE3):
            p0, R0 = _split(start)
            poses = [(p0, R0)]
            p, R = p0, R0
            for w in self.points:
                if w.position is not None:
                    p = (p0 if self.relative else 0.0) + np.asarray(w.position, float)
                if w.rpy_deg is not None:
                    R = R0 @ rpy_matrix(w.rpy_deg) if self.relative else rpy_matrix(w.rpy_deg)
                poses.append((np.asarray(p, float), R))
            return _PoseSegments(times, poses)
        v0 = np.array(start, dtype=float)
        values = [v0]
        v = v0
        for w in self.points:
            if w.position is not None:
                v = (v0 if self.relative else 0.0) + np.asarray(w.position, float)
            values.append(np.asarray(v, float))
        return _VectorSegments(times, values)


@dataclass(frozen=True)
class Keyframe(Target):
    """Blend the posture to one of the model's keyframes with minimum jerk.

    Attributes:
        keyframe: Keyframe name in the model.
        duration: Blend time [s]; 0 jumps at t = 0.
        start_time: When the blend starts [s].
    """

    kind: ClassVar[str] = "keyframe"
    supports: ClassVar[frozenset[ValueKind]] = frozenset({ValueKind.POSTURE})
    keyframe: str = ""
    duration: float = 0.0
    start_time: float = 0.0

    def bind(self, start: mink.SE3 | np.ndarray, *, model: mujoco.MjModel) -> Trajectory:
        q0 = np.array(start, dtype=float)
        q1 = np.array(model.key(self.keyframe).qpos, dtype=float)
        return _PostureBlend(model, q0, q1, self.start_time, self.duration)


TARGET_TYPES: dict[str, type[Target]] = {
    cls.kind: cls for cls in (Static, Offset, Circle, Line, Waypoints, Keyframe, ComShift)
}
"""Target classes by the ``type`` name used in spec files."""


# ----------------------------------------------------------------------------------------
# Trajectories (what the runner evaluates every tick)
# ----------------------------------------------------------------------------------------


class _Constant:
    def __init__(self, value: mink.SE3 | np.ndarray) -> None:
        self._value = value

    def at(self, t: float) -> mink.SE3 | np.ndarray:
        return self._value


class _VectorFunction:
    def __init__(self, fn: Callable[[float], np.ndarray]) -> None:
        self._fn = fn

    def at(self, t: float) -> np.ndarray:
        return np.asarray(self._fn(t))


class _PoseFunction:
    """A moving position with a fixed orientation."""

    def __init__(self, fn: Callable[[float], np.ndarray], R: np.ndarray) -> None:
        self._fn = fn
        self._rot = mink.SO3.from_matrix(R)

    def at(self, t: float) -> mink.SE3:
        p = np.asarray(self._fn(t), dtype=float)
        return mink.SE3.from_rotation_and_translation(self._rot, p)


def _segment(times: list[float], t: float) -> tuple[int, float]:
    """Index ``i`` of the segment ``[times[i], times[i+1]]`` holding ``t`` and its phase.

    Zero-length segments are passed as soon as ``t`` reaches them (a jump at that time).
    """
    for i in range(len(times) - 1):
        t0, t1 = times[i], times[i + 1]
        if t < t1:
            return i, max(0.0, (t - t0) / (t1 - t0)) if t1 > t0 else 0.0
    return len(times) - 2, 1.0


class _VectorSegments:
    def __init__(self, times: list[float], values: list[np.ndarray]) -> None:
        self._times = times
        self._values = values

    def at(self, t: float) -> np.ndarray:
        i, tau = _segment(self._times, t)
        s = min_jerk(tau)
        a, b = self._values[i], self._values[i + 1]
        return np.asarray(a + s * (b - a))


class _PoseSegments:
    def __init__(self, times: list[float], poses: list[tuple[np.ndarray, np.ndarray]]) -> None:
        self._times = times
        self._poses = poses
        # Relative rotations of each segment, as rotation vectors (geodesic interpolation).
        self._dw = [_so3_log(poses[i][1].T @ poses[i + 1][1]) for i in range(len(poses) - 1)]

    def at(self, t: float) -> mink.SE3:
        i, tau = _segment(self._times, t)
        s = min_jerk(tau)
        (pa, Ra), (pb, _) = self._poses[i], self._poses[i + 1]
        return _pose(pa + s * (pb - pa), Ra @ _so3_exp(s * self._dw[i]))


class _PostureBlend:
    def __init__(
        self, model: mujoco.MjModel, q0: np.ndarray, q1: np.ndarray, t0: float, duration: float
    ) -> None:
        self._model = model
        self._q0 = q0
        self._t0 = t0
        self._duration = duration
        # Blend on the configuration manifold so quaternion joints stay normalized.
        self._dq = np.zeros(model.nv)
        mujoco.mj_differentiatePos(model, self._dq, 1.0, q0, q1)
        self._q1 = q1

    def at(self, t: float) -> np.ndarray:
        if self._duration <= 0.0:
            return self._q1 if t >= self._t0 else self._q0
        s = min_jerk((t - self._t0) / self._duration)
        q = self._q0.copy()
        mujoco.mj_integratePos(self._model, q, self._dq, s)
        return q


def _qpos_adr(model: mujoco.MjModel, joint: str) -> int:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    if jid < 0:
        raise InvalidInput(f"joint {joint!r} not found in the model")
    return int(model.jnt_qposadr[jid])

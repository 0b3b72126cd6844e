"""Plants: what the control loop drives.

- :class:`KinematicPlant`: the controller integrates its own velocity (pure IK); the
  "measurement" is the controller's own configuration.
- :class:`PhysicsPlant`: a MuJoCo simulation of the robot's ``scene.xml`` stepped with
  ``mj_step`` at the model's time step, driven through the model's actuators by kind
  (position servo, velocity servo, motor with a joint-space PD). Every control tick the
  controller is synced from the *measured* configuration (closed loop), and its command is
  sent to the actuators; between two ticks the simulation runs
  ``decimation = round(dt / timestep)`` steps.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from ..._errors import InvalidInput, QpikError, shown
from ...ik.problem.contacts import Contact
from ...model.robot import Robot, load_model
from ..specfile.schema import MAX_SUBSTEPS
from .actuators import (
    ActuatorKind,
    JointActuator,
    classify_actuators,
    ctrl_limits,
    kinds_count,
)
from .gravity import SupportedGravityCompensation
from .pd import (
    DEFAULT_BANDWIDTH,
    DEFAULT_DAMPING_RATIO,
    Gain,
    PdGains,
    check_default_gains,
    number_in,
    pd_gains,
)
from .scene import frame_bodies


def robot_scene(robot: Robot) -> mujoco.MjModel:
    """A fresh simulation model of ``robot``: its ``scene.xml`` (robot plus floor) when the
    robot has one, else a copy of the robot's own model (never the controller's instance,
    since physics settings are changed on it; a copy, not a second compilation).

    Raises:
        QpikError: The scene file does not compile.
    """
    scene = robot.metadata.scene
    if scene and robot.path is not None:
        return load_model(Path(robot.path).parent / scene)
    return copy.deepcopy(robot.model)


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
        controller: The :class:`qpik.Controller` whose configuration is the state.
        scene: Model used for rendering (the robot's scene), or a function returning it
            (called on the first render, so a run that never renders compiles nothing),
            or None to render the controller's own model.
    """

    closed_loop = False

    def __init__(
        self,
        controller: Any,
        *,
        scene: mujoco.MjModel | Callable[[], mujoco.MjModel | None] | None = None,
    ) -> None:
        self._controller = controller
        self._scene = scene
        self._render: tuple[mujoco.MjModel, mujoco.MjData, np.ndarray] | None = None

    def measure(self) -> np.ndarray:
        return np.array(self._controller.q, dtype=float)

    def measured_velocity(self) -> np.ndarray | None:
        return None

    def command(self, q: np.ndarray, velocity: np.ndarray) -> None:
        # The controller already integrated its own velocity: nothing to do.
        return None

    def render_data(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        if self._render is None:
            own = self._controller.configuration.model
            scene = self._scene() if callable(self._scene) else self._scene
            model = own if scene is None else scene
            self._render = (model, mujoco.MjData(model), _qpos_map(own, model))
        model, data, qmap = self._render
        data.qpos[qmap] = self._controller.q
        mujoco.mj_kinematics(model, data)
        return model, data


class PhysicsPlant:
    """MuJoCo simulation driven through the model's own actuators (closed loop).

    Every actuator is classified from the model (:mod:`qpik.experiment.sim.actuators`)
    and driven by its kind each control tick:

    - position servo: ``ctrl`` = the controller's integrated ``q`` (plus the velocity
      lead, below);
    - velocity servo: ``ctrl`` = the commanded velocity;
    - motor: a joint-space PD computed by the plant every physics step,
      ``tau = kp (q_cmd - q) + kd (v_cmd - qdot) + tau_ff`` with ``tau_ff`` the gravity
      compensation, written as ``ctrl = tau / (gain * gear)`` clipped to ``ctrlrange``
      (:mod:`qpik.experiment.sim.pd`: gains and their model-derived defaults).

    Between two ticks the simulation runs ``decimation = round(dt / timestep)`` steps.

    Args:
        robot_model: The controlled model (the controller's).
        scene: The simulated model (the robot plus a floor); its joints must include every
            joint of ``robot_model`` by name. Not shared with the controller. With the
            implicit or implicitfast integrator its motors get the PD's damping as their
            velocity bias (``_damp_motors``): pass a model of the plant's own.
        q0: Initial configuration of ``robot_model``, (nq,).
        dt: Control period [s].
        gravity_compensation: Add the bias forces (gravity, Coriolis) of the driven
            joints as a feedforward force. On a floating base with ``supports``, the
            forces that hold the measured state on the active supports
            (:class:`~qpik.experiment.sim.gravity.SupportedGravityCompensation`): a stance
            leg then carries the robot instead of holding itself up as if hung from a
            fixed pelvis. None (default): on for motor-driven joints (their ``tau_ff``),
            off for servo-driven ones (applied as ``qfrc_applied``).
        velocity_feedforward: Lead each position servo's command by ``(kv / kp) v`` so
            that the actuator's force becomes ``kp (q_cmd - q) - kv (qdot - v)``: its
            damping then acts on the error to the commanded velocity ``v`` instead of
            braking all motion. It goes through the actuator, so its force range applies.
        supports: The controller's contacts, whose active ones carry the floating base
            for the gravity compensation (their frames are looked up in ``scene``).
        kp: PD stiffness of the motor-driven joints [N m/rad or N/m]: a number, a table
            joint name -> number, or None for the model-derived default.
        kd: PD damping [N m s/rad or N s/m], as ``kp``.
        bandwidth: [rad/s] bandwidth of the default gains.
        damping_ratio: Damping ratio of the default gains.

    Raises:
        UnsupportedActuators: An actuator of ``scene`` cannot be driven (tendon, site or
            body transmission, muscle or integrator dynamics, a mixed gain and bias).
        InvalidInput: ``q0`` is not (nq,) finite numbers; ``dt`` is not a positive number
            of at most :data:`~qpik.experiment.specfile.schema.MAX_SUBSTEPS` physics steps;
            a flag is not a boolean; a gain table names a joint no motor drives, or a gain,
            ``bandwidth`` or ``damping_ratio`` is invalid (checked with or without motors).
    """

    closed_loop = True

    def __init__(
        self,
        robot_model: mujoco.MjModel,
        scene: mujoco.MjModel,
        q0: np.ndarray,
        *,
        dt: float,
        gravity_compensation: bool | None = None,
        velocity_feedforward: bool = False,
        supports: Sequence[Contact] = (),
        kp: Gain = None,
        kd: Gain = None,
        bandwidth: float = DEFAULT_BANDWIDTH,
        damping_ratio: float = DEFAULT_DAMPING_RATIO,
    ) -> None:
        q0 = _check_arguments(
            robot_model, scene, q0, dt, gravity_compensation, velocity_feedforward, supports
        )
        check_default_gains(bandwidth, damping_ratio)
        self.model = scene
        self.data = mujoco.MjData(scene)
        self._qmap = _qpos_map(robot_model, scene)
        self._vmap = _dof_map(robot_model, scene)
        self.decimation = max(1, round(dt / scene.opt.timestep))
        driven: list[tuple[JointActuator, int, int]] = []  # (actuator, robot qadr, vadr)
        for act in classify_actuators(scene):
            jid = mujoco.mj_name2id(robot_model, mujoco.mjtObj.mjOBJ_JOINT, act.joint)
            if jid >= 0:
                driven.append(
                    (act, int(robot_model.jnt_qposadr[jid]), int(robot_model.jnt_dofadr[jid]))
                )
        self.actuators: tuple[JointActuator, ...] = tuple(a for a, _, _ in driven)
        """The actuators the plant drives (those on joints of the controlled model)."""

        def group(kind: ActuatorKind) -> _Group:
            return _Group([(a, qa, va) for a, qa, va in driven if a.kind is kind])

        self._pos = group(ActuatorKind.POSITION)
        self._vel = group(ActuatorKind.VELOCITY)
        self._mot = group(ActuatorKind.MOTOR)
        # Position servos: force = kp (ctrl - q) - kv qdot.
        kp_servo = np.array([a.gain for a in self._pos.acts], dtype=float)
        kv_servo = np.array([a.damping for a in self._pos.acts], dtype=float)
        self._lead = np.divide(kv_servo, kp_servo, out=np.zeros_like(kv_servo), where=kp_servo > 0)
        # A servo's ctrl is clipped to its ctrlrange here, as MuJoCo clamps it: data.ctrl is
        # then what the actuator applies (a target beyond the range is not recorded as sent).
        self._pos_lim = ctrl_limits(list(self._pos.acts))
        self._vel_lim = ctrl_limits(list(self._vel.acts))
        self.gravity_compensation = gravity_compensation
        self.velocity_feedforward = velocity_feedforward
        self._support = SupportedGravityCompensation(scene, supports) if supports else None
        self.data.qpos[self._qmap] = q0
        self.data.ctrl[self._pos.ids] = np.clip(q0[self._pos.qadr], *self._pos_lim)
        self.gains: PdGains | None = None
        """The PD gains of the motor-driven joints (None without motors)."""
        self.implicit_damping = False
        """The PD's damping ``-kd qdot`` is the motors' own velocity bias in ``scene``,
        integrated implicitly by MuJoCo (the implicit and implicitfast integrators), rather
        than computed by the plant from the state (Euler, RK4)."""
        if self._mot.acts:
            self.gains = pd_gains(
                scene,
                self.data,
                self._mot.acts,
                kp=kp,
                kd=kd,
                bandwidth=bandwidth,
                damping_ratio=damping_ratio,
                supports=frame_bodies(scene, [(c.frame_name, c.frame_type) for c in supports]),
            )
            scale = np.array([a.gain * a.gear for a in self._mot.acts], dtype=float)
            self._scale = scale
            lo, hi = ctrl_limits(list(self._mot.acts))
            self._ctrl_lo, self._ctrl_hi = lo, hi
            self.implicit_damping = int(scene.opt.integrator) in _IMPLICIT
            if self.implicit_damping:
                _damp_motors(scene, self._mot.acts, self.gains.kd)
        mujoco.mj_forward(scene, self.data)
        self._q_cmd = np.array(q0[self._mot.qadr], dtype=float)
        self._v_cmd = np.zeros(len(self._mot.acts))

    @classmethod
    def from_robot(
        cls,
        robot: Robot,
        q0: np.ndarray,
        *,
        dt: float,
        scene: mujoco.MjModel | None = None,
        gravity_compensation: bool | None = None,
        velocity_feedforward: bool = True,
        supports: Sequence[Contact] = (),
        kp: Gain = None,
        kd: Gain = None,
        bandwidth: float = DEFAULT_BANDWIDTH,
        damping_ratio: float = DEFAULT_DAMPING_RATIO,
    ) -> PhysicsPlant:
        """The simulation of ``robot`` (its scene), driven by its actuators.

        Args:
            robot: The controlled robot.
            q0: Initial configuration of ``robot.model``, (nq,).
            dt: Control period [s].
            scene: The simulated model; default :func:`robot_scene` (compiled here).
            gravity_compensation: As in the class arguments.
            velocity_feedforward: As in the class arguments.
            supports: As in the class arguments.
            kp: As in the class arguments.
            kd: As in the class arguments.
            bandwidth: As in the class arguments.
            damping_ratio: As in the class arguments.
        """
        sim = robot_scene(robot) if scene is None else scene
        return cls(
            robot.model,
            sim,
            q0,
            dt=dt,
            gravity_compensation=gravity_compensation,
            velocity_feedforward=velocity_feedforward,
            supports=supports,
            kp=kp,
            kd=kd,
            bandwidth=bandwidth,
            damping_ratio=damping_ratio,
        )

    @property
    def support_compensation(self) -> SupportedGravityCompensation | None:
        """The gravity compensation on the supports (a floating base with contacts and
        the compensation on), or None."""
        return self._support if self.gravity_compensation is not False else None

    @property
    def actuated_qadr(self) -> np.ndarray:
        """Indices in ``q`` of the joints the actuators drive."""
        return np.concatenate([self._pos.qadr, self._vel.qadr, self._mot.qadr])

    def kinds(self) -> dict[str, int]:
        """Number of driven actuators of each kind."""
        return kinds_count(list(self.actuators))

    def warnings(self) -> dict[str, int]:
        """MuJoCo's counters of the instability warnings so far (:data:`INSTABILITY`)."""
        return {name: int(self.data.warning[int(w)].number) for name, w in INSTABILITY.items()}

    @property
    def dof_map(self) -> np.ndarray:
        """For each dof of the controlled model, its dof in the simulated one, (nv,)."""
        return self._vmap

    def measure(self) -> np.ndarray:
        return np.array(self.data.qpos[self._qmap], dtype=float)

    def measured_velocity(self) -> np.ndarray | None:
        return np.array(self.data.qvel[self._vmap], dtype=float)

    def command(self, q: np.ndarray, velocity: np.ndarray) -> None:
        d = self.data
        pos, vel, mot = self._pos, self._vel, self._mot
        if pos.acts:
            ctrl = q[pos.qadr]
            if self.velocity_feedforward:
                ctrl = ctrl + self._lead * velocity[pos.vadr]
            d.ctrl[pos.ids] = np.clip(ctrl, *self._pos_lim)
        if vel.acts:
            d.ctrl[vel.ids] = np.clip(velocity[vel.vadr], *self._vel_lim)
        self._q_cmd = np.array(q[mot.qadr], dtype=float)
        self._v_cmd = np.array(velocity[mot.vadr], dtype=float)
        servo_ff = self.gravity_compensation is True and bool(pos.acts or vel.acts)
        motor_ff = self.gravity_compensation is not False
        servo_dofs = np.concatenate([pos.dofs, vel.dofs])
        support = self._support
        for _ in range(self.decimation):
            frc = None
            if servo_ff or (motor_ff and mot.acts):
                # qfrc_bias (and the support Jacobians) are from the start of the previous
                # physics step: one step of lag.
                frc = d.qfrc_bias if support is None else support.forces(d)
            if servo_ff and frc is not None:
                d.qfrc_applied[servo_dofs] = frc[servo_dofs]
            if mot.acts:
                self._drive_motors(None if not motor_ff else frc)
            mujoco.mj_step(self.model, d)

    def _drive_motors(self, frc: np.ndarray | None) -> None:
        """Write the motors' PD torques (plus ``frc``'s feedforward) into ``ctrl``."""
        d, mot, g = self.data, self._mot, self.gains
        assert g is not None
        qdot = 0.0 if self.implicit_damping else d.qvel[mot.dofs]
        tau = g.kp * (self._q_cmd - d.qpos[mot.sq]) + g.kd * (self._v_cmd - qdot)
        if frc is not None:
            tau = tau + frc[mot.dofs]
        d.ctrl[mot.ids] = np.clip(tau / self._scale, self._ctrl_lo, self._ctrl_hi)

    def render_data(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        return self.model, self.data


def _check_arguments(
    robot_model: mujoco.MjModel,
    scene: mujoco.MjModel,
    q0: Any,
    dt: Any,
    gravity_compensation: Any,
    velocity_feedforward: Any,
    supports: Any,
) -> np.ndarray:
    """``q0`` as a float array once every argument of :class:`PhysicsPlant` but the gains
    is valid (raises InvalidInput naming the first that is not)."""
    if not isinstance(robot_model, mujoco.MjModel) or not isinstance(scene, mujoco.MjModel):
        raise InvalidInput("PhysicsPlant: robot_model and scene must be mujoco.MjModel")
    timestep = float(scene.opt.timestep)
    if not number_in(dt, 0.0, MAX_SUBSTEPS * timestep, lo_open=True):
        raise InvalidInput(
            f"PhysicsPlant: dt must be > 0 and at most {MAX_SUBSTEPS:,} physics time steps "
            f"({MAX_SUBSTEPS * timestep:g} s), got {shown(dt)}"
        )
    if gravity_compensation is not None and not isinstance(gravity_compensation, bool):
        raise InvalidInput(
            "PhysicsPlant: gravity_compensation must be True, False or None, got "
            f"{shown(gravity_compensation)}"
        )
    if not isinstance(velocity_feedforward, bool):
        raise InvalidInput(
            f"PhysicsPlant: velocity_feedforward must be a bool, got {shown(velocity_feedforward)}"
        )
    if isinstance(supports, (str, bytes)) or not all(isinstance(c, Contact) for c in supports):
        raise InvalidInput("PhysicsPlant: supports must be a sequence of qpik.Contact")
    try:
        q = np.asarray(q0)
        ok = q.dtype.kind in "biuf" and q.shape == (robot_model.nq,)
        q = q.astype(float) if ok else q
    except (TypeError, ValueError):
        ok = False
    if not ok or not np.all(np.isfinite(q)) or np.any(np.abs(q) > _MAX_Q):
        raise InvalidInput(
            f"PhysicsPlant: q0 must be ({robot_model.nq},) finite real numbers of magnitude "
            f"at most {_MAX_Q:g}, got {shown(q0)}"
        )
    return q


_MAX_Q = 1e6
"""Largest magnitude of an entry of ``q0`` [rad or m]: beyond it MuJoCo's kinematics lose
their precision (a joint angle of 1e6 rad is a wound-up joint, not a start state)."""


_IMPLICIT = {int(mujoco.mjtIntegrator.mjINT_IMPLICIT), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)}


def _damp_motors(model: mujoco.MjModel, motors: Sequence[JointActuator], kd: np.ndarray) -> None:
    """Give each motor of ``model`` the PD's damping as its velocity bias, so that MuJoCo's
    implicit integrator integrates it (an explicit ``-kd qdot`` from the plant is unstable
    on light links between stiff joints, as a humanoid's pelvis between waist and hips).

    The motor's force becomes ``gain ctrl - (kd / gear^2) gear qdot``: the joint torque
    ``gear * force`` gets ``-kd qdot``. Its total force is limited to ``gain * ctrlrange``
    (with its own ``forcerange``), so ctrl and damping together stay within the torque
    the actuator can give.
    """
    for a, k in zip(motors, kd, strict=True):
        i = a.actuator
        model.actuator_biastype[i] = int(mujoco.mjtBias.mjBIAS_AFFINE)
        model.actuator_biasprm[i, :3] = (0.0, 0.0, -float(k) / a.gear**2)
        if a.ctrlrange is not None:
            lo, hi = sorted((a.gain * a.ctrlrange[0], a.gain * a.ctrlrange[1]))
            if model.actuator_forcelimited[i]:
                lo = max(lo, float(model.actuator_forcerange[i, 0]))
                hi = min(hi, float(model.actuator_forcerange[i, 1]))
            model.actuator_forcelimited[i] = 1
            model.actuator_forcerange[i] = (lo, hi)


INSTABILITY = {
    "bad_qpos": mujoco.mjtWarning.mjWARN_BADQPOS,
    "bad_qvel": mujoco.mjtWarning.mjWARN_BADQVEL,
    "bad_qacc": mujoco.mjtWarning.mjWARN_BADQACC,
    "bad_ctrl": mujoco.mjtWarning.mjWARN_BADCTRL,
}
"""MuJoCo's warnings of an unstable simulation (a non-finite or huge state, acceleration or
control; MuJoCo resets the state when they fire)."""


class _Group:
    """The actuators of one kind with their index arrays."""

    def __init__(self, rows: Sequence[tuple[JointActuator, int, int]]) -> None:
        self.acts = tuple(a for a, _, _ in rows)
        self.ids = np.array([a.actuator for a in self.acts], dtype=int)
        self.sq = np.array([a.qadr for a in self.acts], dtype=int)  # scene qpos
        self.dofs = np.array([a.dofadr for a in self.acts], dtype=int)  # scene qvel
        self.qadr = np.array([qa for _, qa, _ in rows], dtype=int)  # robot q
        self.vadr = np.array([va for _, _, va in rows], dtype=int)  # robot v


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

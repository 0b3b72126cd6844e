"""Plants: what the control loop drives.

- :class:`KinematicPlant`: the controller integrates its own velocity (pure IK); the
  "measurement" is the controller's own configuration.
- :class:`PhysicsPlant`: a MuJoCo simulation of the robot's ``scene.xml`` stepped with
  ``mj_step`` at the model's time step, driven through position actuators. Every control
  tick the controller is synced from the *measured* configuration (closed loop), and its
  integrated ``q`` is sent to the position actuators; between two ticks the simulation runs
  ``decimation = round(dt / timestep)`` steps.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from ..._errors import QpikError
from ...ik.problem.contacts import Contact
from ...model.robot import Robot, load_model
from .gravity import SupportedGravityCompensation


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


def joint_actuators(robot: Robot, scene: mujoco.MjModel) -> dict[str, int]:
    """Joint name -> id in ``scene`` of the position actuator driving that joint.

    ``Robot.joint_actuators`` gives ids in the robot's own model; they are matched to the
    scene by actuator name (a scene may add actuators of its own).
    """
    model = robot.model
    out: dict[str, int] = {}
    for joint, aid in dict(robot.joint_actuators or {}).items():
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(aid))
        sid = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_ACTUATOR, name) if name else -1
        if sid < 0:
            sid = int(aid) if int(aid) < scene.nu else -1
        if sid >= 0:
            out[str(joint)] = sid
    return out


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
            joints as a feedforward force. On a floating base with ``supports``, the
            forces that hold the measured state on the active supports
            (:class:`~qpik.experiment.sim.gravity.SupportedGravityCompensation`): a stance
            leg then carries the robot instead of holding itself up as if hung from a
            fixed pelvis.
        supports: The controller's contacts, whose active ones carry the floating base
            for the gravity compensation (their frames are looked up in ``scene``).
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
        supports: Sequence[Contact] = (),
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
        self._support = SupportedGravityCompensation(scene, supports) if supports else None
        self.data.qpos[self._qmap] = q0
        self.data.ctrl[self._act] = q0[self._act_qadr]
        mujoco.mj_forward(scene, self.data)

    @classmethod
    def from_robot(
        cls,
        robot: Robot,
        q0: np.ndarray,
        *,
        dt: float,
        scene: mujoco.MjModel | None = None,
        gravity_compensation: bool = False,
        velocity_feedforward: bool = True,
        supports: Sequence[Contact] = (),
    ) -> PhysicsPlant:
        """The simulation of ``robot`` (its scene), driven by its position actuators.

        Args:
            robot: The controlled robot.
            q0: Initial configuration of ``robot.model``, (nq,).
            dt: Control period [s].
            scene: The simulated model; default :func:`robot_scene` (compiled here).
            gravity_compensation: As in the class arguments.
            velocity_feedforward: As in the class arguments.
            supports: As in the class arguments.
        """
        sim = robot_scene(robot) if scene is None else scene
        return cls(
            robot.model,
            sim,
            q0,
            dt=dt,
            joint_actuators=joint_actuators(robot, sim),
            gravity_compensation=gravity_compensation,
            velocity_feedforward=velocity_feedforward,
            supports=supports,
        )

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
        support = self._support
        for _ in range(self.decimation):
            if self.gravity_compensation:
                # qfrc_bias (and the support Jacobians) are from the start of the previous
                # physics step: one step of lag.
                frc = d.qfrc_bias if support is None else support.forces(d)
                d.qfrc_applied[self._act_dofs] = frc[self._act_dofs]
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

"""Physics balance of a spec that releases a contact (a foot lifted, a walk of one step).

A spec without a ``[walk]`` table that switches a contact off during the run (a contact
task with ``release`` windows) and has a CoM task is balanced in physics mode as a walk is
(:mod:`.stabilizer`): the whole-body IK runs on its own reference state (the plant's
``closed_loop`` off), the position servos track it, and the measured DCM closes the loop.

The walk's plan gives the reference CoM, its velocity and the planned ZMP; here they come
from the CoM task's own trajectory, each tick, by central differences over one control
period ``dt``:

    c_ref = c(t),   c_dot_ref = (c(t + dt) - c(t - dt)) / 2 dt,
    p_ref = c_ref - c_ddot_ref / omega^2

(the ZMP of the linear inverted pendulum following the CoM trajectory; ``omega`` from the
CoM's height above the soles at the start), and the support polygon is that of the active
contacts at the controller's reference state. The gains are the walk's defaults.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from ...ik.problem.contacts import Contact
from ...ik.problem.support import support_polygon
from ..build import TaskBinding
from ..specfile.walk_schema import DEFAULT_DCM_GAIN, DEFAULT_FEEDFORWARD, DEFAULT_ZMP_GAIN
from .stabilizer import DcmStabilizer


class StanceStabilizer:
    """The measured-DCM feedback on a released-contact spec's CoM task.

    Args:
        com: The CoM task's binding (its trajectory is the reference).
        contacts: The spec's contacts (the active ones make the support polygon).
        configuration: Called for the controller's reference configuration (mink).
        model: The simulated model.
        data: Its data (the plant's).
        body: The floating base's body in ``model``.
        com_height: [m] The CoM height above the soles (``omega``'s).
        dt: [s] The control period.
        support: The plant's support gravity compensation (None: no wrench feedforward).
    """

    def __init__(
        self,
        com: TaskBinding,
        contacts: list[Contact],
        configuration: Any,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        body: int,
        *,
        com_height: float,
        dt: float,
        support: Any = None,
    ) -> None:
        self.com = com
        self.contacts = contacts
        self._configuration = configuration
        self.dt = float(dt)
        self.dcm = DcmStabilizer(
            model,
            data,
            body,
            com_height=com_height,
            gain=DEFAULT_DCM_GAIN,
            zmp_gain=DEFAULT_ZMP_GAIN,
            feedforward=DEFAULT_FEEDFORWARD,
            support=support,
        )

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference CoM (3,) [m], its velocity (3,) [m/s] and the pendulum's ZMP (2,)
        [m] at time ``t`` [s], from the CoM task's trajectory."""
        traj = self.com.trajectory
        assert traj is not None
        h = self.dt
        c = np.asarray(traj.at(t), dtype=float)
        before = np.asarray(traj.at(max(t - h, 0.0)), dtype=float)
        after = np.asarray(traj.at(t + h), dtype=float)
        span = (t + h) - max(t - h, 0.0)
        velocity = (after - before) / span
        acceleration = (after - 2.0 * c + before) / (h * h) if t >= h else np.zeros(3)
        w = self.dcm.omega
        return c, velocity, c[:2] - acceleration[:2] / (w * w)

    def update(self, t: float) -> None:
        """One tick at time ``t`` [s] (after the bindings' update): the CoM target moved
        by the DCM feedback, the support compensation's acceleration set."""
        c, v, zmp = self.reference(t)
        polygon = support_polygon(self.contacts, self._configuration())
        if polygon.shape[0] < 3:
            return
        target = c.copy()
        target[:2] += self.dcm.update(c[:2], v[:2], zmp, polygon)
        self.com.task.set_target(target)  # type: ignore[attr-defined]


def stance_stabilizer(exp: Any) -> StanceStabilizer | None:
    """The stance stabilizer of experiment ``exp`` (an ``Experiment``): a physics run of a
    floating-base spec without ``[walk]`` that has a CoM task and releases a contact;
    None otherwise. It turns the plant's ``closed_loop`` off."""
    from ..sim.plant import PhysicsPlant

    plant = exp.plant
    if exp.spec.walk is not None or not isinstance(plant, PhysicsPlant) or exp.probe is None:
        return None
    coms = [b for b in exp.bindings if b.spec.type.value == "com" and b.trajectory is not None]
    contacts = [b for b in exp.bindings if isinstance(b.task, Contact)]
    if not coms or not any(b.spec.release for b in contacts) or not exp.probe.base_body:
        return None
    model = plant.model
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, exp.probe.base_body)
    config = exp.controller.configuration
    ground = min(
        float(
            config.get_transform_frame_to_world(b.task.frame_name, b.task.frame_type).translation()[
                2
            ]
        )
        for b in contacts
    )
    com0 = np.asarray(coms[0].trajectory.at(0.0), dtype=float)
    plant.closed_loop = False
    return StanceStabilizer(
        coms[0],
        [b.task for b in contacts],
        lambda: exp.controller.configuration,
        model,
        plant.data,
        max(body, 1),
        com_height=float(com0[2]) - ground,
        dt=exp.dt,
        support=plant.support_compensation,
    )

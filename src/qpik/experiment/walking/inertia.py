"""The swing limbs' inertia in the support compensation (physics walking and stances).

The support gravity compensation (``sim/gravity.py``) is quasi-static: it holds the
robot's weight (in a walk, in an accelerating frame) but not the torques that accelerate
the limbs. A leg swinging down then gets them from its servos' position error only, and
its reaction pitches the base about the stance foot: the foot of ``humanoid_single_leg``
landed 3.3 cm from where it lifted (``docs/walking_physics.md``).

Each control tick this adds the reference motion's inverse dynamics: the reference's
generalized acceleration ``qdd = (v_k - v_{k-1}) / dt`` from the controller's commanded
velocities, low-passed with the time constant :data:`TIME_CONSTANT` (the command's
tick-to-tick steps are not accelerations the servos can follow), with zero on the base
and on every dof between the base and an active support. The compensation then computes
``M qdd + bias`` (``mj_rne``): the free limbs' torques, whose reaction on the base the
supports carry through the wrench distribution. The stance legs' own acceleration is left
out: the reference moves them against a fixed base, which the floating robot is not.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ...ik.problem.contacts import Contact
from ...model.frames import FrameKind, resolve_frame
from ..sim.gravity import SupportedGravityCompensation

TIME_CONSTANT = 0.05
"""[s] Of the low-pass on the reference's acceleration. On humanoid_single_leg in physics
the landed foot's drift is 7.3 / 5.6 / 13.0 / 17.6 mm with 0.03 / 0.05 / 0.075 / 0.1 s
(33.2 mm without the feedforward); only 0.05 s meets the spec's bars. Without a filter the
simulation diverges (the command's tick-to-tick steps)."""


def support_chain(model: mujoco.MjModel, contact: Contact) -> np.ndarray:
    """The dofs of ``model`` between the floating base and ``contact``'s frame (the base's
    own excluded)."""
    fid = resolve_frame(model, contact.frame_name, contact.frame_type)
    kind = contact.frame_type
    body = fid if kind == FrameKind.BODY.value else int(getattr(model, f"{kind}_bodyid")[fid])
    dofs: list[int] = []
    while body > 0:
        n, a = int(model.body_dofnum[body]), int(model.body_dofadr[body])
        if model.body_parentid[body] > 0:  # not the base
            dofs.extend(range(a, a + n))
        body = int(model.body_parentid[body])
    return np.array(dofs, dtype=int)


class LimbInertia:
    """Feeds the reference's limb accelerations into a support compensation.

    Args:
        support: The plant's support gravity compensation (its ``joint_acceleration``
            is set each tick).
        contacts: The controller's contacts (the active ones are supports).
        dofs: For each dof of the controller's model, its dof in the simulated model, (nv,).
        dt: [s] The control period.
    """

    def __init__(
        self,
        support: SupportedGravityCompensation,
        contacts: Sequence[Contact],
        dofs: np.ndarray,
        *,
        dt: float,
    ) -> None:
        self.support = support
        self.contacts = tuple(contacts)
        self._chains = [support_chain(support.model, c) for c in self.contacts]
        self.dofs = np.asarray(dofs, dtype=int)
        self.dt = float(dt)
        self._alpha = self.dt / (TIME_CONSTANT + self.dt)
        self._previous: np.ndarray | None = None
        self.acceleration = np.zeros(support.model.nv)
        """[rad/s^2] The low-passed reference acceleration (simulated model's dofs)."""
        support.joint_acceleration = np.zeros(support.model.nv)

    def update(self, velocity: np.ndarray) -> None:
        """After the controller's step: its commanded ``velocity`` (nv of the controller's
        model) [rad/s]."""
        v = np.asarray(velocity, dtype=float)
        previous, self._previous = self._previous, v.copy()
        if previous is None:
            return
        raw = np.zeros_like(self.acceleration)
        raw[self.dofs] = (v - previous) / self.dt
        raw[self.support.base_dofs] = 0.0
        for contact, chain in zip(self.contacts, self._chains, strict=True):
            if contact.active:
                raw[chain] = 0.0
        self.acceleration += self._alpha * (raw - self.acceleration)
        self.support.joint_acceleration = self.acceleration.copy()


def limb_inertia(exp: object) -> LimbInertia | None:
    """The limb inertia feedforward of experiment ``exp`` (an ``Experiment``): a physics
    stance (:mod:`.stance`: the IK on its reference, ``closed_loop`` off) with a support
    compensation; None otherwise."""
    from ..sim.plant import PhysicsPlant

    plant = getattr(exp, "plant", None)
    if not isinstance(plant, PhysicsPlant) or plant.closed_loop:
        return None
    if getattr(exp, "stance", None) is None:
        # A walk: it halves the slip but the CoP leaves the polygon on 2% of the ticks
        # (docs/walking_physics.md); off until the touch-down is fixed.
        return None
    support = plant.support_compensation
    if support is None or not support.floating:
        return None
    return LimbInertia(support, support.contacts, plant.dof_map, dt=float(exp.dt))  # type: ignore[attr-defined]

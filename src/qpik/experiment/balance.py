"""Gravity compensation of a floating-base robot standing on its contacts.

A fixed-base arm's joint controller adds the bias forces ``qfrc_bias`` (gravity, Coriolis)
of its joints as a feedforward torque. On a floating base that is wrong for every joint
between the base and a foot on the ground: ``qfrc_bias`` of a leg joint is what holds the
*leg* hanging from the pelvis, while a stance leg carries the whole robot through the
floor. The torque that balances the measured state with the feet as supports is the
quasi-static inverse dynamics

    tau = qfrc_bias[joints] - J_c[:, joints]^T f,   with   J_c[:, base]^T f = qfrc_bias[base]

where ``J_c`` stacks the active contacts' Jacobians (6 rows for a sole, 3 for a point
contact) and ``f`` their wrenches: the contact wrenches that hold the unactuated base
(6 equations), of least weighted norm with a sole's moments costlier than its forces
(:data:`MOMENT_ARM`); friction cones and centre-of-pressure bounds are not imposed (the
position servos absorb the difference). With no active contact the
joints get their plain ``qfrc_bias`` (a robot in the air).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ..ik.contacts import Contact
from ..model.frames import kind_info, resolve_frame

MOMENT_ARM = 0.02
"""[m] A sole's moment M weighs like a force M / MOMENT_ARM in the distribution: the
weight moves between the supports by force (as the CoM's position over them asks) rather
than by ankle torque, which a sole's small centre-of-pressure range cannot carry."""


class SupportedGravityCompensation:
    """The joint torques that hold a floating-base robot on its active contacts.

    Args:
        model: The simulated model (its first joint is the free joint of the base).
        contacts: The controller's contacts; those active at each call are the supports
            (their frames are looked up by name in ``model``).

    Raises:
        FrameNotFound: A contact's frame is not in ``model``.
    """

    def __init__(self, model: mujoco.MjModel, contacts: Sequence[Contact]) -> None:
        self.model = model
        self.contacts = tuple(contacts)
        self._frames = [
            (kind_info(c.frame_type).jacobian, resolve_frame(model, c.frame_name, c.frame_type))
            for c in self.contacts
        ]
        base = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        self._base = int(model.jnt_dofadr[base[0]]) if base else -1
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    @property
    def floating(self) -> bool:
        """The model has a free joint (else the compensation is the plain ``qfrc_bias``)."""
        return self._base >= 0

    def forces(self, data: mujoco.MjData) -> np.ndarray:
        """Generalized feedforward forces (nv,) at ``data``'s state (``qfrc_bias`` and the
        contact Jacobians as of its last forward pass); the base's entries are zero."""
        bias = np.array(data.qfrc_bias, dtype=float)
        if not self.floating:
            return bias
        base = slice(self._base, self._base + 6)
        rows, weights = [], []
        for contact, (jac, fid) in zip(self.contacts, self._frames, strict=True):
            if not contact.active:
                continue
            jac(self.model, data, self._jacp, self._jacr, fid)
            rows.append(self._jacp.copy())
            weights.append(np.ones(3))
            if not contact.point:
                rows.append(self._jacr.copy())
                weights.append(np.full(3, MOMENT_ARM**2))
        if rows:
            J = np.concatenate(rows, axis=0)
            A = J[:, base].T  # (6, rows): the wrenches' effect on the base
            # The least f^T W f with A f = bias[base] (W^-1 = w): A has full row rank with
            # one sole or three point contacts; a tiny ridge keeps fewer finite.
            w = np.concatenate(weights)
            Aw = A * w
            wrench = w * (A.T @ np.linalg.solve(Aw @ A.T + 1e-9 * np.eye(6), bias[base]))
            bias -= J.T @ wrench
        bias[base] = 0.0
        return bias

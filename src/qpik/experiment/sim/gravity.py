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
(:data:`MOMENT_ARM`), and a support the split would pull down (the floor only pushes)
dropped; friction cones and centre-of-pressure bounds are not imposed (the position
servos absorb the difference). With no active contact the
joints get their plain ``qfrc_bias`` (a robot in the air).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ...ik.problem.contacts import Contact
from ...model.frames import kind_info, resolve_frame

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
        self.acceleration = np.zeros(3)
        """[m/s^2] The acceleration of the frame the robot is held in (world; default 0:
        the quasi-static compensation), set by a walk's stabilizer each tick."""
        self.joint_acceleration: np.ndarray | None = None
        """[rad/s^2 or m/s^2] (nv,) The reference's generalized acceleration (the base's
        entries zero), or None (default: the compensation ignores the joints' own
        inertia). Set, the bias forces include ``M qdd`` (``mj_mulM``, armature included):
        the inverse dynamics of the reference motion, whose reaction on the base the
        supports carry."""
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    @property
    def base_dofs(self) -> slice:
        """The free joint's dofs (empty without one)."""
        return slice(self._base, self._base + 6) if self._base >= 0 else slice(0, 0)

    @property
    def floating(self) -> bool:
        """The model has a free joint (else the compensation is the plain ``qfrc_bias``)."""
        return self._base >= 0

    def forces(self, data: mujoco.MjData) -> np.ndarray:
        """Generalized feedforward forces (nv,) at ``data``'s state (``qfrc_bias`` and the
        contact Jacobians as of its last forward pass); the base's entries are zero.

        With a non-zero :attr:`acceleration` ``a`` the robot is held in a frame moving at
        ``a``: the bias forces are those of the gravity ``g - a`` (``mj_rne``), so the
        supports carry the inertial force ``-m a`` too (a walk's CoM acceleration, whose
        wrench puts the centre of pressure at its ZMP rather than under the CoM)."""
        if self.acceleration.any():
            m = self.model
            g0 = np.array(m.opt.gravity)
            m.opt.gravity[:] = g0 - self.acceleration
            try:
                bias = np.zeros(m.nv)
                mujoco.mj_rne(m, data, 0, bias)
            finally:
                m.opt.gravity[:] = g0
        else:
            bias = np.array(data.qfrc_bias, dtype=float)
        if self.joint_acceleration is not None:
            inertial = np.zeros(self.model.nv)
            mujoco.mj_mulM(self.model, data, inertial, self.joint_acceleration)
            bias += inertial  # M qdd, the dofs' armature included
        if not self.floating:
            return bias
        base = slice(self._base, self._base + 6)
        blocks: list[tuple[np.ndarray, np.ndarray]] = []  # per active support: (J, w)
        for contact, (jac, fid) in zip(self.contacts, self._frames, strict=True):
            if not contact.active:
                continue
            jac(self.model, data, self._jacp, self._jacr, fid)
            if contact.point:
                blocks.append((self._jacp.copy(), np.ones(3)))
            else:
                J6 = np.concatenate([self._jacp, self._jacr], axis=0)
                blocks.append((J6, np.concatenate([np.ones(3), np.full(3, MOMENT_ARM**2)])))
        # The floor only pushes: a support the distribution would pull down (negative
        # world-z force, as a foot the CoM has moved away from) is dropped and the rest
        # carry the base; at least one support stays.
        while blocks:
            J = np.concatenate([b[0] for b in blocks], axis=0)
            w = np.concatenate([b[1] for b in blocks])
            A = J[:, base].T  # (6, rows): the wrenches' effect on the base
            # The least f^T W f with A f = bias[base] (W^-1 = w): A has full row rank with
            # one sole or three point contacts; a tiny ridge keeps fewer finite.
            wrench = w * (A.T @ np.linalg.solve((A * w) @ A.T + 1e-9 * np.eye(6), bias[base]))
            starts = np.cumsum([0] + [len(b[1]) for b in blocks])[:-1]
            fz = wrench[starts + 2]
            if len(blocks) == 1 or fz.min() >= 0.0:
                bias -= J.T @ wrench
                break
            del blocks[int(np.argmin(fz))]
        bias[base] = 0.0
        return bias

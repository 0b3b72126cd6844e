"""Committing a command: the configuration advances whole, or not at all.

:class:`Commit` integrates a checked command on the configuration manifold in place
(``mj_integratePos``), keeps limited joints in range where the QP's position box does not
cover them, and updates the kinematics the next tick and the tasks read. Any exception
during a commit (KeyboardInterrupt included) rolls the configuration and its kinematics
back to where the tick started. It also knows the model's joints: where the quaternions
are and which joints have a range.
"""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np

from ..._status import Status
from ..qp.assembler import Assembler

__all__ = ["NONFINITE_STEP", "Commit"]

NONFINITE_STEP = "integration produced a non-finite configuration"
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_BALL = int(mujoco.mjtJoint.mjJNT_BALL)


class Commit:
    """Integration, clamp and rollback on one configuration.

    Args:
        configuration: The controller's configuration (its model and data).
        qp: The controller's first assembly (which dofs its position box covers, whether
            every velocity is bounded).

    Attributes:
        quat_adr: qpos addresses of the free and ball joints' quaternions.
        lim_qadr, lim_lo, lim_hi: qpos address and range of each limited dof.
        clamp_needed: Some limited joint is not covered by the QP's position box: the
            integrated configuration is clamped explicitly.
        neq: The model's equality constraints (their rows follow the kinematics).
    """

    def __init__(self, configuration: mink.Configuration, qp: Assembler) -> None:
        model = configuration.model
        self.model, self.data = model, configuration.data
        jt = model.jnt_type
        # int(): a pybind enum compares unequal to a numpy int inside ``in (...)``.
        self.quat_adr = np.array(
            [
                a + (3 if int(t) == _FREE else 0)
                for t, a in zip(jt, model.jnt_qposadr, strict=True)
                if int(t) in (_FREE, _BALL)
            ],
            dtype=np.intp,
        )
        lim = mink.ConfigurationLimit(model)
        dofs = np.asarray(lim.indices, dtype=np.intp)
        qadr = qp.qpos_address[dofs] if len(dofs) else np.zeros(0, int)
        self.lim_qadr = np.asarray(qadr, dtype=np.intp)
        self.lim_lo = model.jnt_range[model.dof_jntid[dofs], 0].copy()
        self.lim_hi = model.jnt_range[model.dof_jntid[dofs], 1].copy()
        self._lim_names = [model.joint(int(model.dof_jntid[d])).name for d in dofs]
        # Position limits in the QP keep integrated joints in range by construction
        # (dq <= gain * (q_max - q)); clamp explicitly only when some limited joint is
        # not covered by the QP's position box.
        covered = set(qp.position_box_dofs.tolist())
        self.clamp_needed = not set(dofs.tolist()) <= covered
        self.neq = int(model.neq)
        # With every dof's velocity bounded, a checked command cannot make q non-finite.
        self._need_backup = not qp.every_velocity_bounded
        # The clamp needs the old configuration too.
        self._backup = self._need_backup or self.clamp_needed
        self.ranges = (self.lim_qadr, self.lim_lo, self.lim_hi)

    def integrate(
        self, qp: Assembler, v: np.ndarray, dt: float, q_prev: np.ndarray
    ) -> tuple[Status, str] | None:
        """Advance the configuration by ``v`` (nv,) over ``dt`` [s] and update its
        kinematics. Returns None when committed, else the hold's (status, message) with
        the configuration unchanged (restored to ``q_prev``, the last valid one, when it
        was not finite to begin with). Rolls back to ``q_prev`` and re-raises on any
        exception."""
        qpos = self.data.qpos
        q_old = qpos.copy() if self._backup or qp.limit_violation else qpos
        try:
            mujoco.mj_integratePos(self.model, qpos, v, dt)
            if self.clamp_needed or qp.limit_violation:
                self.clamp(qpos, q_old)
            # With every dof bounded, a checked v cannot make q non-finite.
            if self._need_backup and not math.isfinite(qpos.dot(qpos)):
                qpos[:] = q_old
                if math.isfinite(q_old.dot(q_old)):
                    return Status.SOLVER_ERROR, NONFINITE_STEP
                self.rollback(q_prev)
                return (
                    Status.INVALID_STATE,
                    "the configuration was not finite (written directly into the "
                    "configuration's data?); restored the last valid one (use sync())",
                )
            # Commit: kinematics of the new configuration for the next tick and the
            # tasks. A configuration that started in range stays in range (position box,
            # clip); one that started outside is checked again next tick.
            self.kinematics()
        except BaseException:
            self.rollback(q_prev)
            raise
        return None

    def kinematics(self) -> None:
        """The kinematics of the data's qpos (and the equality rows, if the model has
        any), as the tasks read them."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        if self.neq:
            mujoco.mj_makeConstraint(self.model, self.data)

    def rollback(self, q_old: np.ndarray) -> None:
        """Restore ``q_old`` (nq,) and its kinematics."""
        self.data.qpos[:] = q_old
        self.kinematics()

    def clamp(self, qpos: np.ndarray, q_old: np.ndarray) -> None:
        """Keep limited joints in range, never pushing one further out than it was."""
        adr = self.lim_qadr
        if not len(adr):
            return
        qa = qpos[adr]
        old = q_old[adr]
        hi = np.maximum(self.lim_hi, old)
        lo = np.minimum(self.lim_lo, old)
        qpos[adr] = np.minimum(np.maximum(qa, lo), hi)

    def violation_detail(self, q: np.ndarray) -> str:
        """The joints of ``q`` (nq,) outside their range."""
        vals = q[self.lim_qadr]
        out = []
        for name, val, lo, hi in zip(self._lim_names, vals, self.lim_lo, self.lim_hi, strict=True):
            if val < lo - 1e-9 or val > hi + 1e-9:
                out.append(f"joint {name!r} = {val:.4g} outside [{lo:.4g}, {hi:.4g}]")
        return "; ".join(out) or "configuration outside its joint ranges"

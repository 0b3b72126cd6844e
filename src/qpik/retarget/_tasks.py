"""A position-only frame task with its error in the world frame.

Why not a ``FrameTask`` with ``orientation_cost=0``: mink's frame error is the SE(3)
logarithm of ``T_target^-1 T``, whose translation rows depend on the rotation too (its
Jacobian has a ``1/2 rho^`` block coupling the frame's angular velocity into the position
rows, for a position error ``rho``). With a zero orientation cost that coupling has no
counterweight: where a keypoint cannot be reached exactly (an elbow or a knee whose limb
proportions differ from the human's, a residual of centimetres) the frame's rotation seems
to reduce the position error, and the per-frame solve of a weakly weighted elbow diverges
in a period-2 oscillation (measured: the elbow's command doubling and changing sign every
frame on the shipped humanoid). :class:`PointTask` is ``e = p - p_target`` in the world
frame with ``J = J_p`` (``mj_jac*`` of the frame's origin): exactly the position's
derivative, with no rotation in it.
"""

from __future__ import annotations

from typing import Any

import mink
import mujoco
import numpy as np

from .._errors import InvalidTarget
from ..model.frames import kind_info, resolve_frame


class PointTask(mink.Task):
    """Keep a frame's origin at a target point: ``e = p - p_target`` (3,) [m], world frame.

    Args:
        frame: Frame name.
        frame_type: "site", "body" or "geom".
        cost: [1/m], scalar or (3,).
        gain: Task gain in [0, 1].
        lm_damping: Levenberg-Marquardt damping >= 0.
    """

    def __init__(
        self,
        frame: str,
        frame_type: str,
        *,
        cost: float,
        gain: float = 1.0,
        lm_damping: float = 0.0,
    ) -> None:
        super().__init__(cost=np.full(3, float(cost)), gain=gain, lm_damping=lm_damping)
        self.frame = frame
        self.frame_type = frame_type
        self._info = kind_info(frame_type)
        self._id: tuple[mujoco.MjModel, int] | None = None
        self.target = np.zeros(3)
        self._jac = np.zeros((3, 0))

    def set_target(self, position: Any) -> None:
        """Set the target point (3,) [m]; :class:`qpik.InvalidTarget` if not finite."""
        p = np.asarray(position, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise InvalidTarget(f"PointTask {self.frame!r}: target must be 3 finite numbers [m]")
        self.target[:] = p

    def _frame_id(self, model: mujoco.MjModel) -> int:
        if self._id is None or self._id[0] is not model:
            self._id = (model, resolve_frame(model, self.frame, self.frame_type))
            self._jac = np.zeros((3, model.nv))
        return self._id[1]

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """(3,) ``p - p_target`` [m] in the world frame."""
        fid = self._frame_id(configuration.model)
        return np.asarray(getattr(configuration.data, self._info.xpos)[fid] - self.target)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """(3, nv) world-frame Jacobian of the frame's origin."""
        fid = self._frame_id(configuration.model)
        self._info.jacobian(configuration.model, configuration.data, self._jac, None, fid)
        return self._jac.copy()

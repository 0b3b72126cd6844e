"""Stall detection: a robot that stopped short of its targets, not one that converged.

A tick that barely moves (``|v| < stuck_speed``) while the tasks keep a weighted error
(above ``stuck_error``) is either *stuck* (limits, a singularity or a conflict hold it short
of a target) or *converged to a compromise* (weighted tasks balanced against each other,
or a lower priority level left unmet, which is what weights and levels are for). The
difference is how far each task is from its own target: :class:`StallJudge` calls a tick
stuck only when some task of the highest level is farther than its tolerance, per task and
per part of the task's error:

- frame tasks (``FrameTask``, ``RelativeFrameTask``: 6 rows, translation then rotation):
  the translation error against ``position`` [m], the rotation error against
  ``orientation`` [rad], each only where its cost is non-zero;
- every other row task (CoM, or any mink task through its ``compute_error``): the norm of
  its error (the rows with non-zero cost) against ``position`` (metres for a CoM task);
- posture and damping tasks are regularization and never count.

So the user's run that converged to 0.34 mm / 0.86 mrad next to a light posture task
reads ``OK``, and an arm held 30 cm short of its target by a joint limit reads ``STUCK``
(``tests/ik/test_stall.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mink
import numpy as np

__all__ = ["DEFAULT_STUCK_TOLERANCE", "StallJudge"]

DEFAULT_STUCK_TOLERANCE = (1e-3, 1e-2)
"""(position [m], orientation [rad]): a task this close to its target has converged."""

_FRAME_TYPES = (mink.FrameTask, mink.RelativeFrameTask)


class StallJudge:
    """Whether the highest level's tasks are still beyond their tolerances.

    Args:
        tasks: The controller's tasks (task order).
        priorities: Their priority levels (task order; the smallest is judged).
        tolerance: ``(position [m], orientation [rad])``.
    """

    def __init__(
        self, tasks: Sequence[Any], priorities: Sequence[int], tolerance: tuple[float, float]
    ) -> None:
        self.tolerance = (float(tolerance[0]), float(tolerance[1]))
        top = min(priorities, default=0)
        judged: list[tuple[int, Any, bool]] = []
        for i, (task, prio) in enumerate(zip(tasks, priorities, strict=True)):
            if prio != top or isinstance(task, (mink.PostureTask, mink.DampingTask)):
                continue
            judged.append((i, task, isinstance(task, _FRAME_TYPES)))
        self._judged = tuple(judged)

    def unmet(self, qp: Any) -> bool:
        """Some judged task of the last assembly in ``qp`` is beyond its tolerance (an
        error that is not available, such as a dense task's, counts as beyond)."""
        spec = qp.error_spec()
        ws = qp.workspace.ws
        pos_tol, ori_tol = self.tolerance
        for i, task, frame in self._judged:
            where = spec[i]
            e = ws[where] if isinstance(where, slice) else where
            e = np.asarray(e, dtype=float)
            cost = np.broadcast_to(np.asarray(getattr(task, "cost", 1.0), dtype=float), e.shape)
            if frame and e.shape == (6,):
                for part, tol in ((slice(0, 3), pos_tol), (slice(3, 6), ori_tol)):
                    mask = cost[part] != 0.0
                    if mask.any() and not _within(e[part][mask], tol):
                        return True
            else:
                mask = cost != 0.0
                if mask.any() and not _within(e[mask], pos_tol):
                    return True
        return False


def _within(e: np.ndarray, tol: float) -> bool:
    n = math.sqrt(float(e.dot(e)))
    return n <= tol  # NaN counts as beyond

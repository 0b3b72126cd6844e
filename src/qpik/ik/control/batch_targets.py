"""Setting one task's targets across a batch's members from one (n, ...) array
(:meth:`qpik.BatchController.set_targets`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mink
import numpy as np
from mink.tasks import BaseTask

from ..._errors import InvalidInput
from .. import inputs

__all__ = ["set_task_targets"]


def set_task_targets(
    members: Sequence[Sequence[BaseTask]], task: Any, targets: Any, nq: int
) -> None:
    """Task ``task`` of each member's tasks ``members[i]`` gets ``targets[i]`` through its
    own ``set_target`` (so it checks what it checks, as for a separate controller): a
    frame task's (n, 7) ``wxyz_xyz`` rows, (n, 4, 4) matrices or n ``mink.SE3``; a CoM
    task's (n, 3) [m]; a posture task's (n, nq). The shape is checked for all first
    (InvalidInput); a member's task that refuses its row raises with the member named."""
    n = len(members)
    count = len(members[0])
    if (
        isinstance(task, bool)
        or not isinstance(task, (int, np.integer))
        or not (-count <= task < count)
    ):
        raise InvalidInput(f"task must be an index into the members' {count} tasks, got {task!r}")
    first = members[0][int(task)]
    rows: Sequence[Any]
    if hasattr(first, "transform_target_to_world"):
        if isinstance(targets, Sequence) and targets and isinstance(targets[0], mink.SE3):
            if len(targets) != n or not all(isinstance(t, mink.SE3) for t in targets):
                raise InvalidInput(f"targets must be {n} mink.SE3, got {len(targets)} items")
            rows = targets
        else:
            arr = inputs.float_array("targets", targets, InvalidInput)
            if arr.shape not in ((n, 7), (n, 4, 4)):
                raise InvalidInput(
                    f"a frame task's targets must be ({n}, 7) wxyz_xyz or ({n}, 4, 4), got "
                    f"shape {arr.shape}"
                )
            rows = [mink.SE3(wxyz_xyz=r) if arr.ndim == 2 else mink.SE3.from_matrix(r) for r in arr]
    elif hasattr(first, "target_com") or hasattr(first, "target_q"):
        size = 3 if hasattr(first, "target_com") else nq
        arr = inputs.float_array("targets", targets, InvalidInput)
        if arr.shape != (n, size):
            raise InvalidInput(
                f"a {type(first).__name__}'s targets must be ({n}, {size}), got {arr.shape}"
            )
        rows = list(arr)
    else:
        raise InvalidInput(
            f"task {task} ({type(first).__name__}) is not a frame, CoM or posture task"
        )
    k = int(task)
    for i, (tasks, row) in enumerate(zip(members, rows, strict=True)):
        t = tasks[k]
        plain = _PLAIN.get(type(t))  # mink's own class: what its set_target stores
        try:
            if plain is None:
                t.set_target(row)  # type: ignore[attr-defined]
            else:
                setattr(t, plain, row.copy())
        except Exception as err:
            err.add_note(f"in BatchController member {i}")
            raise


_PLAIN = {
    mink.FrameTask: "transform_target_to_world",
    mink.ComTask: "target_com",
    mink.PostureTask: "target_q",
}
"""mink's task classes (exactly: not qpik's, which check more) whose ``set_target`` only
stores a copy of a target of the checked shape: the copy is stored directly."""

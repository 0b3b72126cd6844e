"""The ``[walk]`` table of a spec: a walking command the runner turns into contact
switches and moving targets (``qpik.walk`` plans it; ``experiment/walking`` runs it).

```toml
[walk]
feet = ["left_foot", "right_foot"]   # the two contact tasks (left, right)
steps = 10                           # advancing steps (a closing step is added)
step_length = 0.15                   # [m] forward per step
turn = 0.0                           # [deg] heading change per step (+: left)
lateral = 0.0                        # [m] sideways per step (+: left)
step_height = 0.05                   # [m] swing apex
single_support = 0.6                 # [s]
double_support = 0.2                 # [s]
com_height = 0.64                    # [m] CoM above the soles while walking (default:
                                     # standing; lowered during the first second)
com = "com"                          # the CoM task (default: the spec's one 'com' task)
pelvis = ["pelvis", "torso"]         # orientation tasks whose yaw follows the feet
                                     # (a name or names; default: "pelvis" if any)
dcm_gain = 2.0                       # physics mode: DCM feedback on the CoM target
                                     # (experiment/walking/stabilizer.py; 0: none)
zmp_gain = 2.0                       # [1/s] physics: the desired ZMP's DCM gain
feedforward = 1.5                    # physics: the supports' wrench feedforward (0: none)

[walk.acceptance]
min_progress = 1.4                   # [m] pelvis travel along the start heading
max_placement_error = 1e-3           # [m] each foot at touch-down vs its plan
max_stance_drift = 1e-4              # [m] a held foot's drift from its anchor
min_zmp_margin = 0.01                # [m] planned ZMP inside the support polygon
max_heading_error = 2.0              # [deg] final pelvis heading vs plan
```

Each foot also gets a swing frame task on the contact's frame (named
``<contact>_swing``, unless the spec already has a frame task on that frame): it tracks
the planned foot pose on every tick (while the contact holds the foot the two agree).
"""

from __future__ import annotations

from typing import Any

from .schema import TaskSpec, TaskType, check_number
from .values import _MISSING, _Ctx, _describe, _string, _Table
from .walk_schema import (
    DEFAULT_DCM_GAIN,
    DEFAULT_FEEDFORWARD,
    DEFAULT_ZMP_GAIN,
    WalkCriteria,
    WalkSpec,
)

SWING_POSITION_COST = 10.0
"""[cost] / [m] of an added swing task: ten times a unit-cost task, so the swing foot
tracks its plan to well under a millimetre against the CoM and posture tasks."""
SWING_ORIENTATION_COST = 10.0
"""[cost] / [rad] of an added swing task."""


_KEYS = (
    "feet",
    "steps",
    "step_length",
    "turn",
    "lateral",
    "step_height",
    "single_support",
    "double_support",
    "com_height",
    "com",
    "pelvis",
    "dcm_gain",
    "zmp_gain",
    "feedforward",
    "acceptance",
)
_CRITERIA = (
    "min_progress",
    "max_placement_error",
    "max_stance_drift",
    "min_zmp_margin",
    "max_heading_error",
)


def read_walk(
    ctx: _Ctx, data: Any, tasks: tuple[TaskSpec, ...]
) -> tuple[WalkSpec | None, tuple[TaskSpec, ...]]:
    """The ``[walk]`` table (None when absent) and the tasks with the swing tasks added.

    Raises:
        SpecError: A malformed table, ``feet`` that are not two contact tasks with a sole,
            no CoM task, a ``pelvis`` name that is not an orientation or frame task.
    """
    if data is None:
        return None, tasks
    t = _Table(ctx, "walk", data, _KEYS, required=("feet", "steps"))
    raw_feet = t.raw("feet")
    if not isinstance(raw_feet, list) or len(raw_feet) != 2:
        raise ctx.error("walk.feet", f"expected two contact task names, got {_describe(raw_feet)}")
    by_name = {task.name: task for task in tasks}
    contacts = [n for n, task in by_name.items() if task.type is TaskType.CONTACT]
    feet = []
    for i, value in enumerate(raw_feet):
        name = _string(ctx, f"walk.feet[{i}]", value)
        task = by_name.get(name)
        if task is None or task.type is not TaskType.CONTACT:
            what = "no task" if task is None else f"a {task.type.value!r} task"
            listed = ", ".join(contacts) or "none"
            raise ctx.error(
                f"walk.feet[{i}]", f"{name!r} is {what}, not a contact (contact tasks: {listed})"
            )
        if task.sole is None:
            raise ctx.error(f"walk.feet[{i}]", f"contact {name!r} needs a sole to walk on")
        if task.release:
            raise ctx.error(
                f"walk.feet[{i}]",
                f"contact {name!r} has 'release' intervals: the walk schedules its releases",
            )
        feet.append(task)
    if feet[0].name == feet[1].name:
        raise ctx.error("walk.feet", "the two feet must be different contacts")

    def number(key: str, default: Any) -> Any:
        value = t.raw(key, default)
        if key not in t.data:
            return value
        problem = check_number(f"walk.{key}", value)
        if problem is not None:
            raise ctx.error(t.at(key), problem)
        return value

    coms = [n for n, task in by_name.items() if task.type is TaskType.COM]
    com = t.string("com", coms[0] if len(coms) == 1 else _MISSING)
    if by_name.get(com) is None or by_name[com].type is not TaskType.COM:
        raise ctx.error("walk.com", f"{com!r} is not a 'com' task (com tasks: {coms or 'none'})")
    raw = t.raw("pelvis", ["pelvis"] if "pelvis" in by_name else [])
    names = [raw] if isinstance(raw, str) else raw
    if not isinstance(names, list):
        raise ctx.error("walk.pelvis", f"expected a task name or names, got {_describe(raw)}")
    pelvis = []
    for i, value in enumerate(names):
        path = "walk.pelvis" if isinstance(raw, str) else f"walk.pelvis[{i}]"
        name = _string(ctx, path, value)
        task = by_name.get(name)
        if task is None or task.type not in (TaskType.ORIENTATION, TaskType.FRAME):
            raise ctx.error(path, f"{name!r} is not an 'orientation' or 'frame' task")
        pelvis.append(name)

    swing = []
    added = []
    for foot in feet:
        own = [
            task
            for task in tasks
            if task.type is TaskType.FRAME and task.frame == foot.frame and not task.constraint
        ]
        if own:
            swing.append(own[0].name)
            continue
        name = f"{foot.name}_swing"
        if name in by_name:
            raise ctx.error("walk.feet", f"the swing task name {name!r} is taken by another task")
        added.append(
            TaskSpec(
                name=name,
                type=TaskType.FRAME,
                path=f"walk (swing task of {foot.name})",
                frame=foot.frame,
                frame_type=foot.frame_type,
                position_cost=SWING_POSITION_COST,
                orientation_cost=SWING_ORIENTATION_COST,
                lm_damping=1e-3,
            )
        )
        swing.append(name)

    criteria = WalkCriteria()
    if t.has("acceptance"):
        a = _Table(ctx, "walk.acceptance", t.raw("acceptance"), _CRITERIA)
        values = {}
        for key in _CRITERIA:
            if a.has(key):
                problem = check_number(f"walk.acceptance.{key}", a.raw(key))
                if problem is not None:
                    raise ctx.error(a.at(key), problem)
                values[key] = float(a.raw(key))
        criteria = WalkCriteria(**values)
    walk = WalkSpec(
        feet=(feet[0].name, feet[1].name),
        swing=(swing[0], swing[1]),
        com=com,
        pelvis=tuple(pelvis),
        steps=int(number("steps", _MISSING)),
        step_length=float(number("step_length", 0.0)),
        turn=float(number("turn", 0.0)),
        lateral=float(number("lateral", 0.0)),
        step_height=float(number("step_height", 0.05)),
        single_support=float(number("single_support", 0.6)),
        double_support=float(number("double_support", 0.2)),
        com_height=None if not t.has("com_height") else float(number("com_height", None)),
        dcm_gain=float(number("dcm_gain", DEFAULT_DCM_GAIN)),
        zmp_gain=float(number("zmp_gain", DEFAULT_ZMP_GAIN)),
        feedforward=float(number("feedforward", DEFAULT_FEEDFORWARD)),
        acceptance=criteria,
    )
    return walk, (*tasks, *added)

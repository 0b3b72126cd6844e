"""The ``[[tasks]]`` tables of a spec: each task's keys, its contact table and its target
(static, offset, circle, line, waypoints, keyframe, CoM shift), read strictly.
"""

from __future__ import annotations

from typing import Any

from ...model.frames import LOOKUP_ORDER
from ..targets import (
    TARGET_TYPES,
    Circle,
    ComShift,
    Keyframe,
    Line,
    Offset,
    Static,
    Target,
    ValueKind,
    Waypoint,
    Waypoints,
)
from .schema import (
    TaskSpec,
    TaskType,
)
from .values import (
    _MISSING,
    _Ctx,
    _describe,
    _join,
    _names,
    _number,
    _string,
    _Table,
)

_COMMON_TASK_KEYS = ("type", "name", "gain", "lm_damping", "priority", "constraint", "target")


_FRAME_KEYS = ("frame", "frame_type")


TASK_KEYS: dict[TaskType, tuple[str, ...]] = {
    TaskType.FRAME: (*_FRAME_KEYS, "position_cost", "orientation_cost"),
    TaskType.POSITION: (*_FRAME_KEYS, "position_cost"),
    TaskType.ORIENTATION: (*_FRAME_KEYS, "orientation_cost"),
    TaskType.RELATIVE_FRAME: (
        *_FRAME_KEYS,
        "root",
        "root_type",
        "position_cost",
        "orientation_cost",
    ),
    TaskType.COM: ("cost",),
    TaskType.POSTURE: ("cost",),
    TaskType.DAMPING: ("cost",),
    TaskType.KINETIC_ENERGY: ("cost",),
    TaskType.LOOK_AT: (*_FRAME_KEYS, "axis", "cost"),
    TaskType.AXIS_ALIGN: (*_FRAME_KEYS, "axis", "cost"),
    TaskType.EQUALITY: ("cost", "equalities"),
    TaskType.DOF_FREEZING: ("joints",),
    TaskType.LOW_ACCELERATION: ("cost",),
    TaskType.CONTACT: (*_FRAME_KEYS, "sole", "point", "release"),
}


_TARGET_REQUIRED = {TaskType.LOOK_AT}


def read_tasks(ctx: _Ctx, data: Any) -> tuple[TaskSpec, ...]:
    if not isinstance(data, list):
        raise ctx.error("tasks", f"expected an array of tables ([[tasks]]), got {_describe(data)}")
    if not data:
        raise ctx.error("tasks", "at least one task is required")
    tasks = [_read_task(ctx, f"tasks[{i}]", d) for i, d in enumerate(data)]
    seen: dict[str, str] = {}
    for task in tasks:
        if task.name in seen:
            raise ctx.error(
                f"{task.path}.name",
                f"duplicate task name {task.name!r} (also {seen[task.name]}); set a unique 'name'",
            )
        seen[task.name] = task.path
    if all(t.constraint for t in tasks):
        raise ctx.error("tasks", "at least one task must be an objective (constraint = false)")
    return tuple(tasks)


def _read_task(ctx: _Ctx, path: str, data: Any) -> TaskSpec:
    if not isinstance(data, dict):
        raise ctx.error(path, f"expected a table, got {_describe(data)}")
    if "type" not in data:
        raise ctx.error(f"{path}.type", "missing required key")
    type_names = [t.value for t in TaskType]
    kind = TaskType(_string(ctx, f"{path}.type", data["type"], choices=type_names))
    allowed = (*_COMMON_TASK_KEYS, *TASK_KEYS[kind])
    required: list[str] = []
    if "frame" in TASK_KEYS[kind]:
        required.append("frame")
    if kind is TaskType.RELATIVE_FRAME:
        required.append("root")
    if kind is TaskType.DOF_FREEZING:
        required.append("joints")
    if kind in _TARGET_REQUIRED:
        required.append("target")
    t = _Table(ctx, path, data, allowed, required=required, what=f"keys of a {kind.value!r} task")
    values: dict[str, Any] = {}
    for key in ("frame", "root"):
        if t.has(key):
            values[key] = t.string(key)
    for key in ("frame_type", "root_type"):
        if t.has(key):
            values[key] = t.string(key, choices=LOOKUP_ORDER)
    for key in ("position_cost", "orientation_cost"):
        if key in allowed:
            values[key] = t.cost(key, 1.0, sizes=(1, 3))
    if kind is TaskType.POSITION:
        values["orientation_cost"] = 0.0
    if kind is TaskType.ORIENTATION:
        values["position_cost"] = 0.0
    if "cost" in allowed:
        sizes = _COST_SIZES[kind]
        # (nv,)-sized costs are checked against the model later; accept any length here.
        values["cost"] = t.cost("cost", 1.0, sizes=None if 0 in sizes else sizes)
    if "axis" in allowed:
        values["axis"] = t.vector("axis", (0.0, 0.0, 1.0), "task.axis")
        if sum(a * a for a in values["axis"]) < 1e-18:
            raise ctx.error(t.at("axis"), "must be a non-zero vector")
    if t.has("joints"):
        values["joints"] = _names(ctx, t.at("joints"), t.raw("joints"))
        if not values["joints"]:
            raise ctx.error(t.at("joints"), "must name at least one joint")
    if t.has("equalities"):
        values["equalities"] = _names(ctx, t.at("equalities"), t.raw("equalities"))
    if kind is TaskType.CONTACT:
        values.update(_read_contact(ctx, t))
    values["gain"] = t.number("gain", 1.0, "task.gain")
    values["lm_damping"] = t.number("lm_damping", None, "task.lm_damping")
    values["priority"] = t.integer("priority", 0, "task.priority")
    values["constraint"] = t.boolean("constraint", kind is TaskType.DOF_FREEZING)
    if values["constraint"] and t.has("priority"):
        raise ctx.error(
            t.at("priority"),
            "an exact constraint (constraint = true) has no priority: constraints hold above "
            "every priority level; remove 'priority' or make the task an objective",
        )
    values["constraint"] = t.boolean(
        "constraint", kind in (TaskType.DOF_FREEZING, TaskType.CONTACT)
    )
    if kind is TaskType.CONTACT and not values["constraint"]:
        raise ctx.error(
            t.at("constraint"),
            "a 'contact' is an exact constraint (use a 'frame' task to weigh a foot instead)",
        )
    if values["constraint"] and kind is TaskType.KINETIC_ENERGY:
        raise ctx.error(t.at("constraint"), "a 'kinetic_energy' task cannot be a constraint")
    name = t.string("name", default_task_name(values.get("frame"), kind.value))
    if not name or any(ch in name for ch in ".[] "):
        raise ctx.error(
            t.at("name"), f"must be non-empty without spaces, dots or brackets: {name!r}"
        )
    target = None
    if t.has("target"):
        if kind.value_kind is None:
            raise ctx.error(t.at("target"), f"a {kind.value!r} task has no target")
        target = _read_target(ctx, t.at("target"), t.raw("target"), kind)
    return TaskSpec(name=name, type=kind, path=path, target=target, **values)


def _read_contact(ctx: _Ctx, t: _Table) -> dict[str, Any]:
    """``sole`` [m], ``point`` and ``release`` intervals [s] of a contact."""
    out: dict[str, Any] = {"point": t.boolean("point", False)}
    if t.has("sole"):
        if out["point"]:
            raise ctx.error(t.at("sole"), "a point contact (point = true) has no sole")
        length, width = t.vector("sole", None, "task.sole", n=2)
        out["sole"] = (length, width)
    intervals = []
    raw = t.raw("release", [])
    if not isinstance(raw, list):
        raise ctx.error(
            t.at("release"), f"expected an array of [t0, t1] intervals, got {_describe(raw)}"
        )
    for i, item in enumerate(raw):
        path = f"{t.at('release')}[{i}]"
        if not isinstance(item, list) or len(item) != 2:
            raise ctx.error(path, f"expected [t0, t1] in [s], got {_describe(item)}")
        t0, t1 = (_number(ctx, f"{path}[{k}]", item[k], "task.release") for k in range(2))
        if not t1 > t0:
            raise ctx.error(path, f"the interval must end after it starts, got [{t0}, {t1}]")
        intervals.append((float(t0), float(t1)))
    out["release"] = tuple(intervals)
    return out


def _read_target(ctx: _Ctx, path: str, data: Any, task: TaskType) -> Target:
    if not isinstance(data, dict):
        raise ctx.error(path, f"expected a table, got {_describe(data)}")
    if "type" not in data:
        raise ctx.error(f"{path}.type", "missing required key")
    kind = _string(ctx, f"{path}.type", data["type"], choices=list(TARGET_TYPES))
    vk = task.value_kind
    assert vk is not None  # checked by the caller (internal invariant, not user input)
    by_kind = _TARGET_KEYS[kind]
    if vk not in by_kind:
        usable = [k for k, v in _TARGET_KEYS.items() if vk in v]
        raise ctx.error(
            f"{path}.type",
            f"a {kind!r} target does not apply to a {task.value!r} task "
            f"(usable: {', '.join(usable)})",
        )
    t = _Table(ctx, path, data, ("type", *by_kind[vk]), what=f"keys of a {kind!r} target here")
    if kind == "static":
        if t.has("wxyz") and t.has("rpy_deg"):
            raise ctx.error(t.at("rpy_deg"), "give either 'wxyz' or 'rpy_deg', not both")
        wxyz = t.vector("wxyz", None, "target.wxyz", n=4)
        if wxyz is not None and sum(a * a for a in wxyz) < 1e-12:
            raise ctx.error(t.at("wxyz"), "quaternion must be non-zero")
        direction = t.vector("direction", None, "target.direction")
        if direction is not None and sum(a * a for a in direction) < 1e-18:
            raise ctx.error(t.at("direction"), "must be a non-zero vector")
        if vk is ValueKind.POINT and task is TaskType.LOOK_AT and not t.has("position"):
            raise ctx.error(t.at("position"), "missing required key")
        return Static(
            position=t.vector("position", None, "target.position"),
            wxyz=wxyz,
            rpy_deg=t.vector("rpy_deg", None, "target.rpy_deg"),
            joints=joint_table(ctx, t, "joints"),
            direction=direction,
        )
    if kind in ("offset", "com_shift"):
        if vk is ValueKind.POSTURE and not t.has("joints"):
            raise ctx.error(
                t.at("joints"),
                "missing required key: an 'offset' target on a posture task offsets joints "
                "(joints = { <joint name> = <offset [rad] or [m]>, ... })",
            )
        cls = ComShift if kind == "com_shift" else Offset
        pos_key = "offset" if kind == "com_shift" else "position"
        if kind == "com_shift" and not t.has("offset"):
            raise ctx.error(t.at("offset"), "missing required key")
        return cls(
            position=t.vector(pos_key, (0.0, 0.0, 0.0), f"target.{pos_key}"),
            rpy_deg=t.vector("rpy_deg", (0.0, 0.0, 0.0), "target.rpy_deg"),
            joints=joint_table(ctx, t, "joints"),
            duration=t.number("duration", 0.0, "target.duration"),
            start_time=t.number("start_time", 0.0, "target.start_time"),
        )
    if kind == "circle":
        normal = t.vector("normal", (0.0, 0.0, 1.0), "target.normal")
        if sum(a * a for a in normal) < 1e-18:
            raise ctx.error(t.at("normal"), "must be a non-zero vector")
        return Circle(
            radius=t.number("radius", 0.1, "target.radius"),
            period=t.number("period", 4.0, "target.period"),
            normal=normal,
            ramp=t.number("ramp", 0.0, "target.ramp"),
        )
    if kind == "line":
        return Line(
            offset=t.vector("offset", (0.1, 0.0, 0.0), "target.offset"),
            period=t.number("period", 2.0, "target.period"),
        )
    if kind == "waypoints":
        return _read_waypoints(ctx, t, vk)
    keyframe = t.string("keyframe", None)
    if keyframe is None:
        raise ctx.error(t.at("keyframe"), "missing required key")
    return Keyframe(
        keyframe=keyframe,
        duration=t.number("duration", 0.0, "target.duration"),
        start_time=t.number("start_time", 0.0, "target.start_time"),
    )


def joint_table(ctx: _Ctx, t: _Table, key: str, entry: str = "target.joints") -> dict[str, float]:
    if not t.has(key):
        return {}
    raw = t.raw(key)
    if not isinstance(raw, dict):
        raise ctx.error(t.at(key), f"expected a table of joint name = value, got {_describe(raw)}")
    if not raw:
        raise ctx.error(t.at(key), "must name at least one joint")
    return {str(k): _number(ctx, _join(t.at(key), k), v, entry) for k, v in raw.items()}


def _read_waypoints(ctx: _Ctx, t: _Table, vk: ValueKind) -> Waypoints:
    raw = t.raw("points", None)
    if raw is None:
        raise ctx.error(t.at("points"), "missing required key")
    if not isinstance(raw, list) or not raw:
        raise ctx.error(t.at("points"), "expected a non-empty array of waypoint tables")
    keys = ("time", "position", "rpy_deg") if vk is ValueKind.POSE else ("time", "position")
    points = []
    last = 0.0
    for i, item in enumerate(raw):
        path = f"{t.at('points')}[{i}]"
        w = _Table(ctx, path, item, keys, required=("time",), what="keys of a waypoint")
        time = w.number("time", _MISSING, "waypoint.time")
        if time <= last:
            raise ctx.error(
                w.at("time"), f"waypoint times must increase strictly, got {time:g} after {last:g}"
            )
        last = time
        if not (w.has("position") or w.has("rpy_deg")):
            raise ctx.error(path, "a waypoint needs 'position' or 'rpy_deg'")
        points.append(
            Waypoint(
                time=time,
                position=w.vector("position", None, "target.position"),
                rpy_deg=w.vector("rpy_deg", None, "target.rpy_deg"),
            )
        )
    return Waypoints(points=tuple(points), relative=t.boolean("relative", True))


_COST_SIZES: dict[TaskType, tuple[int, ...]] = {
    TaskType.COM: (1, 3),
    TaskType.POSTURE: (1, 0),
    TaskType.DAMPING: (1, 0),
    TaskType.KINETIC_ENERGY: (1,),
    TaskType.LOOK_AT: (1,),
    TaskType.AXIS_ALIGN: (1,),
    TaskType.EQUALITY: (1,),
    TaskType.LOW_ACCELERATION: (1, 0),
}


_TARGET_KEYS: dict[str, dict[ValueKind, tuple[str, ...]]] = {
    "static": {
        ValueKind.POSE: ("position", "wxyz", "rpy_deg"),
        ValueKind.POINT: ("position",),
        ValueKind.POSTURE: ("joints",),
        ValueKind.DIRECTION: ("direction",),
    },
    "offset": {
        ValueKind.POSE: ("position", "rpy_deg", "duration", "start_time"),
        ValueKind.POINT: ("position", "duration", "start_time"),
        ValueKind.POSTURE: ("joints", "duration", "start_time"),
    },
    "com_shift": {ValueKind.POINT: ("offset", "duration", "start_time")},
    "circle": {
        ValueKind.POSE: ("radius", "period", "normal", "ramp"),
        ValueKind.POINT: ("radius", "period", "normal", "ramp"),
    },
    "line": {ValueKind.POSE: ("offset", "period"), ValueKind.POINT: ("offset", "period")},
    "waypoints": {ValueKind.POSE: ("points", "relative"), ValueKind.POINT: ("points", "relative")},
    "keyframe": {ValueKind.POSTURE: ("keyframe", "duration", "start_time")},
}


def default_task_name(frame: Any, kind: str) -> str:
    """The name a task gets when its table has no ``name``: its frame, else its type (the
    one rule: the reader and the sweep grid's keys both use it)."""
    return str(frame or kind)

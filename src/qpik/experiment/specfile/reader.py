"""The spec reader: TOML text -> :class:`~.schema.Spec`, strict.

:func:`load_spec` checks every key before any tick: unknown keys, wrong types, out-of-range
or non-finite values raise :class:`qpik.SpecError` with the file, the key path and, when a
close name exists, a "did you mean" hint::

    tasks/panda_circle.toml: tasks[0].postion_cost: unknown key; did you mean 'position_cost'?

Names the model must have (frames, joints, keyframes) are checked by :mod:`.checks`. The
schema is written out in the ``_read_*`` functions below (one per table) and documented for
users in ``tasks/README.md``.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..._errors import (
    BackendUnavailable,
    QpikError,
    SpecError,
    did_you_mean,
    listing,
    shorten,
    shown,
)
from ...ik.backends.registry import backend_names, resolve_name
from ...ik.control.controller import SINGULARITY_DAMPING
from ...model.frames import LOOKUP_ORDER
from ...model.resources import data_dir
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
from .checks import check_against_model
from .schema import (
    AccelerationLimitSpec,
    CollisionLimitSpec,
    ConfigurationLimitSpec,
    Criteria,
    FreeJointLimitSpec,
    LimitsSpec,
    Mode,
    PhysicsSpec,
    Spec,
    SupportPolygonSpec,
    TaskSpec,
    TaskType,
    VelocityLimitSpec,
    VideoSpec,
    one_line,
    run_length_problem,
    substeps_problem,
)
from .values import (
    _MISSING,
    _check,
    _Ctx,
    _describe,
    _join,
    _names,
    _number,
    _string,
    _Table,
)
from .walk import read_walk

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib


def shipped_specs() -> dict[str, Path]:
    """Shipped spec files by name (stem), sorted by name."""
    try:
        folder = data_dir("tasks")
    except QpikError:
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def resolve_spec_path(spec: str | Path) -> Path:
    """Return the file of ``spec``: an existing path, or the name of a shipped spec."""
    shipped = shipped_specs()
    if not str(spec).strip():
        raise SpecError(
            f"empty spec path {str(spec)!r}: give a spec file or the name of a shipped spec "
            f"({listing(shipped)})"
        )
    path = Path(spec)
    try:
        if path.is_file():
            return path
        exists = path.exists()
    except (OSError, ValueError) as err:  # name too long, embedded NUL byte...
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise SpecError(f"{shorten(str(spec), 120)}: cannot read: {reason}") from None
    if path.suffix == "" and str(spec) in shipped:
        return shipped[str(spec)]
    if exists:
        raise SpecError(f"{shorten(str(spec), 120)}: not a file")
    hint = did_you_mean(str(spec), list(shipped))
    raise SpecError(
        f"{shorten(str(spec), 120)}: no such spec file{hint or ''} "
        f"(shipped specs: {listing(shipped)})"
    )


def load_spec(spec: str | Path, *, check_model: bool = True) -> Spec:
    """Read and validate a spec file.

    Args:
        spec: Path of a ``.toml`` file, or the name of a shipped spec (``panda_circle``).
        check_model: Also load the model and check frames, joints and keyframes.

    Raises:
        SpecError: With ``"<file>: <key path>: <problem>"`` for the first problem found.
    """
    path = resolve_spec_path(spec)
    display = str(spec) if Path(spec).is_file() else str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SpecError(f"{display}: cannot read: {err}") from err
    return loads_spec(text, source=Path(display), check_model=check_model)


def loads_spec(text: str, *, source: str | Path | None = None, check_model: bool = True) -> Spec:
    """Validate a spec given as TOML text (see :func:`load_spec`)."""
    name = Path(source).stem if source is not None else "spec"
    ctx = _Ctx(str(source) if source is not None else "<spec>")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SpecError(f"{ctx.file}: not valid TOML: {one_line(str(err))}") from None
    except ValueError:
        # tomllib lets int()'s own error out: an integer literal over Python's limit of
        # digits for a string conversion (4300 by default).
        raise SpecError(
            f"{ctx.file}: not valid TOML: an integer literal has too many digits "
            f"(at most {sys.get_int_max_str_digits() or 'unlimited'})"
        ) from None
    except RecursionError:
        raise SpecError(f"{ctx.file}: not valid TOML: arrays or tables nested too deeply") from None
    spec = _read_spec(ctx, data, name=name, source=Path(source) if source is not None else None)
    if check_model:
        spec = check_against_model(spec)
    return spec


def resolve_solver(name: str, *, error: Callable[[str], SpecError] = SpecError) -> str:
    """The registry name of QP backend ``name`` (a spec's ``[solver] name``, ``--solver``).

    Backend names are strings only here, at the spec and command-line boundary; they are
    resolved once, through the backend registry, so a backend added with
    :func:`qpik.register_backend` is accepted like a built-in one.

    Args:
        name: The name as the user wrote it (case-insensitive; aliases accepted).
        error: Builds the exception from the one-line message (adds file and key path).
    """
    try:
        return resolve_name(name)
    except BackendUnavailable:
        names = backend_names()
        raise error(
            f"unknown solver {shown(name)}{did_you_mean(name, names)} "
            f"(choose from {listing(names)})"
        ) from None


_TOP_KEYS = (
    "description",
    "model",
    "keyframe",
    "run",
    "solver",
    "tasks",
    "limits",
    "physics",
    "acceptance",
    "video",
    "walk",
)


def _read_spec(ctx: _Ctx, data: dict[str, Any], *, name: str, source: Path | None) -> Spec:
    top = _Table(ctx, "", data, _TOP_KEYS, required=("model", "run", "tasks"))
    model = top.string("model")
    if not model.strip():
        raise ctx.error("model", "must not be empty")
    run = _Table(
        ctx, "run", top.raw("run"), ("rate", "duration", "mode", "modes"), required=("duration",)
    )
    rate = run.number("rate", 100.0, "run.rate")
    duration = run.number("duration", _MISSING, "run.duration")
    problem = run_length_problem(rate, duration)
    if problem is not None:
        raise ctx.error("run.duration", problem)
    mode_names = [m.value for m in Mode]
    mode = Mode(run.string("mode", "kinematic", choices=mode_names))
    if run.has("modes"):
        raw_modes = run.raw("modes")
        if not isinstance(raw_modes, list) or not raw_modes:
            raise ctx.error("run.modes", "expected a non-empty array of mode names")
        modes = tuple(
            Mode(_string(ctx, f"run.modes[{i}]", m, choices=mode_names))
            for i, m in enumerate(raw_modes)
        )
        if mode not in modes:
            raise ctx.error("run.mode", f"{mode.value!r} is not one of run.modes")
    else:
        modes = (mode,)

    solver, settings, damping, singular = _read_solver(ctx, top.raw("solver", {}))
    tasks = _read_tasks(ctx, top.raw("tasks"))
    walk, tasks = read_walk(ctx, top.raw("walk", None), tasks)
    limits = _read_limits(ctx, top.raw("limits", {}))
    physics = _read_physics(ctx, top.raw("physics", {}))
    if physics.timestep is not None:
        problem = substeps_problem(1.0 / rate, physics.timestep)
        if problem is not None:
            raise ctx.error("physics.timestep", problem)
    video = _read_video(ctx, top.raw("video", {}))
    acceptance, by_mode = _read_acceptance(ctx, top.raw("acceptance", {}), tasks)
    for path, criteria in [("acceptance", acceptance)] + [
        (f"acceptance.{m.value}", c) for m, c in by_mode.items()
    ]:
        _check_settling(ctx, path, criteria, rate=rate, duration=duration)
    return Spec(
        source=source,
        name=name,
        description=top.string("description", ""),
        model=model,
        keyframe=top.string("keyframe", None),
        rate=rate,
        duration=duration,
        mode=mode,
        modes=modes,
        solver=solver,
        solver_settings=settings,
        damping=damping,
        singularity_damping=singular,
        tasks=tasks,
        limits=limits,
        physics=physics,
        acceptance=acceptance,
        acceptance_by_mode=by_mode,
        video=video,
        walk=walk,
    )


def _check_settling(
    ctx: _Ctx, path: str, criteria: Criteria, *, rate: float, duration: float
) -> None:
    """Error criteria after settling need a tick at or after ``settling_time``."""
    if not (criteria.max_error or criteria.rms_error):
        return
    last = (max(1, round(duration * rate)) - 1) / rate  # time of the last tick [s]
    if criteria.settling_time > last + 1e-12:
        raise ctx.error(
            f"{path}.settling_time",
            f"{criteria.settling_time:g} s is after the last tick ({last:g} s of a "
            f"{duration:g} s run): no sample would lie after settling for max_error/rms_error",
        )


def _read_solver(
    ctx: _Ctx, data: Any
) -> tuple[str, dict[str, Any], float, tuple[float, float] | None]:
    t = _Table(ctx, "solver", data, ("name", "damping", "settings", "singularity_damping"))
    name = resolve_solver(t.string("name", "native"), error=lambda m: ctx.error("solver.name", m))
    damping = t.number("damping", 1e-12, "solver.damping")
    singular = _read_singularity_damping(ctx, t.raw("singularity_damping", True))
    raw = t.raw("settings", {})
    if not isinstance(raw, dict):
        raise ctx.error("solver.settings", f"expected a table, got {_describe(raw)}")
    settings: dict[str, Any] = {}
    for key, value in raw.items():
        path = f"solver.settings.{key}"
        if isinstance(value, (bool, str)):
            settings[key] = value
        elif isinstance(value, int):
            _check(ctx, path, value, "solver.settings.int")
            settings[key] = value
        elif isinstance(value, float):
            settings[key] = _number(ctx, path, value, "solver.settings.float")
        else:
            raise ctx.error(path, f"expected a number, boolean or string, got {_describe(value)}")
    return name, settings, damping, singular


def _read_singularity_damping(ctx: _Ctx, data: Any) -> tuple[float, float] | None:
    """``true`` (qpik's default), ``false`` (off) or ``{ lambda_max = ..., epsilon = ... }``."""
    path = "solver.singularity_damping"
    if isinstance(data, bool):
        return SINGULARITY_DAMPING if data else None
    if not isinstance(data, dict):
        raise ctx.error(
            path,
            f"expected true, false or a table {{ lambda_max, epsilon }}, got {_describe(data)}",
        )
    t = _Table(ctx, path, data, ("lambda_max", "epsilon"))
    lam = t.number("lambda_max", SINGULARITY_DAMPING[0], f"{path}.lambda_max")
    eps = t.number("epsilon", SINGULARITY_DAMPING[1], f"{path}.epsilon")
    return (float(lam), float(eps))


_COMMON_TASK_KEYS = ("type", "name", "gain", "lm_damping", "priority", "constraint", "target")
_FRAME_KEYS = ("frame", "frame_type")
_TASK_KEYS: dict[TaskType, tuple[str, ...]] = {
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
# Tasks whose targets have no natural "hold the start" default.
_TARGET_REQUIRED = {TaskType.LOOK_AT}
# Vector costs: the allowed lengths (0 stands for "one per dof", checked against the model).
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


def _read_tasks(ctx: _Ctx, data: Any) -> tuple[TaskSpec, ...]:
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
    allowed = (*_COMMON_TASK_KEYS, *_TASK_KEYS[kind])
    required: list[str] = []
    if "frame" in _TASK_KEYS[kind]:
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
    default_name = values.get("frame") or kind.value
    name = t.string("name", default_name)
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


# Keys of each target type, by the kind of value it applies to.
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
            joints=_joint_table(ctx, t, "joints"),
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
            joints=_joint_table(ctx, t, "joints"),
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


def _joint_table(ctx: _Ctx, t: _Table, key: str, entry: str = "target.joints") -> dict[str, float]:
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


def _read_limits(ctx: _Ctx, data: Any) -> LimitsSpec:
    t = _Table(
        ctx,
        "limits",
        data,
        ("configuration", "velocity", "free_joint", "collision", "acceleration", "support_polygon"),
    )
    if not data:
        return LimitsSpec()
    support = None
    if t.has("support_polygon"):
        raw = t.raw("support_polygon")
        if raw is True or isinstance(raw, dict):
            sp = _Table(
                ctx,
                t.at("support_polygon"),
                raw if isinstance(raw, dict) else {},
                ("margin", "gain"),
            )
            support = SupportPolygonSpec(
                margin=sp.number("margin", 0.0, "limits.support_polygon.margin"),
                gain=sp.number("gain", 0.95, "limits.support_polygon.gain"),
            )
        elif raw is not False:
            raise ctx.error(
                t.at("support_polygon"), f"expected true, false or a table, got {_describe(raw)}"
            )

    def toggle(key: str) -> tuple[bool, _Table | None]:
        raw = t.raw(key, key not in ("collision", "acceleration"))
        if isinstance(raw, bool):
            return raw, None
        if isinstance(raw, dict):
            return True, _Table(ctx, t.at(key), raw, _LIMIT_KEYS[key])
        raise ctx.error(t.at(key), f"expected true, false or a table, got {_describe(raw)}")

    on, sub = toggle("configuration")
    configuration = None
    if on:
        configuration = ConfigurationLimitSpec(
            gain=sub.number("gain", 0.95, "limits.configuration.gain") if sub else 0.95,
            min_distance=(
                sub.number("min_distance", 0.0, "limits.configuration.min_distance") if sub else 0.0
            ),
        )
    on, sub = toggle("velocity")
    velocity = None
    if on:
        joints: dict[str, float] = {}
        if sub and sub.has("joints"):
            joints = _joint_table(ctx, sub, "joints", "limits.velocity.joints")
        velocity = VelocityLimitSpec(
            scale=sub.number("scale", 1.0, "limits.velocity.scale") if sub else 1.0, joints=joints
        )
    on, sub = toggle("free_joint")
    free_joint = None
    if on:
        lin, ang = "max_linear_velocity", "max_angular_velocity"
        free_joint = FreeJointLimitSpec(
            max_linear_velocity=sub.number(lin, None, f"limits.free_joint.{lin}") if sub else None,
            max_angular_velocity=sub.number(ang, None, f"limits.free_joint.{ang}") if sub else None,
        )
    on, sub = toggle("collision")
    collision = None
    if on:
        if sub is None or not sub.has("pairs"):
            raise ctx.error("limits.collision.pairs", "missing required key")
        collision = CollisionLimitSpec(
            pairs=_read_pairs(ctx, "limits.collision.pairs", sub.raw("pairs")),
            min_distance=sub.number("min_distance", 0.005, "limits.collision.min_distance"),
            detection_distance=sub.number(
                "detection_distance", 0.01, "limits.collision.detection_distance"
            ),
            gain=sub.number("gain", 0.85, "limits.collision.gain"),
        )
    on, sub = toggle("acceleration")
    acceleration = None
    if on:
        acc_joints: dict[str, float] = {}
        if sub and sub.has("joints"):
            acc_joints = _joint_table(ctx, sub, "joints", "limits.acceleration")
        acceleration = AccelerationLimitSpec(
            max=sub.number("max", None, "limits.acceleration") if sub else None,
            joints=acc_joints,
        )
    default = (
        configuration == ConfigurationLimitSpec()
        and velocity == VelocityLimitSpec()
        and free_joint == FreeJointLimitSpec()
        and collision is None
        and acceleration is None
    )
    return LimitsSpec(
        configuration,
        velocity,
        free_joint,
        collision,
        default=default,
        acceleration=acceleration,
        support_polygon=support,
    )


_LIMIT_KEYS = {
    "configuration": ("gain", "min_distance"),
    "velocity": ("scale", "joints"),
    "free_joint": ("max_linear_velocity", "max_angular_velocity"),
    "collision": ("pairs", "min_distance", "detection_distance", "gain"),
    "acceleration": ("max", "joints"),
}


def _read_pairs(
    ctx: _Ctx, path: str, raw: Any
) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
    if not isinstance(raw, list) or not raw:
        raise ctx.error(path, "expected a non-empty array of [[geoms...], [geoms...]] pairs")
    pairs = []
    for i, pair in enumerate(raw):
        p = f"{path}[{i}]"
        if not isinstance(pair, list) or len(pair) != 2:
            raise ctx.error(p, "expected a pair [[geom names], [geom names]]")
        a = _names(ctx, f"{p}[0]", pair[0])
        b = _names(ctx, f"{p}[1]", pair[1])
        pairs.append((a, b))
    return tuple(pairs)


def _read_physics(ctx: _Ctx, data: Any) -> PhysicsSpec:
    t = _Table(ctx, "physics", data, ("timestep", "gravity_compensation", "velocity_feedforward"))
    return PhysicsSpec(
        timestep=t.number("timestep", None, "physics.timestep"),
        gravity_compensation=t.boolean("gravity_compensation", False),
        velocity_feedforward=t.boolean("velocity_feedforward", True),
    )


def _read_video(ctx: _Ctx, data: Any) -> VideoSpec:
    t = _Table(ctx, "video", data, ("fps", "width", "height"))
    width = t.integer("width", 640, "video.size")
    height = t.integer("height", 480, "video.size")
    return VideoSpec(fps=t.number("fps", 30.0, "video.fps"), width=width, height=height)


_CRITERIA_KEYS = (
    "settling_time",
    "max_error",
    "rms_error",
    "final_error",
    "max_joint_limit_violations",
    "max_velocity_limit_violations",
    "max_non_ok_ticks",
    "max_acceleration_limit_violations",
    "max_sign_changes_per_s",
    "pelvis_height",
    "max_foot_slip",
    "min_support_margin",
)


def _read_acceptance(
    ctx: _Ctx, data: Any, tasks: Sequence[TaskSpec]
) -> tuple[Criteria, dict[Mode, Criteria]]:
    modes = [m.value for m in Mode]
    t = _Table(ctx, "acceptance", data, (*_CRITERIA_KEYS, *modes))
    base = _read_criteria(ctx, t, tasks, None)
    by_mode = {}
    for m in Mode:
        if t.has(m.value):
            sub = _Table(ctx, t.at(m.value), t.raw(m.value), _CRITERIA_KEYS)
            by_mode[m] = _read_criteria(ctx, sub, tasks, base)
    return base, by_mode


def _read_criteria(
    ctx: _Ctx, t: _Table, tasks: Sequence[TaskSpec], base: Criteria | None
) -> Criteria:
    values: dict[str, Any] = {}
    if t.has("settling_time"):
        values["settling_time"] = t.number("settling_time", _MISSING, "acceptance.settling_time")
    for key in ("max_error", "rms_error", "final_error"):
        if t.has(key):
            merged = dict(getattr(base, key)) if base else {}
            merged.update(_read_error_bounds(ctx, t.at(key), t.raw(key), tasks))
            values[key] = merged
    for key in (
        "max_joint_limit_violations",
        "max_velocity_limit_violations",
        "max_non_ok_ticks",
        "max_acceleration_limit_violations",
    ):
        if t.has(key):
            values[key] = t.integer(key, _MISSING, "acceptance.count")
    if t.has("max_sign_changes_per_s"):
        values["max_sign_changes_per_s"] = float(
            t.number("max_sign_changes_per_s", _MISSING, "acceptance.sign_changes")
        )
    if t.has("pelvis_height"):
        band = t.vector("pelvis_height", _MISSING, "acceptance.height", n=2)
        if not band[0] < band[1]:
            raise ctx.error(
                t.at("pelvis_height"), f"expected [low, high] with low < high, got {list(band)}"
            )
        values["pelvis_height"] = (float(band[0]), float(band[1]))
    if t.has("max_foot_slip"):
        values["max_foot_slip"] = float(t.number("max_foot_slip", _MISSING, "acceptance.error"))
    if t.has("min_support_margin"):
        values["min_support_margin"] = float(
            t.number("min_support_margin", _MISSING, "acceptance.support_margin")
        )
    return dataclasses.replace(base or Criteria(), **values)


def _read_error_bounds(
    ctx: _Ctx, path: str, raw: Any, tasks: Sequence[TaskSpec]
) -> dict[str, float]:
    if not isinstance(raw, dict):
        raise ctx.error(path, f"expected a table of task name = bound, got {_describe(raw)}")
    by_name = {t.name: t for t in tasks if t.type.channels}
    bounds: dict[str, float] = {}
    for name, value in raw.items():
        p = _join(path, name)
        if name not in by_name:
            hint = did_you_mean(name, list(by_name))
            raise ctx.error(
                p,
                f"no task named {name!r} with an error{hint or ''} (tasks: {listing(by_name)})",
            )
        channels = by_name[name].type.channels
        if isinstance(value, dict):
            sub = _Table(ctx, p, value, channels, what=f"error channels of task {name!r}")
            for ch in value:
                bounds[f"{name}.{ch}"] = sub.number(ch, _MISSING, "acceptance.error")
        elif len(channels) == 1:
            bounds[f"{name}.{channels[0]}"] = _number(ctx, p, value, "acceptance.error")
        else:
            raise ctx.error(
                p,
                f"task {name!r} has {len(channels)} error channels; give a table "
                + "{"
                + ", ".join(f"{c} = ..." for c in channels)
                + "}",
            )
    return bounds

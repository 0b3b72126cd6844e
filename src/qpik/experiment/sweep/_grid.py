"""Sweep grids: ``KEY=V1,V2,...`` parsed, overrides applied to a spec's TOML table and
every point re-read through the spec reader (:mod:`..spec.reader`), so a grid value is
checked exactly as the same value written in a spec file (types, ranges, names, and the
"did you mean" of an unknown key) before any run starts.

A key is a dotted path into the spec's TOML: ``run.rate``, ``solver.name``,
``limits.velocity.scale``; ``tasks.<name>.<key>`` addresses the task of that name
(``tasks.tcp.position_cost``, ``tasks.tcp.target.radius``), as ``[[tasks]]`` is an array.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..._errors import InvalidInput, SpecError, did_you_mean, listing, shorten, shown
from ...model.robot import Robot
from ..specfile import Spec, check_against_model, load_spec_robot, loads_spec, resolve_spec_path
from ..specfile.tasks_table import default_task_name

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid`` dimension.

    Attributes:
        key: Dotted path into the spec (``tasks.tcp.position_cost``).
        values: The values, as TOML values (float, int, bool, str, list).
    """

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep: what a worker needs, and nothing shared.

    Attributes:
        run_id: The run's directory name under ``DIR/runs`` (a hash of the resolved spec,
            so the same point of the same command has the same id: resume).
        spec: The spec's name (file stem).
        source: The spec file as the user gave it (for messages).
        path: The spec file, absolute (what the worker reads relative model paths from).
        toml: The resolved spec (overrides applied) as TOML text: what the run reads.
        values: Grid key -> value of this point.
        repeat: Index of the repetition (0 for the first).
        out: The run directory.
        plots: Write the per-run PNG plots.
    """

    run_id: str
    spec: str
    source: str
    path: str
    toml: str
    values: dict[str, Any]
    repeat: int
    out: str
    plots: bool = True


# ----------------------------------------------------------------------------------------
# Parsing --grid
# ----------------------------------------------------------------------------------------


def parse_grid(items: Iterable[str]) -> list[GridAxis]:
    """Parse ``KEY=V1,V2,...`` items (the ``--grid`` options) into axes.

    Each value is a TOML value (``1e-3``, ``true``, ``"daqp"``, ``[0, 0, 1]``); a bare word
    that is not valid TOML is taken as a string, so ``solver.name=daqp,osqp`` works.
    Commas inside brackets, braces or quotes do not split.

    Raises:
        InvalidInput: No ``=``, an empty key, an empty value list or value, a key given twice.
    """
    axes: list[GridAxis] = []
    for item in items:
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise InvalidInput(
                f"--grid {shown(item)}: expected KEY=V1,V2,... (e.g. run.rate=100,200)"
            )
        parts = _split_values(text)
        if not parts or all(not p.strip() for p in parts):
            raise InvalidInput(f"--grid {key}: empty value list (give KEY=V1,V2,...)")
        values = []
        for i, part in enumerate(parts):
            if not part.strip():
                raise InvalidInput(f"--grid {key}: value {i + 1} of {len(parts)} is empty")
            values.append(parse_value(part))
        axes.append(GridAxis(key, tuple(values)))
    return check_axes(axes)


def check_axes(axes: Sequence[GridAxis]) -> list[GridAxis]:
    """Reject repeated keys and empty value lists (the Python API's mapping arrives here)."""
    seen: set[str] = set()
    for axis in axes:
        if not axis.key or not isinstance(axis.key, str):
            raise InvalidInput(f"grid key must be a non-empty string, got {shown(axis.key)}")
        if axis.key in seen:
            raise InvalidInput(f"--grid {axis.key}: given twice (put every value in one list)")
        if not axis.values:
            raise InvalidInput(f"--grid {axis.key}: empty value list (give KEY=V1,V2,...)")
        seen.add(axis.key)
    return list(axes)


def parse_value(text: str) -> Any:
    """``text`` as a TOML value, or the stripped text itself when it is not valid TOML."""
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, ValueError, RecursionError):
        return text


def _split_values(text: str) -> list[str]:
    parts: list[str] = []
    depth = 0
    quote = ""
    start = 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote and text[i - 1] != "\\":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts if text.strip() else []


# ----------------------------------------------------------------------------------------
# Applying overrides to the TOML table
# ----------------------------------------------------------------------------------------


def apply_override(data: dict[str, Any], key: str, value: Any, *, label: str) -> None:
    """Set ``key`` (dotted) to ``value`` in the spec table ``data``, in place.

    ``tasks.<name>`` selects the task of that name in the ``[[tasks]]`` array; missing
    intermediate tables are created (``limits.velocity.scale`` on a spec without
    ``[limits]``). Whether the final key exists in the schema is the reader's to say.

    Raises:
        SpecError: A path through a value that is not a table, or an unknown task name.
    """
    parts = key.split(".")
    if any(not p for p in parts):
        raise SpecError(f"{label}: grid key {shown(key)}: empty part in the dotted path")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        where = ".".join(parts[: depth + 1])
        if depth == 0 and part == "tasks" and isinstance(node.get("tasks"), list):
            node = _task_by_name(node["tasks"], parts, label=label)
            if len(parts) == 2:
                raise SpecError(f"{label}: grid key {shown(key)}: name a key of the task")
            return _set_in(node, parts[2:], value, key=key, label=label)
        child = node.get(part, None)
        if child is None or child is True:
            # An absent table, or a limit given as `velocity = true`: the table it stands for.
            child = node[part] = {}
        if not isinstance(child, dict):
            raise SpecError(
                f"{label}: grid key {shown(key)}: {where} is {_kind(child)}, not a table"
            )
        node = child
    node[parts[-1]] = value
    return None


def _set_in(node: dict[str, Any], parts: list[str], value: Any, *, key: str, label: str) -> None:
    for depth, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise SpecError(
                f"{label}: grid key {shown(key)}: {'.'.join(parts[: depth + 1])} of the task "
                f"is {_kind(child)}, not a table"
            )
        node = child
    node[parts[-1]] = value


def _task_by_name(tasks: list[Any], parts: list[str], *, label: str) -> dict[str, Any]:
    if len(parts) < 2:
        raise SpecError(f"{label}: grid key 'tasks': name a task (tasks.<name>.<key>)")
    names = [_task_name(t) for t in tasks]
    name = parts[1]
    if name not in names:
        raise SpecError(
            f"{label}: grid key {shown('.'.join(parts))}: no task named {shown(name)}"
            f"{did_you_mean(name, names)} (tasks: {listing(names)})"
        )
    task = tasks[names.index(name)]
    if not isinstance(task, dict):
        raise SpecError(f"{label}: tasks.{name} is {_kind(task)}, not a table")
    return task


def _task_name(task: Any) -> str:
    """The name the reader gives a task (``name``, else the reader's default name)."""
    if not isinstance(task, dict):
        return ""
    return str(task.get("name") or default_task_name(task.get("frame"), task.get("type") or ""))


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    return type(value).__name__


# ----------------------------------------------------------------------------------------
# TOML out: the resolved spec of a point, written into its run directory
# ----------------------------------------------------------------------------------------


def dumps_toml(data: Mapping[str, Any]) -> str:
    """TOML text for a table read by ``tomllib`` (strings, numbers, booleans, arrays,
    tables, arrays of tables); ``tomllib.loads(dumps_toml(d)) == d``."""
    lines: list[str] = []
    _emit_table(lines, [], data)
    return "\n".join(lines).lstrip("\n") + "\n"


def _emit_table(lines: list[str], path: list[str], table: Mapping[str, Any]) -> None:
    subtables = []
    for key, value in table.items():
        if isinstance(value, Mapping) or _is_table_array(value):
            subtables.append((key, value))
        else:
            lines.append(f"{_key(key)} = {_value(value)}")
    for key, value in subtables:
        sub = [*path, key]
        name = ".".join(_key(k) for k in sub)
        if isinstance(value, Mapping):
            lines.extend(["", f"[{name}]"])
            _emit_table(lines, sub, value)
        else:
            for item in value:
                lines.extend(["", f"[[{name}]]"])
                _emit_table(lines, sub, item)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def _key(key: str) -> str:
    if key and all(c.isalnum() or c in "_-" for c in key) and key.isascii():
        return key
    return _string(key)


def _string(text: str) -> str:
    out = ['"']
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + " }"
    # Dates and times (tomllib reads them); no spec key takes one, the reader says so.
    return str(value.isoformat())


def value_text(value: Any) -> str:
    """A grid value as the user would type it (for tables, ids and plot labels)."""
    return value if isinstance(value, str) else _value(value)


# ----------------------------------------------------------------------------------------
# The points of a sweep, validated
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepPlan:
    """Every run of a sweep, validated, in order (spec, grid point, repeat)."""

    points: tuple[RunPoint, ...]
    axes: tuple[GridAxis, ...]


def plan_sweep(
    specs: Sequence[str | Path],
    axes: Sequence[GridAxis],
    *,
    out: Path,
    repeat: int = 1,
    fixed: Mapping[str, Any] | None = None,
    plots: bool = True,
) -> SweepPlan:
    """Expand ``specs`` x the Cartesian product of ``axes`` x ``repeat`` into run points,
    each re-read by the spec reader and checked against its model (nothing runs).

    Args:
        specs: Spec files or shipped spec names.
        axes: The grid.
        out: The sweep directory (runs go to ``out/runs/<id>``).
        repeat: Runs per point (>= 1).
        fixed: Overrides applied to every point before the grid's (``--mode``,
            ``--duration`` become ``run.mode``, ``run.duration``).
        plots: Per-run PNG plots.

    Raises:
        SpecError: A grid point that is not a valid spec, with the point and the reader's
            message (file, key path, "did you mean").
        InvalidInput: No spec, ``repeat < 1``.
    """
    if not specs:
        raise InvalidInput("give at least one spec")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise InvalidInput(f"--repeat must be an integer >= 1, got {shown(repeat)}")
    robots: dict[str, Robot] = {}
    points: list[RunPoint] = []
    for spec_arg in specs:
        path = resolve_spec_path(spec_arg)
        display = str(spec_arg) if Path(spec_arg).is_file() else str(path)
        try:
            base = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, ValueError):
            # The reader composes the message for a file it cannot read.
            loads_spec(path.read_text(encoding="utf-8"), source=display, check_model=False)
            raise
        for combo in itertools.product(*(a.values for a in axes)):
            values = {a.key: v for a, v in zip(axes, combo, strict=True)}
            data = copy.deepcopy(base)
            label = _label(display, values)
            for key, value in {**(fixed or {}), **values}.items():
                apply_override(data, key, value, label=label)
            text = dumps_toml(data)
            spec = _check_point(text, display=display, label=label, robots=robots)
            digest = hashlib.sha256(f"{spec.name}\n{text}".encode()).hexdigest()[:10]
            for k in range(repeat):
                run_id = f"{spec.name}-{digest}" + (f"-r{k}" if k else "")
                points.append(
                    RunPoint(
                        run_id=run_id,
                        spec=spec.name,
                        source=display,
                        path=str(path.resolve()),
                        toml=text,
                        values=values,
                        repeat=k,
                        out=str(out / "runs" / run_id),
                        plots=plots,
                    )
                )
    return SweepPlan(tuple(points), tuple(axes))


def _label(display: str, values: Mapping[str, Any]) -> str:
    point = " ".join(f"{k}={value_text(v)}" for k, v in values.items())
    return shorten(f"{display} [{point}]" if point else display, 200)


def _check_point(text: str, *, display: str, label: str, robots: dict[str, Robot]) -> Spec:
    """Read a point's TOML like a spec file and check its names against the model."""
    try:
        spec = loads_spec(text, source=display, check_model=False)
        robot = robots.get(spec.model)
        if robot is None:
            robot = robots[spec.model] = load_spec_robot(spec)
        check_against_model(spec, robot.model)
    except SpecError as err:
        message = str(err)
        if message.startswith(f"{display}: "):
            message = message[len(display) + 2 :]
        raise SpecError(f"{label}: {message}") from None
    return spec

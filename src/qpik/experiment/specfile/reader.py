"""The spec reader: TOML text -> :class:`~.schema.Spec`, strict; the one entry point.

:func:`load_spec` checks every key before any tick: unknown keys, wrong types, out-of-range
or non-finite values raise :class:`qpik.SpecError` with the file, the key path and, when a
close name exists, a "did you mean" hint::

    tasks/panda_circle.toml: tasks[0].postion_cost: unknown key; did you mean 'position_cost'?

Names the model must have (frames, joints, keyframes) are checked by :mod:`.checks`. Each
table has its reader module (:mod:`.tasks_table`, :mod:`.limits_table`,
:mod:`.physics_table`, :mod:`.acceptance_table`); this module reads the top level, ``[run]``
and ``[solver]`` and hands each table to its reader. The schema is documented for users in
``tasks/README.md``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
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
from ...model.resources import data_dir
from .acceptance_table import read_acceptance
from .checks import check_against_model
from .limits_table import read_limits
from .physics_table import read_physics, read_video
from .schema import (
    Criteria,
    Mode,
    Spec,
    one_line,
    run_length_problem,
    substeps_problem,
)
from .tasks_table import read_tasks
from .values import (
    _MISSING,
    _check,
    _Ctx,
    _describe,
    _number,
    _string,
    _Table,
)
from .walk_table import read_walk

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
    tasks = read_tasks(ctx, top.raw("tasks"))
    walk, tasks = read_walk(ctx, top.raw("walk", None), tasks)
    limits = read_limits(ctx, top.raw("limits", {}))
    physics = read_physics(ctx, top.raw("physics", {}))
    if physics.timestep is not None:
        problem = substeps_problem(1.0 / rate, physics.timestep)
        if problem is not None:
            raise ctx.error("physics.timestep", problem)
    video = read_video(ctx, top.raw("video", {}))
    acceptance, by_mode = read_acceptance(ctx, top.raw("acceptance", {}), tasks)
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
) -> tuple[str, dict[str, Any], float | None, tuple[float, float] | None]:
    t = _Table(ctx, "solver", data, ("name", "damping", "settings", "singularity_damping"))
    name = resolve_solver(t.string("name", "native"), error=lambda m: ctx.error("solver.name", m))
    damping = t.number("damping", None, "solver.damping")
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

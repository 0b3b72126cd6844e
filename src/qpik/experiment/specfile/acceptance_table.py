"""The ``[acceptance]`` table of a spec (and its per-mode tables): the criteria a run is
judged by, read strictly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from ..._errors import (
    did_you_mean,
    listing,
)
from .schema import (
    Criteria,
    Mode,
    TaskSpec,
)
from .values import (
    _MISSING,
    _Ctx,
    _describe,
    _join,
    _number,
    _Table,
)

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
    "max_peak_acceleration",
    "pelvis_height",
    "max_foot_slip",
    "min_support_margin",
    "max_instability_warnings",
    "max_nonfinite_ticks",
    "min_base_height_ratio",
    "max_base_tilt",
    "max_non_ok_fraction",
    "min_cop_inside_fraction",
)


def read_acceptance(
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
        "max_instability_warnings",
        "max_nonfinite_ticks",
    ):
        if t.has(key):
            values[key] = t.integer(key, _MISSING, "acceptance.count")
    if t.has("max_sign_changes_per_s"):
        values["max_sign_changes_per_s"] = float(
            t.number("max_sign_changes_per_s", _MISSING, "acceptance.sign_changes")
        )
    if t.has("max_peak_acceleration"):
        values["max_peak_acceleration"] = float(
            t.number("max_peak_acceleration", _MISSING, "acceptance.peak_acceleration")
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
    for key, entry in (
        ("min_base_height_ratio", "acceptance.base_height_ratio"),
        ("max_base_tilt", "acceptance.tilt_deg"),
        ("max_non_ok_fraction", "acceptance.fraction"),
        ("min_cop_inside_fraction", "acceptance.fraction"),
    ):
        if t.has(key):
            values[key] = float(t.number(key, _MISSING, entry))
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

"""DH tables in TOML (the layout is documented in docs/kinematics.md).

```toml
name = "panda"               # optional, the arm's (and the MJCF model's) name
convention = "modified"      # "standard" (distal) or "modified" (Craig)
angle_unit = "rad"           # optional: "rad" (default) or "deg" for alpha, theta,
                             #   revolute limits and rpy
[base]                       # optional T_world_base
xyz = [0.0, 0.0, 0.0]        # [m]
rpy = [0.0, 0.0, 0.0]        # roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll))
[tool]                       # optional T_flange_tool, same keys
xyz = [0.0, 0.0, 0.107]

[[joints]]                   # one table per row, base outwards
name = "joint1"              # optional (default joint<i>)
type = "revolute"            # optional: "revolute" (default) or "prismatic"
a = 0.0                      # [m]
alpha = 0.0                  # [angle_unit]
d = 0.333                    # [m]
theta = 0.0                  # optional offset [angle_unit]
limits = [-2.8973, 2.8973]   # optional [angle_unit] (revolute) or [m] (prismatic)
```
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._errors import InvalidInput, did_you_mean, shown
from ..model.resources import data_dir
from ._dh import Convention, DHLink, DHTable, JointType, parse_enum, transform_from_xyz_rpy

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

_TOP = ("name", "convention", "angle_unit", "base", "tool", "joints")
_JOINT = ("name", "type", "a", "alpha", "d", "theta", "limits")
_POSE = ("xyz", "rpy")
_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}


class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> InvalidInput:
        where = f"{self.source}: {key}: " if key else f"{self.source}: "
        return InvalidInput(where + problem)

    def keys(self, table: Mapping[str, Any], key: str, allowed: tuple[str, ...]) -> None:
        for k in table:
            if k not in allowed:
                hint = did_you_mean(k, allowed)
                raise self.fail(
                    f"{key}.{k}" if key else k,
                    f"unknown key{hint} Allowed: {', '.join(allowed)}",
                )

    def table(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a table, got {shown(value)}")
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {shown(value)}")
        if not math.isfinite(value):
            raise self.fail(key, f"{value!r} is not finite")
        return float(value)

    def vector(self, value: Any, key: str, size: int) -> list[float]:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(key, f"expected a list of {size} numbers, got {shown(value)}")
        return [self.number(v, f"{key}[{i}]") for i, v in enumerate(value)]

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {shown(value)}")
        return value


def dh_table_from_dict(data: Mapping[str, Any], *, source: str = "<DH table>") -> DHTable:
    """A :class:`DHTable` from a mapping with the TOML layout (module doc).

    Raises:
        InvalidInput: Unknown keys (with a "did you mean" hint), wrong types, non-finite
            numbers, no joints, an unknown joint type or convention; the message names
            ``source`` and the key path.
    """
    r = _Reader(source)
    data = r.table(data, "")
    r.keys(data, "", _TOP)
    unit_name = r.string(data.get("angle_unit", "rad"), "angle_unit")
    if unit_name not in _UNITS:
        raise r.fail("angle_unit", f"{unit_name!r} is not one of {', '.join(_UNITS)}")
    unit = _UNITS[unit_name]
    try:
        convention = parse_enum(Convention, data.get("convention", "standard"), "DH convention")
    except InvalidInput as err:
        raise r.fail("convention", str(err)) from None

    def pose(key: str) -> Any:
        table = r.table(data.get(key, {}), key)
        r.keys(table, key, _POSE)
        xyz = r.vector(table.get("xyz", [0.0, 0.0, 0.0]), f"{key}.xyz", 3)
        rpy = r.vector(table.get("rpy", [0.0, 0.0, 0.0]), f"{key}.rpy", 3)
        return transform_from_xyz_rpy(xyz, [v * unit for v in rpy])

    rows = data.get("joints", [])
    if not isinstance(rows, list):
        raise r.fail("joints", f"expected an array of tables ([[joints]]), got {shown(rows)}")
    if not rows:
        raise r.fail("joints", "the DH table is empty: give at least one [[joints]] row")
    links = []
    for i, row in enumerate(rows):
        key = f"joints[{i}]"
        row = r.table(row, key)
        r.keys(row, key, _JOINT)
        for required in ("a", "alpha", "d"):
            if required not in row:
                raise r.fail(f"{key}.{required}", "missing (a, alpha and d are required)")
        try:
            jt = parse_enum(JointType, row.get("type", "revolute"), "joint type")
        except InvalidInput as err:
            raise r.fail(f"{key}.type", str(err)) from None
        lower = upper = None
        if "limits" in row:
            lo, hi = r.vector(row["limits"], f"{key}.limits", 2)
            scale = unit if jt is JointType.REVOLUTE else 1.0
            lower, upper = lo * scale, hi * scale
        links.append(
            DHLink(
                a=r.number(row["a"], f"{key}.a"),
                alpha=r.number(row["alpha"], f"{key}.alpha") * unit,
                d=r.number(row["d"], f"{key}.d"),
                theta=r.number(row.get("theta", 0.0), f"{key}.theta") * unit,
                joint_type=jt,
                name=r.string(row.get("name", ""), f"{key}.name"),
                lower=lower,
                upper=upper,
            )
        )
    name = r.string(data.get("name", Path(source).stem or "dh_arm"), "name")
    try:
        return DHTable(tuple(links), convention, pose("base"), pose("tool"), name)
    except InvalidInput as err:
        raise r.fail("", str(err)) from None


SHIPPED_TABLE = "dh.toml"
"""File name of a shipped model's DH table (``models/<name>/dh.toml``)."""


def shipped_dh_tables() -> list[str]:
    """Names of the shipped models that have a DH table, sorted."""
    root = data_dir("models")
    return sorted(p.name for p in root.iterdir() if (p / SHIPPED_TABLE).is_file())


def load_dh_table(name_or_path: str | os.PathLike[str]) -> DHTable:
    """Read a DH table: a shipped one by model name (``"panda"``, ``"ur5e"``; see
    :func:`shipped_dh_tables`) or any TOML file by path (layout: module doc,
    docs/kinematics.md). Strings with a path separator or ending in ``.toml`` are paths.

    Raises:
        InvalidInput: The file is missing, not TOML, or invalid (the message names the file
            and the key path), or no shipped model of that name has a table.
    """
    text = os.fspath(name_or_path)
    is_name = not isinstance(name_or_path, os.PathLike) and not text.lower().endswith(".toml")
    if is_name and "/" not in text and os.sep not in text:
        names = shipped_dh_tables()
        if text not in names:
            raise InvalidInput(
                f"no shipped DH table {text!r}{did_you_mean(text, names) or '.'} "
                f"Shipped tables: {', '.join(names)}; pass a path for your own"
            )
        name_or_path = data_dir("models") / text / SHIPPED_TABLE
    path = Path(name_or_path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError as err:
        raise InvalidInput(f"DH table file {str(path)!r} does not exist") from err
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise InvalidInput(f"{path}: cannot read the DH table: {err}") from err
    return dh_table_from_dict(data, source=str(path))


def loads_dh_table(text: str, *, source: str = "<string>") -> DHTable:
    """Read a DH table from TOML text (see :func:`load_dh_table`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InvalidInput(f"{source}: cannot read the DH table: {err}") from err
    return dh_table_from_dict(data, source=source)

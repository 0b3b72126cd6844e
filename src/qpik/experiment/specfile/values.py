"""Reading typed TOML values for the spec reader: a table that rejects unknown keys up
front, then strings, numbers (checked against the schema's one range table), vectors and
names, each error naming the file and the key path."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from ..._errors import SpecError, did_you_mean, listing, shown
from .schema import Cost, check_number, describe, one_line


class _Ctx:
    def __init__(self, file: str) -> None:
        self.file = file

    def error(self, path: str, message: str) -> SpecError:
        where = f"{path}: " if path else ""
        return SpecError(f"{self.file}: {where}{one_line(message)}")


_MISSING: Any = object()


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    key = key if len(key) <= 40 else key[:39] + f"…({len(key)} characters)"
    return f"{path}.{key}" if path else key


_describe = describe


class _Table:
    """A TOML table being read: rejects unknown keys up front, then reads typed values."""

    def __init__(
        self,
        ctx: _Ctx,
        path: str,
        data: Any,
        allowed: Iterable[str],
        *,
        required: Iterable[str] = (),
        what: str = "",
    ) -> None:
        if not isinstance(data, dict):
            raise ctx.error(path, f"expected a table, got {_describe(data)}")
        self.ctx = ctx
        self.path = path
        self.data = data
        allowed = list(allowed)
        for key in data:
            if key not in allowed:
                hint = did_you_mean(key, allowed)
                extra = hint or f" ({what or 'allowed keys'}: {listing(allowed, 12)})"
                raise ctx.error(_join(path, key), f"unknown key{extra}")
        for key in required:
            if key not in data:
                raise ctx.error(_join(path, key), "missing required key")

    def has(self, key: str) -> bool:
        return key in self.data

    def at(self, key: str) -> str:
        return _join(self.path, key)

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise self.ctx.error(self.at(key), "missing required key")
        return default

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str] = ()) -> Any:
        value = self.raw(key, default)
        if value is default and key not in self.data:
            return value
        return _string(self.ctx, self.at(key), value, choices=choices)

    def number(self, key: str, default: Any, entry: str) -> Any:
        """The number at ``key``, checked against ``RANGES[entry]``."""
        value = self.raw(key, default)
        if key not in self.data:
            return value
        return _number(self.ctx, self.at(key), value, entry)

    def integer(self, key: str, default: Any, entry: str) -> Any:
        """The integer at ``key``, checked against ``RANGES[entry]`` (an integer range)."""
        value = self.raw(key, default)
        if key not in self.data:
            return value
        _check(self.ctx, self.at(key), value, entry)
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> Any:
        value = self.raw(key, default)
        if key not in self.data:
            return value
        if not isinstance(value, bool):
            raise self.ctx.error(
                self.at(key), f"expected a boolean (true/false), got {_describe(value)}"
            )
        return value

    def vector(self, key: str, default: Any, entry: str, *, n: int = 3) -> Any:
        value = self.raw(key, default)
        if key not in self.data:
            return value
        return _vector(self.ctx, self.at(key), value, entry, n=n)

    def cost(self, key: str, default: Any, *, sizes: Sequence[int] | None) -> Cost:
        """A non-negative scalar or a vector of one of ``sizes`` (None: any length)."""
        value = self.raw(key, default)
        if key not in self.data:
            return value
        if isinstance(value, list):
            if sizes is not None and len(value) not in sizes:
                shapes = " or ".join(str(s) for s in sizes)
                raise self.ctx.error(
                    self.at(key),
                    f"expected a number or an array of length {shapes}, "
                    f"got an array of length {len(value)}",
                )
            if not value:
                raise self.ctx.error(self.at(key), "expected a number or a non-empty array")
            return _vector(self.ctx, self.at(key), value, "task.cost", n=len(value))
        return float(_number(self.ctx, self.at(key), value, "task.cost"))


def _string(ctx: _Ctx, path: str, value: Any, *, choices: Sequence[str] = ()) -> str:
    if not isinstance(value, str):
        raise ctx.error(path, f"expected a string, got {_describe(value)}")
    if choices and value not in choices:
        hint = did_you_mean(value, choices)
        raise ctx.error(
            path, f"unknown value {shown(value)}{hint or ''} (choose from {listing(choices)})"
        )
    return value


def _check(ctx: _Ctx, path: str, value: Any, entry: str) -> None:
    problem = check_number(entry, value)
    if problem is not None:
        raise ctx.error(path, problem)


def _number(ctx: _Ctx, path: str, value: Any, entry: str) -> float:
    """``value`` as a float, checked against the schema's range ``RANGES[entry]``."""
    _check(ctx, path, value, entry)
    return float(value)


def _vector(ctx: _Ctx, path: str, value: Any, entry: str, *, n: int) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise ctx.error(path, f"expected an array of {n} numbers, got {_describe(value)}")
    if len(value) != n:
        raise ctx.error(path, f"expected an array of {n} numbers, got {len(value)}")
    return tuple(_number(ctx, _join(path, i), v, entry) for i, v in enumerate(value))


def _names(ctx: _Ctx, path: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise ctx.error(path, f"expected an array of names, got {_describe(value)}")
    return tuple(_string(ctx, _join(path, i), v) for i, v in enumerate(value))

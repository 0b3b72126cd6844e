"""The ``[physics]`` and ``[video]`` tables of a spec: how a physics run is simulated and
how a run is filmed, read strictly.
"""

from __future__ import annotations

from typing import Any

from .schema import (
    PhysicsSpec,
    VideoSpec,
)
from .values import (
    _Ctx,
    _describe,
    _join,
    _number,
    _Table,
)

_PHYSICS_KEYS = (
    "timestep",
    "gravity_compensation",
    "velocity_feedforward",
    "scene",
    "floor",
    "kp",
    "kd",
    "bandwidth",
    "damping_ratio",
)


def read_physics(ctx: _Ctx, data: Any) -> PhysicsSpec:
    t = _Table(ctx, "physics", data, _PHYSICS_KEYS)
    scene = t.string("scene", None)
    floor = t.boolean("floor", False)
    if scene is not None and floor:
        raise ctx.error(
            t.at("floor"), "give either scene (a file with a floor) or floor = true, not both"
        )
    return PhysicsSpec(
        timestep=t.number("timestep", None, "physics.timestep"),
        gravity_compensation=t.boolean("gravity_compensation", None),
        velocity_feedforward=t.boolean("velocity_feedforward", True),
        scene=scene,
        floor=floor,
        kp=_gain(ctx, t, "kp"),
        kd=_gain(ctx, t, "kd"),
        bandwidth=t.number("bandwidth", None, "physics.bandwidth"),
        damping_ratio=t.number("damping_ratio", None, "physics.damping_ratio"),
    )


def _gain(ctx: _Ctx, t: _Table, key: str) -> float | dict[str, float] | None:
    """A PD gain: one number, or a table joint name -> number (checked against the model
    when the plant is built)."""
    if not t.has(key):
        return None
    raw = t.raw(key)
    entry = f"physics.{key}"
    if isinstance(raw, dict):
        return {str(j): _number(ctx, _join(t.at(key), j), v, entry) for j, v in raw.items()}
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return _number(ctx, t.at(key), raw, entry)
    raise ctx.error(
        t.at(key), f"expected a number or a table of joint = number, got {_describe(raw)}"
    )


def read_video(ctx: _Ctx, data: Any) -> VideoSpec:
    t = _Table(ctx, "video", data, ("fps", "width", "height"))
    width = t.integer("width", 640, "video.size")
    height = t.integer("height", 480, "video.size")
    return VideoSpec(fps=t.number("fps", 30.0, "video.fps"), width=width, height=height)

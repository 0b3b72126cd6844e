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
    _Table,
)


def read_physics(ctx: _Ctx, data: Any) -> PhysicsSpec:
    t = _Table(ctx, "physics", data, ("timestep", "gravity_compensation", "velocity_feedforward"))
    return PhysicsSpec(
        timestep=t.number("timestep", None, "physics.timestep"),
        gravity_compensation=t.boolean("gravity_compensation", False),
        velocity_feedforward=t.boolean("velocity_feedforward", True),
    )


def read_video(ctx: _Ctx, data: Any) -> VideoSpec:
    t = _Table(ctx, "video", data, ("fps", "width", "height"))
    width = t.integer("width", 640, "video.size")
    height = t.integer("height", 480, "video.size")
    return VideoSpec(fps=t.number("fps", 30.0, "video.fps"), width=width, height=height)

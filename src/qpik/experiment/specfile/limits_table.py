"""The ``[limits]`` table of a spec: position, velocity, free-joint, acceleration,
collision and support-polygon limits, read strictly.
"""

from __future__ import annotations

from typing import Any

from .schema import (
    AccelerationLimitSpec,
    CollisionLimitSpec,
    ConfigurationLimitSpec,
    FreeJointLimitSpec,
    LimitsSpec,
    SupportPolygonSpec,
    VelocityLimitSpec,
)
from .tasks_table import joint_table
from .values import (
    _Ctx,
    _describe,
    _names,
    _Table,
)


def read_limits(ctx: _Ctx, data: Any) -> LimitsSpec:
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
            joints = joint_table(ctx, sub, "joints", "limits.velocity.joints")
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
            acc_joints = joint_table(ctx, sub, "joints", "limits.acceleration")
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

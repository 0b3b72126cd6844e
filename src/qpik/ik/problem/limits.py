"""Limits: qpik's safe default set, built from mink's limit classes.

qpik uses mink's limits unchanged (``mink.ConfigurationLimit``, ``mink.VelocityLimit``,
``mink.FreeJointVelocityLimit``, ``mink.CollisionAvoidanceLimit``, or any user
``mink.Limit``). The QP assembly recognises the box-shaped ones and passes them to the
backend as variable bounds; every other limit becomes inequality rows.

A limit may instead bound the velocity from the previous tick's command (an acceleration
limit, for example): it implements :class:`CommandBoundLimit`, and the assembly then
intersects the velocity box with its bounds each tick (no shipped limit does yet).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import mink
import mujoco
import numpy as np

from ..._errors import InvalidInput

_log = logging.getLogger("qpik")


@runtime_checkable
class CommandBoundLimit(Protocol):
    """A limit that bounds ``v`` from the previous command.

    ``command_bounds(v_prev, dt)`` returns ``(lower, upper)`` (nv,) velocity bounds
    [rad/s or m/s] for this tick given the previous tick's command ``v_prev`` (nv,) and
    the period ``dt`` [s]; ``-inf`` / ``inf`` where a dof is not bounded."""

    def command_bounds(self, v_prev: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) velocity bounds (nv,) for this tick."""
        ...


def command_bounds_of(limit: Any) -> Any:
    """``limit.command_bounds`` when ``limit`` is a :class:`CommandBoundLimit`, else None."""
    return limit.command_bounds if isinstance(limit, CommandBoundLimit) else None


DEFAULT_HINGE_VELOCITY = math.pi
"""Velocity limit [rad/s] used for a hinge joint whose robot has no metadata."""
DEFAULT_SLIDE_VELOCITY = 1.0
"""Velocity limit [m/s] used for a slide joint whose robot has no metadata."""
DEFAULT_FREE_JOINT_VELOCITY = (1.0, 3.0)
"""(linear [m/s], angular [rad/s]) bound on a floating base when the metadata has none."""


def joint_velocity_limits(
    model: mujoco.MjModel, velocity_limits: Mapping[str, float] | None
) -> dict[str, float]:
    """Velocity limit per hinge and slide joint of ``model``.

    Args:
        model: The MuJoCo model.
        velocity_limits: Joint name -> limit ([rad/s] hinge, [m/s] slide), usually from
            the robot's metadata. Joints missing from it get ``DEFAULT_HINGE_VELOCITY`` or
            ``DEFAULT_SLIDE_VELOCITY`` (logged once).

    Returns:
        Joint name -> positive finite limit, for every named hinge and slide joint.
    """
    given = dict(velocity_limits or {})
    out: dict[str, float] = {}
    defaulted: list[str] = []
    for jid in range(model.njnt):
        jtype = int(model.jnt_type[jid])
        if jtype not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        name = model.joint(jid).name
        if not name:
            continue
        if name in given:
            value = float(given.pop(name))
        else:
            value = (
                DEFAULT_HINGE_VELOCITY
                if jtype == int(mujoco.mjtJoint.mjJNT_HINGE)
                else DEFAULT_SLIDE_VELOCITY
            )
            defaulted.append(name)
        if not (math.isfinite(value) and value > 0.0):
            raise InvalidInput(
                f"velocity limit of joint {name!r} must be positive and finite, got {value}"
            )
        out[name] = value
    if given:
        raise InvalidInput(
            f"velocity limits name joints the model lacks (or that are not hinge/slide): "
            f"{sorted(given)}"
        )
    if defaulted:
        _log.info(
            "no velocity limit given for %d joint(s) (%s...); using %.3g rad/s (hinge) / "
            "%.3g m/s (slide)",
            len(defaulted),
            ", ".join(defaulted[:3]),
            DEFAULT_HINGE_VELOCITY,
            DEFAULT_SLIDE_VELOCITY,
        )
    return out


def _ball_velocity_limits(model: mujoco.MjModel, given: dict[str, float]) -> dict[str, Any]:
    """Angular velocity limit (3,) [rad/s] of every named ball joint; removes the ball
    joints' entries from ``given``. Without it, a limited ball joint's cone row (a
    first-order linearization, undefined at the identity) lets one tick jump past the cone.
    """
    out: dict[str, Any] = {}
    for jid in range(model.njnt):
        if int(model.jnt_type[jid]) != int(mujoco.mjtJoint.mjJNT_BALL):
            continue
        name = model.joint(jid).name
        if not name:
            continue
        value = float(given.pop(name, DEFAULT_HINGE_VELOCITY))
        if not (math.isfinite(value) and value > 0.0):
            raise InvalidInput(
                f"velocity limit of ball joint {name!r} must be positive and finite, got {value}"
            )
        out[name] = np.full(3, value)
    return out


def default_limits(
    model: mujoco.MjModel,
    *,
    velocity_limits: Mapping[str, float] | None = None,
    free_joint_velocity_limit: tuple[float, float] | None = None,
) -> list[mink.Limit]:
    """qpik's safe default limit set.

    Joint position limits (``mink.ConfigurationLimit``), joint velocity limits
    (``mink.VelocityLimit``; per angular component for ball joints) and, when the model
    has exactly one free joint, a floating-base velocity bound
    (``mink.FreeJointVelocityLimit``).

    Args:
        model: The MuJoCo model.
        velocity_limits: Joint name -> limit in [rad/s] or [m/s] (robot metadata).
        free_joint_velocity_limit: (linear [m/s], angular [rad/s]) for the floating base.

    Returns:
        The list of mink limits.
    """
    limits: list[mink.Limit] = [mink.ConfigurationLimit(model)]
    given = dict(velocity_limits or {})
    ball = _ball_velocity_limits(model, given)
    vel: dict[str, Any] = dict(joint_velocity_limits(model, given))
    vel.update(ball)
    if vel:
        limits.append(mink.VelocityLimit(model, vel))
    n_free = int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE))
    if n_free == 1:
        lin, ang = free_joint_velocity_limit or DEFAULT_FREE_JOINT_VELOCITY
        limits.append(
            mink.FreeJointVelocityLimit(model, max_linear_velocity=lin, max_angular_velocity=ang)
        )
    elif n_free > 1:
        _log.warning("model has %d free joints: no default floating-base velocity limit", n_free)
    return limits


def robot_limit_facts(robot_or_model: Any) -> tuple[dict[str, float] | None, Any]:
    """(velocity_limits, free_joint_velocity_limit) of a ``qpik.Robot``, or (None, None)."""
    return (
        getattr(robot_or_model, "velocity_limits", None) or None,
        getattr(robot_or_model, "free_joint_velocity_limit", None),
    )

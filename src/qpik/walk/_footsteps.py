"""Footsteps from a walking command: straight, turning and sideways."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from qpik._errors import InvalidInput
from qpik.walk._geometry import Array, rotation_2d, wrap_angle

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")


def other_side(side: Side) -> Side:
    """The other foot's side."""
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class Footstep:
    """One foot placement on flat ground.

    Attributes:
        side: ``"left"`` or ``"right"``.
        position: (2,) sole centre in the world plane [m].
        yaw: heading of the sole's length axis [rad].
    """

    side: Side
    position: Array
    yaw: float

    def transform(self) -> Array:
        """The (3, 3) planar homogeneous transform ``T_world_foot``."""
        T = np.eye(3)
        T[:2, :2] = rotation_2d(self.yaw)
        T[:2, 2] = self.position
        return T

    def in_frame_of(self, other: Footstep) -> tuple[Array, float]:
        """This foot's (2,) position [m] and yaw [rad] in ``other``'s frame."""
        rel = rotation_2d(other.yaw).T @ (self.position - other.position)
        return rel, wrap_angle(self.yaw - other.yaw)


@dataclass(frozen=True)
class FootstepPlan:
    """The feet's start and the landings of a walk, in order.

    Attributes:
        initial: the two feet before the first step, ``{"left": ..., "right": ...}``.
        steps: the landings in walking order, alternating sides; the last one brings the
            trailing foot alongside the other (the closing step) when the plan was made
            with ``close=True``.
        width: lateral distance [m] between the two feet's centres when side by side.
    """

    initial: dict[Side, Footstep]
    steps: tuple[Footstep, ...]
    width: float

    @property
    def first_side(self) -> Side:
        """The side of the first foot to move."""
        return self.steps[0].side if self.steps else "left"

    def final(self) -> dict[Side, Footstep]:
        """The two feet after the last step."""
        feet = dict(self.initial)
        for s in self.steps:
            feet[s.side] = s
        return feet

    def heading(self) -> float:
        """The walking frame's heading after the last step [rad] (the mean of the two final
        feet's yaws, unwrapped over the plan so turns beyond 180 degrees count)."""
        yaw = {side: self.initial[side].yaw for side in SIDES}
        for s in self.steps:
            yaw[s.side] = yaw[s.side] + wrap_angle(s.yaw - yaw[s.side])
        return 0.5 * (yaw["left"] + yaw["right"])

    def previous(self, index: int) -> Footstep:
        """Where the foot of ``steps[index]`` stood before that step."""
        side = self.steps[index].side
        for s in reversed(self.steps[:index]):
            if s.side == side:
                return s
        return self.initial[side]

    def stance(self, index: int) -> Footstep:
        """The support foot during ``steps[index]`` (the other foot's last placement)."""
        side = other_side(self.steps[index].side)
        for s in reversed(self.steps[:index]):
            if s.side == side:
                return s
        return self.initial[side]


def plan_footsteps(
    *,
    steps: int,
    step_length: float,
    width: float,
    turn: float = 0.0,
    lateral: float = 0.0,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    first: Side | Literal["auto"] = "auto",
    close: bool = True,
    max_reach: float | None = None,
    min_width: float | None = None,
) -> FootstepPlan:
    """Footsteps for ``steps`` steps of a walking command.

    A walking frame starts at ``start`` with the feet at ``+-width/2`` on its y axis. Each
    step moves it along a chord of a circular arc: a rotation by ``turn/2``, a translation
    by ``(step_length, lateral)`` in the rotated frame, a rotation by ``turn/2``; the moving
    foot lands at ``+-width/2`` in the new frame, so after ``n`` steps the frame's heading
    is ``n * turn`` and both feet point along it once the closing step has brought the
    trailing foot alongside. Sides alternate.

    Args:
        steps: number of advancing steps (>= 1); the closing step comes on top.
        step_length: forward motion of the walking frame per step [m] (negative: backwards).
        width: lateral distance between the feet's centres [m] (> 0).
        turn: heading change per step [rad] (positive: to the left).
        lateral: sideways motion of the walking frame per step [m] (positive: to the left).
        start: the walking frame's start ``(x [m], y [m], yaw [rad])``.
        first: the first foot to move; ``"auto"`` picks the foot on the side of the
            motion (left for a leftward or left-turning command), so feet never cross.
        close: add the closing step.
        max_reach: if given, the largest distance [m] between the support foot's centre and
            the landing foot's centre; a longer step raises :class:`~qpik.InvalidInput`.
        min_width: if given, the smallest lateral distance [m] from the support foot to the
            landing foot, measured in the support foot's frame on the landing foot's own
            side; a step that would cross or bump the feet raises.

    Returns:
        The :class:`FootstepPlan`.

    Raises:
        InvalidInput: a non-finite or out-of-range argument, a step beyond ``max_reach``
            or feet closer than ``min_width``.
    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise InvalidInput(f"steps must be an integer >= 1, got {steps!r}")
    values = {"step_length": step_length, "width": width, "turn": turn, "lateral": lateral}
    for name, value in values.items():
        if not math.isfinite(value):
            raise InvalidInput(f"{name} must be finite, got {value!r}")
    if not width > 0.0:
        raise InvalidInput(f"width must be > 0 [m], got {width!r}")
    if abs(turn) >= math.pi / 2:
        raise InvalidInput(f"turn must be within +-90 degrees per step, got {math.degrees(turn)}")
    if len(start) != 3 or not all(math.isfinite(v) for v in start):
        raise InvalidInput(f"start must be three finite numbers (x, y, yaw), got {start!r}")
    for name, bound in (("max_reach", max_reach), ("min_width", min_width)):
        if bound is not None and not (math.isfinite(bound) and bound > 0.0):
            raise InvalidInput(f"{name} must be a positive length [m], got {bound!r}")
    if first == "auto":
        first = "right" if (lateral < 0.0 or (lateral == 0.0 and turn < 0.0)) else "left"
    elif first not in SIDES:
        raise InvalidInput(f"first must be 'left', 'right' or 'auto', got {first!r}")

    def foot(frame: Array, side: Side) -> Footstep:
        offset = width / 2 if side == "left" else -width / 2
        pos = frame[:2, 2] + frame[:2, :2] @ np.array([0.0, offset])
        return Footstep(side, pos, float(math.atan2(frame[1, 0], frame[0, 0])))

    def planar(x: float, y: float, yaw: float) -> Array:
        T = np.eye(3)
        T[:2, :2] = rotation_2d(yaw)
        T[:2, 2] = (x, y)
        return T

    frame = planar(*start)
    initial = {side: foot(frame, side) for side in SIDES}
    half_turn = planar(0.0, 0.0, turn / 2)
    move = half_turn @ planar(step_length, lateral, 0.0) @ half_turn
    landings: list[Footstep] = []
    side = first
    for _ in range(steps):
        frame = frame @ move
        landings.append(foot(frame, side))
        side = other_side(side)
    if close:
        landings.append(foot(frame, side))
    plan = FootstepPlan(initial=initial, steps=tuple(landings), width=float(width))
    for i, s in enumerate(plan.steps):
        stance = plan.stance(i)
        rel, _ = s.in_frame_of(stance)
        reach = float(np.hypot(*rel))
        if max_reach is not None and reach > max_reach:
            raise InvalidInput(
                f"step {i + 1} ({s.side} foot) lands {reach:.4f} m from the support foot, "
                f"beyond the reach of {max_reach:.4f} m"
            )
        side_sign = 1.0 if s.side == "left" else -1.0
        if min_width is not None and side_sign * rel[1] < min_width:
            raise InvalidInput(
                f"step {i + 1} ({s.side} foot) lands {side_sign * rel[1]:.4f} m beside the "
                f"support foot, less than min_width = {min_width:.4f} m (the feet would "
                "cross or collide; lower lateral or turn, or widen the stance)"
            )
    return plan

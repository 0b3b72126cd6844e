"""Contacts: a frame held where it touches the world, as an exact constraint.

A :class:`Contact` is a ``mink.Task`` meant for ``Controller(constraints=[...])``: while
it is active its frame's pose (6 rows) or, for a point contact, its position (3 rows) is
held at the *anchor*, the pose the frame had when the contact became active. The rows are
the equality ``J v = -gain e / dt`` of every exact constraint, so the held pose is not
traded against the other tasks (and, if they cannot all hold, the controller's graded
relaxation reports it).

Releasing a contact (``contact.active = False``) keeps its rows in the QP (the layout of
the equality block never changes while running) but makes them ``0 v = 0``: the frame is
then free, and a frame task on it can move it. Re-activating anchors the contact where the
frame is at the next tick, so neither edge asks for a jump: the held pose is the current
one, and the commanded velocity is bounded by the velocity limits on every tick.

The sole (``sole=(length, width)``, centred on the frame in its x-y plane) is what
:class:`qpik.SupportPolygonLimit` adds to the support polygon; a point contact adds its
frame's origin.
"""

from __future__ import annotations

import math
from typing import Any

import mink
import mujoco
import numpy as np

from ..._errors import InvalidInput
from ...model.frames import kind_info, resolve_frame


def _sole(value: Any) -> tuple[float, float]:
    try:
        length, width = (float(x) for x in value)
    except (TypeError, ValueError):
        raise InvalidInput(f"Contact sole must be (length, width) in [m], got {value!r}") from None
    for name, x in (("length", length), ("width", width)):
        if not (math.isfinite(x) and x > 0.0):
            raise InvalidInput(f"Contact sole {name} must be positive and finite [m], got {x}")
    return length, width


class Contact(mink.Task):
    """A frame in contact with the world, held exactly while active.

    Args:
        frame: Name of the contact frame (a foot's sole-centre site, say).
        frame_type: ``"site"``, ``"body"`` or ``"geom"``.
        sole: (length along the frame's x axis, width along its y axis) [m] of the
            rectangular sole centred on the frame; None for no sole (the support polygon
            then uses the frame's origin).
        point: A point contact: only the position (3 rows) is held, the orientation is
            free; it cannot have a sole.
        gain: Fraction of the drift from the anchor closed per tick, in [0, 1].
        active: Start active (held) or released.

    The frame name is checked against the model when a controller is built with the
    contact (:class:`qpik.FrameNotFound` listing the frames of that kind).
    """

    def __init__(
        self,
        frame: str,
        *,
        frame_type: str = "site",
        sole: tuple[float, float] | None = None,
        point: bool = False,
        gain: float = 1.0,
        active: bool = True,
    ) -> None:
        if not isinstance(frame, str) or not frame:
            raise InvalidInput(f"Contact frame must be a non-empty name, got {frame!r}")
        kind_info(frame_type)  # FrameNotFound for an unknown kind
        gain = float(gain)
        if not (math.isfinite(gain) and 0.0 <= gain <= 1.0):
            raise InvalidInput(f"Contact gain must be in [0, 1], got {gain}")
        if point and sole is not None:
            raise InvalidInput("a point contact has no sole: give sole=None with point=True")
        self.point = bool(point)
        self.sole: tuple[float, float] | None = None if sole is None else _sole(sole)
        k = 3 if self.point else 6
        super().__init__(cost=np.ones(k), gain=gain, lm_damping=0.0)
        self.k = k
        self.frame_name = frame
        self.frame_type = frame_type
        self._active = bool(active)
        half_l, half_w = (
            (0.0, 0.0) if self.sole is None else (0.5 * self.sole[0], 0.5 * self.sole[1])
        )
        self._corners = np.array(
            [
                [half_l, half_w, 0.0],
                [-half_l, half_w, 0.0],
                [-half_l, -half_w, 0.0],
                [half_l, -half_w, 0.0],
            ]
        )
        self._anchor: mink.SE3 | None = None
        self._frame_id: tuple[mujoco.MjModel, int] | None = None
        self._pose = mink.FrameTask(
            frame, frame_type, position_cost=1.0, orientation_cost=1.0, gain=1.0
        )

    # ------------------------------------------------------------------ state

    @property
    def active(self) -> bool:
        """The contact is held. Setting it True (from False) anchors the contact at the
        frame's pose of the next evaluation; False releases the frame."""
        return self._active

    @active.setter
    def active(self, value: bool) -> None:
        value = bool(value)
        if value and not self._active:
            self._anchor = None
        self._active = value

    @property
    def anchor(self) -> mink.SE3 | None:
        """``T_world_anchor``: the held pose (None until the first evaluation after
        activation)."""
        return self._anchor

    def set_anchor(self, T_world_anchor: mink.SE3 | None) -> None:
        """Hold the contact at ``T_world_anchor`` (None: where the frame is next)."""
        if T_world_anchor is not None and not isinstance(T_world_anchor, mink.SE3):
            raise InvalidInput(
                f"Contact anchor must be a mink.SE3, got {type(T_world_anchor).__name__}"
            )
        self._anchor = T_world_anchor

    def sole_points(self, configuration: mink.Configuration) -> np.ndarray:
        """World (x, y) of the sole's corners (4, 2), or of the frame's origin (1, 2)."""
        model, data = configuration.model, configuration.data
        cached = self._frame_id
        if cached is None or cached[0] is not model:  # named lookups are slow: once per model
            fid = resolve_frame(model, self.frame_name, self.frame_type)
            cached = self._frame_id = (model, fid)
        info = kind_info(self.frame_type)
        pos = getattr(data, info.xpos)[cached[1]]
        R = getattr(data, info.xmat)[cached[1]].reshape(3, 3)
        if self.sole is None:
            return pos[:2].reshape(1, 2)
        return (self._corners @ R.T + pos)[:, :2]

    # ------------------------------------------------------------------ rows

    def anchor_pose(self, configuration: mink.Configuration) -> mink.SE3:
        """The held pose ``T_world_anchor``; anchored where the frame is at
        ``configuration`` when not anchored yet (as the first evaluation does)."""
        return self._anchored(configuration)

    def _anchored(self, configuration: mink.Configuration) -> mink.SE3:
        if self._anchor is None:
            self._anchor = configuration.get_transform_frame_to_world(
                self.frame_name, self.frame_type
            )
        return self._anchor

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Drift from the anchor: (6,) mink frame-task error, (3,) world position [m] for a
        point contact; zeros while released."""
        if not self._active:
            return np.zeros(self.k)
        anchor = self._anchored(configuration)
        if self.point:
            T = configuration.get_transform_frame_to_world(self.frame_name, self.frame_type)
            return np.asarray(T.translation() - anchor.translation(), dtype=float)
        self._pose.set_target(anchor)
        return np.asarray(self._pose.compute_error(configuration), dtype=float)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """(k, nv) Jacobian of :meth:`compute_error`; zeros while released."""
        nv = configuration.model.nv
        if not self._active:
            return np.zeros((self.k, nv))
        if self.point:
            return _position_jacobian(configuration, self.frame_name, self.frame_type)
        self._pose.set_target(self._anchored(configuration))
        return np.asarray(self._pose.compute_jacobian(configuration), dtype=float)

    def __repr__(self) -> str:
        what = "point" if self.point else f"sole={self.sole}"
        return (
            f"Contact({self.frame_name!r}, frame_type={self.frame_type!r}, {what}, "
            f"active={self._active})"
        )


def _position_jacobian(
    configuration: mink.Configuration, frame: str, frame_type: str
) -> np.ndarray:
    """(3, nv) world-frame Jacobian of a frame's origin (``mj_jacSite`` and its kin)."""
    model, data = configuration.model, configuration.data
    jacp = np.zeros((3, model.nv))
    kind_info(frame_type).jacobian(model, data, jacp, None, resolve_frame(model, frame, frame_type))
    return jacp

"""Frames: the kinds of MuJoCo objects a task can follow, and finding them by name.

This module is the one owner of frame kinds: their names, MuJoCo object types, counts,
Jacobian functions and pose arrays. Tasks, the QP layer, specs and the robot metadata all
ask it.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco

from .._errors import FrameNotFound


class FrameKind(str, enum.Enum):
    """The kinds of MuJoCo objects a frame task can follow (mink's ``frame_type``)."""

    BODY = "body"
    GEOM = "geom"
    SITE = "site"


@dataclass(frozen=True)
class KindInfo:
    """How MuJoCo stores one frame kind."""

    obj: mujoco.mjtObj
    """MuJoCo object type (for ``mj_name2id``)."""
    count: str
    """``MjModel`` attribute holding the number of such objects."""
    jacobian: Callable[..., Any]
    """``mj_jacBody`` / ``mj_jacGeom`` / ``mj_jacSite``."""
    xpos: str
    """``MjData`` attribute of the world positions (n, 3) [m]."""
    xmat: str
    """``MjData`` attribute of the world rotation matrices (n, 9)."""


KINDS: dict[str, KindInfo] = {
    FrameKind.BODY.value: KindInfo(
        mujoco.mjtObj.mjOBJ_BODY, "nbody", mujoco.mj_jacBody, "xpos", "xmat"
    ),
    FrameKind.GEOM.value: KindInfo(
        mujoco.mjtObj.mjOBJ_GEOM, "ngeom", mujoco.mj_jacGeom, "geom_xpos", "geom_xmat"
    ),
    FrameKind.SITE.value: KindInfo(
        mujoco.mjtObj.mjOBJ_SITE, "nsite", mujoco.mj_jacSite, "site_xpos", "site_xmat"
    ),
}
"""Frame kind name -> how MuJoCo stores it."""

FRAME_KINDS: tuple[str, ...] = tuple(k.value for k in FrameKind)
"""The frame kind names, as mink's ``frame_type`` takes them."""

LOOKUP_ORDER: tuple[str, ...] = (FrameKind.SITE.value, FrameKind.BODY.value, FrameKind.GEOM.value)
"""The order in which a frame named without a kind is looked up (specs)."""


def kind_info(kind: Any) -> KindInfo:
    """The storage facts of frame kind ``kind``; raise :class:`FrameNotFound` if unknown."""
    info = KINDS.get(getattr(kind, "value", kind)) if isinstance(kind, str) else None
    if info is None:
        raise FrameNotFound(str(kind), "frame type", list(KINDS))
    return info


def frame_names(model: mujoco.MjModel, kind: str) -> list[str]:
    """Names of all named frames of ``kind`` ('body', 'geom' or 'site') in ``model``."""
    info = kind_info(kind)
    count = getattr(model, info.count)
    return [n for i in range(count) if (n := mujoco.mj_id2name(model, info.obj, i))]


def resolve_frame(model: mujoco.MjModel, name: str | int, kind: str) -> int:
    """Return the id of frame ``name`` (or id) of type ``kind``, or raise
    :class:`FrameNotFound` listing the frames of that kind."""
    info = kind_info(kind)
    count = getattr(model, info.count)
    if isinstance(name, str):
        fid = mujoco.mj_name2id(model, info.obj, name)
    else:
        fid = int(name) if 0 <= int(name) < count else -1
    if fid < 0:
        raise FrameNotFound(name, kind, frame_names(model, kind))
    return int(fid)


def kinds_named(model: mujoco.MjModel, name: str) -> list[str]:
    """The frame kinds (in :data:`LOOKUP_ORDER`) that have an object called ``name``."""
    return [k for k in LOOKUP_ORDER if mujoco.mj_name2id(model, KINDS[k].obj, name) >= 0]

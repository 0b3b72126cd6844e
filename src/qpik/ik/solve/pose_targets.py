"""solve_pose's targets: frame names resolved (site, else body, else geom) and each
target checked and split into a position [m] and a unit quaternion (wxyz)."""

from __future__ import annotations

import weakref
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mink
import mujoco
import numpy as np
from numpy.typing import NDArray

from ..._errors import FrameNotFound, InvalidInput, InvalidTarget
from ...model.frames import frame_names, kinds_named, resolve_frame
from .. import inputs

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Target:
    """One frame's target, resolved."""

    name: str
    kind: str
    fid: int
    position: FloatArray | None  # (3,) [m]
    quat: FloatArray | None  # (4,) wxyz, unit


def _split_target(name: str, target: Any, orientation_only: bool) -> tuple[Any, Any]:
    """(position or None, quaternion or None) of one user target."""
    if isinstance(target, mink.SE3):
        wxyz_xyz = np.asarray(target.wxyz_xyz, dtype=np.float64)
        if wxyz_xyz.shape == (7,) and np.isfinite(wxyz_xyz).all():  # the usual case, fast
            norm = mujoco.mju_norm(wxyz_xyz[:4])
            if norm >= inputs.QUAT_MIN_NORM:
                return (None if orientation_only else wxyz_xyz[4:]), wxyz_xyz[:4] / norm
        quat = inputs.unit_quaternion(name, wxyz_xyz[:4])
        if orientation_only:
            return None, quat
        return inputs.target_vector(name, wxyz_xyz[4:], 3, "position"), quat
    if isinstance(target, mink.SO3):
        return None, inputs.unit_quaternion(name, target.wxyz)
    if orientation_only:
        raise InvalidTarget(
            f"target of frame {name!r}: orientation_only needs a mink.SE3 or mink.SO3 target, "
            f"got {type(target).__name__}"
        )
    return inputs.target_vector(name, target, 3, "position"), None


def _frame_kind(model: mujoco.MjModel, name: Any) -> str:
    """The kind of the frame called ``name``: site, else body, else geom (as in specs)."""
    if not isinstance(name, str):
        raise InvalidInput(f"frame names must be strings, got {type(name).__name__}")
    found = kinds_named(model, name)
    if not found:
        raise FrameNotFound(name, "frame", frame_names(model, "site") + frame_names(model, "body"))
    return found[0]


Frame = tuple[str, str, int, bool, bool]
"""(name, kind, id, has a position target, has an orientation target)."""


FRAME_IDS: weakref.WeakKeyDictionary[mujoco.MjModel, dict[str, tuple[str, int]]] = (
    weakref.WeakKeyDictionary()
)
"""Per model: frame name -> (kind, id), as resolved once."""


def resolve_targets(
    model: mujoco.MjModel, targets: Mapping[str, Any], orientation_only: bool
) -> list[Target]:
    if not isinstance(model, mujoco.MjModel):
        raise InvalidInput(f"model must be a mujoco.MjModel, got {type(model).__name__}")
    if model.nv == 0:
        raise InvalidInput("the model has no degrees of freedom: nothing to solve")
    if not isinstance(targets, Mapping) or not targets:
        raise InvalidInput("targets must be a non-empty mapping frame name -> target")
    names = FRAME_IDS.get(model)
    if names is None:
        names = FRAME_IDS.setdefault(model, {})
    out = []
    for name, target in targets.items():
        found = names.get(name) if isinstance(name, str) else None
        if found is None:
            kind = _frame_kind(model, name)
            found = names[name] = (kind, resolve_frame(model, name, kind))
        position, quat = _split_target(name, target, bool(orientation_only))
        out.append(Target(name, found[0], found[1], position, quat))
    return out

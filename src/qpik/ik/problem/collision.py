"""Collision avoidance as a limit: ``mink.CollisionAvoidanceLimit`` with qpik's checks.

The rows of every ``mink.CollisionAvoidanceLimit`` are computed by qpik in one native call
(mink's, to rounding) in the QP layer, :mod:`qpik.ik.qp.collision_rows`: the assembler
routes them there. :class:`CollisionAvoidanceLimit` is
mink's limit with qpik's checks at construction (unknown geom names with a "did you
mean", parameters out of range).
"""

from __future__ import annotations

import math
from typing import Any

import mink
import mujoco
import numpy as np

from ..._errors import FrameNotFound, InvalidLimit

__all__ = ["CollisionAvoidanceLimit", "check_parameters"]


def check_parameters(
    gain: Any, minimum: Any, detection: Any, relaxation: Any, *, label: str, strict: bool
) -> None:
    """Refuse collision-avoidance parameters mink would accept but that cannot work (a
    non-finite value, a gain outside (0, 1]; with ``strict``, a negative minimum distance
    or a detection distance not above it)."""
    values = {
        "gain": gain,
        "minimum_distance_from_collisions": minimum,
        "collision_detection_distance": detection,
        "bound_relaxation": relaxation,
    }
    for name, value in values.items():
        try:
            ok = math.isfinite(float(value))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InvalidLimit(f"{label}: {name} must be a finite number, got {value!r}")
    if not 0.0 < float(gain) <= 1.0:
        raise InvalidLimit(f"{label}: gain must be in (0, 1], got {gain}")
    if strict and float(minimum) < 0.0:
        raise InvalidLimit(
            f"{label}: minimum_distance_from_collisions must be >= 0 [m], got {minimum} "
            "(a negative one lets the geoms penetrate; mink.CollisionAvoidanceLimit "
            "accepts that on purpose)"
        )
    if strict and float(detection) <= float(minimum):
        raise InvalidLimit(
            f"{label}: collision_detection_distance ({detection} m) must exceed "
            f"minimum_distance_from_collisions ({minimum} m): the limit would act only "
            "once the geoms are already closer than the minimum"
        )


class CollisionAvoidanceLimit(mink.CollisionAvoidanceLimit):
    """``mink.CollisionAvoidanceLimit`` with qpik's checks at construction.

    Same arguments and rows as mink's (see its documentation); additionally raises
    :class:`qpik.FrameNotFound` (also mink's ``InvalidFrame``) for a geom name or id the
    model lacks, listing the geom names with a "did you mean", and
    :class:`qpik.InvalidLimit` (also mink's ``LimitDefinitionError``) for a non-finite
    parameter, a gain outside (0, 1], a negative minimum distance [m] or a detection
    distance [m] not above the minimum distance. Use mink's class to let geoms penetrate
    on purpose (a negative minimum distance).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        geom_pairs: Any,
        gain: float = 0.85,
        minimum_distance_from_collisions: float = 0.005,  # [m]
        collision_detection_distance: float = 0.01,  # [m]
        bound_relaxation: float = 0.0,  # [m/s]
        broadphase: bool = True,
    ) -> None:
        check_parameters(
            gain,
            minimum_distance_from_collisions,
            collision_detection_distance,
            bound_relaxation,
            label="CollisionAvoidanceLimit",
            strict=True,
        )
        names = [model.geom(i).name for i in range(model.ngeom)]
        try:
            pairs = [(list(a), list(b)) for a, b in geom_pairs]
        except (TypeError, ValueError):
            raise InvalidLimit(
                "CollisionAvoidanceLimit: geom_pairs must be a sequence of (geoms, geoms) "
                f"pairs of geom names or ids, got {geom_pairs!r}"
            ) from None
        for group in (g for pair in pairs for g in pair):
            for geom in group:
                if isinstance(geom, str):
                    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom) < 0:
                        raise FrameNotFound(geom, "geom", [n for n in names if n])
                elif not (isinstance(geom, (int, np.integer)) and 0 <= int(geom) < model.ngeom):
                    raise FrameNotFound(geom, "geom", [n for n in names if n])
        super().__init__(
            model,
            pairs,
            gain=gain,
            minimum_distance_from_collisions=minimum_distance_from_collisions,
            collision_detection_distance=collision_detection_distance,
            bound_relaxation=bound_relaxation,
            broadphase=broadphase,
        )

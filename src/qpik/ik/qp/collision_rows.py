"""mink.CollisionAvoidanceLimit's rows computed by qpik, in one native call.

mink's limit loops over its geom pairs in Python: per pair one ``mj_geomDistance``, two
``mj_jac`` calls and a few small numpy operations. :class:`CollisionRows` computes the
same rows (mink's ``compute_qp_inequalities``, to rounding) in one native call
(``qpik._native.CollisionKernel``, ``src/native/collision.cpp``), with:

- mink's pre-filter first when there are many pairs, then a bounding-sphere test per pair
  before the narrow phase; both only drop pairs farther apart than the detection
  distance, whose rows are mink's ``G = 0, h = inf`` either way;
- per remaining pair MuJoCo's C functions on preallocated buffers: ``mj_geomDistance``,
  ``n = normalize(p2 - p1)`` (the witness points), ``mj_jac`` at both points and
  ``row = sign * n^T (J_p2 - J_p1)`` (``mju_subFrom``, ``mju_mulMatTVec``), with
  ``sign = -1`` when the geoms are apart and ``+1`` when they penetrate (``n`` then
  points the other way), exactly mink's formula and order of operations.

The assembler routes every ``mink.CollisionAvoidanceLimit`` here (general rows): see
:func:`fast_rows`. The limit itself is :mod:`qpik.ik.problem.collision`.
"""

from __future__ import annotations

from typing import Any

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint

from ..problem.collision import check_parameters
from . import kernels as _k

__all__ = ["CollisionRows", "fast_rows"]


def fast_rows(limit: Any, model: mujoco.MjModel) -> Any:
    """The limit to evaluate each tick in place of ``limit``: qpik's rows for a
    ``mink.CollisionAvoidanceLimit`` (same ``compute_qp_inequalities`` result), else
    ``limit`` itself."""
    if isinstance(limit, mink.CollisionAvoidanceLimit):
        return CollisionRows(limit, model)
    return limit


class CollisionRows:
    """qpik's evaluation of one ``mink.CollisionAvoidanceLimit``.

    ``compute_qp_inequalities(configuration, dt)`` returns mink's ``Constraint(G, h)``
    for the same state: ``G`` (pairs, nv), ``h`` (pairs,) in displacement units
    (``h = gain * (d - d_min) / dt + relaxation``, ``relaxation`` when ``d <= d_min``;
    ``inf`` and a zero row for a pair farther apart than the detection distance). The
    limit's parameters are read at construction.

    Args:
        limit: The mink limit.
        model: The controller's model (the limit's, or one with the same geoms).

    Raises:
        InvalidLimit: A non-finite parameter or a gain outside (0, 1].
        ModelMismatch: ``model`` has fewer geoms than the limit's pairs name.
    """

    def __init__(self, limit: mink.CollisionAvoidanceLimit, model: mujoco.MjModel) -> None:
        check_parameters(
            limit.gain,
            limit.minimum_distance_from_collisions,
            limit.collision_detection_distance,
            limit.bound_relaxation,
            label=type(limit).__name__,
            strict=False,
        )
        self.limit = limit
        self.model = model
        self.gain = float(limit.gain)
        self.min_dist = float(limit.minimum_distance_from_collisions)
        self.distmax = float(limit.collision_detection_distance)
        self.relaxation = float(limit.bound_relaxation)
        pairs = np.array(limit.geom_id_pairs, dtype=np.intp).reshape(-1, 2)
        if pairs.size and pairs.max() >= model.ngeom:
            from ..._errors import ModelMismatch

            raise ModelMismatch(
                f"{type(limit).__name__} names geom {int(pairs.max())}; the model has "
                f"{model.ngeom} geoms (built for another model?)"
            )
        m, nv = len(pairs), model.nv
        self.m = m
        self._g1, self._g2 = pairs[:, 0].copy(), pairs[:, 1].copy()
        self._G = np.zeros((m, nv))
        self._h = np.full(m, np.inf)
        broadphase = bool(getattr(limit, "broadphase", True))
        rbound = model.geom_rbound
        both = (rbound[self._g1] > 0.0) & (rbound[self._g2] > 0.0)
        # Bounding-sphere reach of each pair (0: not filtered per pair).
        reach = rbound[self._g1] + rbound[self._g2] + self.distmax
        self._sphere_bound = np.where(both & broadphase, reach, 0.0)
        # Many pairs: mink's pre-filter first (its threshold).
        threshold = int(getattr(limit, "broadphase_min_pairs", 16))
        self._vector_broadphase = broadphase and m >= threshold
        self._bound_data: Any = None
        self.finite = True
        """Every entry of the last rows was finite (h's inf of inactive pairs aside)."""
        self.active = 0
        """Pairs within the detection distance at the last evaluation."""

    def compute_qp_inequalities(self, configuration: Any, dt: float) -> Constraint:
        """mink's ``Constraint(G, h)`` of the limit in the configuration's state (the
        arrays are this object's, rewritten by the next call)."""
        self._fill(configuration.data, self._G, self._h, dt, 1.0)
        return Constraint(G=self._G, h=self._h)

    def adopt(self, G: np.ndarray, h: np.ndarray) -> None:
        """Write :meth:`fill_velocity`'s rows into ``G`` (m, nv) and ``h`` (m,) (views of
        the assembler's inequality block)."""
        self._Gv, self._hv = G, h

    def fill_velocity(self, data: mujoco.MjData, dt: float) -> None:
        """The rows in velocity units (``h / dt``) into the adopted block."""
        self._fill(data, self._Gv, self._hv, dt, 1.0 / dt)

    def _fill(
        self,
        data: mujoco.MjData,
        G: np.ndarray,
        h: np.ndarray,
        dt: float,
        scale: float,
    ) -> None:
        """mink's rows into ``G``, ``h`` (times ``scale``), in one native call."""
        if data is not self._bound_data:
            self._bind(data)
        self.finite, self.active = self._kernel.fill(G, h, dt, scale)

    def _bind(self, data: mujoco.MjData) -> None:
        """The native kernel on ``data`` (``qpik._native.CollisionKernel``)."""
        self._bound_data = data
        self._kernel = _k.CollisionKernel(
            self.model,
            data,
            self._g1.astype(np.int64),
            self._g2.astype(np.int64),
            self._sphere_bound,
            self.gain,
            self.min_dist,
            self.distmax,
            self.relaxation,
            self._vector_broadphase,
        )

"""Collision avoidance rows computed by qpik: ``mink.CollisionAvoidanceLimit``'s, faster.

mink's limit loops over its geom pairs in Python: per pair one ``mj_geomDistance``, two
``mj_jac`` calls and a few small numpy operations. :class:`CollisionRows` computes the
same rows (mink's ``compute_qp_inequalities``, to rounding) with:

- a bounding-sphere test per pair (``mju_dist3``) before the narrow phase, and mink's
  vectorized pre-filter first when there are many pairs; both only drop pairs farther
  apart than the detection distance, whose rows are mink's ``G = 0, h = inf`` either way;
- per remaining pair only MuJoCo calls on preallocated buffers and their views (no numpy
  call: on 3-vectors one costs more than the MuJoCo call): ``mj_geomDistance``,
  ``n = normalize(p2 - p1)`` (the witness points), ``mj_jac`` at both points and
  ``row = sign * n^T (J_p2 - J_p1)`` (``mju_subFrom``, ``mju_mulMatTVec``), with
  ``sign = -1`` when the geoms are apart and ``+1`` when they penetrate (``n`` then
  points the other way), exactly mink's formula and order of operations.

The assembler routes every ``mink.CollisionAvoidanceLimit`` here (general rows): see
:func:`fast_rows`. :class:`CollisionAvoidanceLimit` is mink's limit with qpik's checks at
construction (unknown geom names with a "did you mean", parameters out of range).
"""

from __future__ import annotations

import math
from typing import Any

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint

from .._errors import FrameNotFound, InvalidLimit

__all__ = ["CollisionAvoidanceLimit", "CollisionRows", "fast_rows"]

_MIN_NORM = mujoco.mjMINVAL  # mju_normalize3's threshold (below it: the x axis)


def fast_rows(limit: Any, model: mujoco.MjModel) -> Any:
    """The limit to evaluate each tick in place of ``limit``: qpik's rows for a
    ``mink.CollisionAvoidanceLimit`` (same ``compute_qp_inequalities`` result), else
    ``limit`` itself."""
    if isinstance(limit, mink.CollisionAvoidanceLimit):
        return CollisionRows(limit, model)
    return limit


def _check_parameters(
    gain: Any, minimum: Any, detection: Any, relaxation: Any, *, label: str, strict: bool
) -> None:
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
        _check_parameters(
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
        _check_parameters(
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
            from .._errors import ModelMismatch

            raise ModelMismatch(
                f"{type(limit).__name__} names geom {int(pairs.max())}; the model has "
                f"{model.ngeom} geoms (built for another model?)"
            )
        m, nv = len(pairs), model.nv
        self.m = m
        self._g1, self._g2 = pairs[:, 0].copy(), pairs[:, 1].copy()
        self._g1l, self._g2l = self._g1.tolist(), self._g2.tolist()
        self._b1 = model.geom_bodyid[self._g1]
        self._b2 = model.geom_bodyid[self._g2]
        self._b1l, self._b2l = self._b1.tolist(), self._b2.tolist()
        # Preallocated buffers and their per-pair views: the per-pair work is MuJoCo
        # calls on them (a numpy call costs more than a MuJoCo one on 3-vectors).
        self._fromto = np.zeros((m, 6))
        self._fromto_rows = [self._fromto[i] for i in range(m)]
        self._p1 = [row[:3] for row in self._fromto_rows]
        self._p2 = [row[3:] for row in self._fromto_rows]
        self._n = np.zeros(3)
        self._jac1 = np.zeros((3, nv))
        self._jac2 = np.zeros((3, nv))
        self._jac1_flat = self._jac1.reshape(-1)
        self._jac2_flat = self._jac2.reshape(-1)
        self._G = np.zeros((m, nv))
        self._h = np.full(m, np.inf)
        self._G_rows = [self._G[i] for i in range(m)]
        self._all = list(range(m))
        broadphase = bool(getattr(limit, "broadphase", True))
        rbound = model.geom_rbound
        both = (rbound[self._g1] > 0.0) & (rbound[self._g2] > 0.0)
        # Bounding-sphere reach of each pair (0: not filtered per pair).
        reach = rbound[self._g1] + rbound[self._g2] + self.distmax
        self._sphere_bound = np.where(both & broadphase, reach, 0.0).tolist()
        # Many pairs: mink's vectorized pre-filter first (its threshold).
        threshold = int(getattr(limit, "broadphase_min_pairs", 16))
        self._vector_broadphase = broadphase and m >= threshold
        self._bound_data: Any = None
        self._init_broadphase(model)

    def _init_broadphase(self, model: mujoco.MjModel) -> None:
        """mink's pre-filter (mj_filterSphere with the detection distance as margin)."""
        g1, g2 = self._g1, self._g2
        rbound = model.geom_rbound
        is_plane = model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
        both = (rbound[g1] > 0.0) & (rbound[g2] > 0.0)
        plane1 = is_plane[g1] & (rbound[g2] > 0.0)
        plane2 = is_plane[g2] & (rbound[g1] > 0.0)
        plane_pair = (plane1 | plane2) & ~both
        self._ss = np.flatnonzero(both)
        self._ss_g1, self._ss_g2 = g1[self._ss], g2[self._ss]
        self._ss_bound = rbound[g1[self._ss]] + rbound[g2[self._ss]] + self.distmax
        self._ss_bound2 = self._ss_bound * self._ss_bound
        pg = np.flatnonzero(plane_pair)
        plane_is_g1 = plane1[pg]
        self._pg = pg
        self._pg_plane = np.where(plane_is_g1, g1[pg], g2[pg])
        self._pg_other = np.where(plane_is_g1, g2[pg], g1[pg])
        self._pg_bound = self.distmax + rbound[self._pg_other]
        self._keep = np.flatnonzero(~both & ~plane_pair)

    def _survivors(self, data: mujoco.MjData) -> list[int]:
        xpos = data.geom_xpos
        parts = [self._keep]
        if self._ss.size:
            diff = xpos[self._ss_g1] - xpos[self._ss_g2]
            parts.append(self._ss[np.einsum("ij,ij->i", diff, diff) <= self._ss_bound2])
        if self._pg.size:
            normal = data.geom_xmat[self._pg_plane][:, [2, 5, 8]]
            diff = xpos[self._pg_other] - xpos[self._pg_plane]
            parts.append(self._pg[np.einsum("ij,ij->i", normal, diff) <= self._pg_bound])
        return np.concatenate(parts).tolist()

    def compute_qp_inequalities(self, configuration: Any, dt: float) -> Constraint:
        """mink's ``Constraint(G, h)`` of the limit in the configuration's state (the
        arrays are this object's, rewritten by the next call)."""
        self._fill(configuration.data, self._G, self._h, self._G_rows, dt, 1.0)
        return Constraint(G=self._G, h=self._h)

    def adopt(self, G: np.ndarray, h: np.ndarray) -> None:
        """Write :meth:`fill_velocity`'s rows into ``G`` (m, nv) and ``h`` (m,) (views of
        the assembler's inequality block)."""
        self._Gv, self._hv = G, h
        self._Gv_rows = [G[i] for i in range(self.m)]

    def fill_velocity(self, data: mujoco.MjData, dt: float) -> None:
        """The rows in velocity units (``h / dt``) into the adopted block."""
        self._fill(data, self._Gv, self._hv, self._Gv_rows, dt, 1.0 / dt)

    def _fill(
        self,
        data: mujoco.MjData,
        G: np.ndarray,
        h: np.ndarray,
        G_rows: list[np.ndarray],
        dt: float,
        scale: float,
    ) -> None:
        """mink's rows into ``G``, ``h`` (times ``scale``)."""
        model = self.model
        if data is not self._bound_data:
            self._bind(data)
        distmax, min_dist = self.distmax, self.min_dist
        gain_dt, relaxation = self.gain / dt, self.relaxation
        geom_distance, dist3 = mujoco.mj_geomDistance, mujoco.mju_dist3
        sub3, normalize3 = mujoco.mju_sub3, mujoco.mju_normalize3
        jac, sub_from, mul_t, scl = (
            mujoco.mj_jac,
            mujoco.mju_subFrom,
            mujoco.mju_mulMatTVec,
            mujoco.mju_scl,
        )
        n, jac1, jac2, jac2_flat, jac1_flat = (
            self._n,
            self._jac1,
            self._jac2,
            self._jac2_flat,
            self._jac1_flat,
        )
        G[:] = 0.0
        h[:] = np.inf
        survivors = self._survivors(data) if self._vector_broadphase else self._all
        sphere = self._sphere_bound
        xpos1, xpos2 = self._xpos1, self._xpos2
        for i in survivors:
            r = sphere[i]
            # The pair's bounding spheres farther apart than the detection distance:
            # mj_geomDistance would return distmax (mink's broadphase, per pair).
            if r > 0.0 and dist3(xpos1[i], xpos2[i]) > r:
                continue
            ft = self._fromto_rows[i]
            d = geom_distance(model, data, self._g1l[i], self._g2l[i], distmax, ft)
            if abs(d - distmax) < 1e-12:
                continue
            p1, p2 = self._p1[i], self._p2[i]
            sub3(n, p2, p1)
            normalize3(n)
            jac(model, data, jac2, None, p2, self._b2l[i])
            jac(model, data, jac1, None, p1, self._b1l[i])
            sub_from(jac2_flat, jac1_flat)
            row = G_rows[i]
            mul_t(row, jac2, n)  # n^T (J_p2 - J_p1)
            if d >= 0.0:
                scl(row, row, -1.0)
            bound = gain_dt * (d - min_dist) + relaxation if d > min_dist else relaxation
            h[i] = bound * scale

    def _bind(self, data: mujoco.MjData) -> None:
        """Per-pair views of ``data`` (the geoms' positions) for the per-pair filter."""
        self._bound_data = data
        xpos = data.geom_xpos
        self._xpos1 = [xpos[g] for g in self._g1l]
        self._xpos2 = [xpos[g] for g in self._g2l]

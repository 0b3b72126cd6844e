"""Support polygon limit: the CoM's horizontal projection stays over the active contacts.

Each tick the support polygon is the convex hull of the active contacts' sole corners
(:meth:`qpik.Contact.sole_points`), shrunk by the margin (for a convex polygon, moving each
edge inward by ``margin`` is exactly the set of points at least ``margin`` inside). With
``n_i . p <= d_i`` the hull's edges (unit outward normals ``n_i``) and ``c`` the CoM
(``data.subtree_com[1]``, as ``mink.ComTask``), the rows are, in mink's limit convention
(displacement ``dq = v dt``)::

    n_i^T J_com[:2] dq <= gain (d_i - margin - n_i . c)

with ``J_com`` from ``mj_jacSubtreeCom``: a CoM inside the shrunk polygon may approach an
edge by a fraction ``gain`` of its distance per tick (as ``mink.ConfigurationLimit`` does
for joint ranges), so it never crosses to first order. A CoM already outside is brought
back at no more than ``return_speed``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mink
import mujoco
import numpy as np

from ..._errors import InvalidInput
from .contacts import Contact

HULL_TOL = 1e-7
"""[m] Hull vertices closer than this to the chord of their neighbours are dropped (they
change the polygon by less than this, and their short edges would have noisy normals)."""


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull vertices (h, 2) of ``points`` (n, 2) (Andrew's monotone
    chain with an exact turn test, then vertices within :data:`HULL_TOL` of the chord of
    their neighbours dropped). Plain Python floats: a handful of sole corners per tick,
    where numpy's per-call overhead would dominate."""
    pts = sorted(set(map(tuple, np.asarray(points, dtype=float).reshape(-1, 2).tolist())))
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def chain(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            # Exact test: a tolerance here can drop an extreme point of a nearly vertical
            # run of points whose x order is set by rounding noise.
            while len(out) >= 2:
                (ox, oy), (ax, ay) = out[-2], out[-1]
                if (ax - ox) * (p[1] - oy) - (ay - oy) * (p[0] - ox) > 0.0:
                    break
                out.pop()
            out.append(p)
        return out

    hull = chain(pts)[:-1] + chain(pts[::-1])[:-1]
    changed = True
    while changed and len(hull) > 3:
        changed = False
        for i in range(len(hull)):
            (px, py), (ax, ay), (nx, ny) = hull[i - 1], hull[i], hull[(i + 1) % len(hull)]
            chord = math.hypot(nx - px, ny - py)
            if chord == 0.0:
                continue
            dist = abs((nx - px) * (ay - py) - (ny - py) * (ax - px)) / chord
            if dist < HULL_TOL:
                del hull[i]
                changed = True
                break
    return np.array(hull, dtype=float)


def hull_halfplanes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals (h, 2) and offsets (h,) of a counter-clockwise polygon's
    edges: the polygon is ``{p : normals @ p <= offsets}``."""
    v = np.asarray(vertices, dtype=float)
    edges = np.empty_like(v)
    edges[:-1] = v[1:] - v[:-1]
    edges[-1] = v[0] - v[-1]
    normals = np.empty_like(v)
    normals[:, 0], normals[:, 1] = edges[:, 1], -edges[:, 0]
    normals /= np.sqrt(normals[:, 0] ** 2 + normals[:, 1] ** 2)[:, None]
    return normals, normals[:, 0] * v[:, 0] + normals[:, 1] * v[:, 1]


def signed_margin(point: np.ndarray, vertices: np.ndarray) -> float:
    """Signed distance [m] of ``point`` (2,) inside a convex polygon (positive inside):
    ``min_i (d_i - n_i . p)``; ``-inf`` for a degenerate polygon (fewer than 3 vertices)."""
    if len(vertices) < 3:
        return -math.inf
    n, d = hull_halfplanes(vertices)
    return float(np.min(d - n @ np.asarray(point, dtype=float)))


def support_polygon(contacts: Sequence[Contact], configuration: mink.Configuration) -> np.ndarray:
    """The support polygon (h, 2), counter-clockwise, of the *active* ``contacts`` at
    ``configuration`` (the hull of their sole corners; no margin); (0, 2) when none is
    active. Fewer than 3 vertices (point contacts) is a polygon with no inside."""
    pts = [c.sole_points(configuration) for c in contacts if c.active]
    if not pts:
        return np.zeros((0, 2))
    return convex_hull(np.concatenate(pts, axis=0))


class SupportPolygonLimit(mink.Limit):
    """Keep the horizontal CoM projection inside the active contacts' support polygon.

    Args:
        contacts: The contacts whose soles make the polygon (those active each tick).
        margin: Distance [m] the CoM keeps from the polygon's edges (>= 0, and less than
            half the smallest sole dimension, so every single sole still has an inside).
        gain: Fraction of the distance to an edge the CoM may close per tick, in (0, 1].
        return_speed: Speed [m/s] at most at which a CoM outside the polygon is brought
            back (bounded so the rows never demand more than the velocity limits allow).

    With no active contact (or a degenerate polygon: only one or two point contacts) the
    limit adds no rows and :attr:`supported` is False for that tick.
    """

    def __init__(
        self,
        contacts: Sequence[Contact],
        *,
        margin: float = 0.0,
        gain: float = 0.95,
        return_speed: float = 0.1,
    ) -> None:
        if isinstance(contacts, Contact) or not isinstance(contacts, Sequence):
            raise InvalidInput("SupportPolygonLimit contacts must be a sequence of qpik.Contact")
        if not contacts:
            raise InvalidInput(
                "SupportPolygonLimit needs at least one contact (the polygon is their soles)"
            )
        for i, c in enumerate(contacts):
            if not isinstance(c, Contact):
                raise InvalidInput(
                    f"SupportPolygonLimit contacts[{i}] must be a qpik.Contact, got "
                    f"{type(c).__name__}"
                )
        margin, gain, return_speed = float(margin), float(gain), float(return_speed)
        if not (math.isfinite(margin) and margin >= 0.0):
            raise InvalidInput(f"support polygon margin must be >= 0 and finite [m], got {margin}")
        soles = [(c.frame_name, c.sole) for c in contacts if c.sole is not None]
        for name, (length, width) in soles:
            if 2.0 * margin >= min(length, width):
                raise InvalidInput(
                    f"support polygon margin {margin} m leaves nothing of contact {name!r}'s "
                    f"sole {length} x {width} m: the margin must be less than "
                    f"{0.5 * min(length, width):g} m (half its smallest side)"
                )
        if not (math.isfinite(gain) and 0.0 < gain <= 1.0):
            raise InvalidInput(f"support polygon gain must be in (0, 1], got {gain}")
        if not (math.isfinite(return_speed) and return_speed > 0.0):
            raise InvalidInput(
                f"support polygon return_speed must be > 0 [m/s], got {return_speed}"
            )
        self.contacts = tuple(contacts)
        self.margin = margin
        self.gain = gain
        self.return_speed = return_speed
        self.supported = True
        """The last evaluation had a polygon (an active contact set with an inside)."""
        self.vertices = np.zeros((0, 2))
        """The last evaluation's polygon (before the margin), (h, 2) counter-clockwise."""
        self.vertices_q: np.ndarray | None = None
        """The configuration (nq,) :attr:`vertices` was computed at (a reader reuses the
        polygon only at that configuration)."""
        self._jac: np.ndarray | None = None

    def polygon(self, configuration: mink.Configuration) -> np.ndarray:
        """The active contacts' support polygon (h, 2) at ``configuration`` (no margin)."""
        return support_polygon(self.contacts, configuration)

    def support_margin(self, configuration: mink.Configuration) -> float:
        """Signed distance [m] of the CoM projection inside the polygon (no margin)."""
        return signed_margin(configuration.data.subtree_com[1][:2], self.polygon(configuration))

    def holds(self, point: np.ndarray, configuration: mink.Configuration) -> bool:
        """Whether the limit can hold a CoM at ``point`` (2,) (world x, y [m]): it lies at
        least :attr:`margin` inside the active polygon at ``configuration``. A CoM target
        for which this is False is *cut*: the limit keeps the CoM inside, short of it."""
        m = signed_margin(np.asarray(point, dtype=float)[:2], self.polygon(configuration))
        return m >= self.margin

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Any:
        """``G dq <= h`` (one row per polygon edge), or no rows when unsupported."""
        verts = self.polygon(configuration)
        self.vertices = verts
        self.vertices_q = np.array(configuration.q)
        if len(verts) < 3:
            self.supported = False
            return mink.Constraint()
        self.supported = True
        model, data = configuration.model, configuration.data
        if self._jac is None or self._jac.shape[1] != model.nv:
            self._jac = np.zeros((3, model.nv))
        mujoco.mj_jacSubtreeCom(model, data, self._jac, 1)
        normals, offsets = hull_halfplanes(verts)
        com = data.subtree_com[1][:2]
        slack = offsets - self.margin - normals @ com
        h = np.where(slack >= 0.0, self.gain * slack, np.maximum(slack, -self.return_speed * dt))
        G = normals @ self._jac[:2]
        return mink.Constraint(G=G, h=h)

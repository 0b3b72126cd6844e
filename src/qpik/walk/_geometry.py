"""Planar geometry of the walk: sole rectangles, their convex hull, a point's margin."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from qpik._errors import InvalidInput

Array = NDArray[np.float64]


def rotation_2d(yaw: float) -> Array:
    """The (2, 2) rotation by ``yaw`` [rad] about the vertical."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def wrap_angle(angle: float) -> float:
    """``angle`` [rad] wrapped to [-pi, pi)."""
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def sole_corners(position: Sequence[float] | Array, yaw: float, *, sole: Sequence[float]) -> Array:
    """The (4, 2) corners [m], counter-clockwise, of a sole of ``sole = (length, width)`` [m]
    centred at ``position[:2]`` [m] with its length along ``yaw`` [rad]."""
    length, width = float(sole[0]), float(sole[1])
    if not (length > 0.0 and width > 0.0):
        raise InvalidInput(f"sole size must be two positive lengths [m], got {list(sole)}")
    half = np.array([[1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=float) * [length / 2, width / 2]
    return np.asarray(position, dtype=float)[:2] + half @ rotation_2d(yaw).T


def convex_hull(points: Array) -> Array:
    """The convex hull of (n, 2) ``points`` [m], counter-clockwise, without repeated ends
    (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, dtype=float)})
    if len(pts) < 3:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def polygon_margin(point: Sequence[float] | Array, polygon: Array) -> float:
    """Signed distance [m] from ``point`` (2,) to the boundary of the convex, counter-clockwise
    ``polygon`` (n, 2): positive inside, negative outside (then it is minus the largest
    violation of an edge's half plane, a lower bound of the distance)."""
    p = np.asarray(point, dtype=float)[:2]
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    # Inward normal of a counter-clockwise edge: the edge rotated by +90 degrees.
    inward = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / length[:, None]
    return float(np.min(np.sum((p - a) * inward, axis=1)))

"""Closed-form inverse kinematics: the 2-link planar arm and the UR-family 6R arm.

Both return an :class:`IKSolutions`: every solution as a row, or none with the reason.

**2-link planar** (joint 1 at the origin, link lengths ``l1``, ``l2``, angles from the x
axis): ``cos q2 = (x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2)``, ``q2 = ±acos(.)``,
``q1 = atan2(y, x) - atan2(l2 sin q2, l1 + l2 cos q2)``. On the boundary of the annulus
(stretched or folded) the two coincide and one solution is returned.

**UR family** (standard DH, ``alpha = (pi/2, 0, 0, pi/2, -pi/2, 0)``,
``a1 = a4 = a5 = a6 = 0``, ``d2 = d3 = 0``: UR3/5/10/16 and their e-series): joints 2-4
are parallel, so with ``p5 = p6 - d6 z6`` the wrist lies in a plane at distance ``d4``
from the base axis. ``q1 = psi + asin(d4 / r)`` or ``psi + pi - asin(d4 / r)``
(``psi = atan2(p5y, p5x)``, ``r = |p5_xy|``); ``cos q5 = (p6 · z1 - d4) / d6``;
``q6`` from the tool axes' components along ``z1``; ``q2, q3`` by the 2-link solution in
the plane of the parallel axes, ``q4 = q234 - q2 - q3``. Up to 2 x 2 x 2 = 8 solutions.
At the wrist singularity (``sin q5 = 0``) ``q6`` is not determined; ``q6 = 0`` is chosen
(the pose is reproduced, the set of solutions is then a continuum).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import InvalidInput
from ._dh import Convention, DHTable, as_floats, check_transform, rot_x, rot_z, translation


@dataclass(frozen=True, eq=False)
class IKSolutions:
    """The solutions of a closed-form IK problem (empty with a reason when there are none)."""

    q: np.ndarray
    """(k, n) joint values [rad], one solution per row (k may be 0)."""
    reason: str = ""
    """Why there is no solution (empty when there is one)."""

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter(self.q)

    def __bool__(self) -> bool:
        return len(self) > 0


def _finite(*values: float) -> None:
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)):
            raise InvalidInput(f"expected a number, got {v!r}")
        if not math.isfinite(float(v)):
            raise InvalidInput(f"{float(v)!r} is not finite")


def _two_link(
    x: float, y: float, l1: float, l2: float, tol: float
) -> tuple[list[tuple[float, float]], str]:
    """(q1, q2) pairs of a planar 2-link arm (any signs of the lengths), or [] and a reason."""
    r2 = x * x + y * y
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    # the tolerance is on the distance: |r - r_boundary| <= tol
    r = math.sqrt(r2)
    outer, inner = abs(l1) + abs(l2), abs(abs(l1) - abs(l2))
    if r > outer + tol:
        return [], f"target at distance {r:.6g} m is beyond the reach {outer:.6g} m (l1 + l2)"
    if r < inner - tol:
        return (
            [],
            f"target at distance {r:.6g} m is inside the inner radius {inner:.6g} m (|l1 - l2|)",
        )
    on_boundary = abs(r - outer) <= tol or abs(r - inner) <= tol
    c2 = math.copysign(1.0, c2) if on_boundary else min(1.0, max(-1.0, c2))
    q2s = [math.acos(c2)]
    if not on_boundary and abs(c2) < 1.0:
        q2s.append(-q2s[0])
    out = []
    for q2 in q2s:
        q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        out.append((_wrap(q1), q2))
    return out, ""


def _wrap(a: float) -> float:
    """Angle in (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def planar_2link_ik(target: Any, *, l1: float, l2: float, tol: float = 1e-12) -> IKSolutions:
    """Closed-form IK of a planar 2-link arm (module doc).

    Args:
        target: (2,) end point (x, y) [m] in the arm's plane, joint 1 at the origin.
        l1: First link length [m] (non-zero).
        l2: Second link length [m] (non-zero).
        tol: Distance [m] within which a target counts as on the boundary (one solution)
            rather than outside it.

    Returns:
        Two solutions (elbow one way and the other) inside the annulus
        ``|l1 - l2| <= r <= l1 + l2``, one on its boundary, none (with the reason) outside.
        Angles [rad], ``q1`` in (-pi, pi], ``q2`` in [-pi, pi].
    """
    t = as_floats(target, "target")
    if t.shape != (2,) or not np.isfinite(t).all():
        raise InvalidInput(f"target must be a finite (2,) point, got {target!r}")
    _finite(l1, l2, tol)
    if l1 == 0 or l2 == 0:
        raise InvalidInput(f"link lengths must be non-zero, got l1={l1!r}, l2={l2!r}")
    sols, reason = _two_link(float(t[0]), float(t[1]), float(l1), float(l2), float(tol))
    return IKSolutions(np.array(sols, dtype=float).reshape(-1, 2), reason)


_UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def check_ur_family(table: DHTable) -> None:
    """Raise :class:`InvalidInput` unless ``table`` has the UR family's structure (module
    doc): six revolute joints, standard DH, the UR twists and zero ``a1, a4, a5, a6, d2, d3``."""
    problems = []
    if table.convention is not Convention.STANDARD:
        problems.append("convention is not standard (convert with to_standard())")
    if table.n != 6:
        problems.append(f"{table.n} joints, not 6")
    else:
        for i, (link, alpha) in enumerate(zip(table.links, _UR_ALPHA, strict=True)):
            if not link.revolute:
                problems.append(f"joint {i + 1} is not revolute")
            if abs(link.alpha - alpha) > 1e-12:
                problems.append(f"alpha{i + 1} = {link.alpha:.6g}, expected {alpha:.6g}")
        for name, value in (
            ("a1", table.links[0].a),
            ("a4", table.links[3].a),
            ("a5", table.links[4].a),
            ("a6", table.links[5].a),
            ("d2", table.links[1].d),
            ("d3", table.links[2].d),
        ):
            if value != 0.0:
                problems.append(f"{name} = {value!r}, expected 0")
        if table.links[1].a == 0 or table.links[2].a == 0 or table.links[5].d == 0:
            problems.append("a2, a3 and d6 must be non-zero")
    if problems:
        raise InvalidInput("not a UR-family DH table: " + "; ".join(problems))


def ur_ik(
    table: DHTable,
    T_world_tool: Any,
    *,
    within_limits: bool = False,
    q_ref: Any = None,
    tol: float = 1e-10,
) -> IKSolutions:
    """All closed-form IK solutions of a UR-family arm for a tool pose (module doc).

    Args:
        table: A UR-family DH table (:func:`check_ur_family`); its base and tool
            transforms and ``theta`` offsets are taken into account.
        T_world_tool: (4, 4) target pose of the tool in the world.
        within_limits: Keep only solutions inside the joint limits, each joint moved by a
            multiple of 2 pi into its range where possible (nearest to ``q_ref``).
        q_ref: (6,) reference [rad] for choosing among the 2 pi representatives (default
            zeros); only used with ``within_limits``.
        tol: Slack on the reachability tests (distances [m], cosines).

    Returns:
        Up to 8 solutions (6 angles [rad] each, in (-pi, pi] unless moved into the limits),
        or none with the reason (out of reach, or no solution within the limits).
    """
    check_ur_family(table)
    _finite(tol)
    T = check_transform(T_world_tool, "T_world_tool")
    T06 = np.linalg.inv(table.T_world_base) @ T @ np.linalg.inv(table.T_flange_tool)
    L = table.links
    d1, a2, a3, d4, d5, d6 = L[0].d, L[1].a, L[2].a, L[3].d, L[4].d, L[5].d
    offsets = np.array([lk.theta for lk in L])
    x6, y6, z6, p6 = T06[:3, 0], T06[:3, 1], T06[:3, 2], T06[:3, 3]
    p5 = p6 - d6 * z6
    r = math.hypot(p5[0], p5[1])
    if r < abs(d4) - tol:
        return IKSolutions(
            np.zeros((0, 6)),
            f"the wrist centre is {r:.6g} m from the base axis, closer than d4 = {abs(d4):.6g} m",
        )
    psi = math.atan2(p5[1], p5[0])
    phi = math.asin(max(-1.0, min(1.0, d4 / r))) if r > 0 else math.pi / 2
    q1s = [psi + phi] if abs(r - abs(d4)) <= tol else [psi + phi, psi + math.pi - phi]
    solutions: list[list[float]] = []
    reasons: list[str] = []
    for q1 in q1s:
        s1, c1 = math.sin(q1), math.cos(q1)
        z1 = np.array([s1, -c1, 0.0])
        c5 = (float(p6 @ z1) - d4) / d6
        if abs(c5) > 1 + tol:
            reasons.append(f"|cos q5| = {abs(c5):.6g} > 1")
            continue
        c5 = max(-1.0, min(1.0, c5))
        q5a = math.acos(c5)
        for q5 in [q5a, -q5a] if q5a > 0 else [q5a]:
            s5 = math.sin(q5)
            q6 = 0.0 if abs(s5) < 1e-12 else math.atan2(-float(y6 @ z1) / s5, float(x6 @ z1) / s5)
            T01 = rot_z(q1) @ translation(z=d1) @ rot_x(math.pi / 2)
            T46 = (
                rot_z(q5) @ translation(z=d5) @ rot_x(-math.pi / 2) @ rot_z(q6) @ translation(z=d6)
            )
            T14 = np.linalg.inv(T01) @ T06 @ np.linalg.inv(T46)
            q234 = math.atan2(T14[1, 0], T14[0, 0])
            pairs, why = _two_link(T14[0, 3], T14[1, 3], a2, a3, tol)
            if not pairs:
                reasons.append(why)
            for q2, q3 in pairs:
                q4 = q234 - q2 - q3
                solutions.append([q1, q2, q3, q4, q5, q6])
    if not solutions:
        return IKSolutions(np.zeros((0, 6)), "unreachable: " + "; ".join(sorted(set(reasons))))
    q = np.array([[_wrap(v) for v in s] for s in solutions]) - offsets
    q = np.array([[_wrap(v) for v in row] for row in q])
    if within_limits:
        q = _into_limits(table, q, q_ref)
        if q.shape[0] == 0:
            return IKSolutions(q, "no solution within the joint limits")
    return IKSolutions(q)


def _into_limits(table: DHTable, q: np.ndarray, q_ref: Any) -> np.ndarray:
    """Move each angle by multiples of 2 pi into its range (nearest to q_ref); drop rows
    that cannot be."""
    ref = np.zeros(table.n) if q_ref is None else as_floats(q_ref, "q_ref")
    if ref.shape != (table.n,) or not np.isfinite(ref).all():
        raise InvalidInput(f"q_ref must be a finite ({table.n},) array, got {q_ref!r}")
    lim = table.limits(unlimited_revolute=None) if all(lk.limited for lk in table.links) else None
    if lim is None:
        raise InvalidInput("within_limits needs limits on every joint of the table")
    kept = []
    tau = 2.0 * math.pi
    for row in q:
        out = np.empty(table.n)
        for j, v in enumerate(row):
            ks = range(math.ceil((lim[j, 0] - v) / tau), math.floor((lim[j, 1] - v) / tau) + 1)
            cands = [v + k * tau for k in ks]
            if not cands:
                break
            out[j] = cands[int(np.argmin(np.abs(np.array(cands) - ref[j])))]
        else:
            kept.append(out)
    return np.array(kept).reshape(-1, table.n)

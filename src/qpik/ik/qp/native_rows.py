"""The constraints the tick kernel assembles besides the tasks.

Three kinds of constraint used to be Python-side work around the tick kernel and so kept
a controller off the one native call (:attr:`Assembler.one_call`):

- :class:`ContactRows`: the equality rows ``A v = b`` of exact :class:`qpik.Contact`
  constraints (6 rows, mink's frame-task error and Jacobian against the anchor; 3 rows,
  the world position, for a point contact);
- :class:`SupportRows`: the rows of a :class:`qpik.SupportPolygonLimit` (the hull of the
  active soles, one row per edge), written into the workspace's fixed rows;
- :class:`CommandBounds`: the acceleration box of a :class:`qpik.AccelerationLimit` with
  its braking bound near the position limits, on the velocity box (the Python version,
  for every limit that bounds ``v`` from the previous command, and the native one).

Each writes the same numbers as the Python it replaces (``tests/ik/test_native_rows.py``
compares them); the kernels are in ``src/native/constraints.hpp`` and ``tick.cpp``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mink
import numpy as np

from ...model.frames import kind_info, resolve_frame
from ..problem.acceleration import AccelerationLimit
from ..problem.contacts import Contact
from ..problem.support import HULL_TOL, SupportPolygonLimit

__all__ = ["GIVE_TOL", "UNSUPPORTED", "CommandBounds", "ContactRows", "SupportRows"]

GIVE_TOL = 1e-9
"""A bound from the previous command counts as giving way beyond this [rad/s or m/s]."""

UNSUPPORTED = (
    "unsupported: no active contact polygon (the support polygon limit holds no CoM row this tick)"
)
"""The tick's message while a support polygon has no inside (every contact released)."""

assert HULL_TOL == 1e-7, "src/native/tick.cpp passes 1e-7 to convex_hull"


class _ContactTerm:
    """An exact contact's place in ``A``: its task, row count and drift (a view)."""

    __slots__ = ("error", "k", "task")

    def __init__(self, task: Contact, error: np.ndarray) -> None:
        self.task = task
        self.k = task.k
        self.error = error


def native_contacts(constraints: Sequence[Any]) -> bool:
    """Every exact constraint is an active :class:`qpik.Contact` (the kernel's rows)."""
    return bool(constraints) and all(isinstance(c, Contact) and c.active for c in constraints)


class ContactRows:
    """The equality rows of active contacts, written by the tick kernel.

    Args:
        contacts: The active contacts, in constraint order.
        configuration: The controller's configuration (its model and data).
        tick: The assembler's ``qpik._native.Tick``.
    """

    def __init__(
        self, contacts: Sequence[Contact], configuration: mink.Configuration, tick: Any
    ) -> None:
        model = configuration.model
        nv = model.nv
        self.contacts = tuple(contacts)
        self._configuration = configuration
        kinds = np.array([int(kind_info(c.frame_type).obj) for c in contacts], dtype=np.intp)
        ids = np.array(
            [resolve_frame(model, c.frame_name, c.frame_type) for c in contacts], dtype=np.intp
        )
        point = np.array([1 if c.point else 0 for c in contacts], dtype=np.intp)
        gain = np.array([float(c.gain) for c in contacts])
        p = int(sum(c.k for c in contacts))
        self.A = np.zeros((p, nv))
        """``A`` (p, nv) of ``A v = b``."""
        self.b = np.zeros(p)
        """``b`` (p,) [1/s]: ``-gain e / dt``."""
        self.E = np.zeros(p)
        """Each contact's drift from its anchor (p,) (mink's frame error, or [m])."""
        self.anchors = np.zeros((len(contacts), 7))
        self.terms: list[tuple[_ContactTerm, slice]] = []
        row = 0
        for c in contacts:
            s = slice(row, row + c.k)
            self.terms.append((_ContactTerm(c, self.E[s]), s))
            row += c.k
        self._seen: list[Any] = [None] * len(contacts)
        tick.set_contacts(kinds, ids, point, gain, self.anchors, self.A, self.b, self.E)

    def sync_anchors(self) -> None:
        """Anchor a contact not yet anchored where its frame is now (as its first
        evaluation would) and copy changed anchors for the kernel."""
        seen = self._seen
        for i, c in enumerate(self.contacts):
            anchor = c.anchor
            if anchor is None:
                anchor = c.anchor_pose(self._configuration)
            if anchor is not seen[i]:
                self.anchors[i] = anchor.wxyz_xyz
                seen[i] = anchor


class SupportRows:
    """A support polygon's rows, written by the tick kernel into the workspace's fixed
    rows (one per hull edge; unused rows are ``0 v <= inf``).

    Args:
        limit: The limit.
        model: Its model (the contacts' frames are resolved on it).
        tick: The assembler's ``qpik._native.Tick``.
        G, h: The workspace's rows for it: (:meth:`row_count`, nv) and (:meth:`row_count`,).
    """

    def __init__(
        self, limit: SupportPolygonLimit, model: Any, tick: Any, G: np.ndarray, h: np.ndarray
    ) -> None:
        self.limit = limit
        contacts = limit.contacts
        kinds = np.array([int(kind_info(c.frame_type).obj) for c in contacts], dtype=np.intp)
        ids = np.array(
            [resolve_frame(model, c.frame_name, c.frame_type) for c in contacts], dtype=np.intp
        )
        half = np.array(
            [(0.0, 0.0) if c.sole is None else (0.5 * c.sole[0], 0.5 * c.sole[1]) for c in contacts]
        ).reshape(-1, 2)
        self._active = np.ones(len(contacts))
        params = np.array([limit.margin, limit.gain, limit.return_speed])
        rows = self.row_count(limit)
        self._hull = np.zeros((rows, 2))
        self._info = np.zeros(2)
        h[:] = np.inf
        tick.set_support(kinds, ids, half, self._active, params, G, h, self._hull, self._info)

    @staticmethod
    def row_count(limit: SupportPolygonLimit) -> int:
        """Rows the limit needs at most: a polygon vertex per sole corner or point."""
        return sum(1 if c.sole is None else 4 for c in limit.contacts)

    def sync(self) -> None:
        """The contacts' active flags, for the kernel."""
        active = self._active
        for i, c in enumerate(self.limit.contacts):
            active[i] = 1.0 if c.active else 0.0

    def publish(self) -> None:
        """The last assembly's polygon into the limit (``supported``, ``vertices``)."""
        n = int(self._info[0])
        self.limit.supported = n >= 3
        self.limit.vertices = self._hull[:n].copy()
        self.limit.vertices_q = None  # the kernel's polygon: of the state before the step

    @property
    def com_margin(self) -> float:
        """The CoM's signed distance inside the last polygon [m] (no margin)."""
        return float(self._info[1])


class CommandBounds:
    """The bounds on ``v`` from the previous command: each such limit's box (the
    acceleration box ``v_prev -+ a dt``) and its braking bound toward the position
    limits, intersected with the velocity box. Where they conflict they give way in a
    fixed order (``docs/acceleration.md``): the bound from the previous command first,
    then the braking bound, never the position or velocity box; the dof is then pinned
    at the nearest value the rest allows.

    Args:
        limits: ``(limit, limit.command_bounds)`` pairs.
        model: The controller's model.
        tick: The assembler's ``qpik._native.Tick`` (the native bounds are set on it
            when the only such limit is one :class:`qpik.AccelerationLimit`).
        pos_dofs, pos_gain, qpos_address: The position box's dofs, gains and every
            dof's qpos address.
        pos_hi, pos_lo, vel_hi: The workspace's position range and velocity limit (nv,).
    """

    def __init__(
        self,
        limits: Sequence[tuple[Any, Any]],
        model: Any,
        tick: Any,
        *,
        pos_dofs: np.ndarray,
        pos_gain: np.ndarray,
        qpos_address: np.ndarray,
        pos_hi: np.ndarray,
        pos_lo: np.ndarray,
        vel_hi: np.ndarray,
    ) -> None:
        self.limits = tuple(limits)
        self._model = model
        self._tick = tick
        self._pos_dofs, self._pos_gain, self._qadr = pos_dofs, pos_gain, qpos_address
        self._pos_hi, self._pos_lo, self._vel_hi = pos_hi, pos_lo, vel_hi
        self._brake_cache: tuple[Any, ...] | None = None
        self.relaxed_mask = np.zeros(model.nv)
        """The dofs on which the native bound gave way at the last step (1.0)."""
        only = self.limits[0][0] if len(self.limits) == 1 else None
        self.native = type(only) is AccelerationLimit
        """The kernel applies these bounds in ``Tick.step`` (one acceleration limit)."""
        self._a_set: Any = None
        if self.native:
            self.refresh()

    def refresh(self) -> None:
        """Hand the acceleration limit's current values to the kernel (when changed)."""
        a = self.limits[0][0].max_acceleration
        if a is not self._a_set:
            self._tick.set_acceleration(np.asarray(a, dtype=float), self.relaxed_mask, GIVE_TOL)
            self._a_set = a

    def message(self, relaxed: np.ndarray) -> tuple[tuple[int, ...], str]:
        """``(dofs, message)`` for the dofs on which a bound gave way."""
        dofs = np.flatnonzero(relaxed)
        if not len(dofs):
            return (), ""
        m = self._model
        names = [repr(m.joint(int(m.dof_jntid[d])).name or f"dof {d}") for d in dofs[:5]]
        more = " ..." if len(dofs) > 5 else ""
        return tuple(int(d) for d in dofs), (
            "the acceleration bound gave way to the braking, position or velocity bounds on "
            f"{', '.join(names)}{more} (pinned at the nearest allowed velocity)"
        )

    def apply(
        self,
        lb: np.ndarray,
        ub: np.ndarray,
        q: np.ndarray,
        v_prev: np.ndarray | None,
        dt: float,
        position_margin: float,
    ) -> tuple[tuple[int, ...], str]:
        """Intersect ``lb``, ``ub`` (nv,) with the bounds at the configuration ``q`` (in
        place, the Python version); returns :meth:`message`'s ``(dofs, message)``."""
        nv = len(lb)
        if v_prev is None:
            v_prev = np.zeros(nv)
        relaxed = np.zeros(nv, dtype=bool)
        for limit, bounds in self.limits:
            brake = getattr(limit, "braking_acceleration", None)
            if brake is not None and len(self._pos_dofs):
                self._braking(np.asarray(brake, dtype=float), dt, lb, ub, q, position_margin)
            lo, hi = bounds(v_prev, dt)
            # The bound from the previous command gives way to the box (and braking).
            if (lo - ub).max() > GIVE_TOL or (lb - hi).max() > GIVE_TOL:
                relaxed |= (lo > ub + GIVE_TOL) | (hi < lb - GIVE_TOL)
            np.maximum(lb, np.minimum(lo, ub), out=lb)
            np.minimum(ub, np.maximum(hi, lb), out=ub)
        return self.message(relaxed) if relaxed.any() else ((), "")

    def _braking(
        self,
        decel: np.ndarray,
        dt: float,
        lb: np.ndarray,
        ub: np.ndarray,
        qpos: np.ndarray,
        position_margin: float,
    ) -> None:
        """Toward each position limit, ``|v| <= braking_speed(distance, a, dt)``
        (the numbers of :func:`qpik.ik.problem.acceleration.braking_speed`, its per-dof factors
        cached); it gives way to the box (a joint beyond its range returns as the box
        says)."""
        key = (id(decel), dt)
        cache = self._brake_cache
        if cache is None or cache[0] != key:
            a_all = decel[self._pos_dofs]
            sel = np.flatnonzero(np.isfinite(a_all))
            a, g = a_all[sel], self._pos_gain[sel]
            dofs = self._pos_dofs[sel]
            margin = np.tile(np.maximum(1.0 - g, 0.0) / g * a * dt * dt, 2)  # both sides
            cache = (
                key,
                dofs,
                self._qadr[dofs],
                self._pos_hi[dofs].copy(),
                self._pos_lo[dofs].copy(),
                margin,
                np.tile(2.0 * a, 2),
                np.tile(0.5 * a * dt, 2),
                np.tile(a * dt, 2),
                np.tile(g / dt, 2),
                np.empty(2 * len(dofs)),
                np.empty(2 * len(dofs)),
                # Beyond this distance from every limit braking allows the velocity limit.
                float(
                    np.max(
                        np.maximum(1.0 - g, 0.0) / g * a * dt * dt
                        + (self._vel_hi[dofs] + 0.5 * a * dt) ** 2 / (2.0 * a),
                        initial=-np.inf,
                    )
                ),
            )
            self._brake_cache = cache
        _, dofs, qadr, hi, lo, margin, two_a, half, a_dt, g_dt, D, E, far = cache
        n = len(dofs)
        if not n or position_margin >= far:
            return  # every joint far enough from its limits to stop from full speed
        q = qpos[qadr]
        np.subtract(hi, q, out=D[:n])
        np.subtract(q, lo, out=D[n:])
        np.maximum(D, 0.0, out=D)
        np.multiply(D, g_dt, out=E)  # a speed the next tick can cancel outright
        np.minimum(E, a_dt, out=E)
        D -= margin
        np.maximum(D, 0.0, out=D)
        D *= two_a
        np.sqrt(D, out=D)
        D -= half
        np.maximum(D, E, out=D)
        lo_d, hi_d = lb[dofs], ub[dofs]
        ub[dofs] = np.minimum(hi_d, np.maximum(D[:n], lo_d))
        lb[dofs] = np.maximum(lo_d, np.minimum(-D[n:], ub[dofs]))

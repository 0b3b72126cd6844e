"""The balance probe: per tick, at the measured state, where the contacts are, how far
the CoM (and its target) is inside the support polygon, and the floating base's height.

Built by the :class:`~qpik.experiment.experiment.Experiment` when its spec has contacts; the
loop records its samples into a :class:`~qpik.experiment.report.balance.BalanceSeries`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mink
import mujoco
import numpy as np

from ...ik.problem.contacts import Contact
from ...ik.problem.support import SupportPolygonLimit, support_polygon
from ...model.frames import kind_info, resolve_frame
from ..report.balance import BalanceSeries


@dataclass(frozen=True)
class BalanceSample:
    """One tick's balance figures (see :class:`BalanceSeries` for the meanings)."""

    active: np.ndarray
    position: np.ndarray
    support_margin: float
    target_margin: float
    base_height: float
    cop: np.ndarray | None = None
    """The measured centre of pressure (x, y) [m] and normal force [N], (3,); None in
    kinematic mode."""
    cop_margin: float = math.nan


class BalanceProbe:
    """Samples the balance figures of a configuration.

    Args:
        model: The controlled model.
        names: The contacts' task names, (C,).
        contacts: The contacts, (C,).
        support: The support polygon limit (its margin is the required one), or None.
        com_targets: Called each tick for the CoM task's current target (3,) [m], or
            None when the spec has no CoM task.
        com_channels: The error channels of CoM tasks.
        cop: Called each tick for the measured centre of pressure ``(p, f_z)``
            (:class:`~qpik.experiment.sim.cop.MeasuredCop`), or None (kinematic mode).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        names: Sequence[str],
        contacts: Sequence[Contact],
        *,
        support: SupportPolygonLimit | None,
        com_target: Any = None,
        com_channels: Sequence[str] = (),
        cop: Any = None,
    ) -> None:
        self._cop = cop
        self.names = tuple(names)
        self.contacts = tuple(contacts)
        self.support = support
        self._com_target = com_target
        self.com_channels = tuple(com_channels)
        self._frames = [
            (kind_info(c.frame_type).xpos, resolve_frame(model, c.frame_name, c.frame_type))
            for c in self.contacts
        ]
        free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        self._base_qadr = int(model.jnt_qposadr[free[0]]) if free else -1
        self.base_body = (
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[free[0]])) or ""
            if free
            else ""
        )

    def sample(self, config: mink.Configuration) -> BalanceSample:
        """The figures at ``config`` (kinematics up to date), this tick's contact states.

        Called after the tick's step: the support limit's polygon is then the one at
        ``config`` when the controller stepped from it (else it is computed here)."""
        data = config.data
        pos = np.array([getattr(data, attr)[fid] for attr, fid in self._frames], dtype=float)
        active = np.array([c.active for c in self.contacts], dtype=bool)
        support = self.support
        if (
            support is not None
            and support.vertices_q is not None
            and np.array_equal(support.vertices_q, config.q)
        ):
            poly = support.vertices  # this tick's, from the controller's step
        else:
            poly = support_polygon(self.contacts, config)
        target = self._com_target() if self._com_target is not None else None
        com = data.subtree_com[1]
        points = [(com[0], com[1])] + ([] if target is None else [(target[0], target[1])])
        cop = None
        if self._cop is not None:
            p, fz = self._cop()
            cop = np.array([p[0], p[1], fz], dtype=float)
            points.append((p[0], p[1]))
        margins = _margins(poly.tolist(), points)
        margin = margins[0]
        target_margin = margins[1] if target is not None else math.nan
        # Off the floor (no CoP): -inf, outside any polygon.
        cop_margin = math.nan
        if cop is not None:
            cop_margin = margins[-1] if math.isfinite(cop[0]) else -math.inf
        height = math.nan if self._base_qadr < 0 else float(config.q[self._base_qadr + 2])
        return BalanceSample(
            active, pos.reshape(-1, 3), margin, target_margin, height, cop, cop_margin
        )

    def series(self, samples: Sequence[BalanceSample]) -> BalanceSeries:
        """The recorded samples as a :class:`BalanceSeries`."""
        c = len(self.contacts)
        return BalanceSeries(
            contact_names=self.names,
            active=np.array([s.active for s in samples], dtype=bool).reshape(-1, c),
            position=np.array([s.position for s in samples], dtype=float).reshape(-1, c, 3),
            support_margin=np.array([s.support_margin for s in samples], dtype=float),
            target_margin=np.array([s.target_margin for s in samples], dtype=float),
            base_height=np.array([s.base_height for s in samples], dtype=float),
            required_margin=self.support.margin if self.support is not None else math.nan,
            base_body=self.base_body,
            com_channels=self.com_channels,
            cop=None
            if self._cop is None
            else np.array([s.cop for s in samples], dtype=float).reshape(-1, 3),
            cop_margin=None
            if self._cop is None
            else np.array([s.cop_margin for s in samples], dtype=float),
        )


def _margins(vertices: list[list[float]], points: list[tuple[float, float]]) -> list[float]:
    """:func:`qpik.ik.problem.support.signed_margin` of each point in plain Python floats (a
    handful of edges per tick, where numpy's per-call overhead would dominate); -inf for
    fewer than 3 vertices."""
    if len(vertices) < 3:
        return [-math.inf] * len(points)
    out = [math.inf] * len(points)
    for i, (ax, ay) in enumerate(vertices):
        bx, by = vertices[(i + 1) % len(vertices)]
        nx, ny = by - ay, ax - bx  # outward normal of a counter-clockwise edge
        norm = math.hypot(nx, ny)
        for k, (px, py) in enumerate(points):
            out[k] = min(out[k], (nx * (ax - px) + ny * (ay - py)) / norm)
    return out

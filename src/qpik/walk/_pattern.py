"""The walk pattern: footsteps, schedule, swing feet and a preview-controlled CoM, on the
control tick."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from qpik._errors import InvalidInput
from qpik.walk._footsteps import SIDES, FootstepPlan, Side
from qpik.walk._geometry import Array, convex_hull, polygon_margin, sole_corners, wrap_angle
from qpik.walk._lipm import GRAVITY
from qpik.walk._preview import ComTrajectory, PreviewGains, preview_com, preview_gains
from qpik.walk._schedule import ContactSchedule
from qpik.walk._swing import SwingTrajectory, _blend


@dataclass(frozen=True)
class FootTrack:
    """One foot over the pattern, per tick.

    Attributes:
        position: (K, 3) sole centre [m].
        yaw: (K,) sole yaw [rad], unwrapped.
        contact: (K,) whether the foot is on the ground (held by its contact).
    """

    position: Array
    yaw: Array
    contact: Array


@dataclass(frozen=True)
class WalkPattern:
    """Everything a walking controller tracks, sampled every ``schedule.dt`` [s].

    Attributes:
        schedule: the contact schedule (and its footstep plan).
        gains: the preview controller's gains.
        sole: the sole ``(length, width)`` [m] the support polygons are made of.
        time: (K,) tick times [s].
        zmp_ref: (K, 2) reference ZMP [m].
        com: the preview-controlled CoM (its ``zmp`` is the cart-table ZMP of each tick).
        feet: ``{"left": FootTrack, "right": FootTrack}``.
        pelvis_yaw: (K,) the mean of the two feet's yaws [rad].
        swings: the swing trajectory of each step, in the order of ``plan.steps``.
    """

    schedule: ContactSchedule
    gains: PreviewGains
    sole: tuple[float, float]
    time: Array
    zmp_ref: Array
    com: ComTrajectory
    feet: dict[Side, FootTrack]
    pelvis_yaw: Array
    swings: tuple[SwingTrajectory, ...]

    @property
    def plan(self) -> FootstepPlan:
        """The footsteps."""
        return self.schedule.plan

    def support_polygon(self, tick: int) -> Array:
        """The (n, 2) counter-clockwise support polygon [m] at ``tick``: the hull of the
        soles on the ground."""
        corners = [
            sole_corners(track.position[tick], float(track.yaw[tick]), sole=self.sole)
            for track in self.feet.values()
            if track.contact[tick]
        ]
        return convex_hull(np.vstack(corners))

    def zmp_margin(self) -> Array:
        """(K,) distance [m] of the planned ZMP inside the support polygon, every tick
        (negative: outside)."""
        return np.array(
            [
                polygon_margin(self.com.zmp[k], self.support_polygon(k))
                for k in range(self.time.shape[0])
            ]
        )


def plan_walk(
    schedule: ContactSchedule,
    *,
    com_height: float,
    step_height: float,
    sole: Sequence[float],
    ground_height: float = 0.0,
    com_start: Sequence[float] | Array | None = None,
    gravity: float = GRAVITY,
    preview_time: float = 1.6,
    transfer: float = 0.8,
) -> WalkPattern:
    """The walk pattern of ``schedule``.

    The reference ZMP sits at the support foot's centre in single support and moves from
    one foot's centre to the next along a minimum-jerk blend in double support: from
    ``com_start`` to the first support foot over the last ``transfer`` of the initial one,
    to the feet's midpoint over the first ``transfer`` of the last one. The CoM is the
    preview controller's response to it, starting at rest at ``com_start``: the initial
    double support should be at least ``preview_time`` longer than ``transfer``, so the
    controller starts at rest from a reference it sees as constant (a shorter one makes
    the first ticks jerk the ZMP far out of the feet).

    Args:
        schedule: from :func:`plan_schedule`.
        com_height: CoM height above the ground [m] (the LIPM's ``z_c``).
        step_height: swing apex height [m] (>= 0).
        sole: ``(length, width)`` [m] of each sole, centred on the foot's position.
        ground_height: height [m] of the soles' centres on the ground.
        com_start: (2,) initial CoM [m]; default the feet's midpoint.
        gravity: [m/s^2].
        preview_time: the preview horizon [s].
        transfer: duration [s] of the first move of the reference ZMP (onto the first
            support foot, at the end of the initial double support) and of the last one
            (to the feet's midpoint, at the start of the final double support).
    """
    plan = schedule.plan
    dt = schedule.dt
    if not (math.isfinite(step_height) and step_height >= 0.0):
        raise InvalidInput(f"step_height must be >= 0 [m], got {step_height!r}")
    if len(sole) != 2 or not all(math.isfinite(v) and v > 0.0 for v in sole):
        raise InvalidInput(f"sole must be two positive lengths [m], got {list(sole)}")
    if not math.isfinite(ground_height):
        raise InvalidInput(f"ground_height must be finite [m], got {ground_height!r}")
    n_transfer = max(1, round(transfer / dt))
    if not (math.isfinite(transfer) and transfer > 0.0):
        raise InvalidInput(f"transfer must be > 0 [s], got {transfer!r}")
    gains = preview_gains(dt=dt, com_height=com_height, gravity=gravity, preview_time=preview_time)
    K = schedule.n_ticks
    middle = 0.5 * (plan.initial["left"].position + plan.initial["right"].position)
    start = middle if com_start is None else np.asarray(com_start, dtype=float)
    if start.shape != (2,) or not np.all(np.isfinite(start)):
        raise InvalidInput(f"com_start must be a finite (2,) position [m], got {start.tolist()}")
    final = plan.final()
    end = 0.5 * (final["left"].position + final["right"].position)

    zmp_ref = np.empty((K, 2))
    for phase in schedule.phases:
        stop = K if phase is schedule.phases[-1] else phase.end
        ticks = np.arange(phase.start, stop)
        if phase.kind == "single":
            zmp_ref[ticks] = plan.stance(phase.step).position
            continue
        if phase.step < 0:  # the initial double support: onto the first support foot
            a, b = start, plan.stance(0).position
        elif phase.step == len(plan.steps) - 1:  # the last: to the feet's midpoint
            a, b = plan.stance(phase.step).position, end
        else:  # onto the foot that just landed
            a, b = plan.stance(phase.step).position, plan.steps[phase.step].position
        first, last = phase.start, phase.end
        if phase.step < 0:
            first = max(phase.start, phase.end - n_transfer)
        elif phase.step == len(plan.steps) - 1:
            last = min(phase.end, phase.start + n_transfer)
        n = last - first
        for k in ticks:
            s, _ = _blend(min(max(float(k - first), 0.0) / n, 1.0))
            zmp_ref[k] = a + s * (b - a)

    com = preview_com(zmp_ref, gains=gains, position=start)

    swings = []
    for phase in schedule.phases:
        if phase.kind != "single":
            continue
        step = plan.steps[phase.step]
        before = plan.previous(phase.step)
        swings.append(
            SwingTrajectory(
                start=np.array([*before.position, ground_height]),
                end=np.array([*step.position, ground_height]),
                start_yaw=before.yaw,
                end_yaw=step.yaw,
                height=float(step_height),
                t0=phase.start * dt,
                duration=(phase.end - phase.start) * dt,
            )
        )

    time = np.asarray(np.arange(K) * dt, dtype=np.float64)
    feet: dict[Side, FootTrack] = {}
    for side in SIDES:
        pos = np.empty((K, 3))
        yaw = np.empty(K)
        contact = np.ones(K, dtype=bool)
        current = plan.initial[side]
        unwrapped = current.yaw
        for phase in schedule.phases:
            stop = int(K if phase is schedule.phases[-1] else phase.end)
            if phase.kind == "single" and phase.swing == side:
                swing = swings[phase.step]
                for j in range(phase.start, stop):
                    pos[j] = swing.position(j * dt)
                    yaw[j] = unwrapped + (swing.yaw(j * dt) - swing.start_yaw)
                contact[phase.start : stop] = False
                unwrapped += wrap_angle(plan.steps[phase.step].yaw - current.yaw)
                current = plan.steps[phase.step]
            else:
                pos[phase.start : stop] = [*current.position, ground_height]
                yaw[phase.start : stop] = unwrapped
        feet[side] = FootTrack(pos, yaw, contact)
    pelvis_yaw = 0.5 * (feet["left"].yaw + feet["right"].yaw)
    return WalkPattern(
        schedule=schedule,
        gains=gains,
        sole=(float(sole[0]), float(sole[1])),
        time=time,
        zmp_ref=zmp_ref,
        com=com,
        feet=feet,
        pelvis_yaw=pelvis_yaw,
        swings=tuple(swings),
    )

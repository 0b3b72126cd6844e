"""The contact schedule: double and single support phases on the control tick."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from qpik._errors import InvalidInput
from qpik.walk._footsteps import FootstepPlan, Side

PhaseKind = Literal["double", "single"]


def ticks_of(duration: float, dt: float, *, name: str) -> int:
    """``duration`` [s] as a whole number of ticks of ``dt`` [s]; raises
    :class:`~qpik.InvalidInput` if it is not one (to 1e-9 of a tick)."""
    if not (math.isfinite(duration) and duration > 0.0):
        raise InvalidInput(f"{name} must be > 0 [s], got {duration!r}")
    n = round(duration / dt)
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration / dt) * dt:
        raise InvalidInput(
            f"{name} = {duration!r} s is not a whole number of ticks of {dt!r} s "
            f"(nearest: {max(n, 1) * dt:.6g} s)"
        )
    return n


@dataclass(frozen=True)
class Phase:
    """One phase of the schedule, over ticks ``[start, end)``.

    Attributes:
        kind: ``"double"`` (both feet on the ground) or ``"single"`` (one swings).
        start: first tick.
        end: one past the last tick.
        step: in single support, the index in ``plan.steps`` of the step being taken; in
            double support, the index of the step that just landed (-1 before the first).
        swing: the swinging foot's side in single support, else ``None``.
    """

    kind: PhaseKind
    start: int
    end: int
    step: int
    swing: Side | None


@dataclass(frozen=True)
class ContactSchedule:
    """When each foot is in contact: an initial double support, then for each step a
    single support (the step's foot swings) and a double support (the weight moves onto
    it); the last double support lets the CoM settle between the feet.

    Attributes:
        plan: the footsteps.
        dt: the tick [s].
        phases: the phases in time order, covering ticks ``[0, n_ticks)``.
    """

    plan: FootstepPlan
    dt: float
    phases: tuple[Phase, ...]

    @property
    def n_ticks(self) -> int:
        """Ticks covered, the last one being the end of the final double support."""
        return self.phases[-1].end + 1

    @property
    def duration(self) -> float:
        """Time [s] from the first tick to the last."""
        return (self.n_ticks - 1) * self.dt

    def phase_index(self, tick: int) -> int:
        """The index in ``phases`` of the phase holding ``tick`` (the last tick belongs to
        the final phase)."""
        lo, hi = 0, len(self.phases) - 1
        if tick >= self.phases[-1].start:
            return hi
        while lo < hi:
            mid = (lo + hi) // 2
            if tick >= self.phases[mid].end:
                lo = mid + 1
            else:
                hi = mid
        return lo

    def in_contact(self, side: Side, tick: int) -> bool:
        """Whether the ``side`` foot is on the ground at ``tick`` (a foot lifts off at the
        first tick of its single support and is down again at the first tick after it)."""
        phase = self.phases[self.phase_index(tick)]
        return phase.swing != side

    def release_intervals(self, side: Side) -> list[tuple[float, float]]:
        """The ``[start, end]`` times [s] of the ``side`` foot's swings."""
        return [
            (p.start * self.dt, p.end * self.dt)
            for p in self.phases
            if p.kind == "single" and p.swing == side
        ]


def plan_schedule(
    plan: FootstepPlan,
    *,
    single_support: float,
    double_support: float,
    dt: float,
    initial_double_support: float = 2.4,
    final_double_support: float = 2.0,
) -> ContactSchedule:
    """The contact schedule of ``plan`` on a tick ``dt`` [s].

    Args:
        plan: the footsteps.
        single_support: duration of each swing [s].
        double_support: duration of each weight transfer between two swings [s].
        dt: the control tick [s]; every duration must be a whole number of ticks.
        initial_double_support: time [s] before the first swing: the preview controller's
            horizon at rest, then the CoM's move over the first support foot (see
            :func:`plan_walk`).
        final_double_support: time [s] after the last step for the CoM to settle.

    Raises:
        InvalidInput: a duration that is not positive or does not fit the tick, a swing
            shorter than two ticks.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise InvalidInput(f"dt must be > 0 [s], got {dt!r}")
    n_ss = ticks_of(single_support, dt, name="single_support")
    n_ds = ticks_of(double_support, dt, name="double_support")
    n_ini = ticks_of(initial_double_support, dt, name="initial_double_support")
    n_fin = ticks_of(final_double_support, dt, name="final_double_support")
    if n_ss < 2:
        raise InvalidInput(f"single_support = {single_support} s is shorter than two ticks")
    phases = [Phase("double", 0, n_ini, -1, None)]
    tick = n_ini
    last = len(plan.steps) - 1
    for i, step in enumerate(plan.steps):
        phases.append(Phase("single", tick, tick + n_ss, i, step.side))
        tick += n_ss
        n = n_fin if i == last else n_ds
        phases.append(Phase("double", tick, tick + n, i, None))
        tick += n
    return ContactSchedule(plan=plan, dt=float(dt), phases=tuple(phases))

"""Status values of a control tick."""

from __future__ import annotations

import enum


class Status(enum.Enum):
    """Outcome of one :meth:`qpik.Controller.step`.

    Only ``OK`` (and ``LIMIT_VIOLATION`` / ``FALLBACK`` / ``RELAXED`` / ``STUCK``, which
    still command a valid, limit-respecting velocity) move the robot; every other status
    holds it (zero velocity, configuration unchanged).
    """

    OK = "ok"
    """The QP was solved and its solution passed every check."""
    STUCK = "stuck"
    """A valid command was produced but the tasks make no progress (far or singular target)."""
    LIMIT_VIOLATION = "limit_violation"
    """The configuration started outside its joint ranges; the command returns toward
    them at no more than the velocity limits."""
    FALLBACK = "fallback"
    """The configured backend failed on this tick; a fallback backend of the chain produced
    a valid command (``StepResult.backend`` names it, ``StepResult.attempts`` lists the
    failures before it)."""
    RELAXED = "relaxed"
    """The exact constraints could not be met; they were solved as heavily weighted
    objectives instead (see ``StepResult.unmet_constraints``). Also: a bound from the
    previous command (``qpik.AccelerationLimit``) gave way to the position and velocity
    limits, which still hold (``StepResult.message`` names the joints;
    ``docs/acceleration.md``)."""
    INFEASIBLE = "infeasible"
    """The QP has no solution (conflicting limits or constraints); the robot holds."""
    SOLVER_ERROR = "solver_error"
    """The backend raised, or returned a non-finite or wrongly shaped solution; holds."""
    INACCURATE = "inaccurate"
    """The backend's solution violates the bounds or constraints beyond tolerance; holds."""
    INVALID_STATE = "invalid_state"
    """The QP cannot be built from finite data: the configuration, a target, a cost or a
    limit is non-finite (the message names which); holds without calling a backend."""
    FAULT_LATCHED = "fault_latched"
    """Too many consecutive failures: the controller holds until ``reset()``."""

    @property
    def moves(self) -> bool:
        """True when the tick commanded a (possibly zero) valid velocity."""
        return self in _MOVING

    @property
    def ok(self) -> bool:
        """True only for ``Status.OK``."""
        return self is Status.OK


_MOVING = frozenset(
    {Status.OK, Status.STUCK, Status.LIMIT_VIOLATION, Status.FALLBACK, Status.RELAXED}
)

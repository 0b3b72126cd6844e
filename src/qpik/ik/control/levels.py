"""The strict priority levels as stages of a tick: their outcome written into the tick's
facts (:class:`~qpik.ik.control.ledger.TickState`)."""

from __future__ import annotations

from ..qp.assembler import Assembler
from .hierarchy import Hierarchy, LevelOutcome
from .ledger import TickState

__all__ = ["all_levels", "lower_levels"]


def all_levels(
    hierarchy: Hierarchy, qp: Assembler, tick: TickState, commit: float, backend: str
) -> LevelOutcome | None:
    """Strict levels all in one native call if it can: its outcome (``committed``: that
    call also integrated q, as the one-call tick does; ``commit`` 1.0 lets it, 0.0 not),
    with the command in ``tick``; None otherwise (level 0 is then solved on the general
    path)."""
    out = hierarchy.solve_all(qp, tick.dt * commit)
    if not out:
        return None
    tick.status = out.tick_status(tick.status)
    tick.solved(out.velocity, -1.0, out.solve_time, out.iterations, backend)
    return out


def lower_levels(hierarchy: Hierarchy, qp: Assembler, tick: TickState) -> LevelOutcome:
    """The levels below 0, each in the freedom the higher ones leave (after level 0's
    command in ``tick``)."""
    assert tick.v is not None
    out = hierarchy.solve_lower(qp, tick.v)
    tick.status = out.tick_status(tick.status)
    spent, iters = tick.solve_time + out.solve_time, tick.iterations + out.iterations
    tick.solved(out.velocity, -1.0, spent, iters, tick.backend)
    return out

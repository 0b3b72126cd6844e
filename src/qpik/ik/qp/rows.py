"""Inequality rows with both bounds, and their one-sided form for the backends.

The QP layer describes inequality rows as blocks ``l <= C v <= u`` (either side may be
infinite). The backends take one-sided rows ``G v <= h``; :func:`one_sided` converts the
blocks once per assembly, block by block: ``[C; -C] v <= [u; -l]``, leaving out a side
that bounds nothing (a block from mink, ``l = -inf``, gives its own rows unchanged;
negation is exact, so the conversion changes no number).

The floating bases' linear-velocity limits are such blocks (``-v_max <= R^T v_lin <=
v_max``); their stacked form ``[R^T; -R^T] v <= [v_max; v_max]`` is fixed at construction
and rewritten in place by the tick kernel (see :mod:`qpik.ik.qp.workspace`). mink's
limits give one-sided blocks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RangeRows:
    """Rows ``lower <= C v <= upper`` in velocity units.

    Attributes:
        C: Row matrix (m, nv).
        lower: Lower bounds (m,); ``-inf`` where a row has none.
        upper: Upper bounds (m,); ``+inf`` where a row has none.
    """

    C: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def upper_only(cls, G: np.ndarray, h: np.ndarray) -> RangeRows:
        """The rows ``G v <= h`` (mink's form)."""
        return cls(G, np.full(h.shape[0], -np.inf), h)

    @classmethod
    def symmetric(cls, C: np.ndarray, bound: np.ndarray) -> RangeRows:
        """The rows ``-bound <= C v <= bound``."""
        return cls(C, -bound, bound)


def one_sided(blocks: Sequence[RangeRows]) -> tuple[np.ndarray, np.ndarray] | None:
    """``(G, h)`` of the blocks for ``G v <= h``: per block its upper rows ``C v <= u``
    then its lower rows ``-C v <= -l``. A side is left out when it bounds nothing (every
    ``u`` is ``+inf``, or every ``l`` is ``-inf``); otherwise it is taken whole, so a row
    of an emitted side may have an infinite right-hand side (which every backend accepts)
    and a NaN stays visible to the finiteness checks. None when no row remains."""
    G_parts: list[np.ndarray] = []
    h_parts: list[np.ndarray] = []
    for block in blocks:
        C, lo, up = block.C, block.lower, block.upper
        if not C.shape[0]:
            continue
        if not (up == np.inf).all():
            G_parts.append(C)
            h_parts.append(up)
        if not (lo == -np.inf).all():
            G_parts.append(-C)
            h_parts.append(-lo)
    if not G_parts:
        return None
    return np.vstack(G_parts), np.concatenate(h_parts)

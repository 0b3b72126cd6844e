"""One cache of built problems per owner (a configuration, a model), for the one-shot solvers.

``solve_ik`` and ``solve_pose`` are called in loops with the same tasks or frames: the QP
assembly, the backend and the scratch arrays they build are kept per owner, weakly (an
owner that is garbage-collected drops its entries), least recently used first out when
an owner has more than ``size`` of them.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from collections.abc import Hashable
from typing import Any, Generic, TypeVar

__all__ = ["ProblemCache"]

V = TypeVar("V")


class ProblemCache(Generic[V]):
    """Built problems by (owner, key), weakly keyed by the owner.

    Args:
        size: Most entries kept per owner (least recently used dropped); None: no bound.
    """

    def __init__(self, size: int | None = None) -> None:
        self.size = size
        self._entries: weakref.WeakKeyDictionary[Any, OrderedDict[Hashable, V]] = (
            weakref.WeakKeyDictionary()
        )

    def get(self, owner: Any, key: Hashable) -> V | None:
        """The entry of ``key`` for ``owner`` (now the most recently used), or None;
        None too for an owner that cannot be weakly referenced or hashed."""
        try:
            entries = self._entries.get(owner)
        except TypeError:
            return None
        if entries is None:
            return None
        found = entries.get(key)
        if found is not None and self.size is not None:
            entries.move_to_end(key)
        return found

    def put(self, owner: Any, key: Hashable, value: V) -> None:
        """Keep ``value`` for (``owner``, ``key``); nothing for an owner that cannot be
        weakly referenced or hashed."""
        try:
            entries = self._entries.setdefault(owner, OrderedDict())
        except TypeError:
            return
        entries[key] = value
        if self.size is not None:
            while len(entries) > self.size:
                entries.popitem(last=False)

    def count(self, owner: Any) -> int:
        """Number of entries kept for ``owner``."""
        try:
            entries = self._entries.get(owner)
        except TypeError:
            return 0
        return 0 if entries is None else len(entries)

    def values(self, owner: Any) -> list[V]:
        """The entries kept for ``owner`` (least recently used first)."""
        try:
            entries = self._entries.get(owner)
        except TypeError:
            return []
        return [] if entries is None else list(entries.values())

    def clear(self) -> None:
        """Drop every entry."""
        self._entries.clear()

"""One memory budget, shared by the executor's output cache and the process memo.

An :class:`~rendergraph.executor.Executor` is given one number, ``memory_cache_bytes``: how
much it may keep in memory between runs.  Two stores draw on it -- the LRU cache of node
outputs (:class:`~rendergraph.cache.MemoryCache`) and the process memo of loaded scenes,
textures, BVHs and line topology (:data:`rendergraph.memo.MEMO`) -- and together they stay
under it.  When a store grows past the budget, the least recently used entry *of either
store* is dropped, one at a time, until the total fits: every entry carries a stamp from
one process-wide access counter, and each store's oldest entry is the first of its own LRU
order, so finding the globally oldest entry costs one comparison per store.

Why one pool rather than a fixed share for each store: what a graph needs varies too much
for a fixed split.  A sweep over a textured 1M-triangle scene wants most of the budget for
the memo (the scene and its mip pyramids are touched by every run), a deep graph at 4K wants
it for outputs; a split would evict one store's live data while the other's share sits
empty.  Under one LRU, whatever the current runs touch stays, whichever store it is in.

A store attaches itself with :meth:`MemoryBudget.attach` and must provide ``bytes`` (what
it holds), ``_oldest_stamp()`` (the stamp of its least recently used entry, or ``None``)
and ``_evict_oldest()``.  The budget holds stores weakly, so an executor that is dropped
takes its cache with it.  Locks are always taken budget first, then store; a store calls
:meth:`MemoryBudget.settle` only after releasing its own lock.
"""

from __future__ import annotations

import itertools
import threading
import weakref
from typing import Protocol

__all__ = ["MemoryBudget", "stamp"]

#: The next value of the process-wide access counter (later accesses get larger stamps).
stamp = itertools.count().__next__


class BudgetStore(Protocol):
    """What a store that draws on a :class:`MemoryBudget` provides."""

    bytes: int

    def _oldest_stamp(self) -> int | None: ...

    def _evict_oldest(self) -> None: ...


class MemoryBudget:
    """A byte bound shared by several stores, enforced least-recently-used first across all.

    Args:
        max_bytes: the bound; 0 keeps nothing.
    """

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = int(max_bytes)
        # Weak references in a plain list: settle() runs on every cache put, and iterating a
        # WeakSet costs several times more than this.
        self._refs: list[weakref.ref[BudgetStore]] = []
        self._lock = threading.RLock()

    @property
    def used(self) -> int:
        """Bytes held by every attached store."""
        return sum(s.bytes for s in self._live())

    def attach(self, store: BudgetStore) -> None:
        """Count ``store`` against this budget (evicting at once if the total is over)."""
        with self._lock:
            if all(r() is not store for r in self._refs):
                self._refs = [r for r in self._refs if r() is not None] + [weakref.ref(store)]
        self.settle()

    def detach(self, store: BudgetStore) -> None:
        """Stop counting ``store``."""
        with self._lock:
            self._refs = [r for r in self._refs if r() is not None and r() is not store]

    def settle(self) -> None:
        """Evict least recently used entries, across every store, until the total fits."""
        total = 0
        for r in self._refs:  # the common case, lock-free: everything fits
            s = r()
            if s is not None:
                total += s.bytes
        if total <= self.max_bytes:
            return
        with self._lock:
            stores = self._live()
            total = sum(s.bytes for s in stores)
            while total > self.max_bytes:
                oldest, victim = None, None
                for s in stores:
                    t = s._oldest_stamp()
                    if t is not None and (oldest is None or t < oldest):
                        oldest, victim = t, s
                if victim is None:
                    return
                before = victim.bytes
                victim._evict_oldest()
                total -= before - victim.bytes

    def _live(self) -> list[BudgetStore]:
        return [s for r in self._refs if (s := r()) is not None]

    def __repr__(self) -> str:
        return f"MemoryBudget(max_bytes={self.max_bytes}, used={self.used})"

"""One process-wide memo for derived data that outlives a run: loaded scenes, decoded textures,
ray-tracing BVHs, line topology.

The executor's caches hold node *outputs* by content key.  Some work happens below that level
-- parsing a 1M-triangle mesh to find that it has not changed, building a BVH for a geometry
that several nodes trace against, decoding a texture two materials share -- and is worth
keeping between runs of one process.  Before this module each of those kept its own dict or
``lru_cache``, none of them bounded by anything the user set.  Now they all go through
:data:`MEMO`::

    bvh = MEMO.get_or_build("bvh", geometry_key, lambda: build_bvh(positions, faces))

Entries are grouped by *kind* (a short name such as ``"scene"`` or ``"bvh"``) for the run
report's hit and miss counts; keys must be hashable and must identify the content (a file's
path with its mtime and size, a content hash, ...).  The memo is bounded in bytes: the least
recently used entries are dropped when the total passes :attr:`ProcessMemo.max_bytes`.  It
knows nothing of what it stores.

The bound is a :class:`~rendergraph.budget.MemoryBudget`.  On its own the memo has a private
one (:data:`DEFAULT_MAX_BYTES`); an :class:`~rendergraph.executor.Executor` that runs puts the
memo on *its* budget (``MEMO.set_budget(executor.budget)``), which the executor's output cache
draws on too, so outputs and derived data together stay under ``memory_cache_bytes`` and the
least recently used entry of either goes first.  The memo stays on that budget until another
executor runs or :meth:`ProcessMemo.set_budget` is called.  An executor with a zero budget
(which only disables its output cache) leaves the memo where it is.
"""

from __future__ import annotations

import dataclasses
import functools
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

import numpy as np

from .budget import MemoryBudget, stamp

__all__ = ["MEMO", "ProcessMemo", "estimate_nbytes"]

T = TypeVar("T")

#: Default bound of the process memo, until an executor puts it on its own budget.
DEFAULT_MAX_BYTES = 1 << 30


def estimate_nbytes(obj: Any, _depth: int = 0) -> int:
    """Bytes held by the numpy arrays reachable from ``obj`` (through tuples, lists, dicts,
    dataclass fields and instance attributes, four levels deep); an object may say for itself
    with an ``nbytes`` attribute.  Python overhead is not counted."""
    if isinstance(obj, np.ndarray):
        return int(obj.nbytes)
    if _depth > 4 or obj is None or isinstance(obj, (str, bytes, int, float, bool)):
        return len(obj) if isinstance(obj, (str, bytes)) else 0
    own = getattr(obj, "nbytes", None)
    if isinstance(own, (int, np.integer)) and not isinstance(own, bool):
        return int(own)
    if isinstance(obj, dict):
        items: Any = obj.values()
    elif isinstance(obj, (list, tuple, set, frozenset)):
        items = obj
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        items = (getattr(obj, f.name, None) for f in dataclasses.fields(obj))
    elif hasattr(obj, "__dict__"):
        items = vars(obj).values()
    else:
        return 0
    return sum(estimate_nbytes(v, _depth + 1) for v in items)


@dataclasses.dataclass
class KindStats:
    """Hits, misses and current holdings of one kind of entry."""

    hits: int = 0
    misses: int = 0
    entries: int = 0
    bytes: int = 0

    def to_json(self) -> dict[str, int]:
        return dataclasses.asdict(self)


class ProcessMemo:
    """A byte-bounded LRU memo of derived data, shared by everything in one process.

    Args:
        max_bytes: drop least recently used entries beyond this; 0 keeps nothing (every
            call builds).  :meth:`set_budget` may share a budget instead.
    """

    def __init__(self, max_bytes: int = DEFAULT_MAX_BYTES) -> None:
        self._items: OrderedDict[tuple[str, Hashable], list[Any]] = OrderedDict()  # [value, size, stamp]
        self._stats: dict[str, KindStats] = {}
        self._lock = threading.RLock()
        self.bytes = 0
        self.budget = MemoryBudget(max_bytes)
        self.budget.attach(self)

    @property
    def max_bytes(self) -> int:
        """The bound of the budget the memo draws on (shared with other stores, or its own)."""
        return self.budget.max_bytes

    def get_or_build(self, kind: str, key: Hashable, build: Callable[[], T], *,
                     nbytes: int | Callable[[T], int] | None = None,
                     valid: Callable[[T], bool] | None = None) -> T:
        """The memoized value of ``(kind, key)``, building (and keeping) it on a miss.

        Args:
            kind: the entry's group, for statistics (``"scene"``, ``"texture"``, ``"bvh"``...).
            key: hashable, identifies the content the value is derived from.
            build: computes the value; called outside the lock, so builders may themselves
                use the memo.
            nbytes: the value's size, or a function of it; default :func:`estimate_nbytes`.
            valid: for a key that cannot name every input (a scene file names the meshes it
                reads only once parsed), a check of a held value (e.g. by the files' mtimes);
                a held value that fails it counts as a miss and is rebuilt and replaced.
        """
        full = (kind, key)
        if valid is not None:
            with self._lock:
                held = self._items.get(full)
            if held is not None and not valid(held[0]):  # checked outside the lock: it may do I/O
                self.discard(kind, key)  # so the lookup below misses, and the rebuilt value replaces it
        with self._lock:
            stats = self._stats.setdefault(kind, KindStats())
            item = self._items.get(full)
            if item is not None:
                self._items.move_to_end(full)
                item[2] = stamp()
                stats.hits += 1
                return item[0]
            stats.misses += 1
        value = build()
        size = nbytes(value) if callable(nbytes) else (estimate_nbytes(value) if nbytes is None else int(nbytes))
        self.put(kind, key, value, size)
        return value

    def get(self, kind: str, key: Hashable) -> Any | None:
        """The value of ``(kind, key)`` if held (counted as a hit), else ``None`` (not counted)."""
        with self._lock:
            item = self._items.get((kind, key))
            if item is None:
                return None
            self._items.move_to_end((kind, key))
            item[2] = stamp()
            self._stats.setdefault(kind, KindStats()).hits += 1
            return item[0]

    def put(self, kind: str, key: Hashable, value: Any, nbytes: int | None = None) -> None:
        """Keep ``value`` under ``(kind, key)`` (replacing any), then evict down to the bound."""
        size = estimate_nbytes(value) if nbytes is None else int(nbytes)
        with self._lock:
            stats = self._stats.setdefault(kind, KindStats())
            old = self._items.pop((kind, key), None)
            if old is not None:
                self._forget(kind, old[1])
            if size > self.max_bytes:
                return
            self._items[(kind, key)] = [value, size, stamp()]
            stats.entries += 1
            stats.bytes += size
            self.bytes += size
        self.budget.settle()  # outside our lock: the budget locks first, then each store

    def discard(self, kind: str, key: Hashable) -> None:
        """Drop ``(kind, key)`` if held."""
        with self._lock:
            old = self._items.pop((kind, key), None)
            if old is not None:
                self._forget(kind, old[1])

    def set_budget(self, budget: int | MemoryBudget) -> None:
        """Draw on ``budget`` from now on: a shared :class:`~rendergraph.budget.MemoryBudget`
        (the executor's), or a byte count for a budget of the memo's own.  Evicts at once if
        the holdings do not fit."""
        new = budget if isinstance(budget, MemoryBudget) else MemoryBudget(budget)
        with self._lock:
            old, self.budget = self.budget, new
        if old is not new:
            old.detach(self)
            new.attach(self)

    def stats(self) -> dict[str, dict[str, int]]:
        """``{kind: {"hits", "misses", "entries", "bytes"}}`` since the process started (or
        :meth:`reset_stats`)."""
        with self._lock:
            return {k: s.to_json() for k, s in sorted(self._stats.items())}

    def reset_stats(self) -> None:
        """Zero the hit and miss counters (holdings are kept)."""
        with self._lock:
            for s in self._stats.values():
                s.hits = s.misses = 0

    def clear(self) -> None:
        """Drop every entry and every counter."""
        with self._lock:
            self._items.clear()
            self._stats.clear()
            self.bytes = 0

    def memoize(self, kind: str) -> Callable[[Callable[..., T]], Callable[..., T]]:
        """Decorator: keep the results of a pure function of hashable arguments under ``kind``.

        The key is the function's qualified name and its arguments, so use it only where they
        determine the result (small tables computed from a few numbers, say)::

            @MEMO.memoize("halftone_radius")
            def dot_radius_table(cell: float, angle: float, antialias: bool) -> np.ndarray: ...
        """
        def decorate(fn: Callable[..., T]) -> Callable[..., T]:
            name = f"{fn.__module__}.{fn.__qualname__}"

            @functools.wraps(fn)
            def memoized(*args: Any, **kwargs: Any) -> T:
                key = (name, args, tuple(sorted(kwargs.items())))
                return self.get_or_build(kind, key, lambda: fn(*args, **kwargs))

            return memoized

        return decorate

    def __len__(self) -> int:
        return len(self._items)

    def _forget(self, kind: str, size: int) -> None:
        stats = self._stats[kind]
        stats.entries -= 1
        stats.bytes -= size
        self.bytes -= size

    def _oldest_stamp(self) -> int | None:
        with self._lock:
            return next(iter(self._items.values()))[2] if self._items else None

    def _evict_oldest(self) -> None:
        with self._lock:
            if self._items:
                (kind, _), (_, size, _) = self._items.popitem(last=False)
                self._forget(kind, size)


#: The process memo.  An executor bounds it by its memory budget and reports its statistics.
MEMO = ProcessMemo()

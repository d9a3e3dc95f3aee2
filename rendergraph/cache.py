"""Content-addressed caching of node outputs, in memory and on disk.

Every node output has a *content key*: a SHA-256 over the pass name, the pass's code version,
its canonical parameters, the keys of its inputs and, for source passes, a token derived
from the content of the files they read.  Equal keys mean equal values, so a re-run after a
parameter change recomputes only the changed node and what depends on it.

On disk (``--cache DIR``) each output is one file::

    DIR/v1/<key[:2]>/<key>.rgc  =  b"RGCACHE1" | sha256(payload) (32 bytes) | payload

where ``payload`` is an uncompressed ``.npz`` (no pickles: ``allow_pickle=False`` on read).
Files are written atomically.  On read the magic, length and checksum are verified; an
entry that fails is reported (a :class:`CacheWarning`), deleted and recomputed -- never
trusted.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import threading
import warnings
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write
from .budget import MemoryBudget, stamp
from .buffers import BufferSpec, ResourceSpec, TypeSpec

MAGIC = b"RGCACHE1"
_LAYOUT = "v1"


class CacheWarning(UserWarning):
    """A cache entry was unreadable and has been discarded."""


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False, default=str)


def node_key(pass_name: str, code_version: str, params: Mapping[str, Any], input_keys: Mapping[str, str | None],
             token: str | None = None) -> str:
    """The content key of one node: what determines every one of its outputs."""
    blob = _canonical({"pass": pass_name, "version": code_version, "params": params,
                       "inputs": dict(input_keys), "token": token})
    return hashlib.sha256(blob.encode()).hexdigest()


def output_key(node_key_: str, port: str) -> str:
    """The content key of one output port of a node."""
    return hashlib.sha256(f"{node_key_}/{port}".encode()).hexdigest()


def value_nbytes(value: Any) -> int:
    """Bytes held by a buffer or resource (resources may define ``nbytes``)."""
    if isinstance(value, np.ndarray):
        return int(value.nbytes)
    return int(getattr(value, "nbytes", 0) or 0)


class MemoryCache:
    """An in-process LRU cache of output values keyed by content key.

    Args:
        max_bytes: the bound when the cache has a budget of its own; 0 disables the cache.
        budget: a :class:`~rendergraph.budget.MemoryBudget` to share instead (the executor
            shares its own with the process memo); least recently used entries of every
            store on it are evicted first.
    """

    def __init__(self, max_bytes: int = 2 << 30, *, budget: MemoryBudget | None = None) -> None:
        self.budget = budget if budget is not None else MemoryBudget(max_bytes)
        self._items: OrderedDict[str, list[Any]] = OrderedDict()  # key -> [value, size, stamp]
        self._lock = threading.Lock()
        self.bytes = 0
        self.budget.attach(self)

    @property
    def max_bytes(self) -> int:
        return self.budget.max_bytes

    def __contains__(self, key: str) -> bool:
        return key in self._items

    def get(self, key: str) -> Any | None:
        # No lock on the hot path: each step is one atomic dict operation, and an entry
        # evicted meanwhile (by another store's put, from another thread) is still returned.
        item = self._items.get(key)
        if item is None:
            return None
        item[2] = stamp()
        try:
            self._items.move_to_end(key)
        except KeyError:
            pass
        return item[0]

    def put(self, key: str, value: Any) -> None:
        size = value_nbytes(value)
        cap = self.budget.max_bytes
        if size > cap or cap <= 0:
            return
        if isinstance(value, np.ndarray):
            value.flags.writeable = False  # a consumer must never edit a cached buffer in place
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self.bytes -= old[1]
            self._items[key] = [value, size, stamp()]
            self.bytes += size
        self.budget.settle()

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self.bytes = 0

    def __len__(self) -> int:
        return len(self._items)

    def _oldest_stamp(self) -> int | None:
        with self._lock:
            return next(iter(self._items.values()))[2] if self._items else None

    def _evict_oldest(self) -> None:
        with self._lock:
            if self._items:
                _, (_, size, _) = self._items.popitem(last=False)
                self.bytes -= size


class DiskCache:
    """Output values on disk under ``root``, verified on every read.

    Image buffers are stored as arrays; resources whose class implements ``to_payload`` /
    ``from_payload`` as their arrays plus JSON metadata; other resources are not stored.
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        self.events: list[str] = []  # corrupt entries found, for the run report

    def path(self, key: str) -> Path:
        return self.root / _LAYOUT / key[:2] / f"{key}.rgc"

    def __contains__(self, key: str) -> bool:
        return self.path(key).is_file()

    @staticmethod
    def can_store(spec: TypeSpec) -> bool:
        return isinstance(spec, BufferSpec) or (isinstance(spec, ResourceSpec) and spec.serializable)

    def put(self, key: str, value: Any, spec: TypeSpec) -> bool:
        """Store ``value``; returns False when its type cannot live on disk."""
        if not self.can_store(spec):
            return False
        if isinstance(spec, BufferSpec):
            arrays, meta = {"data": np.ascontiguousarray(value)}, {"kind": "buffer"}
        else:
            arrays, rmeta = value.to_payload()
            meta = {"kind": "resource", "resource": spec.name, "meta": rmeta}
        buf = io.BytesIO()
        np.savez(buf, __meta__=np.frombuffer(_canonical(meta).encode(), dtype=np.uint8), **arrays)
        payload = buf.getvalue()
        # Not fsynced: every read verifies the entry, and a torn one is recomputed.
        with atomic_write(self.path(key), durable=False) as fh:
            fh.write(MAGIC)
            fh.write(hashlib.sha256(payload).digest())
            fh.write(payload)
        return True

    def get(self, key: str, spec: TypeSpec, *, where: str = "") -> Any | None:
        """The stored value, or ``None`` when absent or corrupt (then reported and deleted)."""
        path = self.path(key)
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            return self._discard(path, f"cannot be read ({exc})", where)
        if len(raw) < len(MAGIC) + 32 or not raw.startswith(MAGIC):
            return self._discard(path, "has no valid header (truncated or not a cache file)", where)
        digest, payload = raw[len(MAGIC):len(MAGIC) + 32], raw[len(MAGIC) + 32:]
        if hashlib.sha256(payload).digest() != digest:
            return self._discard(path, "fails its checksum (truncated or modified)", where)
        try:
            with np.load(io.BytesIO(payload), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            meta = json.loads(arrays.pop("__meta__").tobytes().decode())
            if meta["kind"] == "buffer":
                value = arrays["data"]
                why = spec.check_array(value)
                if why:
                    return self._discard(path, f"does not match its type: {why}", where)
                return value
            if not isinstance(spec, ResourceSpec) or meta.get("resource") != spec.name:
                return self._discard(path, f"holds a {meta.get('resource')!r}, expected {spec.describe()}", where)
            return spec.type.from_payload(arrays, meta["meta"])
        except Exception as exc:  # noqa: BLE001 - anything unreadable is discarded, never trusted
            return self._discard(path, f"cannot be decoded ({type(exc).__name__}: {exc})", where)

    def _discard(self, path: Path, why: str, where: str) -> None:
        message = f"cache entry {path}{' for ' + where if where else ''} {why}; it was discarded and will be recomputed"
        self.events.append(message)
        warnings.warn(message, CacheWarning, stacklevel=3)
        try:
            path.unlink()
        except OSError:
            pass
        return None

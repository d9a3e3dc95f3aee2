"""Content-addressed caching of node outputs, in memory and on disk.

Every node output has a *content key*: a SHA-256 over the pass name, the pass's code version,
its canonical parameters, the keys of its inputs and, for source passes, a token derived
from the content of the files they read.  Equal keys mean equal values, so a re-run after a
parameter change recomputes only the changed node and what depends on it.

On disk (``--cache DIR``) each output is one file, bound to its key::

    DIR/v2/<key[:2]>/<key>.rgc  =  b"RGCACHE2" | sha256(header + payload) (32 bytes)
                                   | len(header) (4 bytes, big-endian) | header | payload

``header`` is canonical JSON: the entry's ``key``, its ``kind``, the full buffer ``spec``
(or, for a resource, its kind, its Python type and the metadata ``from_payload`` needs) and
every array's name, shape and dtype; ``payload`` is an uncompressed ``.npz`` of those arrays
(no pickles: ``allow_pickle=False`` on read).  Files are written atomically.  A read checks
the magic, the checksum over header and payload, that the header's key is the key asked
for, its spec the spec the consumer expects, and every array against the header (sizes
before anything is allocated); an entry that fails any of it -- truncated, edited, copied
over another key's file, written by another version -- is reported once (a
:class:`CacheWarning`), deleted and recomputed: never trusted.  Entries of older layouts
live in ``DIR/v1`` and are never read.  No cache problem stops a render (see
:class:`DiskCache`); ``docs/cache-and-dumps.md`` is the user's guide.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import stat
import threading
import warnings
import zipfile
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write, pause_point
from .budget import MemoryBudget, stamp
from .buffers import BufferSpec, ResourceSpec, TypeSpec, spec_from_json
from .fileerrors import blocking_file, cause, is_whole_device, name_problem
from .warn import RenderGraphWarning

#: The first bytes of every entry of the current layout.
MAGIC = b"RGCACHE2"
#: The layout's number: in the header, and as the directory ``DIR/v2`` (older layouts' entries
#: stay in ``DIR/v1`` and are never read).
LAYOUT_VERSION = 2
_LAYOUT = f"v{LAYOUT_VERSION}"
#: The ``format`` field of every entry's header.
ENTRY_FORMAT = "rendergraph.cache-entry"


class CacheWarning(RenderGraphWarning):
    """The disk cache had a problem (an entry that cannot be trusted, a directory that cannot
    be written) and the run went on without it for that entry, or for the rest of the run."""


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

    An entry remembers the spec it was stored with, and :meth:`get` given the spec the
    consumer expects returns only a value stored under an equal one, of the right array type:
    a key that some defect made collide across types (a pass whose declared outputs changed
    while its hand-set ``version`` did not) is a miss, never a value of the wrong spec.

    Args:
        max_bytes: the bound when the cache has a budget of its own; 0 disables the cache.
        budget: a :class:`~rendergraph.budget.MemoryBudget` to share instead (the executor
            shares its own with the process memo); least recently used entries of every
            store on it are evicted first.
    """

    def __init__(self, max_bytes: int = 2 << 30, *, budget: MemoryBudget | None = None) -> None:
        self.budget = budget if budget is not None else MemoryBudget(max_bytes)
        self._items: OrderedDict[str, list[Any]] = OrderedDict()  # key -> [value, size, stamp, spec]
        self._lock = threading.Lock()
        self.bytes = 0
        self.budget.attach(self)

    @property
    def max_bytes(self) -> int:
        return self.budget.max_bytes

    def __contains__(self, key: str) -> bool:
        return key in self._items

    def get(self, key: str, spec: TypeSpec | None = None) -> Any | None:
        """The value stored under ``key``, or ``None``; with ``spec``, only if it was stored
        with an equal spec and its array type still matches (else the entry is dropped)."""
        # No lock on the hot path: each step is one atomic dict operation, and an entry
        # evicted meanwhile (by another store's put, from another thread) is still returned.
        item = self._items.get(key)
        if item is None:
            return None
        if spec is not None and not _same_type(item, spec):
            self._drop(key)
            return None
        item[2] = stamp()
        try:
            self._items.move_to_end(key)
        except KeyError:
            pass
        return item[0]

    def put(self, key: str, value: Any, spec: TypeSpec | None = None) -> None:
        """Keep ``value`` under ``key`` (with the spec it satisfies, when given)."""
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
            self._items[key] = [value, size, stamp(), spec]
            self.bytes += size
        self.budget.settle()

    def _drop(self, key: str) -> None:
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self.bytes -= old[1]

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
                _, (_, size, *_) = self._items.popitem(last=False)
                self.bytes -= size


def _same_type(item: list[Any], spec: TypeSpec) -> bool:
    """Whether a memory-cache entry may be handed to a consumer expecting ``spec``."""
    stored, value = item[3], item[0]
    if stored is not None and stored != spec:
        return False
    if isinstance(spec, BufferSpec):
        return (isinstance(value, np.ndarray) and value.ndim == 3 and value.dtype == np.dtype(spec.dtype)
                and (spec.channels is None or value.shape[2] == spec.channels))
    return spec.check_array(value) is None


class _Unusable(Exception):
    """Why an entry's bytes cannot be trusted (internal to :meth:`DiskCache.get`)."""


def _type_name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _array_info(a: np.ndarray) -> dict[str, Any]:
    return {"shape": list(a.shape), "dtype": a.dtype.str}


class DiskCache:
    """Output values on disk under ``root``, bound to their key and verified on every read.

    Image buffers are stored as arrays; resources whose class implements ``to_payload`` /
    ``from_payload`` as their arrays plus JSON metadata; other resources are not stored.

    The disk cache is an optimisation, so no problem with it stops a render: an entry that
    cannot be trusted is reported (one :class:`CacheWarning` per entry and run), discarded
    when it can be deleted, and recomputed; a cache that cannot be written (read-only, full,
    a file where its directory should be) is reported once and then only read, or not used,
    for the rest of the run; an entry that cannot be stored (too large for a file-size limit,
    a directory in its place) is skipped.  :meth:`begin_run` starts each run afresh.

    Attributes:
        events: the messages of this run's problems, for the run report (each was also
            issued as a :class:`CacheWarning`).
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self._given = os.fspath(root)
        self.root = Path(root)
        self.events: list[str] = []
        self._reported: set[str] = set()  # entry paths (and causes) already reported this run
        self._skip: set[Path] = set()  # entries not to store this run
        self._usable: bool | None = None  # None: not checked yet this run
        self._writable = True

    def begin_run(self) -> None:
        """Forget the previous run's problems: each run reports (and retries) afresh."""
        self.events = []
        self._reported.clear()
        self._skip.clear()
        self._usable = None
        self._writable = True

    def path(self, key: str) -> Path:
        return self.root / _LAYOUT / key[:2] / f"{key}.rgc"

    def __contains__(self, key: str) -> bool:
        try:
            return self._check_root() and self.path(key).is_file()
        except OSError:
            return False

    @staticmethod
    def can_store(spec: TypeSpec) -> bool:
        return isinstance(spec, BufferSpec) or (isinstance(spec, ResourceSpec) and spec.serializable)

    # -- writing -----------------------------------------------------------------------------

    def put(self, key: str, value: Any, spec: TypeSpec, *, where: str = "") -> bool:
        """Store ``value``; returns False when it was not stored (its type cannot live on disk,
        or the cache cannot take it -- then said once, and the run goes on)."""
        if not self.can_store(spec) or not self._check_root() or not self._writable:
            return False
        path = self.path(key)
        if path in self._skip:
            return False
        try:
            header, arrays = self._describe(key, value, spec)
            buf = io.BytesIO()
            np.savez(buf, **arrays)
            payload = buf.getvalue()
        except Exception as exc:  # noqa: BLE001 - a value that will not serialize is not cached
            self._skip.add(path)
            self._report(path, f"cache entry {path}{_for(where)} cannot be stored: {type(exc).__name__}: {exc}; "
                               "the output is used but not cached")
            return False
        head = _canonical(header).encode()
        try:
            # A killed writer leaves ".<key>.rgc.partial.*": no entry.  Not fsynced: every read
            # verifies checksum and key, and a torn entry is recomputed (see rendergraph.atomic).
            with atomic_write(path, suffix="", durable=False) as fh:
                fh.write(MAGIC)
                fh.write(hashlib.sha256(head + payload).digest())
                fh.write(len(head).to_bytes(4, "big"))
                fh.write(head)
                half = len(payload) // 2
                fh.write(payload[:half])
                fh.flush()
                pause_point("cache-mid-write")
                fh.write(payload[half:])
        except OSError as exc:
            self._write_failed(path, exc, where)
            return False
        return True

    @staticmethod
    def _describe(key: str, value: Any, spec: TypeSpec) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The header and the arrays of one entry."""
        header: dict[str, Any] = {"format": ENTRY_FORMAT, "layout": LAYOUT_VERSION, "key": key, "kind": spec.kind}
        if isinstance(spec, BufferSpec):
            arrays = {"data": np.ascontiguousarray(value)}
            header["spec"] = spec.to_json()
        else:
            assert isinstance(spec, ResourceSpec)
            raw, meta = value.to_payload()
            arrays = {name: np.ascontiguousarray(a) for name, a in raw.items()}
            header.update(resource=spec.name, type=_type_name(spec.type), meta=meta)
        header["arrays"] = {name: _array_info(a) for name, a in arrays.items()}
        return header, arrays

    def _write_failed(self, path: Path, exc: OSError, where: str) -> None:
        why = cause(exc, path)
        blocker = blocking_file(path) if exc.errno in (errno.ENOTDIR, errno.EEXIST) else None
        if blocker is not None and (blocker == self.root or blocker in self.root.parents):
            self._usable = False
            self._report("root", f"the disk cache {self.root} cannot be used: {why}; the run goes on without it")
        elif is_whole_device(exc):
            self._writable = False
            self._report("write", f"cannot store entries in the disk cache {self.root}: {why} (while writing "
                                  f"{path}); nothing more is stored in it during this run, and the render goes on")
        elif exc.errno == errno.EFBIG:
            self._skip.add(path)
            self._report("efbig", f"cannot store cache entry {path}{_for(where)}: {why}; entries this large are "
                                  "not stored, and the render goes on")
        else:
            self._skip.add(path)
            self._report(path, f"cannot store cache entry {path}{_for(where)}: {why}; the output is used but not "
                               "cached")

    # -- reading -----------------------------------------------------------------------------

    def get(self, key: str, spec: TypeSpec, *, where: str = "") -> Any | None:
        """The stored value, or ``None`` when absent or not trustworthy (then reported, deleted
        when possible, and left to be recomputed)."""
        if not self.can_store(spec) or not self._check_root():
            return None
        path = self.path(key)
        try:
            raw = _read_regular(path)
        except FileNotFoundError:
            return None
        except _NotRegular:
            self._skip.add(path)
            self._report(path, f"cache entry {path}{_for(where)} is not a regular file (a pipe, a device?); it was "
                               "left in place, and the output is recomputed and not stored there")
            return None
        except IsADirectoryError:
            self._skip.add(path)
            self._report(path, f"cache entry {path}{_for(where)} is a directory, not a cache file; it was left in "
                               "place, and the output is recomputed and not stored there")
            return None
        except OSError as exc:
            if exc.errno == errno.ENOTDIR:
                self._skip.add(path)
            self._report(path, f"cache entry {path}{_for(where)} cannot be read: {cause(exc, path)}; it was left "
                               "in place, and the output is recomputed")
            return None
        try:
            return self._decode(raw, key, spec)
        except _Unusable as why:
            self._discard(path, str(why), where)
        except Exception as exc:  # noqa: BLE001 - anything undecodable is discarded, never trusted
            self._discard(path, f"cannot be decoded ({type(exc).__name__}: {exc})", where)
        return None

    def _decode(self, raw: bytes, key: str, spec: TypeSpec) -> Any:
        header, payload = _split(raw)
        if header.get("key") != key:
            other = header.get("key")
            raise _Unusable(f"holds the entry of another key ({str(other)[:12]}...): it was copied or renamed "
                            "from another entry" if isinstance(other, str) else "has no key in its header")
        if header.get("kind") != spec.kind:
            raise _Unusable(f"holds a {header.get('kind')}, expected {spec.describe()}")
        if isinstance(spec, BufferSpec):
            if header.get("spec") != spec.to_json():
                raise _Unusable(f"holds {_described(header.get('spec'))}, expected {spec.describe()}")
        else:
            assert isinstance(spec, ResourceSpec)
            if header.get("resource") != spec.name or header.get("type") != _type_name(spec.type):
                raise _Unusable(f"holds resource {header.get('resource')!r} ({header.get('type')}), expected "
                                f"{spec.describe()} ({_type_name(spec.type)})")
        arrays = _arrays(header, payload)
        if isinstance(spec, BufferSpec):
            if set(arrays) != {"data"}:
                raise _Unusable(f"holds arrays {sorted(arrays)}, expected one 'data' array")
            value = arrays["data"]
        else:
            value = spec.type.from_payload(arrays, header.get("meta"))
        why = spec.check_array(value)
        if why:
            raise _Unusable(f"does not match its type: {why}")
        return value

    def _discard(self, path: Path, why: str, where: str) -> None:
        try:
            path.unlink()
        except FileNotFoundError:
            done = "it was discarded and will be recomputed"
        except OSError as exc:
            done = f"it could not be deleted ({cause(exc, path)}) and the output is recomputed"
            if is_whole_device(exc):
                self._writable = False
                done += "; nothing is stored in the cache during this run"
            else:
                self._skip.add(path)
        else:
            done = "it was discarded and will be recomputed"
        self._report(path, f"cache entry {path}{_for(where)} {why}; {done}")

    # -- the cache as a whole ----------------------------------------------------------------

    def _check_root(self) -> bool:
        """Whether the cache directory can be used at all this run (checked once per run:
        a regular file where it, or one of its parents, should be makes it unusable)."""
        if self._usable is None:
            why = name_problem(self._given)
            if why is not None:
                self._usable = False
                self._report("root", f"the disk cache {self._given!r} cannot be used: {why}; the run goes on "
                                     "without it")
                return False
            blocker = blocking_file(self.root)
            self._usable = blocker is None
            if blocker is not None:
                self._report("root", f"the disk cache {self.root} cannot be used: '{blocker}' is a file, not a "
                                     "directory; the run goes on without it")
        return self._usable

    def _report(self, what: str | Path, message: str) -> None:
        """Warn once per ``what`` (an entry path, or a whole-cache cause) per run."""
        if str(what) in self._reported:
            return
        self._reported.add(str(what))
        self.events.append(message)
        warnings.warn(message, CacheWarning, stacklevel=4)

    def verify(self) -> dict[str, str]:
        """Every entry under the current layout that is not self-consistent (magic, checksum,
        header, the key matching its file name, the arrays matching the header), as
        ``{path: problem}``; empty for a consistent cache.  Reads every entry."""
        problems: dict[str, str] = {}
        for path in sorted((self.root / _LAYOUT).glob("*/*.rgc")):
            if path.name.startswith("."):  # a killed writer's temporary file: never read
                continue
            try:
                header, payload = _split(path.read_bytes())
                if header.get("key") != path.stem:
                    raise _Unusable(f"holds the entry of key {header.get('key')!r}")
                _arrays(header, payload)
            except (OSError, _Unusable, ValueError) as exc:
                problems[str(path)] = str(exc)
        return problems


class _NotRegular(Exception):
    pass


def _read_regular(path: Path) -> memoryview | bytes:
    """The bytes of ``path`` if it is a regular file (following symlinks).  Opened without
    blocking and checked before reading: a FIFO would block forever, ``/dev/zero`` never end."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
        if not stat.S_ISREG(info.st_mode):
            raise _NotRegular()
        # One copy from the page cache into memory that is not zeroed first; the arrays a
        # read returns are views of it.
        buf = np.empty(info.st_size, dtype=np.uint8)
        view, got = memoryview(buf), 0
        while got < len(buf):
            n = os.readv(fd, [view[got:]])
            if n == 0:
                break
            got += n
        extra = []
        while got == len(buf):  # the file grew while being read
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                break
            extra.append(chunk)
        if extra:
            return bytes(view) + b"".join(extra)
        return view[:got]
    finally:
        os.close(fd)


def _for(where: str) -> str:
    return f" for {where}" if where else ""


def _described(spec_json: Any) -> str:
    try:
        return spec_from_json(spec_json).describe()
    except Exception:  # noqa: BLE001 - a foreign header: show what it says
        return f"an unknown type ({_canonical(spec_json)[:80]})"


def _split(raw: bytes | memoryview) -> tuple[dict[str, Any], memoryview]:
    """``(header, payload)`` of an entry's bytes, after its magic, length and checksum."""
    raw = memoryview(raw)
    fixed = len(MAGIC) + 32 + 4
    start = bytes(raw[:fixed])
    if start.startswith(b"RGCACHE") and not start.startswith(MAGIC):
        raise _Unusable(f"was written by another version of rendergraph (magic {start[:8]!r}, expected {MAGIC!r})")
    if len(raw) < fixed or not start.startswith(MAGIC):
        raise _Unusable("has no valid header (truncated or not a cache file)")
    digest = start[len(MAGIC):len(MAGIC) + 32]
    size = int.from_bytes(start[len(MAGIC) + 32:fixed], "big")
    if size > len(raw) - fixed:
        raise _Unusable("is truncated (its header is cut short)")
    if hashlib.sha256(raw[fixed:]).digest() != digest:
        raise _Unusable("fails its checksum (truncated or modified)")
    try:
        header = json.loads(bytes(raw[fixed:fixed + size]).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise _Unusable(f"has a header that is not JSON ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != ENTRY_FORMAT:
        raise _Unusable("has a header that is not a rendergraph cache entry's")
    if header.get("layout") != LAYOUT_VERSION:
        raise _Unusable(f"has layout {header.get('layout')!r}, expected {LAYOUT_VERSION}")
    return header, raw[fixed + size:]


class _ViewReader(io.RawIOBase):
    """A read-only, seekable file over a buffer, without copying it (for :mod:`zipfile`)."""

    def __init__(self, data: bytes | memoryview) -> None:
        self._data = memoryview(data)
        self._pos = 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: len(self._data)}[whence]
        self._pos = max(0, base + offset)
        return self._pos

    def readinto(self, b: Any) -> int:
        chunk = self._data[self._pos:self._pos + len(b)]
        n = len(chunk)
        memoryview(b).cast("B")[:n] = chunk
        self._pos += n
        return n


def _stored_array(payload: bytes | memoryview, member: zipfile.ZipInfo) -> np.ndarray:
    """The ``.npy`` array of an uncompressed zip member, as a read-only view of ``payload``
    (no copy: a 40 MB entry decodes in microseconds rather than the 50 ms ``np.load`` takes)."""
    local = bytes(payload[member.header_offset:member.header_offset + 30])
    if len(local) < 30 or local[:4] != b"PK\x03\x04":
        raise _Unusable(f"has a damaged payload (member {member.filename!r} has no local header)")
    start = member.header_offset + 30 + int.from_bytes(local[26:28], "little") + int.from_bytes(local[28:30], "little")
    head = io.BytesIO(bytes(payload[start:start + min(member.file_size, 1 << 16)]))
    try:
        version = np.lib.format.read_magic(head)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(head)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(head)
        else:
            raise ValueError(f".npy format {version[0]}.{version[1]} is not written by this version")
    except ValueError as exc:
        raise _Unusable(f"has a damaged array {member.filename!r} ({exc})") from None
    if dtype.hasobject:
        raise _Unusable(f"holds array {member.filename.removesuffix('.npy')!r} as Python objects (a pickle), "
                        "which are never loaded")
    count = int(np.prod(shape, dtype=np.int64))
    offset = start + head.tell()
    if offset + count * dtype.itemsize > start + member.file_size or start + member.file_size > len(payload):
        raise _Unusable(f"has array {member.filename!r} cut short")
    a = np.frombuffer(payload, dtype=dtype, count=count, offset=offset)
    a = a.reshape(shape[::-1]).T if fortran else a.reshape(shape)
    a.flags.writeable = False
    return a


def _arrays(header: Mapping[str, Any], payload: bytes | memoryview) -> dict[str, np.ndarray]:
    """The payload's arrays, each checked against the header's names, shapes and dtypes --
    and their declared size against the payload's, before anything is allocated."""
    declared = header.get("arrays")
    if not isinstance(declared, dict) or not declared:
        raise _Unusable("lists no arrays in its header")
    total = 0
    for name, info in declared.items():
        try:
            shape, dtype = tuple(int(n) for n in info["shape"]), np.dtype(info["dtype"])
        except (KeyError, TypeError, ValueError):
            raise _Unusable(f"describes array {name!r} wrongly in its header") from None
        if dtype.hasobject or any(n < 0 for n in shape):
            raise _Unusable(f"declares array {name!r} as {dtype} {shape}")
        total += int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if total > len(payload):
        raise _Unusable(f"declares {total} bytes of arrays in a payload of {len(payload)} (truncated or forged)")
    try:
        with zipfile.ZipFile(_ViewReader(payload)) as zf:  # io.BytesIO would copy the payload
            members = {i.filename: i for i in zf.infolist()}
    except zipfile.BadZipFile as exc:
        raise _Unusable(f"has a payload that is not an .npz ({exc})") from None
    if set(members) != {f"{name}.npy" for name in declared}:
        raise _Unusable(f"holds arrays {sorted(m.removesuffix('.npy') for m in members)}, its header lists "
                        f"{sorted(declared)}")
    if any(m.compress_type != zipfile.ZIP_STORED for m in members.values()):
        raise _Unusable("has a compressed payload (entries are stored uncompressed)")
    arrays = {name: _stored_array(payload, members[f"{name}.npy"]) for name in declared}
    for name, a in arrays.items():
        info = declared[name]
        if list(a.shape) != list(info["shape"]) or a.dtype != np.dtype(info["dtype"]):
            raise _Unusable(f"holds array {name!r} as {a.dtype} {a.shape}, its header says "
                            f"{np.dtype(info['dtype'])} {tuple(info['shape'])}")
    return arrays

"""OpenEXR files as ordered dicts of 2-D arrays: :func:`write_exr` and :func:`read_exr`.

A file holds one single-part scanline image of ``(H, W)`` channels, each stored as

============================  ==========  ================================================
array dtype given             EXR type    read back as
============================  ==========  ================================================
any float (name in ``half``)  HALF        ``float16``
any float (otherwise)         FLOAT       ``float32`` (float64 input is rounded; values
                                          beyond float32 range become +-inf)
uint8, uint16, uint32         UINT        ``uint32``
int8, int16, int32            UINT        ``int32``: the bits are stored as they are
                                          (``-1`` is ``0xFFFFFFFF`` on disk) and the
                                          channel is listed in :data:`INT32_ATTRIBUTE`
int64, uint64                 UINT        as int32 / uint32 when every value fits one of
                                          them, otherwise an :class:`ExrError`
============================  ==========  ================================================

Conventions written into every file (other EXR tools just see extra attributes):

* Channel order.  EXR sorts channels by name, so the order the caller gave is stored as a
  string-vector attribute :data:`ORDER_ATTRIBUTE`; :func:`read_exr` restores it.  Files
  written by other tools come back in the file's (alphabetical) order.
* Custom header attributes.  Every user key ``k`` is stored as ``rendergraph/k`` (see
  :data:`HEADER_PREFIX`; the slash is the namespace separator other renderers use too:
  ``arnold/...``, ``cryptomatte/...``), so no user key can clash with a standard attribute
  such as ``compression``, ``comment`` or ``owner``.  Values may be ``str`` (exact), ``int``
  (stored as EXR ``int``: must fit in int32) or ``float`` (stored as EXR ``float``: the
  binding has no way to write a ``double``, so the value read back is rounded to
  float32).  ``bool`` is refused: it would come back as an ``int``.  The full stored
  name must be at most 255 bytes of UTF-8.  The two internal attributes
  (:data:`ORDER_ATTRIBUTE`, :data:`INT32_ATTRIBUTE`) share the prefix; their names are
  reserved and never reported as user header.  Files written before the prefix was unified
  (user keys under ``rendergraph:``, internal ones under ``rendergraph.``) still read.
* Standard attributes (``attributes=``): unprefixed, for what other tools understand:
  ``worldToCamera`` / ``worldToNDC`` (a ``(4, 4)`` matrix, stored as ``M44f``),
  ``screenWindowWidth`` (float), ``screenWindowCenter`` (a 2-vector, ``V2f``),
  ``cryptomatte/<key>/name`` (str) ...
* Multi-part files (:func:`write_exr_parts`, :func:`read_exr_parts`): each part is one
  :class:`ExrPart` / :class:`ExrImage` with its own name, channels, size and header.
  OpenEXR requires parts to share their display window, so every part's display window is
  the first part's size; a part of another size keeps its own data window.

Quirks of the OpenEXR 3.5 Python binding (``OpenEXR.File``) that this module works around:

* Reading without ``separate_channels=True`` merges ``R,G,B[,A]`` into one ``"RGB"`` /
  ``"RGBA"`` ``(H, W, 3|4)`` array and ``color.R,G,B,A`` into ``"color"``; we always read
  with ``separate_channels=True``.
* A non-contiguous array (``img[..., 0]``) is written with the wrong pixels, silently; we
  pass contiguous copies.
* Only float32, float16 and uint32 arrays are accepted; int32 and float64 are refused.
* Ints are written as 32-bit ``int`` attributes with silent wraparound (``2**31`` reads
  back negative); numpy integer scalars are refused; attribute names longer than 255
  bytes are silently dropped.  We check all three before writing.
* ``File(header, channels)`` replaces the arrays in the ``channels`` dict it is given by
  ``Channel`` objects, and adds ``dataWindow`` to ``header``; we pass throw-away dicts.
* Parts of a multi-part file must agree on ``displayWindow``; the binding otherwise sets
  each part's display window to its data window and the library refuses to read the file
  ("Conflicting attributes found for header").  We set it explicitly.
* A file whose pixel data is truncated or corrupt does not raise: the constructor prints
  ``Warning: Exception raised reading pixel data ...`` to ``sys.stdout`` and returns a
  file with zero parts, and the C core prints its own diagnosis on file descriptor 2.  We
  capture both while the library runs (see :func:`_native_output`; this serialises EXR
  I/O between threads) and raise an :class:`ExrError` that quotes what the library said.
* A file that is not EXR, or is cut inside the header, raises ``RuntimeError("Unable to
  open '...' for read")``; corrupt header strings raise ``UnicodeDecodeError``.  EXR has
  no checksums, so a flipped bit in uncompressed pixel data is not detected at all.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import io
import os
import sys
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Union

import numpy as np
import OpenEXR

from .atomic import atomic_path
from .errors import ExrError, FileAccessError
from .fileerrors import cause, file_error

__all__ = [
    "COMPRESSIONS",
    "HEADER_PREFIX",
    "INT32_ATTRIBUTE",
    "LOSSLESS_COMPRESSIONS",
    "ORDER_ATTRIBUTE",
    "ExrFileNotFoundError",
    "ExrWriteError",
    "exr_frame",
    "ExrImage",
    "ExrPart",
    "HeaderValue",
    "read_exr",
    "read_exr_parts",
    "write_exr",
    "write_exr_parts",
]

HeaderValue = Union[str, int, float]

#: User header key ``k`` is stored as attribute ``HEADER_PREFIX + k``.
HEADER_PREFIX = "rendergraph/"
#: String-vector attribute: the channel names in the order the writer gave them.
ORDER_ATTRIBUTE = HEADER_PREFIX + "channelOrder"
#: String-vector attribute: channels whose UINT bits are to be read back as int32.
INT32_ATTRIBUTE = HEADER_PREFIX + "int32Channels"
_RESERVED_KEYS = frozenset({ORDER_ATTRIBUTE[len(HEADER_PREFIX):], INT32_ATTRIBUTE[len(HEADER_PREFIX):]})
# Files written before the prefix was unified: user keys and internal attributes.
_LEGACY_HEADER_PREFIX = "rendergraph:"
_LEGACY_ORDER_ATTRIBUTE = "rendergraph.channelOrder"
_LEGACY_INT32_ATTRIBUTE = "rendergraph.int32Channels"
MAX_ATTRIBUTE_NAME_BYTES = 255  # longer names are silently dropped by the library
#: Attributes the library manages per part; ``attributes=`` may not set them.
_STRUCTURAL = frozenset({"channels", "compression", "dataWindow", "displayWindow", "lineOrder", "type", "name",
                         "tiles", "version", "chunkCount", "pixelAspectRatio"})

_INT32 = np.iinfo(np.int32)
_UINT32 = np.iinfo(np.uint32)
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_MAGIC = b"\x76\x2f\x31\x01"


def _compression_table() -> dict[str, OpenEXR.Compression]:
    table = {}
    for member_name, member in OpenEXR.Compression.__members__.items():
        if member_name.startswith("NUM_"):
            continue
        short = member_name.removesuffix("_COMPRESSION").lower()
        table["none" if short == "no" else short] = member
    return table


#: Compression names accepted by :func:`write_exr` (those this OpenEXR build knows).
COMPRESSIONS: dict[str, OpenEXR.Compression] = _compression_table()
#: Compressions that return every pixel bit for bit.  ``pxr24`` rounds float32 to 24
#: bits, ``b44``/``b44a`` are lossy for half, ``dwaa``/``dwab`` for colour-named channels.
LOSSLESS_COMPRESSIONS = frozenset({"none", "rle", "zips", "zip", "piz", "zstd", "htj2k256", "htj2k32", "lj2k"}
                                  & COMPRESSIONS.keys())


class ExrFileNotFoundError(ExrError, FileNotFoundError):
    """The EXR file to read does not exist."""


class ExrWriteError(FileAccessError, ExrError):
    """The EXR file cannot be written: no space, a file-size limit, no permission (the message
    names the file and the cause in words)."""


@dataclass(frozen=True)
class ExrImage:
    """The pixels and custom header of one EXR file.

    Attributes:
        channels: name -> ``(H, W)`` array, in the order the file was written with (see
            :data:`ORDER_ATTRIBUTE`); dtype float32, float16, uint32 or int32.
        header: the custom attributes, keys without :data:`HEADER_PREFIX`; values are
            ``str``, ``int`` or ``float`` (or whatever another tool stored under the prefix).
        shape: ``(H, W)``.
        dtypes: name -> dtype of ``channels[name]``, in the same order.
        attributes: every other attribute except the structural ones (channels,
            compression, windows, ...), as the binding returns them: ``worldToCamera`` is a
            ``(4, 4) float32`` array, ``screenWindowWidth`` a ``float``, strings ``str``.
        name: the part's name (``""`` for a single-part file without one).
    """

    channels: dict[str, np.ndarray]
    header: dict[str, HeaderValue]
    shape: tuple[int, int]
    dtypes: dict[str, np.dtype]
    attributes: dict[str, Any] = field(default_factory=dict)
    name: str = ""


@dataclass(frozen=True)
class ExrPart:
    """One part to write with :func:`write_exr_parts` (arguments as for :func:`write_exr`)."""

    name: str
    channels: Mapping[str, np.ndarray]
    header: Mapping[str, HeaderValue] = field(default_factory=dict)
    attributes: Mapping[str, Any] = field(default_factory=dict)
    half: Iterable[str] = ()


def write_exr(
    path: str | os.PathLike[str],
    channels: Mapping[str, np.ndarray],
    *,
    header: Mapping[str, HeaderValue] | None = None,
    attributes: Mapping[str, Any] | None = None,
    half: Iterable[str] = (),
    compression: str = "zip",
) -> None:
    """Write ``channels`` to ``path`` as a single-part scanline EXR, atomically.

    Args:
        path: destination; its directory is created.  A reader sees the old file or the
            complete new one, never half of it.
        channels: name -> ``(H, W)`` array, all the same shape, ``H, W >= 1``.  Names are
            any non-empty strings without NUL (``normal.X``, ``gbuffer.albedo.R``); their
            order is kept.  See the module docstring for how each dtype is stored.
        header: custom attributes, stored under :data:`HEADER_PREFIX`.
        attributes: standard (unprefixed) attributes: ``str``, ``int``, ``float``, a
            ``(4, 4)`` matrix (``M44f``) or a 2-vector (``V2f``).  Names the library manages
            (``channels``, ``compression``, the windows ...) and names under
            :data:`HEADER_PREFIX` are refused.
        half: names of float channels to store as half (float16); a single ``str`` is one name.
        compression: a key of :data:`COMPRESSIONS`; the default ``"zip"`` is lossless.

    Raises:
        ExrError: bad channel names, shapes, dtypes or header values (nothing is
            written), or the library failed to write (no file is left behind).
    """
    write_exr_parts(path, [ExrPart("", channels, header or {}, attributes or {}, half)], compression=compression)


def write_exr_parts(path: str | os.PathLike[str], parts: Iterable[ExrPart], *, compression: str = "zip") -> None:
    """Write ``parts`` to ``path``: one part as a single-part file, several as a multi-part
    file (each part needs a unique non-empty name then).  Atomic, as :func:`write_exr`.

    Every part's display window is the first part's size (OpenEXR requires parts to share
    it); each part's data window is its own size.
    """
    where = os.fspath(path)
    parts = list(parts)
    if not parts:
        raise ExrError("no parts to write", file=where, hint="pass at least one ExrPart")
    if compression not in COMPRESSIONS:
        raise ExrError(f"unknown EXR compression {compression!r}", file=where,
                       hint=f"use one of {', '.join(sorted(COMPRESSIONS))}")
    if len(parts) > 1:
        names = [p.name for p in parts]
        if any(not isinstance(n, str) or not n for n in names) or len(set(names)) != len(names):
            raise ExrError(f"the parts of a multi-part file need unique non-empty names, got {names}", file=where)
    encoded = []
    display = None
    for part in parts:
        half = part.half
        arrays, int32_names = _encode_channels(part.channels, {half} if isinstance(half, str) else set(half), where)
        attrs = _encode_attributes(part.attributes, where)
        attrs.update(_encode_header(part.header, where))
        attrs["compression"] = COMPRESSIONS[compression]
        attrs["type"] = OpenEXR.scanlineimage
        attrs[ORDER_ATTRIBUTE] = list(arrays)
        if int32_names:
            attrs[INT32_ATTRIBUTE] = int32_names
        h, w = next(iter(arrays.values())).shape
        if display is None:
            display = (np.array([0, 0], np.int32), np.array([w - 1, h - 1], np.int32))
        attrs["displayWindow"] = (display[0].copy(), display[1].copy())
        encoded.append((part.name, attrs, arrays))

    with atomic_path(where) as tmp:
        with _native_output() as said:
            try:
                if len(encoded) == 1:
                    name, attrs, arrays = encoded[0]
                    if name:
                        attrs["name"] = name
                    OpenEXR.File(attrs, dict(arrays)).write(str(tmp))
                else:
                    OpenEXR.File([OpenEXR.Part(attrs, dict(arrays), name) for name, attrs, arrays in encoded]
                                 ).write(str(tmp))
            except Exception as exc:
                # The library reports an OS error as text naming the temporary file; say it
                # about the target, in words.
                text = str(exc).replace(str(tmp), where)
                code = _errno_in(text)
                if code is not None:
                    raise file_error(OSError(code, os.strerror(code)), where, cls=ExrWriteError) from exc
                raise ExrError(f"could not write the EXR file: {text}{_quote(said().replace(str(tmp), where))}",
                               file=where, hint="check the disk space and permissions of the directory") from exc


def _errno_in(text: str) -> int | None:
    """The errno whose C-library text (``File too large``) the library's message quotes, if any."""
    for code in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EACCES, errno.EROFS, errno.EIO, errno.EISDIR,
                 errno.ENOTDIR):
        if os.strerror(code) in text:
            return code
    return None


def read_exr(path: str | os.PathLike[str]) -> ExrImage:
    """Read a single-part, flat (not deep) EXR written by :func:`write_exr` or another tool.

    Returns:
        An :class:`ExrImage` with ``(H, W)`` channels in the written order.

    Raises:
        ExrFileNotFoundError: ``path`` does not exist.
        ExrError: ``path`` is not an EXR file, is truncated or corrupt, has several parts
            (read those with :func:`read_exr_parts`) or deep data, or its channels are not all
            ``(H, W)`` (subsampled channels).
    """
    parts = read_exr_parts(path)
    if len(parts) > 1:
        raise ExrError(f"the file has {len(parts)} parts; only single-part EXR files are supported here",
                       file=os.fspath(path),
                       hint="read it with rendergraph.exr.read_exr_parts, or pick a node with the exr "
                            "pass's 'node' parameter")
    return parts[0]


def exr_frame(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """``(H, W)`` of the largest part of an EXR file, from its header alone (for the memory
    estimate); ``None`` when the header cannot be read (reading the file says why)."""
    where = os.fspath(path)
    try:
        _check_is_exr(Path(where), where)
        with _native_output():
            with OpenEXR.File(where, header_only=True) as exr_file:
                shapes = [_data_window_shape(dict(part.header)) for part in exr_file.parts]
    except Exception:  # noqa: BLE001 - an estimate only: the read proper reports the problem
        return None
    return max(shapes, key=lambda s: s[0] * s[1]) if shapes else None


def read_exr_parts(path: str | os.PathLike[str]) -> list[ExrImage]:
    """Read every part of a flat EXR file (one for a single-part file), in file order.

    Raises:
        As :func:`read_exr`, except that several parts are fine.
    """
    where = os.fspath(path)
    _check_is_exr(Path(where), where)
    raw = []
    with _native_output() as said:
        try:
            with OpenEXR.File(where, separate_channels=True) as exr_file:
                if len(exr_file.parts) == 0:
                    raise _Truncated()
                for part in exr_file.parts:
                    attrs = dict(part.header)  # the live dict is emptied on __exit__
                    found = {name: ch.pixels for name, ch in part.channels.items()}
                    sampling = {name: (ch.xSampling, ch.ySampling) for name, ch in part.channels.items()}
                    raw.append((attrs, found, sampling))
        except _Truncated:
            raise ExrError(f"the pixel data cannot be read (truncated or corrupt file){_quote(said())}",
                           file=where, hint="write the file again") from None
        except Exception as exc:
            raise ExrError(f"the header cannot be read (truncated or corrupt file): {exc}{_quote(said())}",
                           file=where, hint="write the file again") from exc
    return [_decode_part(attrs, found, sampling, where) for attrs, found, sampling in raw]


def _decode_part(attrs: dict[str, Any], found: dict[str, np.ndarray], sampling: dict[str, tuple[int, int]],
                 where: str) -> ExrImage:
    if str(attrs.get("type", "")).endswith(("deepscanline", "deeptile")):
        raise ExrError("the file holds deep data; only flat images are supported", file=where)
    shape = _data_window_shape(attrs)
    for name, pixels in found.items():
        if pixels is None or pixels.shape != shape or sampling[name] != (1, 1):
            got = "no pixels" if pixels is None else "x".join(map(str, pixels.shape))
            raise ExrError(
                f"channel '{name}' is {got} (sampling {sampling[name][0]}x"
                f"{sampling[name][1]}) but the image is {shape[0]}x{shape[1]}; all channels must be full size",
                file=where, hint="write the file without subsampled channels")

    int32 = _string_list(attrs.get(INT32_ATTRIBUTE)) or _string_list(attrs.get(_LEGACY_INT32_ATTRIBUTE))
    for name in int32:
        if name in found and found[name].dtype == np.uint32:
            found[name] = found[name].view(np.int32)
    order = _string_list(attrs.get(ORDER_ATTRIBUTE)) or _string_list(attrs.get(_LEGACY_ORDER_ATTRIBUTE))
    written = [n for n in order if n in found]
    ordered = {n: found[n] for n in dict.fromkeys(written + list(found))}
    internal = {ORDER_ATTRIBUTE, INT32_ATTRIBUTE, _LEGACY_ORDER_ATTRIBUTE, _LEGACY_INT32_ATTRIBUTE}
    custom: dict[str, Any] = {}
    for prefix in (_LEGACY_HEADER_PREFIX, HEADER_PREFIX):  # the current prefix wins
        custom.update({k[len(prefix):]: v for k, v in attrs.items() if k.startswith(prefix) and k not in internal})
    other = {k: v for k, v in attrs.items()
             if k not in _STRUCTURAL and k not in internal and not k.startswith((HEADER_PREFIX, _LEGACY_HEADER_PREFIX))}
    return ExrImage(channels=ordered, header=custom, shape=shape, dtypes={n: a.dtype for n, a in ordered.items()},
                    attributes=other, name=str(attrs.get("name", "")))


# -- writing helpers ----------------------------------------------------------------------------


def _encode_channels(channels: Mapping[str, np.ndarray], half: set[str],
                     where: str) -> tuple[dict[str, np.ndarray], list[str]]:
    """Validate and convert to contiguous float32 / float16 / uint32 ``(H, W)`` arrays."""
    if not channels:
        raise ExrError("no channels to write", file=where, hint="pass at least one (H, W) array")
    unknown = sorted(half - set(channels))
    if unknown:
        raise ExrError(f"half= names channel(s) not being written: {', '.join(map(repr, unknown))}",
                       file=where, hint=f"channels are {', '.join(map(repr, channels))}")
    out: dict[str, np.ndarray] = {}
    int32_names: list[str] = []
    shape: tuple[int, ...] | None = None
    first = ""
    for name, value in channels.items():
        if not isinstance(name, str) or not name or "\0" in name:
            raise ExrError(f"channel name {name!r} is not a non-empty string without NUL", file=where)
        array = np.asarray(value)
        if array.ndim != 2 or 0 in array.shape:
            raise ExrError(f"channel '{name}' has shape {array.shape}; expected a non-empty (H, W) array",
                           file=where, hint="split (H, W, C) buffers into one channel per component")
        if shape is None:
            shape, first = array.shape, name
        elif array.shape != shape:
            raise ExrError(f"channel '{name}' has shape {array.shape} but '{first}' has {shape}; "
                           "all channels must be the same size", file=where)
        stored, is_int32 = _storage_array(name, array, name in half, where)
        out[name] = np.ascontiguousarray(stored)
        if is_int32:
            int32_names.append(name)
    return out, int32_names


def _storage_array(name: str, array: np.ndarray, as_half: bool, where: str) -> tuple[np.ndarray, bool]:
    """The array the binding can write, and whether it is int32 bits stored as UINT."""
    kind = array.dtype.kind
    if kind == "f":
        with np.errstate(over="ignore", under="ignore"):  # documented: out of range -> +-inf or 0
            return array.astype(np.float16 if as_half else np.float32), False
    if as_half:
        raise ExrError(f"channel '{name}' is {array.dtype}, so it cannot be stored as half",
                       file=where, hint="remove it from half= or convert it to float first")
    if kind in "ui":
        if array.dtype.itemsize <= 4:
            if kind == "u":
                return array.astype(np.uint32), False
            return array.astype(np.int32).view(np.uint32), True
        lo, hi = int(array.min()), int(array.max())
        if 0 <= lo and hi <= _UINT32.max and kind == "u":
            return array.astype(np.uint32), False
        if _INT32.min <= lo and hi <= _INT32.max:
            return array.astype(np.int32).view(np.uint32), True
        if 0 <= lo and hi <= _UINT32.max:
            return array.astype(np.uint32), False
        raise ExrError(f"channel '{name}' ({array.dtype}) holds values in [{lo}, {hi}], which fit neither "
                       "int32 nor uint32 (EXR stores 32-bit integers only)", file=where)
    raise ExrError(f"channel '{name}' has dtype {array.dtype}; EXR stores floats and 32-bit integers",
                   file=where, hint="convert it with .astype(np.float32) or .astype(np.uint32)")


def _encode_header(header: Mapping[str, HeaderValue], where: str) -> dict[str, object]:
    """Prefix user keys and check that every value survives the binding unchanged."""
    out: dict[str, object] = {}
    for key, value in header.items():
        if not isinstance(key, str) or not key or "\0" in key:
            raise ExrError(f"header key {key!r} is not a non-empty string without NUL", file=where)
        if key in _RESERVED_KEYS:
            raise ExrError(f"header key '{key}' is reserved for rendergraph's own bookkeeping", file=where,
                           hint="use another key")
        stored = HEADER_PREFIX + key
        if len(stored.encode("utf-8")) > MAX_ATTRIBUTE_NAME_BYTES:
            raise ExrError(f"header key {key[:40]!r}... is too long: EXR attribute names are at most "
                           f"{MAX_ATTRIBUTE_NAME_BYTES} bytes including the prefix {HEADER_PREFIX!r}", file=where)
        if isinstance(value, (bool, np.bool_)):
            raise ExrError(f"header value for '{key}' is a bool, which EXR would store as an int",
                           file=where, hint=f"pass int({value}) or str({value})")
        if isinstance(value, str):
            out[stored] = value
        elif isinstance(value, (int, np.integer)):
            if not _INT32.min <= int(value) <= _INT32.max:
                raise ExrError(f"header value for '{key}' is {value}, outside the 32-bit EXR int range",
                               file=where, hint=f"pass it as a string: str({value})")
            out[stored] = int(value)
        elif isinstance(value, (float, np.floating)):
            if np.isfinite(value) and abs(float(value)) > _FLOAT32_MAX:
                raise ExrError(f"header value for '{key}' is {value}, beyond the 32-bit EXR float range",
                               file=where, hint=f"pass it as a string: repr({value})")
            out[stored] = float(value)
        else:
            raise ExrError(f"header value for '{key}' is a {type(value).__name__}; use str, int or float",
                           file=where, hint="encode other values as a string, e.g. with json.dumps")
    return out


def _encode_attributes(attributes: Mapping[str, Any], where: str) -> dict[str, object]:
    """Check standard (unprefixed) attributes and convert them to what the binding writes."""
    out: dict[str, object] = {}
    for key, value in attributes.items():
        if not isinstance(key, str) or not key or "\0" in key:
            raise ExrError(f"attribute name {key!r} is not a non-empty string without NUL", file=where)
        if key in _STRUCTURAL or key.startswith((HEADER_PREFIX, _LEGACY_HEADER_PREFIX)):
            raise ExrError(f"attribute '{key}' cannot be set directly", file=where,
                           hint="pass custom keys with header=, and let the writer manage the structure")
        if len(key.encode("utf-8")) > MAX_ATTRIBUTE_NAME_BYTES:
            raise ExrError(f"attribute name {key[:40]!r}... is longer than {MAX_ATTRIBUTE_NAME_BYTES} bytes",
                           file=where)
        if isinstance(value, (bool, np.bool_)):
            raise ExrError(f"attribute '{key}' is a bool, which EXR would store as an int", file=where)
        if isinstance(value, str):
            out[key] = value
        elif isinstance(value, (int, np.integer)) and _INT32.min <= int(value) <= _INT32.max:
            out[key] = int(value)
        elif isinstance(value, (float, np.floating)) and not abs(float(value)) > _FLOAT32_MAX:
            out[key] = float(value)
        else:
            a = np.asarray(value) if isinstance(value, (list, tuple, np.ndarray)) else None
            if a is not None and a.shape in ((4, 4), (2,)) and a.dtype.kind in "fiu" and np.isfinite(a).all() \
                    and np.abs(a).max(initial=0.0) <= _FLOAT32_MAX:
                out[key] = np.ascontiguousarray(a, dtype=np.float32)
            else:
                raise ExrError(f"attribute '{key}' cannot be stored: {type(value).__name__} "
                               f"{getattr(a, 'shape', '')}".rstrip(), file=where,
                               hint="use str, a 32-bit int or float, a finite (4, 4) matrix or a 2-vector")
    return out


# -- reading helpers ----------------------------------------------------------------------------


class _Truncated(Exception):
    pass


def _check_is_exr(path: Path, where: str) -> None:
    if not path.exists():
        raise ExrFileNotFoundError("no such EXR file", file=where, hint="check the path")
    if path.is_dir():
        raise ExrError("is a directory, not an EXR file", file=where)
    if not path.is_file():  # a FIFO or device would block the reader, or never end
        raise ExrError("is not a regular file (a pipe or a device?), so it is not read as an EXR file", file=where)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise ExrError(f"cannot open the file: {cause(exc, where)}", file=where) from exc
    if not magic:
        raise ExrError("the file is empty, not an OpenEXR file", file=where, hint="write the file again")
    if magic != _MAGIC:
        raise ExrError(f"not an OpenEXR file (it starts with {magic!r}, not {_MAGIC!r})", file=where,
                       hint="point at an .exr file")


def _data_window_shape(attrs: Mapping[str, object]) -> tuple[int, int]:
    lo, hi = attrs["dataWindow"]  # type: ignore[misc]
    return int(hi[1]) - int(lo[1]) + 1, int(hi[0]) - int(lo[0]) + 1


def _string_list(value: object) -> list[str]:
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return value
    return []


def _quote(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return f" (OpenEXR said: {' / '.join(lines)})" if lines else ""


# -- native stdout / stderr capture -------------------------------------------------------------

_capture_lock = threading.Lock()


@contextlib.contextmanager
def _native_output() -> Iterator[Callable[[], str]]:
    """Capture what the library prints while the block runs.

    The binding prints through Python's ``sys.stdout`` (pybind11 ``py::print``) and the C
    core writes to file descriptor 2, so both the Python streams and descriptors 1 and 2
    are redirected.  Yields a function returning the text captured so far.  If the block
    succeeds, everything captured is written back where it was going (output of other
    threads in that window is delayed, not lost); if it raises, it is dropped: the caller
    quotes it in its error.  Without usable descriptors only the Python streams are caught.
    """
    with _capture_lock:
        py_sinks = [io.StringIO(), io.StringIO()]
        fd_sinks: list[IO[bytes]] = []
        saved_fds: list[int] = []
        _flush_all()
        try:
            for fd in (1, 2):
                saved_fds.append(os.dup(fd))
            fd_sinks = [tempfile.TemporaryFile(), tempfile.TemporaryFile()]
        except OSError:  # no descriptors 1 / 2 (daemon) or no temp space: Python streams only
            for fd in saved_fds:
                os.close(fd)
            saved_fds, fd_sinks = [], []
        saved_streams = sys.stdout, sys.stderr

        def said() -> str:
            _flush_all()
            return "".join(s.getvalue() for s in py_sinks) + b"".join(_read(s) for s in fd_sinks).decode(
                "utf-8", "replace")

        ok = False
        try:
            for fd, sink in zip((1, 2), fd_sinks):
                os.dup2(sink.fileno(), fd)
            sys.stdout, sys.stderr = py_sinks
            yield said
            ok = True
        finally:
            _flush_all()
            sys.stdout, sys.stderr = saved_streams
            for fd, saved in zip((1, 2), saved_fds):
                os.dup2(saved, fd)
                os.close(saved)
            captured = [_read(s) for s in fd_sinks]
            for sink in fd_sinks:
                sink.close()
    if ok:
        for stream, sink in zip(saved_streams, py_sinks):
            if sink.getvalue() and stream is not None:
                stream.write(sink.getvalue())
                stream.flush()
        for fd, data in zip((1, 2), captured):
            if data:
                os.write(fd, data)


def _read(sink: IO[bytes]) -> bytes:
    _flush_all()
    sink.seek(0)
    return sink.read()


def _flush_all() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    if _libc is not None:
        _libc.fflush(None)


try:  # C stdio buffers printf output when stdout is not a terminal: flush it before switching
    _libc = ctypes.CDLL(None) if os.name == "posix" else None
except OSError:  # pragma: no cover
    _libc = None

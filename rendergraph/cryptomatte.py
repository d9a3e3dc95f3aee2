"""Cryptomatte ids, manifests and header attributes (the open specification, v1.2.0).

Cryptomatte is the convention Nuke, Blender, Arnold, V-Ray and others share for picking ID
mattes by name.  This module is the part of it that knows nothing of rendering: hashing a
name to the id a pixel stores, the EXR channel names and header attributes of a Cryptomatte
layer, and decoding a matte from its channels.  The ranking filter that produces the
(id, coverage) pairs from a rendered id buffer is :mod:`rendergraph.render.cryptomatte`.

From the specification ("Cryptomatte Specification", Psyop, version 1.2.0):

* **Id.**  The 32-bit MurmurHash3 (``MurmurHash3_x86_32``, seed 0) of the name's UTF-8
  bytes, reinterpreted as a little-endian float32 -- except that an exponent of all zeros
  (zero, subnormals) or all ones (inf, NaN) has its lowest exponent bit flipped, so every id
  is a finite, normal float.  No object in a sample is id ``0.0``.
* **Channels.**  Layers ``{typename}00``, ``{typename}01``, ...; each holds two ranks as
  ``R`` = id, ``G`` = coverage of rank ``2k`` and ``B`` = id, ``A`` = coverage of rank
  ``2k + 1``, ranked by decreasing coverage.  The deprecated preview layer ``{typename}`` is
  not written.
* **Header.**  ``cryptomatte/<key>/name``, ``hash`` (``MurmurHash3_32``), ``conversion``
  (``uint32_to_float32``) and ``manifest`` (JSON ``{name: "8 hex digits"}``, the id's float
  bits); ``<key>`` is the first 7 hex digits of the hash of the type name.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .errors import ExrError
from .jsonfile import parse_json

__all__ = [
    "CONVERSION",
    "HASH",
    "channel_names",
    "decode_matte",
    "find_layers",
    "header_attributes",
    "id_bits",
    "id_float",
    "layer_key",
    "manifest",
    "mm3_hash32",
]

HASH = "MurmurHash3_32"
CONVERSION = "uint32_to_float32"
#: Channel suffixes of one rank-pair layer: id, coverage, id, coverage.
RANK_PAIR_CHANNELS = ("R", "G", "B", "A")

_M32 = 0xFFFFFFFF


def _rotl32(x: int, r: int) -> int:
    return ((x << r) | (x >> (32 - r))) & _M32


def mm3_hash32(data: bytes, seed: int = 0) -> int:
    """MurmurHash3_x86_32 of ``data``: an unsigned 32-bit int.

    Pure Python: a scene has at most thousands of names, each hashed once.
    """
    c1, c2 = 0xCC9E2D51, 0x1B873593
    h = seed & _M32
    n_blocks = len(data) // 4
    for (k,) in struct.iter_unpack("<I", data[: 4 * n_blocks]):
        k = _rotl32((k * c1) & _M32, 15) * c2 & _M32
        h = _rotl32(h ^ k, 13)
        h = (h * 5 + 0xE6546B64) & _M32
    tail = data[4 * n_blocks:]
    if tail:
        k = int.from_bytes(tail, "little")
        k = _rotl32((k * c1) & _M32, 15) * c2 & _M32
        h ^= k
    h ^= len(data) & _M32
    h ^= h >> 16
    h = (h * 0x85EBCA6B) & _M32
    h ^= h >> 13
    h = (h * 0xC2B2AE35) & _M32
    h ^= h >> 16
    return h


def id_bits(name: str) -> int:
    """The float32 bit pattern of ``name``'s id: its hash with the exponent fix-up."""
    h = mm3_hash32(name.encode("utf-8"))
    exponent = (h >> 23) & 0xFF
    if exponent in (0, 0xFF):
        h ^= 1 << 23
    return h


def id_float(name: str) -> np.float32:
    """The id a pixel stores for ``name`` (a finite, normal float32, never ``0.0``)."""
    return np.array([id_bits(name)], dtype=np.uint32).view(np.float32)[0]


def layer_key(typename: str) -> str:
    """The 7-hex-digit metadata key of a Cryptomatte type (the spec's suggested method)."""
    return f"{mm3_hash32(typename.encode('utf-8')):08x}"[:7]


def manifest(names: Iterable[str]) -> dict[str, str]:
    """``{name: id bits as 8 lowercase hex digits}``, names in the order given, each once."""
    return {name: f"{id_bits(name):08x}" for name in dict.fromkeys(names)}


def channel_names(typename: str, ranks: int) -> list[str]:
    """``[typename00.R, typename00.G, typename00.B, typename00.A, typename01.R, ...]`` for
    ``ranks`` (even) ranks."""
    if ranks < 2 or ranks % 2:
        raise ValueError(f"cryptomatte ranks must be an even number >= 2, got {ranks}")
    return [f"{typename}{k // 4:02d}.{RANK_PAIR_CHANNELS[k % 4]}" for k in range(2 * ranks)]


def header_attributes(typename: str, names: Iterable[str]) -> dict[str, str]:
    """The four ``cryptomatte/<key>/...`` attributes of one Cryptomatte layer."""
    key = layer_key(typename)
    return {f"cryptomatte/{key}/name": typename, f"cryptomatte/{key}/hash": HASH,
            f"cryptomatte/{key}/conversion": CONVERSION,
            f"cryptomatte/{key}/manifest": json.dumps(manifest(names), ensure_ascii=False, separators=(",", ":"))}


def find_layers(attributes: Mapping[str, Any], *, file: str | None = None) -> dict[str, dict[str, str]]:
    """``{typename: manifest}`` of every Cryptomatte layer named in EXR ``attributes``
    (an empty manifest where the file carries none in its header).

    Raises:
        ExrError: a layer's ``manifest`` is not a JSON object of names to 8 hex digits
            (``file`` names the file in the message).
    """
    by_key: dict[str, dict[str, Any]] = {}
    for attr, value in attributes.items():
        parts = attr.split("/")
        if len(parts) == 3 and parts[0] == "cryptomatte":
            by_key.setdefault(parts[1], {})[parts[2]] = value
    out = {}
    for key, entry in by_key.items():
        if isinstance(entry.get("name"), str):
            text = entry.get("manifest")
            out[entry["name"]] = _manifest(text, key, entry["name"], file) \
                if isinstance(text, str) and text.strip() else {}
    return out


def _manifest(text: str, key: str, typename: str, file: str | None) -> dict[str, str]:
    what = f"the Cryptomatte manifest of layer '{typename}' (cryptomatte/{key}/manifest)"
    try:
        found = parse_json(text, source=None, error=ExrError)
    except ExrError as exc:
        raise ExrError(f"{what} is not valid JSON: {exc.message}", file=file,
                       hint="the file was edited; write it again") from None
    if not isinstance(found, dict) or not all(isinstance(v, str) and len(v) == 8 and _is_hex(v)
                                              for v in found.values()):
        raise ExrError(f"{what} is not a JSON object of names to 8 hex digits", file=file,
                       hint="the file was edited; write it again")
    return found


def _is_hex(text: str) -> bool:
    try:
        int(text, 16)
    except ValueError:
        return False
    return True


def decode_matte(channels: Mapping[str, np.ndarray], typename: str, name: str) -> np.ndarray:
    """``(H, W) float32`` coverage of ``name`` in the ``typename`` layers of ``channels``
    (``{channel name: (H, W) array}``, e.g. :attr:`rendergraph.exr.ExrImage.channels`).

    Sums the coverage of every rank whose id is ``name``'s, as a decoder does.

    Raises:
        KeyError: ``channels`` hold no ``{typename}00`` layer.
    """
    target = np.uint32(id_bits(name))
    out: np.ndarray | None = None
    layer = 0
    while f"{typename}{layer:02d}.R" in channels:
        for id_ch, cov_ch in (("R", "G"), ("B", "A")):
            ids = np.asarray(channels[f"{typename}{layer:02d}.{id_ch}"], dtype=np.float32)
            cov = np.asarray(channels[f"{typename}{layer:02d}.{cov_ch}"], dtype=np.float32)
            hit = np.where(ids.view(np.uint32) == target, cov, np.float32(0.0))
            out = hit if out is None else out + hit
        layer += 1
    if out is None:
        raise KeyError(f"no Cryptomatte layer '{typename}00' among the channels")
    return out.astype(np.float32, copy=False)

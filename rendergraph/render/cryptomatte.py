"""Cryptomatte: the ranking filter over a (supersampled) id buffer, and the resource it fills.

The specification's ranking filter (``docs/cache-and-dumps.md``, "Cryptomatte"): every
display pixel gathers the ``factor x factor`` samples of the supersampled id buffer that
fall in it (a box filter, as :func:`rendergraph.render.resolve.resolve` with ``"box"``),
sums the weight of each distinct id, divides by the number of samples (so coverage is the
fraction of the pixel each id covers) and ranks the ids by decreasing coverage, ties broken
by the smaller index.  Background samples (id ``-1``) count in the denominator but are not
ranked: the coverage of a pixel's ranks sums to its coverage by surfaces, 1 where every
sample hit one.  Unused ranks hold id ``0.0`` and coverage ``0.0`` (the spec's "no
object").  Ids are those of :mod:`rendergraph.cryptomatte`: the float32 of each name's
MurmurHash3.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import cryptomatte as spec

#: Samples ranked per chunk of rows (bounds the sort's memory: ~16 bytes a sample).
_CHUNK_SAMPLES = 1 << 22


def rank_coverage(ids: np.ndarray, factor: int, ranks: int, id_values: np.ndarray) -> np.ndarray:
    """The ranking filter.

    Args:
        ids: ``(H * factor, W * factor)`` or ``(..., 1)`` integer ids; ``-1`` (any negative
            value) is background.
        factor: samples per display pixel along each axis.
        ranks: how many (id, coverage) pairs to keep per pixel (even).
        id_values: ``(N,) float32``, the stored id of index ``i``; every id in ``ids`` must
            be ``< N``.

    Returns:
        ``(H, W, 2 * ranks) float32``: ``[id0, coverage0, id1, coverage1, ...]``.

    Raises:
        ValueError: the shape is not a multiple of ``factor``, or an id has no entry in
            ``id_values``.
    """
    ids = np.asarray(ids)
    if ids.ndim == 3:
        ids = ids[..., 0]
    hs, ws = ids.shape
    if factor < 1 or hs % factor or ws % factor:
        raise ValueError(f"the id buffer is {hs}x{ws}, not a multiple of the factor {factor}")
    if ranks < 2 or ranks % 2:
        raise ValueError(f"ranks must be an even number >= 2, got {ranks}")
    id_values = np.asarray(id_values, dtype=np.float32)
    if ids.size and int(ids.max(initial=-1)) >= len(id_values):
        raise ValueError(f"id {int(ids.max())} has no name (only {len(id_values)} names)")
    h, w, n = hs // factor, ws // factor, factor * factor
    out = np.zeros((h, w, 2 * ranks), dtype=np.float32)
    rows = max(1, _CHUNK_SAMPLES // max(1, w * n))
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        block = ids[r0 * factor:r1 * factor].astype(np.int64)
        samples = block.reshape(r1 - r0, factor, w, factor).transpose(0, 2, 1, 3).reshape(-1, n)
        out[r0:r1] = _rank_block(samples, ranks, id_values).reshape(r1 - r0, w, 2 * ranks)
    return out


def _rank_block(samples: np.ndarray, ranks: int, id_values: np.ndarray) -> np.ndarray:
    """``(P, n)`` ids -> ``(P, 2 * ranks)`` ranked pairs, vectorized over every pixel."""
    p, n = samples.shape
    s = np.sort(samples, axis=1)
    starts = np.ones_like(s, dtype=bool)
    starts[:, 1:] = s[:, 1:] != s[:, :-1]
    first = np.flatnonzero(starts)  # runs never cross pixels: each pixel's row starts one
    count = np.diff(np.append(first, s.size))
    value = s.reshape(-1)[first]
    pixel = first // n
    keep = value >= 0
    value, count, pixel = value[keep], count[keep], pixel[keep]
    order = np.lexsort((value, -count, pixel))
    value, count, pixel = value[order], count[order], pixel[order]
    rank = np.arange(len(pixel)) - np.searchsorted(pixel, pixel, side="left")
    sel = rank < ranks
    out = np.zeros((p, 2 * ranks), dtype=np.float32)
    out[pixel[sel], 2 * rank[sel]] = id_values[value[sel]]
    out[pixel[sel], 2 * rank[sel] + 1] = (count[sel] / n).astype(np.float32)
    return out


@dataclass(frozen=True, eq=False)
class Cryptomatte:
    """One Cryptomatte layer: ranked (id, coverage) pairs and the names they hash.

    Attributes:
        typename: the layer's name, ``"CryptoObject"`` or ``"CryptoMaterial"``.
        ranks: ``(H, W, 2 * R) float32`` ``[id0, coverage0, id1, coverage1, ...]`` (see
            :func:`rank_coverage`); ``R`` even.
        names: every name of this kind in the scene (the manifest), in index order.
    """

    typename: str
    ranks: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        r = np.asarray(self.ranks)
        if r.ndim != 3 or r.shape[2] < 4 or r.shape[2] % 4 or r.dtype != np.float32:
            raise ValueError(f"cryptomatte ranks must be (H, W, 4k) float32, got {r.shape} {r.dtype}")
        if not np.isfinite(r).all():
            raise ValueError("cryptomatte ranks must be finite")
        r = np.array(r, order="C")
        r.flags.writeable = False
        object.__setattr__(self, "ranks", r)
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))

    @property
    def nbytes(self) -> int:
        """Bytes held (for the memory cache's accounting)."""
        return int(self.ranks.nbytes)

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.ranks.shape[0]), int(self.ranks.shape[1])

    def matte(self, name: str) -> np.ndarray:
        """``(H, W) float32`` coverage of ``name`` (zero if it is not in the image)."""
        target = np.uint32(spec.id_bits(name))
        ids = self.ranks[..., 0::2].view(np.uint32)
        return np.where(ids == target, self.ranks[..., 1::2], np.float32(0.0)).sum(axis=-1, dtype=np.float32)

    # -- serialization: disk cache (payload) and EXR dumps ------------------------------------

    def to_payload(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return {"ranks": self.ranks}, {"format": "rendergraph.cryptomatte/1", "typename": self.typename,
                                       "names": list(self.names)}

    @classmethod
    def from_payload(cls, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> Cryptomatte:
        return cls(str(meta["typename"]), np.asarray(arrays["ranks"], dtype=np.float32), tuple(meta["names"]))

    def to_exr(self, prefix: str = "") -> tuple[dict[str, np.ndarray], dict[str, str], dict[str, Any]]:
        """``(channels, attributes, meta)`` for an EXR file: channels
        ``{prefix}{typename}00.R ...``, the spec's ``cryptomatte/<key>/...`` attributes for
        the type name ``{prefix}{typename}`` (a decoder finds the channels by that name), and
        what :meth:`from_exr` needs besides the channels."""
        full = prefix + self.typename
        names = spec.channel_names(full, self.ranks.shape[2] // 2)
        channels = {name: np.ascontiguousarray(self.ranks[..., i]) for i, name in enumerate(names)}
        return channels, spec.header_attributes(full, self.names), {"typename": self.typename,
                                                                     "names": list(self.names)}

    @classmethod
    def from_exr(cls, channels: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> Cryptomatte:
        """Inverse of :meth:`to_exr`: ``channels`` in the order it wrote them."""
        ranks = np.stack([np.asarray(c, dtype=np.float32) for c in channels.values()], axis=-1)
        return cls(str(meta["typename"]), ranks, tuple(meta["names"]))


def cryptomatte_from_ids(ids: np.ndarray, names: Sequence[str], typename: str, *, factor: int = 1,
                         ranks: int = 6) -> Cryptomatte:
    """A :class:`Cryptomatte` of ``ids`` (indices into ``names``; -1 background)."""
    id_values = np.array([spec.id_bits(n) for n in names], dtype=np.uint32).view(np.float32)
    return Cryptomatte(typename, rank_coverage(ids, factor, ranks, id_values), tuple(names))

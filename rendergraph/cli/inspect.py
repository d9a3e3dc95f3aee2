"""Per-channel statistics of an EXR image and their text table, for ``rendergraph inspect``.

Pure functions: :func:`channel_stats` takes an :class:`~rendergraph.exr.ExrImage` (from
:func:`~rendergraph.exr.read_exr`), :func:`format_stats` returns the text to print.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..exr import ExrImage

__all__ = ["ChannelStats", "channel_stats", "format_stats"]


@dataclass(frozen=True)
class ChannelStats:
    """Summary of one ``(H, W)`` channel.

    Attributes:
        name: the channel name, e.g. ``normal.X``.
        dtype: its numpy dtype (float32, float16, uint32 or int32 for EXR data).
        shape: ``(H, W)``.
        min, max, mean: over the finite values only, as Python floats (exact for 32-bit
            integers); ``None`` when the channel has no finite value.
        finite: number of finite values.
        nan, posinf, neginf: numbers of NaN, +inf and -inf values.
    """

    name: str
    dtype: np.dtype
    shape: tuple[int, int]
    min: float | None
    max: float | None
    mean: float | None
    finite: int
    nan: int
    posinf: int
    neginf: int


def channel_stats(image: ExrImage) -> list[ChannelStats]:
    """One :class:`ChannelStats` per channel of ``image``, in the image's channel order."""
    return [_stats(name, array) for name, array in image.channels.items()]


def _stats(name: str, array: np.ndarray) -> ChannelStats:
    a = np.asarray(array)
    wide = a.astype(np.float64)  # exact for every EXR pixel type; a sum cannot overflow
    finite_mask = np.isfinite(wide)
    values = wide[finite_mask]
    has = values.size > 0
    return ChannelStats(
        name=name,
        dtype=a.dtype,
        shape=(int(a.shape[0]), int(a.shape[1])) if a.ndim == 2 else tuple(int(n) for n in a.shape),
        min=float(values.min()) if has else None,
        max=float(values.max()) if has else None,
        mean=float(values.mean()) if has else None,
        finite=int(values.size),
        nan=int(np.count_nonzero(np.isnan(wide))),
        posinf=int(np.count_nonzero(np.isposinf(wide))),
        neginf=int(np.count_nonzero(np.isneginf(wide))),
    )


def format_stats(stats: Sequence[ChannelStats], path: str | os.PathLike[str],
                 header: Mapping[str, object]) -> str:
    """A readable table of ``stats``, then the custom header attributes, one per line.

    Example::

        render.exr: 480x640 (H x W), 2 channels
        channel  dtype    min      max  mean     nan  +inf  -inf
        depth.Z  float32  1.00017  9.5  5.25017  0    12    0
        id       int32    -1       7    2.99997  0    0     0
        header:
          camera = 'persp'
          spp = 16
    """
    shapes = sorted({s.shape for s in stats})
    size = ", ".join(f"{h}x{w}" for h, w in shapes) if shapes else "no pixels"
    lines = [f"{os.fspath(path)}: {size} (H x W), {len(stats)} channel{'s' if len(stats) != 1 else ''}"]
    rows = [["channel", "dtype", "min", "max", "mean", "nan", "+inf", "-inf"]]
    for s in stats:
        rows.append([s.name, str(s.dtype), _number(s.min, s.dtype), _number(s.max, s.dtype),
                     _number(s.mean, None), str(s.nan), str(s.posinf), str(s.neginf)])
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines += ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    if header:
        lines.append("header:")
        lines += [f"  {key} = {_attribute(value)}" for key, value in sorted(header.items())]
    else:
        lines.append("header: (no custom attributes)")
    return "\n".join(lines)


def _number(value: float | None, dtype: np.dtype | None) -> str:
    if value is None:
        return "-"
    if dtype is not None and dtype.kind in "ui":
        return str(int(value))
    return f"{value:.6g}"


def _attribute(value: object) -> str:
    if isinstance(value, str):
        return repr(value) if len(value) <= 200 else repr(value[:200]) + f"... ({len(value)} characters)"
    if isinstance(value, float):
        return f"{value:.9g}"
    return repr(value)

"""Statistics of buffer channels: min, max, mean and the non-finite counts.

One definition for every place that reports them: ``rendergraph inspect`` (per EXR channel)
and the HTML run report (per output channel, :mod:`rendergraph.htmlreport`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ChannelStats", "buffer_stats", "stats_of"]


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


def stats_of(name: str, array: np.ndarray) -> ChannelStats:
    """The :class:`ChannelStats` of one channel (any shape; ``shape`` records it)."""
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


def buffer_stats(array: np.ndarray, names: list[str]) -> list[ChannelStats]:
    """One :class:`ChannelStats` per channel of an ``(H, W, C)`` buffer, named by ``names``
    (e.g. ``spec.channel_names(port)``; missing names become ``c<i>``)."""
    a = np.asarray(array)
    if a.ndim == 2:
        a = a[..., np.newaxis]
    return [stats_of(names[c] if c < len(names) else f"c{c}", a[..., c]) for c in range(a.shape[2])]

"""``tonemap``: linear HDR colour to display sRGB, 8 bits per channel."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..imageio import srgb_to_linear
from .parallel import for_blocks

#: Code ``k + 1`` starts where ``255 * srgb(x) + 0.5`` reaches ``k + 1``: at the linear value
#: whose sRGB encoding is ``(k + 0.5) / 255``.  Counting thresholds <= x therefore gives
#: ``floor(255 * srgb(x) + 0.5)`` without evaluating a power per channel.
SRGB8_THRESHOLDS = srgb_to_linear((np.arange(255, dtype=np.float64) + 0.5) / 255.0)

#: Buckets of ``[0, 1)`` for the look-up: bucket ``b`` is ``[b / N, (b + 1) / N)``, and
#: :data:`SRGB8_BUCKETS` ``[b]`` counts the thresholds ``<= b / N``.  With ``N = 4096`` no
#: bucket holds more than one threshold (the closest two, in the linear part of the curve,
#: are ``1 / (255 * 12.92) = 3.0e-4`` apart; a bucket is ``2.4e-4`` wide), so one comparison
#: with the next threshold finishes the count: exact, like the bisection it replaces.
SRGB8_BUCKET_COUNT = 4096
SRGB8_BUCKETS = np.searchsorted(SRGB8_THRESHOLDS, np.arange(SRGB8_BUCKET_COUNT) / SRGB8_BUCKET_COUNT,
                                side="right").astype(np.int32)
_inside = np.searchsorted(SRGB8_THRESHOLDS, np.arange(1, SRGB8_BUCKET_COUNT + 1) / SRGB8_BUCKET_COUNT, side="left")
# Import-time proof of the one-comparison rule:
assert (_inside - SRGB8_BUCKETS <= 1).all(), "a look-up bucket holds two sRGB thresholds"  # noqa: S101
assert SRGB8_THRESHOLDS[-1] < 1.0  # noqa: S101 - so every x >= 1 counts all 255
del _inside


@njit(cache=True, nogil=True)
def _encode(r0, r1, color, scale, reinhard, thresholds, buckets, out):  # pragma: no cover - compiled
    w, c = color.shape[1], color.shape[2]
    n = thresholds.shape[0]
    nb = buckets.shape[0]
    for i in range(r0, r1):
        for j in range(w):
            for k in range(c):
                x = np.float64(color[i, j, k]) * scale
                if not x == x:  # NaN encodes as black
                    x = 0.0
                if reinhard and x > 0.0:
                    x = x / (1.0 + x) if x < 1e300 else 1.0
                if not x > 0.0:
                    code = 0  # every threshold is > 0
                elif x >= 1.0:
                    code = n
                else:
                    code = buckets[int(x * nb)]  # x * nb is exact (nb is a power of two); int() floors it
                    if code < n and thresholds[code] <= x:
                        code += 1
                out[i, j, k] = code


def tonemap(color: np.ndarray, *, exposure: float = 0.0, operator: str = "clip") -> np.ndarray:
    """``(H, W, 3)`` linear radiance -> ``(H, W, 3) uint8`` sRGB.

    Args:
        exposure: stops; the colour is multiplied by ``2 ** exposure`` first.
        operator: ``"clip"`` (values above 1 saturate) or ``"reinhard"`` (``x / (1 + x)``
            per channel, which keeps highlights from clipping).

    Returns:
        ``floor(255 * srgb(x) + 0.5)`` per channel, computed in float64 (NaN -> 0, negative
        -> 0, above 1 -> 255).
    """
    out = np.empty(color.shape, dtype=np.uint8)
    for_blocks(_encode, color.shape[0], color, 2.0 ** float(exposure), operator == "reinhard", SRGB8_THRESHOLDS,
               SRGB8_BUCKETS, out, block=16)
    return out

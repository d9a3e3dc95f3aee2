"""``tonemap``: linear HDR colour to display sRGB, 8 bits per channel."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..imageio import srgb_to_linear

#: Code ``k + 1`` starts where ``255 * srgb(x) + 0.5`` reaches ``k + 1``: at the linear value
#: whose sRGB encoding is ``(k + 0.5) / 255``.  Counting thresholds <= x therefore gives
#: ``floor(255 * srgb(x) + 0.5)`` without evaluating a power per channel.
SRGB8_THRESHOLDS = srgb_to_linear((np.arange(255, dtype=np.float64) + 0.5) / 255.0)


@njit(cache=True, parallel=True)
def _encode(color, scale, reinhard, thresholds, out):  # pragma: no cover - compiled
    h, w, c = color.shape
    n = thresholds.shape[0]
    for i in prange(h):
        for j in range(w):
            for k in range(c):
                x = np.float64(color[i, j, k]) * scale
                if not x == x:  # NaN encodes as black
                    x = 0.0
                if reinhard and x > 0.0:
                    x = x / (1.0 + x) if x < 1e300 else 1.0
                lo, hi = 0, n  # count of thresholds <= x, by bisection
                while lo < hi:
                    mid = (lo + hi) // 2
                    if thresholds[mid] <= x:
                        lo = mid + 1
                    else:
                        hi = mid
                out[i, j, k] = lo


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
    _encode(color, 2.0 ** float(exposure), operator == "reinhard", SRGB8_THRESHOLDS, out)
    return out

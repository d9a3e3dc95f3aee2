"""``composite``: combine two linear colour images, optionally through a mask.

So a wireframe can overlay any render, and outlines can go over ``toon`` or ``halftone``.
Colour buffers carry no alpha, so coverage comes separately: ``alpha = opacity * mask``
(``mask`` any float32x1 coverage -- a G-buffer ``mask``, a ``lines`` buffer, ...;
clipped to [0, 1]; 1 where unconnected).  Alpha is **straight** (not premultiplied):
``a`` holds the foreground's own colour, not colour times coverage.  Per pixel::

    over      out = alpha * a + (1 - alpha) * b                   a over an opaque b
    multiply  out = (1 - alpha) * b + alpha * (a * b)             a darkens b (ink, outlines)
    screen    out = (1 - alpha) * b + alpha * (1 - (1 - a')(1 - b'))   a brightens b
    mix       out = (1 - alpha) * a + alpha * b                   the mask selects b over a

``over`` is Porter-Duff *a over b* for an opaque ``b``: with straight alpha its result is
``alpha a + (1 - alpha) b``, the same as the premultiplied ``a_pre + (1 - alpha_a) b`` with
``a_pre = alpha a``.  ``screen`` is a display-range operator: ``a'`` and ``b'`` are the
inputs clipped to [0, 1] (unclipped, two HDR values above 1 would *darken*).  ``mix`` is
``over`` with the operands exchanged, kept so a graph reads "the mask picks ``b``".  With
``a`` unconnected, ``a`` is the constant ``a_color`` (a ``lines`` buffer as the mask and
``a_color`` the line colour draws lines over ``b``).
"""

from __future__ import annotations


import numpy as np
from numba import njit

from .parallel import for_blocks
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence

MODES = ("over", "multiply", "screen", "mix")

#: Any single-channel float coverage: ``mask``, ``lines``, ``ao``, ...

_F32_MAX = float(np.finfo(np.float32).max)


def _prepare(a, b, mask, mode, opacity) -> tuple[np.ndarray, bool]:
    """Check the arguments; return ``a`` as an ``(H, W, 3)`` (or ``(1, 1, 3)`` constant) array."""
    if mode not in MODES:
        raise ValueError(f"composite: mode must be one of {', '.join(MODES)}, got {mode!r}")
    if not 0.0 <= opacity <= 1.0:
        raise ValueError(f"composite: opacity must be in [0, 1], got {opacity!r}")
    h, w = b.shape[:2]
    constant = not isinstance(a, np.ndarray) or a.ndim == 1
    fa = np.asarray(a, dtype=np.float64).reshape(1, 1, 3) if constant else a
    for name, buf in (("a", None if constant else fa), ("mask", mask)):
        if buf is not None and buf.shape[:2] != (h, w):
            raise ValueError(f"composite: {name} is {buf.shape[1]}x{buf.shape[0]} but b is {w}x{h}; "
                             "composite images of the same size")
    return fa, constant


def composite_reference(a: np.ndarray | Sequence[float], b: np.ndarray, *, mask: np.ndarray | None = None,
                        mode: str = "over", opacity: float = 1.0) -> np.ndarray:
    """Blend ``a`` with ``b`` (see the module docstring for the formulas); numpy, float64.

    Args:
        a: ``(H, W, 3)`` linear colour, or a ``(3,)`` constant colour.
        b: ``(H, W, 3)`` linear colour (the base image).
        mask: ``(H, W, 1)`` coverage, clipped to [0, 1]; default 1.
        mode: one of :data:`MODES`.
        opacity: scalar in [0, 1] multiplying the mask.

    Returns:
        ``(H, W, 3) float32``, finite for finite inputs (clamped to the float32 range).

    Raises:
        ValueError: unknown mode, opacity outside [0, 1], or sizes that differ.
    """
    fa = _prepare(a, b, mask, mode, opacity)[0].astype(np.float64)
    fb = b.astype(np.float64)
    alpha = opacity if mask is None else opacity * np.clip(mask.astype(np.float64), 0.0, 1.0)
    if mode == "over":
        out = alpha * fa + (1.0 - alpha) * fb
    elif mode == "mix":
        out = (1.0 - alpha) * fa + alpha * fb
    else:
        if mode == "multiply":
            blended = fa * fb
        else:
            ca, cb = np.clip(fa, 0.0, 1.0), np.clip(fb, 0.0, 1.0)
            blended = 1.0 - (1.0 - ca) * (1.0 - cb)
        out = (1.0 - alpha) * fb + alpha * blended
    out = np.broadcast_to(out, b.shape[:2] + (3,))
    return np.minimum(out, _F32_MAX).astype(np.float32)


_OVER, _MULTIPLY, _SCREEN, _MIX = range(4)


@njit(cache=True, nogil=True, error_model="numpy")
def _composite_kernel(r0, r1, a, b, mask, mode, opacity, const_a, has_mask, out):  # pragma: no cover - compiled
    h, w = b.shape[0], b.shape[1]
    for i in range(r0, r1):
        for j in range(w):
            alpha = opacity
            if has_mask:
                alpha = opacity * min(max(np.float64(mask[i, j, 0]), 0.0), 1.0)
            for c in range(3):
                x = np.float64(a[0, 0, c]) if const_a else np.float64(a[i, j, c])
                y = np.float64(b[i, j, c])
                if mode == _OVER:
                    v = alpha * x + (1.0 - alpha) * y
                elif mode == _MIX:
                    v = (1.0 - alpha) * x + alpha * y
                else:
                    if mode == _MULTIPLY:
                        blended = x * y
                    else:
                        blended = 1.0 - (1.0 - min(max(x, 0.0), 1.0)) * (1.0 - min(max(y, 0.0), 1.0))
                    v = (1.0 - alpha) * y + alpha * blended
                out[i, j, c] = min(v, 3.4028234663852886e38)


def composite(a: np.ndarray | Sequence[float], b: np.ndarray, *, mask: np.ndarray | None = None,
              mode: str = "over", opacity: float = 1.0) -> np.ndarray:
    """Same contract as :func:`composite_reference`, one fused parallel pass (numba)."""
    fa, constant = _prepare(a, b, mask, mode, opacity)
    out = np.empty(b.shape[:2] + (3,), dtype=np.float32)
    for_blocks(_composite_kernel, b.shape[0], fa, b, np.zeros((1, 1, 1), np.float32) if mask is None else mask,
               MODES.index(mode), float(opacity), constant, mask is not None, out, block=8)
    return out

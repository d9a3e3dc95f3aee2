"""``resolve``: filter a supersampled colour buffer down to the display resolution."""

from __future__ import annotations

import numpy as np


def filter_weights(factor: int, kind: str) -> np.ndarray:
    """1-D weights of one output pixel over the input samples, ``(n,) float64``, summing to 1.

    * ``box``: the ``factor`` samples inside the output pixel, equally weighted.
    * ``tent``: a triangle of radius one output pixel centred on the output pixel's centre,
      sampled at the input sample centres (``2 * factor`` taps); it trades a little
      sharpness for less aliasing on high-contrast edges.
    """
    if kind == "box" or factor == 1:
        return np.full(factor, 1.0 / factor)
    # Sample centres relative to the output pixel centre, in output pixels.
    offsets = (np.arange(2 * factor) - factor + 0.5) / factor
    w = np.maximum(1.0 - np.abs(offsets), 0.0)
    return w / w.sum()


def resolve(color: np.ndarray, factor: int, kind: str = "box") -> np.ndarray:
    """Downsample ``(H*f, W*f, C)`` to ``(H, W, C)`` with a separable filter.

    Args:
        color: float array whose height and width are multiples of ``factor``.
        factor: samples per output pixel along each axis.
        kind: ``"box"`` or ``"tent"`` (see :func:`filter_weights`); the tent reads one
            neighbouring block on each side, clamped at the image border.

    Returns:
        ``(H, W, C) float32``.
    """
    if factor == 1:
        return color.astype(np.float32, copy=False)
    hs, ws, c = color.shape
    if hs % factor or ws % factor:
        raise ValueError(f"a {ws}x{hs} buffer cannot be resolved by {factor}: its size must be a multiple of it")
    w = filter_weights(factor, kind)
    x = color.astype(np.float64)
    pad = 0 if kind == "box" else factor // 2
    for axis in (0, 1):
        n_out = x.shape[axis] // factor
        if pad:
            pad_width = [(0, 0)] * 3
            pad_width[axis] = (pad, pad)
            x = np.pad(x, pad_width, mode="edge")
        taps = w.shape[0]
        acc = 0.0
        for t in range(taps):  # a handful of strided slices, each over the whole buffer
            sl = [slice(None)] * 3
            sl[axis] = slice(t, t + factor * n_out, factor)
            acc = acc + w[t] * x[tuple(sl)]
        x = acc
    return x.astype(np.float32)

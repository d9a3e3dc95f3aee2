"""Display images: the sRGB transfer function, 8-bit encoding, PNG files and channel previews.

Every function here is pure except :func:`write_png` / :func:`read_png`.  Float arrays
keep their precision (float16 is computed as float32, integers as float64); nothing here
emits a numpy ``RuntimeWarning`` for NaN, +-inf or huge inputs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image

from .atomic import atomic_path
from .fileerrors import file_error
from .errors import RenderGraphError

__all__ = [
    "ImageFileError",
    "ImageFileNotFoundError",
    "encode_srgb8",
    "linear_to_srgb",
    "preview_channel",
    "read_png",
    "srgb_to_linear",
    "write_png",
]

# IEC 61966-2-1 constants.  The two thresholds do not meet exactly (the linear segment
# and the power curve are 3e-8 apart at the join); that is the standard, not a bug.
_LINEAR_KNEE = 0.0031308
_SRGB_KNEE = 0.04045
_SLOPE = 12.92
_A = 0.055
_GAMMA = 2.4


class ImageFileError(RenderGraphError, ValueError):
    """A PNG cannot be written or read, or the array given is not an 8-bit image."""


class ImageFileNotFoundError(ImageFileError, FileNotFoundError):
    """The PNG to read does not exist."""


def linear_to_srgb(x: np.ndarray | float) -> np.ndarray:
    """Encode linear values with the exact piecewise sRGB curve (IEC 61966-2-1).

    Args:
        x: any shape, linear.  NaN becomes 0, then values are clipped to ``[0, 1]``
            (so +inf becomes 1 and -inf 0).

    Returns:
        Same shape, float (float32 for float16/float32 input, else float64), in ``[0, 1]``;
        ``linear_to_srgb(0) == 0`` and ``linear_to_srgb(1) == 1`` exactly.
    """
    c = _unit_interval(x)
    p = np.power(c, 1.0 / _GAMMA)
    # 1.055 * p - 0.055 written so that p == 1 gives exactly 1.
    curve = p + _A * (p - 1.0)
    return _scalar_if_0d(np.clip(np.where(c <= _LINEAR_KNEE, c * _SLOPE, curve), 0.0, 1.0))


def srgb_to_linear(x: np.ndarray | float) -> np.ndarray:
    """Decode sRGB values to linear; the inverse of :func:`linear_to_srgb` on ``[0, 1]``.

    Args:
        x: any shape, sRGB-encoded.  NaN becomes 0, then values are clipped to ``[0, 1]``.

    Returns:
        Same shape and dtype rule as :func:`linear_to_srgb`, in ``[0, 1]``.
    """
    c = _unit_interval(x)
    # ((c + 0.055) / 1.055) ** 2.4 written so that c == 1 gives exactly 1.
    curve = np.power(1.0 + (c - 1.0) / (1.0 + _A), _GAMMA)
    return _scalar_if_0d(np.clip(np.where(c <= _SRGB_KNEE, c / _SLOPE, curve), 0.0, 1.0))


def encode_srgb8(color: np.ndarray, exposure_stops: float = 0.0) -> np.ndarray:
    """Linear float colour to display-ready sRGB bytes.

    Args:
        color: ``(H, W, C)`` (or ``(H, W)``) float, linear.  With ``C`` of 2 or 4 the last
            channel is alpha: it is clipped to ``[0, 1]`` and stored linearly, without
            exposure or the sRGB curve.
        exposure_stops: colour is multiplied by ``2 ** exposure_stops`` before encoding.

    Returns:
        Same shape, uint8: ``floor(255 * linear_to_srgb(color * 2**stops) + 0.5)``
        (round to nearest, halves up).  NaN encodes as 0.
    """
    a = _as_float(color)
    if a.ndim not in (2, 3):
        raise ValueError(f"encode_srgb8 expects an (H, W, C) or (H, W) array, got shape {a.shape}")
    scale = 2.0 ** float(exposure_stops)
    with np.errstate(over="ignore", invalid="ignore"):  # huge * scale -> inf, then clipped
        exposed = a * scale
    encoded = linear_to_srgb(exposed)
    if a.ndim == 3 and a.shape[2] in (2, 4):
        encoded[..., -1] = _unit_interval(a[..., -1])
    return _to_uint8(encoded)


def write_png(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an 8-bit image as PNG, atomically (a reader never sees half a file).

    Args:
        path: destination; its directory is created.
        image: ``(H, W)`` or ``(H, W, C)`` uint8 with ``C`` in 1 (grey), 2 (grey + alpha),
            3 (RGB) or 4 (RGBA).  Float images must be encoded first (:func:`encode_srgb8`).

    Raises:
        ImageFileError: the array is not such an image, or the file cannot be written.
    """
    where = os.fspath(path)
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ImageFileError(f"PNG images must be uint8, got {a.dtype}", file=where,
                             hint="encode float images with encode_srgb8 or preview_channel first")
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (2, 3, 4))) or 0 in a.shape:
        raise ImageFileError(f"expected an (H, W) or (H, W, 1|2|3|4) image, got shape {np.shape(image)}",
                             file=where)
    picture = Image.fromarray(np.ascontiguousarray(a))
    with atomic_path(where) as tmp:
        try:
            picture.save(tmp, format="PNG")
        except OSError as exc:
            if exc.errno is not None:  # the file system's refusal: in words, about the target
                raise file_error(exc, where) from None
            raise ImageFileError(f"could not write the PNG: {exc}", file=where) from exc


def read_png(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PNG as ``(H, W, C)`` uint8, always 3-D.

    ``C`` is 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA).  Palette images are
    expanded to RGB (RGBA if they have transparency); 16-bit grey is rounded to 8 bits.

    Raises:
        ImageFileNotFoundError: ``path`` does not exist.
        ImageFileError: not a PNG, or truncated / corrupt.
    """
    where = os.fspath(path)
    if not Path(where).exists():
        raise ImageFileNotFoundError("no such PNG file", file=where, hint="check the path")
    try:
        with Image.open(where) as picture:
            if picture.format != "PNG":
                raise ImageFileError(f"not a PNG file (Pillow reads it as {picture.format})", file=where)
            picture.load()
            array = _png_array(picture)
    except ImageFileError:
        raise
    except Exception as exc:  # Pillow raises OSError, SyntaxError, ValueError, ... for bad files
        raise ImageFileError(f"cannot read the PNG (truncated or corrupt file?): {exc}", file=where,
                             hint="write the file again") from exc
    return array if array.ndim == 3 else array[..., np.newaxis]


def preview_channel(array: np.ndarray, *, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Map one channel linearly to grey bytes for a quick look (``rendergraph inspect --png``).

    Args:
        array: ``(H, W)`` float or integer.
        lo, hi: values that map to 0 and 255; default to the min and max of the finite
            values (widened to include the other bound if only one is given).  Values
            outside are clipped.

    Returns:
        ``(H, W)`` uint8.  NaN and -inf map to 0, +inf to 255 (a depth buffer's empty
        background shows as white).  When ``lo == hi`` (a constant image), values equal to
        it map to 128, larger ones to 255 and smaller ones to 0.

    Raises:
        ValueError: ``array`` is not 2-D, or ``lo``/``hi`` are not finite with ``lo <= hi``.
    """
    a = np.asarray(array)
    if a.ndim != 2:
        raise ValueError(f"preview_channel expects an (H, W) array, got shape {a.shape}")
    a = a.astype(np.float64)  # exact for float16/32 and 32-bit ints
    finite = np.isfinite(a)
    values = a[finite]
    data_lo, data_hi = (float(values.min()), float(values.max())) if values.size else (0.0, 0.0)
    if lo is None:
        lo = data_lo if hi is None else min(data_lo, float(hi))
    if hi is None:
        hi = max(data_hi, float(lo))
    lo, hi = float(lo), float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ValueError(f"preview_channel needs finite lo <= hi, got lo={lo}, hi={hi}")
    filled = np.where(finite, a, lo)
    span = hi * 0.5 - lo * 0.5  # halves: hi - lo may overflow for float64 extremes
    if span > 0:
        with np.errstate(over="ignore"):
            t = np.clip((filled * 0.5 - lo * 0.5) / span, 0.0, 1.0)
    else:
        t = np.where(filled > hi, 1.0, np.where(filled < lo, 0.0, 0.5))
    t = np.where(np.isposinf(a), 1.0, np.where(finite, t, 0.0))
    return _to_uint8(t)


# -- helpers ------------------------------------------------------------------------------------


def _as_float(x: np.ndarray | float) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind not in "fiub":
        raise ValueError(f"expected a real numeric array, got dtype {a.dtype}")
    return a.astype(np.result_type(a.dtype, np.float32), copy=False)


def _unit_interval(x: np.ndarray | float) -> np.ndarray:
    a = _as_float(x)
    return np.clip(np.where(np.isnan(a), 0, a), 0, 1)


def _to_uint8(unit: np.ndarray) -> np.ndarray:
    return np.floor(unit * 255 + 0.5).astype(np.uint8)


def _scalar_if_0d(a: np.ndarray) -> np.ndarray:
    return a[()] if a.ndim == 0 else a


def _png_array(picture: Image.Image) -> np.ndarray:
    mode = picture.mode
    if mode in ("L", "LA", "RGB", "RGBA"):
        return np.asarray(picture)
    if mode.startswith("I"):  # 16-bit grey ("I;16", or "I" in some Pillow versions)
        wide = np.clip(np.asarray(picture).astype(np.int64), 0, 65535)
        return ((wide * 255 + 32767) // 65535).astype(np.uint8)
    if mode == "1":
        return np.asarray(picture.convert("L"))
    has_alpha = mode in ("PA", "La") or "transparency" in picture.info
    return np.asarray(picture.convert("RGBA" if has_alpha else "RGB"))

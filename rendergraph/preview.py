"""Pictures of buffers for a person to look at: one remap per meaning, thumbnails, PNG bytes.

:func:`display_image` is the one place that decides how a typed buffer looks on screen; it
is what ``rendergraph run -o x.png`` writes for a buffer that is not colour, what a notebook
shows for an output (:mod:`rendergraph.notebook`) and what the HTML run report's thumbnails
are (:mod:`rendergraph.htmlreport`).  The buffer's :class:`~rendergraph.buffers.BufferSpec`
picks the remap:

==========================  =========================================================
meaning                     picture
==========================  =========================================================
``srgb`` (and any uint8)    as stored
``color``, ``albedo``,      linear, encoded with the sRGB curve after ``exposure``
``specular``                stops; values above 1 clip (alpha, if any, kept linear)
``normal``, ``tangent``     ``xyz * 0.5 + 0.5`` as RGB (a zero "empty" normal is grey)
``ao``, ``visibility``,     grey over their defined range ``[0, 1]``: 1 is white, so
``mask``, ``lines``         an unoccluded wall is white, not stretched to the data
``id``                      a distinct colour per id (a hash of it); ``-1`` is black
anything else (``depth``,   each channel normalised to its finite min and max
``position``, ``uv``, ...)  (:func:`~rendergraph.imageio.preview_channel`): ``+inf``
                            (empty depth) is white
==========================  =========================================================

One channel gives a grey ``(H, W)`` picture; two give red and green; three or more give the
first three as RGB.  Nothing here emits a numpy warning, whatever the values (NaN shows as
black).
"""

from __future__ import annotations

import base64
import io
import math

import numpy as np
from PIL import Image

from .buffers import BufferSpec
from .imageio import encode_srgb8, preview_channel

__all__ = ["display_image", "fit", "id_colors", "png_bytes", "png_data_uri", "thumbnail"]

COLOUR = ("color", "albedo", "specular")
DIRECTIONS = ("normal", "tangent")
UNIT_RANGE = ("ao", "visibility", "mask", "lines")


def display_image(array: np.ndarray, spec: BufferSpec | None = None, *, exposure: float = 0.0) -> np.ndarray:
    """The picture of one buffer.

    Args:
        array: ``(H, W, C)`` or ``(H, W)``, any real dtype.
        spec: the buffer's type; its ``semantic`` picks the remap (see the module table).
            Without one, uint8 shows as stored, integers as ids, floats normalised.
        exposure: stops applied to linear colour before the sRGB curve.

    Returns:
        ``(H, W)`` uint8 grey, or ``(H, W, 3)`` RGB, or ``(H, W, 4)`` RGBA (linear colour with
        an alpha channel, and uint8 buffers of four channels).
    """
    a = np.asarray(array)
    if a.ndim == 2:
        a = a[..., np.newaxis]
    if a.ndim != 3 or a.shape[2] == 0:
        raise ValueError(f"display_image expects an (H, W, C) or (H, W) array, got shape {np.shape(array)}")
    if a.dtype.kind not in "fiub":
        raise ValueError(f"display_image expects a real numeric array, got dtype {a.dtype}")
    semantic = spec.semantic if spec is not None else ("srgb" if a.dtype == np.uint8 else
                                                       "id" if a.dtype.kind in "iu" else "scalar")
    if semantic == "id":
        return id_colors(a[..., 0])
    if a.dtype == np.uint8:
        return _layout(a, keep_alpha=True)
    if a.dtype == np.bool_:
        return _layout((a * np.uint8(255)).astype(np.uint8), keep_alpha=False)
    if semantic in COLOUR and a.shape[2] in (1, 3, 4):
        return _layout(encode_srgb8(a, exposure), keep_alpha=True)
    if semantic in DIRECTIONS and a.shape[2] >= 3:
        xyz = np.nan_to_num(a[..., :3].astype(np.float64), nan=0.0, posinf=1.0, neginf=-1.0)
        return _to_uint8(np.clip(xyz * 0.5 + 0.5, 0.0, 1.0))
    if semantic in UNIT_RANGE:
        chans = [preview_channel(a[..., c], lo=0.0, hi=1.0) for c in range(min(a.shape[2], 3))]
    else:
        chans = [preview_channel(a[..., c]) for c in range(min(a.shape[2], 3))]
    return _layout(np.stack(chans, axis=-1), keep_alpha=False)


def id_colors(ids: np.ndarray) -> np.ndarray:
    """``(H, W)`` integer ids to ``(H, W, 3)`` uint8: a colour per id from a hash of it
    (neighbouring ids get unrelated colours, every channel at least 64 so none is near
    black), and black for negative ids (``-1`` is "empty")."""
    i = np.asarray(ids)
    if i.dtype.kind == "f":
        i = np.nan_to_num(i, nan=-1.0, posinf=-1.0, neginf=-1.0)
    wide = i.astype(np.int64)
    # The 32-bit finaliser of MurmurHash3 (fmix32), in int64 so nothing overflows; of id + 1,
    # since fmix32(0) is 0 and id 0, the commonest, would be the darkest grey.
    h = (wide + 1) & 0xFFFFFFFF
    h ^= h >> 16
    h = (h * 0x85EBCA6B) & 0xFFFFFFFF
    h ^= h >> 13
    h = (h * 0xC2B2AE35) & 0xFFFFFFFF
    h ^= h >> 16
    rgb = np.stack([(h >> s) & 0xFF for s in (0, 8, 16)], axis=-1)
    rgb = 64 + (rgb * 191) // 255
    rgb[wide < 0] = 0
    return rgb.astype(np.uint8)


def thumbnail(array: np.ndarray, spec: BufferSpec | None = None, *, max_side: int = 128,
              exposure: float = 0.0) -> np.ndarray:
    """:func:`display_image` of every ``s``-th pixel, ``s`` the smallest stride that makes the
    longer side at most ``max_side``: cheap enough to take of every output of every run.
    Normalised meanings (depth, ...) are normalised over the pixels kept."""
    a = np.asarray(array)
    step = max(1, math.ceil(max(a.shape[:2]) / max_side)) if a.ndim >= 2 and a.size else 1
    return display_image(a[::step, ::step], spec, exposure=exposure)


def fit(image: np.ndarray, max_side: int, *, nearest: bool = False) -> np.ndarray:
    """``image`` (uint8, from :func:`display_image`) shrunk so its longer side is at most
    ``max_side``, averaging pixels (or, with ``nearest``, picking them: for ids, whose colours
    must not blend); returned as is when it already fits."""
    h, w = image.shape[:2]
    if max(h, w) <= max_side:
        return image
    scale = max_side / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    method = Image.Resampling.NEAREST if nearest else Image.Resampling.BOX
    return np.asarray(Image.fromarray(np.ascontiguousarray(image)).resize(size, method))


def png_bytes(image: np.ndarray) -> bytes:
    """The PNG file of a uint8 ``(H, W)``, ``(H, W, 3)`` or ``(H, W, 4)`` picture."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG")
    return buf.getvalue()


def png_data_uri(image: np.ndarray) -> str:
    """``data:image/png;base64,...`` of a picture, for ``<img src>`` in a self-contained page."""
    return "data:image/png;base64," + base64.b64encode(png_bytes(image)).decode("ascii")


def _layout(a: np.ndarray, *, keep_alpha: bool) -> np.ndarray:
    """uint8 ``(H, W, C)`` to grey, RG0, RGB (or RGBA when ``keep_alpha``)."""
    c = a.shape[2]
    if c == 1:
        return a[..., 0]
    if c == 2:
        return np.concatenate([a, np.zeros_like(a[..., :1])], axis=-1)
    if c == 4 and keep_alpha:
        return a
    return a[..., :3]


def _to_uint8(unit: np.ndarray) -> np.ndarray:
    return np.floor(unit * 255 + 0.5).astype(np.uint8)

"""``toon``: cel shading of a G-buffer -- each light's ``N.L`` quantized to a few flat bands.

Seed report section 6.2: ``N.L`` is quantized to three values (dark, light, bright) and
the quantized value replaces ``N.L`` in the diffuse term, so every pixel is one of a few
shades of its base colour.  Here, per pixel and per direct light ``k``::

    v_k    = max(N.L_k, 0) * visibility_k                      (in [0, 1])
    band_k = #{ i : thresholds[i] <= v_k }                     (0 .. n-1)
    colour = albedo * (ambient * Q(ao) + sum_k shades[band_k] * radiance_k * atten_k)

``thresholds`` are the ``n - 1`` increasing band edges and ``shades`` the ``n`` band values;
a value exactly on an edge belongs to the band **above** it (bands are ``[t_i, t_{i+1})``),
so the pixels with ``v >= t`` are exactly those in the bands above ``t``.  ``Q(ao)`` is the
ambient occlusion quantized with the same edges and values (``shades[band(ao)]``), or the
raw AO when ``quantize_ao`` is off, or 1 when no AO is connected.  ``atten_k`` is a point
or spot light's distance falloff, times a spot light's cone (1 for directional lights): it
scales the light's radiance, it does not pick the band, so a spot's pool of light keeps its
smooth edge.  Pixels where ``mask`` is 0 get ``background``.

:func:`shade_toon_reference` is the float64 numpy reference; :func:`shade_toon` runs the fused
parallel numba kernel tested against it, :func:`rendergraph.render.lighting.toon_kernel`
(it lives beside the per-light helper it inlines).
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

import numpy as np

from ..errors import ParameterError
from .lighting import direct_terms_reference, pack_lights, toon_kernel
from .parallel import for_blocks

if TYPE_CHECKING:
    from ..scene.model import Light
    from collections.abc import Sequence

#: Default band edges on ``max(N.L, 0) * visibility`` and the three band values (dark,
#: light, bright).
DEFAULT_THRESHOLDS = (0.2, 0.6)
DEFAULT_SHADES = (0.15, 0.6, 1.0)

_F32_MAX = float(np.finfo(np.float32).max)


def check_bands(thresholds: Sequence[float], shades: Sequence[float]) -> str | None:
    """Why ``(thresholds, shades)`` is not a valid band table, or ``None`` if it is.

    Valid: ``len(shades) == len(thresholds) + 1 >= 1``, thresholds strictly increasing and
    finite, shades finite and ``>= 0``.
    """
    if len(shades) != len(thresholds) + 1:
        return (f"needs one more shade than thresholds (n bands have n - 1 edges), got {len(thresholds)} "
                f"threshold(s) and {len(shades)} shade(s)")
    if not all(np.isfinite(thresholds)) or not all(np.isfinite(shades)):
        return "thresholds and shades must be finite"
    if any(b <= a for a, b in zip(thresholds, thresholds[1:])):
        return f"thresholds must be strictly increasing, got {tuple(thresholds)}"
    if any(s < 0 for s in shades):
        return f"shades must be >= 0, got {tuple(shades)}"
    return None


def check_sizes(height: int, width: int, **buffers: np.ndarray | None) -> None:
    """Raise ``ValueError`` unless every given buffer is ``(height, width, C)``.

    The kernels index all their inputs with the same pixel coordinates and numba does not
    bounds-check, so a mismatched buffer must be refused before it reaches them.
    """
    for name, buf in buffers.items():
        if buf is not None and (buf.ndim != 3 or buf.shape[:2] != (height, width)):
            raise ValueError(f"{name} is {tuple(buf.shape)} but the G-buffer is {height}x{width} (H x W); "
                             "feed buffers rendered from the same camera")


def band_index(value: np.ndarray, thresholds: Sequence[float]) -> np.ndarray:
    """Band of each value: the number of thresholds ``<= value`` (an edge goes up).

    Args:
        value: any-shape float array.
        thresholds: increasing band edges.

    Returns:
        ``int64`` array of ``value``'s shape, in ``0 .. len(thresholds)``.
    """
    return np.searchsorted(np.asarray(thresholds, dtype=np.float64), value, side="right")


def shade_toon_reference(
    position: np.ndarray,
    normal: np.ndarray,
    albedo: np.ndarray,
    lights: Sequence[Light],
    view: np.ndarray,
    *,
    mask: np.ndarray | None = None,
    ao: np.ndarray | None = None,
    visibility: np.ndarray | None = None,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    shades: Sequence[float] = DEFAULT_SHADES,
    quantize_ao: bool = True,
    background: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Toon shading as whole-buffer float64 numpy (the reference of :func:`shade_toon`).

    Args:
        position: ``(H, W, 3)`` view-space positions.
        normal: ``(H, W, 3)`` view-space unit normals (0 where empty).
        albedo: ``(H, W, 3)`` linear base colour; it also reflects the ambient light.
        lights: the scene's lights (ambient lights add ``radiance * albedo * Q(ao)``).
        view: ``(4, 4)`` world-to-view matrix.
        mask: ``(H, W, 1)``; where 0 the output is ``background``. Default: all covered.
        ao: ``(H, W, 1)`` ambient accessibility in [0, 1]; default 1 (no AO term at all).
        visibility: ``(H, W, K)``: channel k is the visibility of the k-th shadow-casting
            direct light; lights beyond K are unshadowed. Default: all lit.
        thresholds: ``n - 1`` strictly increasing band edges on ``max(N.L, 0) * vis``.
        shades: ``n`` band values (multipliers of ``albedo * radiance``), ``>= 0``.
        quantize_ao: band the AO with the same table (else the ambient term is times AO).
        background: linear RGB where ``mask`` is 0.

    Returns:
        ``(H, W, 3) float32`` linear radiance, finite (clamped to the float32 range).

    Raises:
        ValueError: the band table is invalid (:func:`check_bands`).
    """
    why = check_bands(thresholds, shades)
    if why:
        raise ValueError(f"toon: {why}")
    packed = pack_lights(lights, view)
    ndotl, atten, vis = direct_terms_reference(position, normal, packed, visibility)
    table = np.asarray(shades, dtype=np.float64)
    h, w = normal.shape[:2]
    direct = np.zeros((h, w, 3))
    for k in range(packed.count):
        s = table[band_index(np.maximum(ndotl[..., k], 0.0) * vis[..., k], thresholds)] * atten[..., k]
        direct += packed.radiance[k] * s[..., None]
    a = np.ones((h, w, 1))
    if ao is not None:
        a = np.clip(ao.astype(np.float64), 0.0, 1.0)
        if quantize_ao:
            a = table[band_index(a, thresholds)]
    color = albedo.astype(np.float64) * (packed.ambient * a + direct)
    if mask is not None:
        color = np.where(mask.astype(np.float64) > 0.0, color, np.asarray(background, dtype=np.float64))
    return np.minimum(color, _F32_MAX).astype(np.float32)


def shade_toon(position, normal, albedo, lights, view, *, mask=None, ao=None, visibility=None,
               thresholds=DEFAULT_THRESHOLDS, shades=DEFAULT_SHADES, quantize_ao=True,
               background=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Same contract as :func:`shade_toon_reference`, one fused parallel pass (numba)."""
    why = check_bands(thresholds, shades)
    if why:
        raise ValueError(f"toon: {why}")
    h, w = normal.shape[:2]
    check_sizes(h, w, position=position, albedo=albedo, mask=mask, ao=ao, visibility=visibility)
    packed = pack_lights(lights, view)
    dummy = np.zeros((1, 1, 1), np.float32)
    out = np.empty((h, w, 3), dtype=np.float32)
    for_blocks(toon_kernel, h, position, normal, albedo, dummy if mask is None else mask, dummy if ao is None else ao,
               dummy if visibility is None else visibility, packed,
               np.asarray(thresholds, dtype=np.float64).reshape(-1), np.asarray(shades, dtype=np.float64),
               bool(quantize_ao), np.asarray(background, dtype=np.float64), mask is not None, ao is not None,
               visibility is not None, out, block=8)
    return out


def check_band_params(params: Any, pass_name: str) -> None:
    """Cross-field check of ``thresholds``/``shades`` for a ``Params.__post_init__``."""
    why = check_bands(params.thresholds, params.shades)
    if why:
        raise ParameterError(f"{pass_name}: parameters 'thresholds' and 'shades' do not agree: {why}",
                             param="shades", pass_name=pass_name,
                             hint=f"e.g. thresholds {list(DEFAULT_THRESHOLDS)} with shades {list(DEFAULT_SHADES)}")


#: Per-light visibility with any number of channels (the ``phong`` pass's ``visibility`` input).

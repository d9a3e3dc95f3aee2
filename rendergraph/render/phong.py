"""``phong``: deferred Phong / Blinn-Phong lighting of a G-buffer, for any number of lights.

:func:`shade_phong_reference` is the float64 numpy reference; :func:`shade_phong` runs the
fused parallel kernel :func:`rendergraph.render.lighting.phong_kernel`, which lives beside the
per-light helper it inlines.  Each light (its ``L``, attenuation and visibility) is
:func:`rendergraph.render.lighting.light_reference` here and ``direct_light`` in the kernel.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .lighting import light_reference, pack_lights, phong_kernel
from .parallel import for_blocks

if TYPE_CHECKING:
    from ..scene.model import Light
    from collections.abc import Sequence

_F32_MAX = float(np.finfo(np.float32).max)


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def shade_phong_reference(
    position: np.ndarray,
    normal: np.ndarray,
    albedo: np.ndarray,
    specular: np.ndarray,
    shininess: np.ndarray,
    lights: Sequence[Light],
    view: np.ndarray,
    *,
    ambient_albedo: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    ao: np.ndarray | None = None,
    visibility: np.ndarray | None = None,
    model: str = "blinn",
    ao_mode: str = "ambient",
    background: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Ambient + diffuse + specular lighting in view space.

    Args:
        position: ``(H, W, 3)`` view-space positions.
        normal: ``(H, W, 3)`` view-space unit normals (0 where empty).
        albedo, specular: ``(H, W, 3)`` linear reflectances.
        shininess: ``(H, W, 1)`` Phong exponents (>= 0).
        lights: the scene's lights; ``ambient`` ones add ``radiance * ambient_albedo``.
        view: ``(4, 4)`` world-to-view matrix (to bring light directions and positions into
            view space).
        ambient_albedo: ``(H, W, 3)``; defaults to ``albedo``.
        mask: ``(H, W, 1)`` coverage; where 0 the output is ``background``. Default: all 1.
        ao: ``(H, W, 1)`` ambient accessibility in [0, 1]; default 1.
        visibility: ``(H, W, K)``: channel k is the visibility of the k-th shadow-casting
            direct light (scene order); lights beyond K are unshadowed. Default: all lit.
        model: ``"blinn"`` (``N.H``) or ``"phong"`` (``R.V``).
        ao_mode: ``"ambient"`` (AO scales the ambient term) or ``"all"`` (the whole colour,
            as the seed report did).
        background: linear RGB where ``mask`` is 0.

    Returns:
        ``(H, W, 3) float32`` linear HDR radiance, finite everywhere.  Specular is added only
        where ``N.L > 0``.  Point and spot lights attenuate as their ``falloff`` says
        (distance clamped to at least
        :data:`~rendergraph.render.lighting.MIN_LIGHT_DISTANCE`), spot lights also by their
        cone (:mod:`rendergraph.render.lighting`).

    This is the whole-buffer numpy formulation, kept as the float64 reference that the
    numba kernel behind :func:`shade_phong` is tested against.
    """
    h, w = normal.shape[:2]
    n = normal.astype(np.float64)
    p = position.astype(np.float64)
    kd = albedo.astype(np.float64)
    ks = specular.astype(np.float64)
    ka = kd if ambient_albedo is None else ambient_albedo.astype(np.float64)
    e = np.maximum(shininess.astype(np.float64), 0.0)
    v_dir = _normalize(-p)  # toward the eye
    packed = pack_lights(lights, view)
    ambient = packed.ambient * ka
    direct = np.zeros((h, w, 3))
    for k in range(packed.count):
        l_dir, ndotl, atten, vis = light_reference(p, n, packed, k, visibility)
        ndotl = ndotl[..., None]
        lit = ndotl > 0.0
        diffuse = kd * np.maximum(ndotl, 0.0)
        if model == "blinn":
            half = _normalize(l_dir + v_dir)
            s = np.maximum(np.sum(n * half, axis=-1, keepdims=True), 0.0)
        else:
            r = 2.0 * ndotl * n - l_dir
            s = np.maximum(np.sum(r * v_dir, axis=-1, keepdims=True), 0.0)
        # 0 ** 0 is 1 in numpy; a zero exponent means a constant lobe, which is what Phong says.
        spec = np.where(lit, ks * np.power(s, e), 0.0)
        direct += packed.radiance[k] * (atten * vis)[..., None] * (diffuse + spec)
    a = 1.0 if ao is None else np.clip(ao.astype(np.float64), 0.0, 1.0)
    color = (ambient * a + direct) if ao_mode == "ambient" else (ambient + direct) * a
    if mask is not None:
        covered = mask.astype(np.float64) > 0.0
        color = np.where(covered, color, np.asarray(background, dtype=np.float64))
    return np.minimum(np.nan_to_num(color, nan=0.0, posinf=_F32_MAX), _F32_MAX).astype(np.float32)


def shade_phong(position, normal, albedo, specular, shininess, lights, view, *, ambient_albedo=None, mask=None,
                ao=None, visibility=None, model="blinn", ao_mode="ambient", background=(0.0, 0.0, 0.0)):
    """Same contract as :func:`shade_phong_reference`, one fused pass (numba, blocks of rows on threads)."""
    h, w = normal.shape[:2]
    packed = pack_lights(lights, view)
    dummy = np.zeros((1, 1, 1), np.float32)
    out = np.empty((h, w, 3), dtype=np.float32)
    for_blocks(phong_kernel, h, position, normal, albedo, specular, shininess,
               albedo if ambient_albedo is None else ambient_albedo, dummy if mask is None else mask,
               dummy if ao is None else ao, dummy if visibility is None else visibility, packed, model == "blinn",
               ao_mode == "all", np.asarray(background, dtype=np.float64), mask is not None, ao is not None,
               visibility is not None, out, block=8)
    return out

"""``phong``: deferred Phong / Blinn-Phong lighting of a G-buffer, for any number of lights."""

from __future__ import annotations


import numpy as np
from numba import njit, prange

from .lighting import DIRECTIONAL, MIN_LIGHT_DISTANCE, POINT, pack_lights
from typing import TYPE_CHECKING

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
        where ``N.L > 0``.  Point lights attenuate as their ``falloff`` says (distance
        clamped to at least :data:`MIN_LIGHT_DISTANCE`).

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
    rot = view[:3, :3]
    ambient = np.zeros((h, w, 3))
    direct = np.zeros((h, w, 3))
    shadow_index = 0
    for light in lights:
        radiance = np.asarray(light.radiance, dtype=np.float64)
        if light.kind == "ambient":
            ambient += radiance * ka
            continue
        if light.kind == "directional":
            l_dir = np.broadcast_to(_normalize(-(rot @ np.asarray(light.direction, dtype=np.float64))), (h, w, 3))
            atten = np.ones((h, w, 1))
        else:  # point
            lp = view[:3, :3] @ np.asarray(light.position, dtype=np.float64) + view[:3, 3]
            to_l = lp - p
            dist = np.linalg.norm(to_l, axis=-1, keepdims=True)
            l_dir = np.divide(to_l, dist, out=np.zeros_like(to_l), where=dist > 0)
            atten = np.asarray(light.attenuation(np.maximum(dist, MIN_LIGHT_DISTANCE)),
                               dtype=np.float64).reshape(h, w, 1)
        vis = 1.0
        if light.casts_shadows:
            if visibility is not None and shadow_index < visibility.shape[2]:
                vis = np.clip(visibility[..., shadow_index:shadow_index + 1].astype(np.float64), 0.0, 1.0)
            shadow_index += 1
        ndotl = np.sum(n * l_dir, axis=-1, keepdims=True)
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
        direct += radiance * atten * vis * (diffuse + spec)
    a = 1.0 if ao is None else np.clip(ao.astype(np.float64), 0.0, 1.0)
    color = (ambient * a + direct) if ao_mode == "ambient" else (ambient + direct) * a
    if mask is not None:
        covered = mask.astype(np.float64) > 0.0
        color = np.where(covered, color, np.asarray(background, dtype=np.float64))
    return np.minimum(np.nan_to_num(color, nan=0.0, posinf=_F32_MAX), _F32_MAX).astype(np.float32)


# Literal copies of rendergraph.render.lighting's light codes, frozen into the kernel below: numba's
# on-disk cache only notices edits to this file, so drift must fail at import, not go stale.
_DIRECTIONAL, _POINT = 1, 2
if (_DIRECTIONAL, _POINT, 1e-6) != (DIRECTIONAL, POINT, MIN_LIGHT_DISTANCE):  # pragma: no cover
    raise ImportError(f"{__name__}: light constants disagree with rendergraph.render.lighting; update both")


@njit(cache=True, parallel=True)
def _phong_kernel(position, normal, albedo, specular, shininess, ambient_albedo, mask, ao, visibility,
                  ambient_radiance, kinds, vecs, radiance, falloff, shadow_channel, blinn, ao_all, background,
                  has_mask, has_ao, has_vis, out):  # pragma: no cover - compiled
    h, w = normal.shape[0], normal.shape[1]
    n_lights = kinds.shape[0]
    n_vis = visibility.shape[2]
    for i in prange(h):
        for j in range(w):
            if has_mask and not mask[i, j, 0] > 0.0:
                for k in range(3):
                    out[i, j, k] = background[k]
                continue
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            vl = np.sqrt(px * px + py * py + pz * pz)
            vx, vy, vz = 0.0, 0.0, 0.0
            if vl > 0.0:
                vx, vy, vz = -px / vl, -py / vl, -pz / vl
            e = max(np.float64(shininess[i, j, 0]), 0.0)
            dr, dg, db = 0.0, 0.0, 0.0
            for li in range(n_lights):
                if kinds[li] == _DIRECTIONAL:
                    lx, ly, lz = vecs[li, 0], vecs[li, 1], vecs[li, 2]
                    att = 1.0
                else:
                    lx, ly, lz = vecs[li, 0] - px, vecs[li, 1] - py, vecs[li, 2] - pz
                    d = np.sqrt(lx * lx + ly * ly + lz * lz)
                    if d > 0.0:
                        lx, ly, lz = lx / d, ly / d, lz / d
                    d = max(d, 1e-6)
                    att = 1.0 / (falloff[li, 0] + falloff[li, 1] * d + falloff[li, 2] * d * d)
                ch = shadow_channel[li]
                vis = 1.0
                if has_vis and ch >= 0 and ch < n_vis:
                    vis = min(max(np.float64(visibility[i, j, ch]), 0.0), 1.0)
                ndotl = nx * lx + ny * ly + nz * lz
                if ndotl <= 0.0:
                    continue  # no diffuse and, by the Phong rule, no specular either
                if blinn:
                    hx, hy, hz = lx + vx, ly + vy, lz + vz
                    hl = np.sqrt(hx * hx + hy * hy + hz * hz)
                    s = 0.0
                    if hl > 0.0:
                        s = max((nx * hx + ny * hy + nz * hz) / hl, 0.0)
                else:
                    rx, ry, rz = 2.0 * ndotl * nx - lx, 2.0 * ndotl * ny - ly, 2.0 * ndotl * nz - lz
                    s = max(rx * vx + ry * vy + rz * vz, 0.0)
                sp = s ** e
                f = att * vis
                dr += radiance[li, 0] * f * (albedo[i, j, 0] * ndotl + specular[i, j, 0] * sp)
                dg += radiance[li, 1] * f * (albedo[i, j, 1] * ndotl + specular[i, j, 1] * sp)
                db += radiance[li, 2] * f * (albedo[i, j, 2] * ndotl + specular[i, j, 2] * sp)
            a = 1.0
            if has_ao:
                a = min(max(np.float64(ao[i, j, 0]), 0.0), 1.0)
            ar = ambient_radiance[0] * ambient_albedo[i, j, 0]
            ag = ambient_radiance[1] * ambient_albedo[i, j, 1]
            ab = ambient_radiance[2] * ambient_albedo[i, j, 2]
            if ao_all:
                cr, cg, cb = (ar + dr) * a, (ag + dg) * a, (ab + db) * a
            else:
                cr, cg, cb = ar * a + dr, ag * a + dg, ab * a + db
            out[i, j, 0] = min(cr, 3.4028234663852886e38)
            out[i, j, 1] = min(cg, 3.4028234663852886e38)
            out[i, j, 2] = min(cb, 3.4028234663852886e38)


def shade_phong(position, normal, albedo, specular, shininess, lights, view, *, ambient_albedo=None, mask=None,
                ao=None, visibility=None, model="blinn", ao_mode="ambient", background=(0.0, 0.0, 0.0)):
    """Same contract as :func:`shade_phong_reference`, one fused parallel pass (numba)."""
    h, w = normal.shape[:2]
    packed = pack_lights(lights, view)
    dummy = np.zeros((1, 1, 1), np.float32)
    out = np.empty((h, w, 3), dtype=np.float32)
    _phong_kernel(position, normal, albedo, specular, shininess, albedo if ambient_albedo is None else ambient_albedo,
                  dummy if mask is None else mask, dummy if ao is None else ao,
                  dummy if visibility is None else visibility, packed.ambient, packed.kinds, packed.vecs,
                  packed.radiance, packed.falloff, packed.shadow_channel, model == "blinn", ao_mode == "all",
                  np.asarray(background, dtype=np.float64), mask is not None, ao is not None, visibility is not None,
                  out)
    return out

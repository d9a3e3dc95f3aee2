"""``shadow``: deferred shadow-map visibility of one light for every G-buffer pixel.

For each covered pixel (see ``docs/shadows.md`` for the derivation and measurements):

1. its view-space position and normal go to the light's view space
   (``A = V_light @ inverse(V_camera)``; both are rigid, so normals take ``A``'s rotation);
2. where the shading normal faces away from the light (``N.L <= 0``) the visibility is 0: no
   light reaches that side, and phong's diffuse and specular are 0 there anyway;
3. the receiver moves along its normal by ``normal_offset`` texels (the world size of one
   shadow-map texel at the receiver), is projected, and is compared with a ``pcf x pcf``
   block of texels around it; outside the map, or behind a point light, counts as lit;
4. with ``receiver_plane`` (default) each texel is compared with the depth of the receiver's
   tangent plane along *that texel's* ray (Dou et al., "Adaptive depth bias for shadow maps",
   JCGT 2014), so a planar receiver has no acne at any slope or kernel size; without it, with
   the receiver's own depth (the classic test, which needs a slope-scaled bias that grows with
   the kernel);
5. a texel is lit when ``receiver depth - bias <= map depth``, with
   ``bias = texel * (constant + slope * tan(theta))``.  All biases are in texels, so the
   defaults hold at any scene scale and map resolution.

:func:`shadow_visibility` is one parallel numba kernel; :func:`shadow_visibility_reference` is
the same arithmetic as whole-buffer numpy in float64, which the tests compare it with exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .parallel import for_blocks
from .shadow_map import ShadowMap

#: Largest PCF kernel side, in texels (the directional fit pads the map for it).
MAX_PCF = 9
PCF_SIZES = (1, 3, 5, 7, 9)
#: ``tan(theta)`` and the receiver-plane slope are clamped here (87.1 degrees), so grazing
#: receivers get large but finite biases and extrapolations.
MAX_SLOPE = 20.0

_DIRECTIONAL, _POINT = 1, 2


def _setup(shadow_map: ShadowMap, camera_view: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A, P)``: camera-view -> light-view matrix and the light's projection, float64."""
    a = shadow_map.view @ np.linalg.inv(np.asarray(camera_view, dtype=np.float64))
    return np.ascontiguousarray(a), np.ascontiguousarray(shadow_map.projection, dtype=np.float64)


@njit(cache=True, nogil=True, error_model="numpy")
def _shadow_kernel(r0, r1, position, normal, mask, has_mask, a, proj, depth, kind, bias, slope_bias, normal_offset,
                   radius, receiver_plane, max_slope, ray_x, ray_y, out):  # pragma: no cover - compiled
    # ray_x[tj], ray_y[ti]: the light-view ray direction (point) or position (directional) through
    # texel column tj and row ti (_texel_rays: the same expressions, computed once per texel
    # instead of once per tap).
    h, w = normal.shape[0], normal.shape[1]
    res = depth.shape[0]
    tan_half = 1.0 / proj[0, 0]
    k2 = (2 * radius + 1) * (2 * radius + 1)
    for i in range(r0, r1):
        for j in range(w):
            out[i, j, 0] = 1.0
            if has_mask and not mask[i, j, 0] > 0.0:
                continue
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            nl = np.sqrt(nx * nx + ny * ny + nz * nz)
            if not nl > 0.0:
                continue  # empty G-buffer pixel
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            # Light view space: receiver q, unit normal m.
            qx = a[0, 0] * px + a[0, 1] * py + a[0, 2] * pz + a[0, 3]
            qy = a[1, 0] * px + a[1, 1] * py + a[1, 2] * pz + a[1, 3]
            qz = a[2, 0] * px + a[2, 1] * py + a[2, 2] * pz + a[2, 3]
            mx = (a[0, 0] * nx + a[0, 1] * ny + a[0, 2] * nz) / nl
            my = (a[1, 0] * nx + a[1, 1] * ny + a[1, 2] * nz) / nl
            mz = (a[2, 0] * nx + a[2, 1] * ny + a[2, 2] * nz) / nl
            if kind == _DIRECTIONAL:
                ndotl = mz  # toward the light is +Z
                texel = 2.0 * tan_half / res
            else:
                ql = np.sqrt(qx * qx + qy * qy + qz * qz)
                if not ql > 0.0:
                    continue  # the receiver is the light
                ndotl = -(mx * qx + my * qy + mz * qz) / ql
                texel = 2.0 * tan_half / res * max(-qz, 0.0)
            if not ndotl > 0.0:
                out[i, j, 0] = 0.0
                continue
            off = normal_offset * texel
            ox, oy, oz = qx + mx * off, qy + my * off, qz + mz * off
            cw = proj[3, 0] * ox + proj[3, 1] * oy + proj[3, 2] * oz + proj[3, 3]
            if not cw > 0.0:
                continue  # behind a point light: outside its frustum
            x = (proj[0, 0] * ox + proj[0, 1] * oy + proj[0, 2] * oz + proj[0, 3]) / cw
            y = (proj[1, 0] * ox + proj[1, 1] * oy + proj[1, 2] * oz + proj[1, 3]) / cw
            if not (-1.0 <= x <= 1.0 and -1.0 <= y <= 1.0):
                continue  # outside the frustum: lit
            d = -oz
            tan_t = min(np.sqrt(max(1.0 - ndotl * ndotl, 0.0)) / ndotl, max_slope)
            b = texel * (bias + slope_bias * tan_t)
            u = (x + 1.0) * 0.5 * res
            v = (1.0 - y) * 0.5 * res
            ci = min(int(np.floor(v)), res - 1)
            cj = min(int(np.floor(u)), res - 1)
            plane = mx * ox + my * oy + mz * oz  # m . o: the receiver's tangent plane
            lit = 0
            for di in range(-radius, radius + 1):
                ti = ci + di
                for dj in range(-radius, radius + 1):
                    tj = cj + dj
                    if ti < 0 or ti >= res or tj < 0 or tj >= res:
                        lit += 1
                        continue
                    dt = d
                    if receiver_plane:
                        # Depth of the tangent plane along the ray through this texel's centre.
                        lim = max_slope * texel * (abs(tj + 0.5 - u) + abs(ti + 0.5 - v))
                        rx = ray_x[tj]
                        ry = ray_y[ti]
                        if kind == _DIRECTIONAL:
                            delta = (mx * (rx - ox) + my * (ry - oy)) / mz
                        else:
                            den = mx * rx + my * ry - mz
                            delta = lim
                            if den < 0.0:
                                delta = plane / den - d
                        dt = d + min(max(delta, -lim), lim)
                    if dt - b <= depth[ti, tj]:
                        lit += 1
            out[i, j, 0] = lit / k2


def _texel_rays(proj: np.ndarray, res: int, directional: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per texel column and row, the x and y of the light-view ray through the texel centre:
    positions on the orthographic box (directional) or directions at ``z = -1`` (point, spot),
    computed as the kernel and the reference compute them per tap."""
    k = np.arange(res, dtype=np.float64)
    xt = (k + 0.5) / res * 2.0 - 1.0
    yt = 1.0 - (k + 0.5) / res * 2.0
    if directional:
        return (xt - proj[0, 3]) / proj[0, 0], (yt - proj[1, 3]) / proj[1, 1]
    return xt / proj[0, 0], yt / proj[1, 1]


def _check(shadow_map: ShadowMap, pcf: int) -> None:
    if pcf not in PCF_SIZES:
        raise ValueError(f"pcf must be one of {PCF_SIZES}, got {pcf!r}")
    if not isinstance(shadow_map, ShadowMap):
        raise TypeError(f"expected a ShadowMap, got {type(shadow_map).__name__}")


def shadow_visibility(position: np.ndarray, normal: np.ndarray, shadow_map: ShadowMap, camera_view: np.ndarray, *,
                      mask: np.ndarray | None = None, bias: float = 1.0, slope_bias: float = 1.0,
                      normal_offset: float = 0.0, pcf: int = 3, receiver_plane: bool = True) -> np.ndarray:
    """Visibility of ``shadow_map``'s light at every G-buffer pixel.

    Args:
        position: ``(H, W, 3) float32`` view-space positions.
        normal: ``(H, W, 3) float32`` view-space normals, unit where covered, 0 where empty.
        shadow_map: the light's map (:func:`rendergraph.render.shadow_map.render_shadow_map`).
        camera_view: ``(4, 4)`` world-to-view matrix of the camera that made the G-buffer.
        mask: ``(H, W, 1)`` coverage; 0 marks empty pixels.  Default: pixels with a zero
            normal are empty.
        bias: constant depth bias, in texels (world size of one map texel at the receiver).
        slope_bias: extra depth bias per unit of ``tan(theta)``, in texels; ``theta`` is the
            angle between the normal and the direction to the light (clamped at
            :data:`MAX_SLOPE`).
        normal_offset: move the receiver along its normal by this many texels first.
        pcf: kernel side in texels, one of :data:`PCF_SIZES` (1 = a hard shadow).
        receiver_plane: compare each texel with the receiver's tangent plane along that
            texel's ray instead of with the receiver's own depth.

    Returns:
        ``(H, W, 1) float32`` in ``[0, 1]`` (multiples of ``1 / pcf**2``), 1 = fully lit: 1
        where empty or outside the light's frustum, 0 where ``N.L <= 0``.
    """
    _check(shadow_map, pcf)
    a, proj = _setup(shadow_map, camera_view)
    h, w = normal.shape[:2]
    out = np.empty((h, w, 1), dtype=np.float32)
    dummy = np.zeros((1, 1, 1), np.float32)
    ray_x, ray_y = _texel_rays(proj, shadow_map.depth.shape[0], shadow_map.kind == "directional")
    for_blocks(_shadow_kernel, h, position, normal, dummy if mask is None else mask, mask is not None, a, proj,
               shadow_map.depth, _DIRECTIONAL if shadow_map.kind == "directional" else _POINT, float(bias),
               float(slope_bias), float(normal_offset), (pcf - 1) // 2, bool(receiver_plane), MAX_SLOPE, ray_x, ray_y,
               out, block=8)
    return out


def shadow_visibility_reference(position: np.ndarray, normal: np.ndarray, shadow_map: ShadowMap,
                                camera_view: np.ndarray, *, mask: np.ndarray | None = None, bias: float = 1.0,
                                slope_bias: float = 1.0, normal_offset: float = 0.0, pcf: int = 3,
                                receiver_plane: bool = True) -> np.ndarray:
    """Same contract as :func:`shadow_visibility`: whole-buffer numpy, float64, the same
    arithmetic in the same order (so the results are equal, not just close)."""
    _check(shadow_map, pcf)
    a, proj = _setup(shadow_map, camera_view)
    depth = shadow_map.depth
    res = depth.shape[0]
    tan_half = 1.0 / proj[0, 0]
    radius = (pcf - 1) // 2
    p = position.astype(np.float64)
    n = normal.astype(np.float64)
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    nl = np.sqrt(nx * nx + ny * ny + nz * nz)
    covered = nl > 0.0
    if mask is not None:
        covered &= mask[..., 0] > 0.0
    nl = np.where(covered, nl, 1.0)
    qx = a[0, 0] * px + a[0, 1] * py + a[0, 2] * pz + a[0, 3]
    qy = a[1, 0] * px + a[1, 1] * py + a[1, 2] * pz + a[1, 3]
    qz = a[2, 0] * px + a[2, 1] * py + a[2, 2] * pz + a[2, 3]
    mx = (a[0, 0] * nx + a[0, 1] * ny + a[0, 2] * nz) / nl
    my = (a[1, 0] * nx + a[1, 1] * ny + a[1, 2] * nz) / nl
    mz = (a[2, 0] * nx + a[2, 1] * ny + a[2, 2] * nz) / nl
    if shadow_map.kind == "directional":
        ndotl = mz
        texel = np.full_like(qz, 2.0 * tan_half / res)
    else:
        ql = np.sqrt(qx * qx + qy * qy + qz * qz)
        covered &= ql > 0.0
        ndotl = -(mx * qx + my * qy + mz * qz) / np.where(ql > 0.0, ql, 1.0)
        texel = 2.0 * tan_half / res * np.maximum(-qz, 0.0)
    facing = covered & (ndotl > 0.0)
    ndotl = np.where(facing, ndotl, 1.0)
    off = normal_offset * texel
    ox, oy, oz = qx + mx * off, qy + my * off, qz + mz * off
    cw = proj[3, 0] * ox + proj[3, 1] * oy + proj[3, 2] * oz + proj[3, 3]
    front = facing & (cw > 0.0)
    cw = np.where(front, cw, 1.0)
    x = (proj[0, 0] * ox + proj[0, 1] * oy + proj[0, 2] * oz + proj[0, 3]) / cw
    y = (proj[1, 0] * ox + proj[1, 1] * oy + proj[1, 2] * oz + proj[1, 3]) / cw
    inside = front & (x >= -1.0) & (x <= 1.0) & (y >= -1.0) & (y <= 1.0)
    x, y = np.where(inside, x, 0.0), np.where(inside, y, 0.0)
    d = -oz
    tan_t = np.minimum(np.sqrt(np.maximum(1.0 - ndotl * ndotl, 0.0)) / ndotl, MAX_SLOPE)
    b = texel * (bias + slope_bias * tan_t)
    u = (x + 1.0) * 0.5 * res
    v = (1.0 - y) * 0.5 * res
    ci = np.minimum(np.floor(v).astype(np.int64), res - 1)
    cj = np.minimum(np.floor(u).astype(np.int64), res - 1)
    plane = mx * ox + my * oy + mz * oz
    lit = np.zeros(qz.shape, dtype=np.int64)
    for di in range(-radius, radius + 1):
        ti = ci + di
        for dj in range(-radius, radius + 1):
            tj = cj + dj
            outside = (ti < 0) | (ti >= res) | (tj < 0) | (tj >= res)
            dt = d
            if receiver_plane:
                xt = (tj + 0.5) / res * 2.0 - 1.0
                yt = 1.0 - (ti + 0.5) / res * 2.0
                lim = MAX_SLOPE * texel * (np.abs(tj + 0.5 - u) + np.abs(ti + 0.5 - v))
                if shadow_map.kind == "directional":
                    rx = (xt - proj[0, 3]) / proj[0, 0]
                    ry = (yt - proj[1, 3]) / proj[1, 1]
                    delta = (mx * (rx - ox) + my * (ry - oy)) / np.where(facing, mz, 1.0)
                else:
                    rx = xt / proj[0, 0]
                    ry = yt / proj[1, 1]
                    den = mx * rx + my * ry - mz
                    delta = np.where(den < 0.0, plane / np.where(den < 0.0, den, -1.0) - d, lim)
                dt = d + np.minimum(np.maximum(delta, -lim), lim)
            stored = depth[np.clip(ti, 0, res - 1), np.clip(tj, 0, res - 1)]
            lit += outside | (dt - b <= stored)
    vis = lit / ((2 * radius + 1) ** 2)
    vis = np.where(inside, vis, 1.0)
    vis = np.where(covered & ~facing, 0.0, vis)
    return vis[..., None].astype(np.float32)

"""The one lighting path: the scene's lights packed for kernels, each light's math written once.

Every shading method (``phong``, ``toon``, ``halftone``) sees a light the same way, so this
module holds that light twice and nowhere else:

* :func:`light_reference`, the float64 numpy formulation of one light over a whole buffer
  (``L``, ``N.L``, the attenuation, the visibility), which :func:`direct_terms_reference` and
  the references of :mod:`~rendergraph.render.phong` (and, through ``direct_terms_reference``,
  :mod:`~rendergraph.render.toon` and :mod:`~rendergraph.render.halftone`) are built on;
* :func:`direct_light`, the same light at one pixel in numba, inlined (``inline="always"``)
  into the three shading kernels :func:`phong_kernel`, :func:`toon_kernel` and
  :func:`halftone_kernel` (a spot's cone is a call out of line, which keeps the hot loop as
  fast as it was without spot lights).

The shading kernels work on rows ``r0 .. r1 - 1`` (``nogil``; the methods' modules run them on
threads with :func:`rendergraph.render.parallel.for_blocks`).

**Why the kernels live here.**  numba's on-disk cache of a kernel is invalidated only by
edits to the kernel's own file, not to the ``@njit`` helpers it calls from other modules.  So
the kernels that inline :func:`direct_light` sit beside it, and use :data:`DIRECTIONAL`,
:data:`POINT`, :data:`SPOT` and :data:`MIN_LIGHT_DISTANCE` directly (numba freezes them into
the compiled code, and an edit to them is an edit to this file).  The method-specific parts
around the kernels (band tables, the halftone screen and dot radii, the float64 references,
the checks) stay in the methods' modules, which call these kernels.

**Adding a light type** is one edit here (a code, its parameters as columns of
:attr:`PackedLights.params` filled by :func:`pack_lights`, a branch in
:func:`light_reference` and in :func:`direct_light`) plus the scene model's
:class:`~rendergraph.scene.model.Light` that feeds it; the kernels take the whole
:class:`PackedLights` and need no change.

**The lights** (``docs/conventions.md``), in view space:

* ambient lights are summed into one radiance (:attr:`PackedLights.ambient`);
* a directional light is the unit vector *towards* the light, ``L = -direction``,
  attenuation 1;
* a point light is a position: ``L`` is the unit vector from the surface to it and the
  attenuation ``1 / (c + l d + q d^2)`` (its ``falloff``), with the distance ``d`` clamped to
  at least :data:`MIN_LIGHT_DISTANCE` so a light touching a surface stays finite;
* a spot light is a point light times its cone: with ``cos_t = -L . axis`` (``axis`` the
  unit direction the light travels), the cone factor is 1 for ``cos_t >= cos(inner)``, 0 for
  ``cos_t <= cos(outer)`` and ``smoothstep(cos(outer), cos(inner), cos_t)`` between
  (``s = 3 x^2 - 2 x^3`` of ``x = (cos_t - cos(outer)) / (cos(inner) - cos(outer))``);
* every shadow-casting direct light gets the next channel of the ``visibility`` buffer, in
  scene order; a channel the buffer does not have means unshadowed.
"""

from __future__ import annotations

import math
from typing import NamedTuple, TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from ..scene.model import Light
    from collections.abc import Sequence

#: Light kinds in :attr:`PackedLights.kinds`, as every shading kernel sees them.
DIRECTIONAL, POINT, SPOT = 1, 2, 3
#: Point and spot lights closer than this (view-space units) are treated as this far, so
#: inverse-square falloff stays finite on a surface that touches the light.
MIN_LIGHT_DISTANCE = 1e-6

#: Rec. 709 / sRGB luminance weights of linear RGB, for scalar lighting values.
LUMINANCE = (0.2126, 0.7152, 0.0722)

_F32_MAX = 3.4028234663852886e38  # float(np.finfo(np.float32).max), as a literal numba can fold

__all__ = ["DIRECTIONAL", "POINT", "SPOT", "LUMINANCE", "MIN_LIGHT_DISTANCE", "PackedLights", "pack_lights",
           "light_reference", "direct_terms_reference", "direct_light", "phong_kernel", "toon_kernel",
           "halftone_kernel"]


#: Columns of :attr:`PackedLights.params`: ``[VEC, VEC + 3)`` the light's vector,
#: ``[FALLOFF, FALLOFF + 3)`` its falloff, ``[AXIS, AXIS + 3)`` a spot's axis and
#: ``CONE``, ``CONE + 1`` a spot's ``cos(inner)``, ``cos(outer)``.
VEC, FALLOFF, AXIS, CONE = 0, 3, 6, 9
N_PARAMS = 11


class PackedLights(NamedTuple):
    """The direct lights of a scene in view space, ``L`` of them, plus the summed ambient.

    A kernel takes the whole tuple (numba passes a named tuple of arrays as one argument) and
    unpacks it before its parallel loop; a light's numbers are one row of :attr:`params`, so
    a new light parameter is a new column and nothing changes in the kernels.  (Measured:
    one table, unpacked outside the parallel loop, keeps the kernels as fast as with separate array
    arguments; reading the tuple's fields inside the loop cost 8 %.)

    Attributes:
        ambient: ``(3,) float64`` sum of the ambient lights' radiance.
        kinds: ``(L,) int64`` :data:`DIRECTIONAL`, :data:`POINT` or :data:`SPOT`.
        params: ``(L, N_PARAMS) float64``, C-contiguous: each light's geometry, read through
            :attr:`vecs`, :attr:`falloff`, :attr:`axis` and :attr:`cones`.
        radiance: ``(L, 3) float64`` linear RGB ``color * intensity``.
        shadow_channel: ``(L,) int64`` channel of the ``visibility`` buffer, -1 for lights
            that cast no shadow.
    """

    ambient: np.ndarray
    kinds: np.ndarray
    params: np.ndarray
    radiance: np.ndarray
    shadow_channel: np.ndarray

    @property
    def count(self) -> int:
        """Number of direct (directional, point and spot) lights."""
        return int(self.kinds.shape[0])

    @property
    def vecs(self) -> np.ndarray:
        """``(L, 3)``: a directional light's unit view-space vector towards the light; a point
        or spot light's view-space position."""
        return self.params[:, VEC:VEC + 3]

    @property
    def falloff(self) -> np.ndarray:
        """``(L, 3)`` point and spot ``(constant, linear, quadratic)``; unused for directional lights."""
        return self.params[:, FALLOFF:FALLOFF + 3]

    @property
    def axis(self) -> np.ndarray:
        """``(L, 3)`` a spot light's unit view-space direction of travel (its cone's axis); 0
        for other kinds."""
        return self.params[:, AXIS:AXIS + 3]

    @property
    def cones(self) -> np.ndarray:
        """``(L, 2)`` a spot light's ``(cos(inner), cos(outer))``; 0 for other kinds."""
        return self.params[:, CONE:CONE + 2]


_KIND_CODES = {"directional": DIRECTIONAL, "point": POINT, "spot": SPOT}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def pack_lights(lights: Sequence[Light], view: np.ndarray) -> PackedLights:
    """Pack ``lights`` for a kernel, moving directions and positions into view space.

    Args:
        lights: the scene's lights, in scene order.
        view: ``(4, 4) float64`` world-to-view matrix (rigid).

    Returns:
        :class:`PackedLights`; its arrays are contiguous and ready to pass to numba.
    """
    rot, shift = view[:3, :3], view[:3, 3]
    ambient = np.zeros(3)
    direct = [light for light in lights if light.kind != "ambient"]
    for light in lights:
        if light.kind == "ambient":
            ambient += light.radiance
    params = np.zeros((len(direct), N_PARAMS))
    chan = []
    shadow_index = 0
    for row, light in zip(params, direct):
        if light.kind == "directional":
            row[VEC:VEC + 3] = _unit(-(rot @ np.asarray(light.direction, dtype=np.float64)))
        else:
            row[VEC:VEC + 3] = rot @ np.asarray(light.position, dtype=np.float64) + shift
        row[FALLOFF:FALLOFF + 3] = light.falloff
        if light.kind == "spot":
            row[AXIS:AXIS + 3] = _unit(rot @ np.asarray(light.direction, dtype=np.float64))
            row[CONE:CONE + 2] = math.cos(math.radians(light.inner_angle)), math.cos(math.radians(light.outer_angle))
        chan.append(shadow_index if light.casts_shadows else -1)
        shadow_index += bool(light.casts_shadows)
    return PackedLights(
        ambient=ambient,
        kinds=np.array([_KIND_CODES[light.kind] for light in direct], dtype=np.int64),
        params=params,
        radiance=np.array([light.radiance for light in direct], dtype=np.float64).reshape(-1, 3),
        shadow_channel=np.array(chan, dtype=np.int64),
    )


# -- one light, float64 numpy -----------------------------------------------------------------

def light_reference(position: np.ndarray, normal: np.ndarray, packed: PackedLights, k: int,
                    visibility: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Direct light ``k`` at every pixel, as whole-buffer float64 numpy (the reference of
    :func:`direct_light`: the same arithmetic in the same order).

    Args:
        position: ``(H, W, 3)`` view-space positions.
        normal: ``(H, W, 3)`` view-space unit normals (0 where empty).
        packed: from :func:`pack_lights`.
        k: index of the direct light, ``0 <= k < packed.count``.
        visibility: ``(H, W, K)`` in [0, 1], channel c for the c-th shadow-casting light;
            a light whose channel is missing is unshadowed. ``None``: all lit.

    Returns:
        ``(l_dir, ndotl, atten, vis)``: ``(H, W, 3)`` unit vector towards the light (0 on a
        point or spot light itself), and ``(H, W)`` each: ``N.L`` (not clamped), the
        attenuation (falloff with the distance clamped to at least
        :data:`MIN_LIGHT_DISTANCE`, times a spot light's cone; 1 for directional lights) and
        the visibility clipped to [0, 1].
    """
    n = np.asarray(normal, dtype=np.float64)
    p = np.asarray(position, dtype=np.float64)
    h, w = n.shape[:2]
    kind = packed.kinds[k]
    if kind == DIRECTIONAL:
        l_dir = np.broadcast_to(packed.vecs[k], (h, w, 3))
        atten = np.ones((h, w))
    else:
        to_l = packed.vecs[k] - p
        dist = np.linalg.norm(to_l, axis=-1, keepdims=True)
        l_dir = np.divide(to_l, dist, out=np.zeros_like(to_l), where=dist > 0)
        c, lin, q = packed.falloff[k]
        d = np.maximum(dist[..., 0], MIN_LIGHT_DISTANCE)
        atten = 1.0 / (c + lin * d + q * d * d)
        if kind == SPOT:
            a = packed.axis[k]
            cos_t = -(l_dir[..., 0] * a[0] + l_dir[..., 1] * a[1] + l_dir[..., 2] * a[2])
            cos_in, cos_out = packed.cones[k]
            ramp = (cos_t > cos_out) & (cos_t < cos_in)
            x = np.divide(cos_t - cos_out, cos_in - cos_out, out=np.zeros_like(cos_t), where=ramp)
            atten = atten * np.where(cos_t >= cos_in, 1.0, x * x * (3.0 - 2.0 * x))
    # Sum the three products left to right, as the kernels do, so band decisions agree bit
    # for bit.
    ndotl = n[..., 0] * l_dir[..., 0] + n[..., 1] * l_dir[..., 1] + n[..., 2] * l_dir[..., 2]
    vis = np.ones((h, w))
    ch = int(packed.shadow_channel[k])
    if visibility is not None and 0 <= ch < visibility.shape[2]:
        vis = np.clip(visibility[..., ch].astype(np.float64), 0.0, 1.0)
    return l_dir, ndotl, atten, vis


def direct_terms_reference(position: np.ndarray, normal: np.ndarray, packed: PackedLights,
                           visibility: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-pixel, per-light ``N.L``, attenuation and visibility (numpy, float64).

    Args:
        position, normal, packed, visibility: as :func:`light_reference`.

    Returns:
        ``(ndotl, atten, vis)``, each ``(H, W, L) float64``: :func:`light_reference`'s
        terms of every direct light, stacked.
    """
    h, w = normal.shape[:2]
    n = normal.astype(np.float64)
    p = position.astype(np.float64)
    ndotl, atten, vis = np.zeros((h, w, packed.count)), np.ones((h, w, packed.count)), np.ones((h, w, packed.count))
    for k in range(packed.count):
        _, ndotl[..., k], atten[..., k], vis[..., k] = light_reference(p, n, packed, k, visibility)
    return ndotl, atten, vis


# -- one light, numba -------------------------------------------------------------------------

@njit(cache=True)
def _spot_cone(params, li, lx, ly, lz):  # pragma: no cover - compiled
    # Deliberately not inline="always": out of line, the spot's few lines stay out of the
    # kernels' hot loop, which then runs as fast as before spot lights existed (measured;
    # inlined, the untaken branch cost phong 14 % on the teapot).
    cos_t = -(lx * params[li, AXIS] + ly * params[li, AXIS + 1] + lz * params[li, AXIS + 2])
    cos_in, cos_out = params[li, CONE], params[li, CONE + 1]
    if cos_t >= cos_in:
        return 1.0
    if cos_t <= cos_out:
        return 0.0
    x = (cos_t - cos_out) / (cos_in - cos_out)
    return x * x * (3.0 - 2.0 * x)


@njit(cache=True, inline="always")
def direct_light(kinds, params, shadow_channel, li, i, j, nx, ny, nz, px, py, pz, visibility,
                 has_vis):  # pragma: no cover - compiled
    """Direct light ``li`` at pixel ``(i, j)``; ``kinds``, ``params`` and ``shadow_channel``
    are a :class:`PackedLights`'s fields, unpacked by the kernel before its parallel loop.

    ``(nx, ny, nz)`` and ``(px, py, pz)`` are the pixel's view-space normal and position as
    float64; ``visibility`` is read only when ``has_vis``.  Returns ``(lx, ly, lz, ndotl,
    att, vis)``, exactly :func:`light_reference`'s terms at that pixel.
    """
    kind = kinds[li]
    if kind == DIRECTIONAL:
        lx, ly, lz = params[li, VEC], params[li, VEC + 1], params[li, VEC + 2]
        att = 1.0
    else:
        lx, ly, lz = params[li, VEC] - px, params[li, VEC + 1] - py, params[li, VEC + 2] - pz
        d = np.sqrt(lx * lx + ly * ly + lz * lz)
        if d > 0.0:
            lx, ly, lz = lx / d, ly / d, lz / d
        d = max(d, MIN_LIGHT_DISTANCE)
        att = 1.0 / (params[li, FALLOFF] + params[li, FALLOFF + 1] * d + params[li, FALLOFF + 2] * d * d)
        if kind == SPOT:
            att = att * _spot_cone(params, li, lx, ly, lz)
    vis = 1.0
    ch = shadow_channel[li]
    if has_vis and ch >= 0 and ch < visibility.shape[2]:
        vis = min(max(np.float64(visibility[i, j, ch]), 0.0), 1.0)
    return lx, ly, lz, nx * lx + ny * ly + nz * lz, att, vis


# -- the shading kernels that inline it -------------------------------------------------------
# Each is called by its method's module, which documents the contract and holds the reference.

@njit(cache=True, nogil=True, error_model="numpy")
def phong_kernel(r0, r1, position, normal, albedo, specular, shininess, ambient_albedo, mask, ao, visibility, lights,
                 blinn, ao_all, background, has_mask, has_ao, has_vis, out):  # pragma: no cover - compiled
    """:func:`rendergraph.render.phong.shade_phong`'s fused pass."""
    h, w = normal.shape[0], normal.shape[1]
    # Unpacked outside the row loop: see PackedLights.
    kinds, params, channel = lights.kinds, lights.params, lights.shadow_channel
    radiance, ambient = lights.radiance, lights.ambient
    n_lights = kinds.shape[0]
    for i in range(r0, r1):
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
                lx, ly, lz, ndotl, att, vis = direct_light(kinds, params, channel, li, i, j, nx, ny, nz, px, py, pz,
                                                           visibility, has_vis)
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
            ar = ambient[0] * ambient_albedo[i, j, 0]
            ag = ambient[1] * ambient_albedo[i, j, 1]
            ab = ambient[2] * ambient_albedo[i, j, 2]
            if ao_all:
                cr, cg, cb = (ar + dr) * a, (ag + dg) * a, (ab + db) * a
            else:
                cr, cg, cb = ar * a + dr, ag * a + dg, ab * a + db
            out[i, j, 0] = min(cr, _F32_MAX)
            out[i, j, 1] = min(cg, _F32_MAX)
            out[i, j, 2] = min(cb, _F32_MAX)


@njit(cache=True, nogil=True, error_model="numpy")
def toon_kernel(r0, r1, position, normal, albedo, mask, ao, visibility, lights, thresholds, shades, quantize_ao,
                background, has_mask, has_ao, has_vis, out):  # pragma: no cover - compiled
    """:func:`rendergraph.render.toon.shade_toon`'s fused pass."""
    h, w = normal.shape[0], normal.shape[1]
    # Unpacked outside the row loop: see PackedLights.
    kinds, params, channel = lights.kinds, lights.params, lights.shadow_channel
    radiance, ambient = lights.radiance, lights.ambient
    n_lights = kinds.shape[0]
    n_edges = thresholds.shape[0]
    for i in range(r0, r1):
        for j in range(w):
            if has_mask and not mask[i, j, 0] > 0.0:
                for c in range(3):
                    out[i, j, c] = background[c]
                continue
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            dr, dg, db = 0.0, 0.0, 0.0
            for li in range(n_lights):
                _, _, _, ndotl, att, vis = direct_light(kinds, params, channel, li, i, j, nx, ny, nz, px, py, pz,
                                                        visibility, has_vis)
                v = max(ndotl, 0.0) * vis
                band = 0
                while band < n_edges and v >= thresholds[band]:
                    band += 1
                s = shades[band] * att
                dr += radiance[li, 0] * s
                dg += radiance[li, 1] * s
                db += radiance[li, 2] * s
            a = 1.0
            if has_ao:
                a = min(max(np.float64(ao[i, j, 0]), 0.0), 1.0)
                if quantize_ao:
                    band = 0
                    while band < n_edges and a >= thresholds[band]:
                        band += 1
                    a = shades[band]
            out[i, j, 0] = min(albedo[i, j, 0] * (ambient[0] * a + dr), _F32_MAX)
            out[i, j, 1] = min(albedo[i, j, 1] * (ambient[1] * a + dg), _F32_MAX)
            out[i, j, 2] = min(albedo[i, j, 2] * (ambient[2] * a + db), _F32_MAX)


@njit(cache=True, nogil=True, error_model="numpy")
def halftone_kernel(r0, r1, position, normal, albedo, mask, ao, visibility, lights, ambient_lum, lum, thresholds,
                    shades, white, cell, ca, sa, radii, antialias, paper, has_mask, has_ao, has_vis, x0, y0,
                    out):  # pragma: no cover - compiled
    """:func:`rendergraph.render.halftone.halftone`'s fused pass (``lum``: each light's luminance;
    ``x0, y0``: the image coordinates of the buffers' top-left pixel, which place the screen)."""
    h, w = normal.shape[0], normal.shape[1]
    # Unpacked outside the row loop: see PackedLights.
    kinds, params, channel = lights.kinds, lights.params, lights.shadow_channel
    n_lights = kinds.shape[0]
    n_edges = thresholds.shape[0]
    n_tab = radii.shape[0]
    for i in range(r0, r1):
        y = (i + y0) + 0.5
        for j in range(w):
            if has_mask and not mask[i, j, 0] > 0.0:
                for c in range(3):
                    out[i, j, c] = paper[c]
                continue
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            direct = 0.0
            for li in range(n_lights):
                _, _, _, ndotl, att, vis = direct_light(kinds, params, channel, li, i, j, nx, ny, nz, px, py, pz,
                                                        visibility, has_vis)
                direct += lum[li] * att * vis * max(ndotl, 0.0)
            a = 1.0
            if has_ao:
                a = min(max(np.float64(ao[i, j, 0]), 0.0), 1.0)
            tone = min(max((ambient_lum * a + direct) / white, 0.0), 1.0)
            dark = 1.0 - tone
            # The dot: distance to the own cell's centre, radius from the table.
            x = (j + x0) + 0.5
            u = x * ca - y * sa
            v = x * sa + y * ca
            fu = u - np.floor(u) - 0.5
            fv = v - np.floor(v) - 0.5
            rho = cell * np.sqrt(fu * fu + fv * fv)
            t = dark * (n_tab - 1)
            k = min(int(np.floor(t)), n_tab - 2)
            r = radii[k] + (t - k) * (radii[k + 1] - radii[k])
            if dark >= 1.0:
                cov = 1.0
            elif antialias:
                cov = 0.0 if dark <= 0.0 else min(max(r - rho + 0.5, 0.0), 1.0)
            else:
                cov = 1.0 if rho < r else 0.0
            band = 0
            while band < n_edges and tone >= thresholds[band]:
                band += 1
            s = shades[band]
            for c in range(3):
                out[i, j, c] = min(paper[c] + cov * (albedo[i, j, c] * s - paper[c]), _F32_MAX)

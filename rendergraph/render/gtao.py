"""Ground-truth ambient occlusion (GTAO): horizon search in screen space, cosine-weighted.

The method is Jimenez et al. 2016, "Practical Real-Time Strategies for Accurate Indirect
Occlusion", in the form of Intel's XeGTAO (sample spacing, falloff, thickness heuristic).
Per covered pixel with view-space position ``P``, unit normal ``N`` and view vector ``V``
(``-P / |P|``; ``+z`` for an orthographic camera), for each of ``slices`` angles ``phi``:

1. **Slice.**  The view-space direction ``d = (cos phi, sin phi, 0)`` spans, with ``V``, a
   plane through ``P`` (and through the eye, for a perspective camera) whose image is a
   line through the pixel.  ``N`` projected into that plane has length ``|N_p|`` and makes
   the signed angle ``n`` with ``V`` (positive toward ``d``).
2. **Horizons.**  ``steps`` samples on each side of the pixel along that line, at
   ``t_k^2 * r_px + 1.3`` pixels (``t_k = (k + jitter) / steps``, ``r_px`` = ``radius``
   projected at ``P``'s depth; squared spacing puts most samples near the pixel, where
   occluders matter most; 1.3 px skips the pixel itself, as XeGTAO does).  A sample reads
   the pixel it falls in and rebuilds the surface point under the *exact* sample position:
   the eye ray through it meets that pixel's tangent plane (exact on planes, sub-pixel, and
   in the slice plane, so an open plane never raises its own horizon).  Where that ray is
   within ~1 degree of the plane, the point of the plane nearest the pixel's own point within
   the slice plane is used instead, and dropped if it falls on the wrong side of ``P``.  The
   sample's horizon cosine ``cos h = (X - P) . V / |X - P|`` raises that side's horizon
   after a blend toward the tangent-plane horizon ``cos(n +- pi/2)`` by the falloff weight
   ``w = clamp((radius - D) / (falloff * radius), 0, 1)`` (with ``falloff`` 0, ``w = [D < radius]``).
   ``D`` is ``|X - P|`` with the part along ``V`` divided by ``thickness`` (XeGTAO's
   thin-occluder heuristic, which stretches that part by ``1 + c``, is ``thickness = 1 / (1 + c)``;
   ``thickness > 1`` lets a surface far in front of the pixel occlude when it is laterally
   close, i.e. treats visible surfaces as the front of solid objects).  Samples off screen,
   on empty pixels or in the pixel itself leave the horizon alone.
3. **Integral.**  With ``h0 <= 0 <= h1`` the horizon angles from ``V``, the cosine-weighted
   visible arc of the slice is (Jimenez et al. eq. 10) ``|N_p| / 4 * sum_i (cos n +
   2 h_i sin n - cos(2 h_i - n))``, evaluated as ``|N_p| / 2 * sum_i (cos n sin^2 h_i +
   sin n (h_i - sin h_i cos h_i))`` (the same, with no ``cos``), and the open arc (horizons
   on the tangent plane) is ``|N_p| (cos n + n sin n)``.

``ao`` is the sum of the visible arcs over the slices divided by the sum of the open arcs,
each weighted by ``1 / |d - (d . V) V|^2`` (the rate at which the slice's azimuth around
``V`` turns with ``phi``; uniform ``phi`` is not uniform azimuth off the image centre).  With
exact horizons and many slices that ratio is the cosine-weighted visible fraction of the
normal's hemisphere -- what ``raytraced_ao`` estimates with rays of length ``radius`` -- and
it is exactly 1 for an unoccluded pixel with any number of slices.  (The plain slice
average of Jimenez et al. is unbiased only on average over slices: one slice of an open
plane seen at 60 degrees gives anything from 0.2 to 1.4, and clamping to ``[0, 1]`` then
darkens the blurred result by 14%.)  What it cannot know: geometry hidden behind what the
camera sees (``thickness`` is a guess at it) and geometry off screen.

Noise: slice rotation and step jitter come from a ``noise_size x noise_size`` tile,
stratified over the tile (``(rank + 0.5) / noise_size^2``, ranks from the R2 and
interleaved-gradient patterns) and shifted by offsets drawn from ``seed``.  A centred box
blur of width ``noise_size`` (the ``blur`` pass) gives every phase of the tile equal weight,
so after it each pixel integrates ``slices * noise_size^2`` evenly spaced slice angles.

:func:`gtao_reference` is the float64 numpy formulation; :func:`gtao` runs the same
arithmetic in one numba kernel, parallel over rows.  Both read the same precomputed slice
tables and tangent planes, and use only ``+ - * /``, ``sqrt`` and a polynomial ``acos``
(:func:`acos_reference`), so they round identically and agree bit for bit (tested).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .parallel import for_blocks
# The radius default has the same meaning and value as ``ssao``'s and ``raytraced_ao``'s
# (rays of this length), the clamp of its projection as ``ssao``'s; the coverage rule is the
# G-buffer's, shared by every AO method.
from .ssao import DEFAULT_MAX_RADIUS, DEFAULT_RADIUS, covered_pixels

#: The first sample sits this many pixels out, past the pixel itself (XeGTAO's
#: ``pixelTooCloseThreshold``).
MIN_OFFSET_PX = 1.3
#: Samples sit at ``t^DISTRIBUTION_POWER`` of the projected radius (XeGTAO's default).
DISTRIBUTION_POWER = 2.0
#: Largest noise tile side.
MAX_NOISE_SIZE = 16
#: Defaults of :func:`gtao` and the ``gtao`` pass (why these: the pass's docstring).
DEFAULT_SLICES = 1
DEFAULT_STEPS = 6
DEFAULT_FALLOFF = 0.0
DEFAULT_THICKNESS = 3.0
DEFAULT_NOISE_SIZE = 4

# cos(88.85 deg): closer to grazing than this, a neighbour's tangent plane is not intersected.
_GRAZING = 0.02
# R2 sequence (Roberts 2018): fractional parts of multiples of 1/g and 1/g^2, g the plastic number.
_R2 = (0.7548776662466927, 0.5698402909980532)
_GOLDEN = 0.6180339887498949


def _check(position: NDArray, normal: NDArray, projection: NDArray, slices: int, steps: int, radius: float,
           falloff: float, thickness: float, noise_size: int, depth: NDArray | None) -> bool:
    """Validate the arguments; returns whether ``projection`` is orthographic."""
    if position.ndim != 3 or position.shape[2] != 3 or normal.shape != position.shape:
        raise ValueError(f"gtao: position and normal must both be (H, W, 3), got {position.shape} and {normal.shape}")
    if depth is not None and np.shape(depth) != position.shape[:2] + (1,):
        raise ValueError(f"gtao: depth must be (H, W, 1) = {position.shape[:2] + (1,)}, got {np.shape(depth)}")
    if np.shape(projection) != (4, 4):
        raise ValueError(f"gtao: projection must be (4, 4), got {np.shape(projection)}")
    if not 1 <= slices <= 64:
        raise ValueError(f"gtao: slices must be in [1, 64], got {slices}")
    if not 1 <= steps <= 256:
        raise ValueError(f"gtao: steps must be in [1, 256], got {steps}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"gtao: radius must be a finite number > 0, got {radius}")
    if not (np.isfinite(falloff) and 0 <= falloff <= 1):
        raise ValueError(f"gtao: falloff must be in [0, 1], got {falloff}")
    if not (np.isfinite(thickness) and thickness > 0):
        raise ValueError(f"gtao: thickness must be a finite number > 0, got {thickness}")
    if not 1 <= noise_size <= MAX_NOISE_SIZE:
        raise ValueError(f"gtao: noise_size must be in [1, {MAX_NOISE_SIZE}], got {noise_size}")
    pm = np.asarray(projection, dtype=np.float64)
    if not np.isfinite(pm).all():
        raise ValueError("gtao: projection must be finite")
    last = pm[3]
    if np.array_equal(last, [0.0, 0.0, -1.0, 0.0]):
        return False
    if np.array_equal(last, [0.0, 0.0, 0.0, 1.0]):
        return True
    raise ValueError(f"gtao: projection must be an OpenGL perspective or orthographic matrix, last row {last.tolist()}")


def _image(image: tuple[int, int, int, int] | None, w: int, h: int,
           max_radius_px: float) -> tuple[int, int, int, int]:
    """Validate ``image`` and ``max_radius_px``; ``(x0, y0, width, height)`` of the whole image."""
    if not (max_radius_px > 0):  # inf is allowed (no clamp); nan is not
        raise ValueError(f"gtao: max_radius_px must be > 0, got {max_radius_px}")
    if image is None:
        return 0, 0, w, h
    x0, y0, iw, ih = (int(v) for v in image)
    if not (x0 >= 0 and y0 >= 0 and x0 + w <= iw and y0 + h <= ih):
        raise ValueError(f"gtao: a {w}x{h} window at ({x0}, {y0}) is not inside the {iw}x{ih} image {tuple(image)}")
    return x0, y0, iw, ih


def max_offset_px(max_radius_px: float) -> int:
    """How far, in whole pixels along each axis, a sample reads from its pixel when the
    projected radius is clamped to ``max_radius_px``: the pixel containing a point
    ``max_radius_px + MIN_OFFSET_PX`` from the pixel centre."""
    return int(math.floor(0.5 + max_radius_px + MIN_OFFSET_PX)) + 1


def _rank(values: NDArray[np.float64]) -> NDArray[np.int64]:
    flat = values.ravel()
    return np.argsort(np.argsort(flat, kind="stable"), kind="stable").reshape(values.shape)


def noise_tile(noise_size: int, seed: int) -> NDArray[np.float64]:
    """The per-pixel noise.

    Returns:
        ``(n, n, 2) float64`` in ``[0, 1)``; pixel ``(i, j)`` uses ``[i % n, j % n]``.
        Channel 0 rotates the slices, channel 1 jitters the steps.  Each channel takes every
        value ``(k + 0.5) / n^2`` once over the tile, plus a per-channel offset from
        ``seed`` (mod 1): the order is the R2 pattern's (channel 0) and Jimenez's
        interleaved gradient noise's (channel 1), so neighbours differ.
    """
    n = int(noise_size)
    if not 1 <= n <= MAX_NOISE_SIZE:
        raise ValueError(f"gtao: noise_size must be in [1, {MAX_NOISE_SIZE}], got {noise_size}")
    ii, jj = np.mgrid[0:n, 0:n].astype(np.float64)
    r2 = np.mod(_R2[0] * ii + _R2[1] * jj, 1.0)
    ign = np.mod(52.9829189 * np.mod(0.06711056 * jj + 0.00583715 * ii, 1.0), 1.0)
    offset = np.random.default_rng([int(seed), 3]).random(2)
    count = float(n * n)
    u = np.mod((_rank(r2) + 0.5) / count + offset[0], 1.0)
    v = np.mod((_rank(ign) + 0.5) / count + offset[1], 1.0)
    return np.stack([u, v], axis=-1)


def slice_tables(slices: int, steps: int, noise_size: int, seed: int) -> tuple[NDArray[np.float64],
                                                                            NDArray[np.float64]]:
    """The slice directions and step positions every pixel of the noise tile uses.

    Returns:
        ``(directions, spacing)``: ``(n, n, slices, 2) float64`` ``(cos phi, sin phi)`` with
        ``phi = (k + u) / slices * pi`` for slice ``k`` and the pixel's rotation noise ``u``;
        and ``(n, n, slices, steps) float64`` fractions of the projected radius,
        ``((s + jitter_k) / steps) ** DISTRIBUTION_POWER`` in ``(0, 1]``, the jitter shifted
        by the golden ratio from slice to slice.
    """
    noise = noise_tile(noise_size, seed)
    k = np.arange(slices, dtype=np.float64)
    phi = (k + noise[..., 0:1]) / slices * np.pi
    directions = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    jitter = np.mod(noise[..., 1:2] + k * _GOLDEN, 1.0)
    s = np.arange(steps, dtype=np.float64)
    spacing = ((s + jitter[..., None]) / steps) ** DISTRIBUTION_POWER
    return np.ascontiguousarray(directions), np.ascontiguousarray(spacing)


def tangent_planes(position: NDArray[np.floating], normal: NDArray[np.floating],
                   covered: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per-pixel tangent planes, computed once per call (numpy; :func:`_tangent_planes_kernel` is its twin).

    Returns:
        ``(H, W, 4) float64``: the unit normal and ``unit . position``; all 0 where the
        pixel is not covered or its normal is 0 (such pixels are never read as occluders).
    """
    n = np.asarray(normal).astype(np.float64)
    length = np.sqrt(n[..., 0] * n[..., 0] + n[..., 1] * n[..., 1] + n[..., 2] * n[..., 2])[..., None]
    use = covered[..., None] & (length > 0)
    unit = np.divide(n, length, out=np.zeros_like(n), where=use)
    q = np.asarray(position).astype(np.float64)
    offset = unit[..., 0] * q[..., 0] + unit[..., 1] * q[..., 1] + unit[..., 2] * q[..., 2]
    return np.ascontiguousarray(np.concatenate([unit, np.where(use, offset[..., None], 0.0)], axis=-1))


@njit(cache=True, nogil=True, error_model="numpy")
def _tangent_planes_kernel(r0, r1, position, normal, covered, planes):  # pragma: no cover - compiled
    """numba twin of :func:`tangent_planes` (same operations, same order, same bits)."""
    h, w = normal.shape[0], normal.shape[1]
    for i in range(r0, r1):
        for j in range(w):
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            length = np.sqrt(nx * nx + ny * ny + nz * nz)
            if covered[i, j] and length > 0:
                nx, ny, nz = nx / length, ny / length, nz / length
                planes[i, j, 0], planes[i, j, 1], planes[i, j, 2] = nx, ny, nz
                planes[i, j, 3] = (nx * np.float64(position[i, j, 0]) + ny * np.float64(position[i, j, 1])
                                   + nz * np.float64(position[i, j, 2]))
            else:
                planes[i, j, 0], planes[i, j, 1], planes[i, j, 2], planes[i, j, 3] = 0.0, 0.0, 0.0, 0.0


def screen_jacobian(projection: NDArray[np.float64], width: int, height: int) -> NDArray[np.float64]:
    """``(2, 2) float64``: pixel offset ``(d col, d row)`` per view-space ``(dx, dy)`` at ``w = 1``.

    For a perspective camera divide by ``w = -z`` of the point; rows are x right, y down.
    """
    pm = np.asarray(projection, dtype=np.float64)
    return np.array([[pm[0, 0] * (0.5 * width), pm[0, 1] * (0.5 * width)],
                     [-pm[1, 0] * (0.5 * height), -pm[1, 1] * (0.5 * height)]])


#: Abramowitz & Stegun 4.4.46: ``acos(x) = sqrt(1 - x) * sum_k a_k x^k`` on ``[0, 1]``, error <= 2.2e-8 rad.
#: Plain arithmetic, so numpy and numba round it identically (libm's ``acos`` differs between them by
#: ulps, and costs about as much as the rest of a slice).
_ACOS = (1.5707963050, -0.2145988016, 0.0889789874, -0.0501743046, 0.0308918810, -0.0170881256, 0.0066700901,
         -0.0012624911)


def acos_reference(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``arccos`` of ``x`` in ``[-1, 1]`` to 2.2e-8 rad (vectorized twin of :func:`_acos`)."""
    a = np.abs(x)
    p = _ACOS[7] * a + _ACOS[6]
    p = p * a + _ACOS[5]
    p = p * a + _ACOS[4]
    p = p * a + _ACOS[3]
    p = p * a + _ACOS[2]
    p = p * a + _ACOS[1]
    p = p * a + _ACOS[0]
    r = np.sqrt(1.0 - a) * p
    return np.where(x >= 0, r, np.pi - r)


@njit(cache=True)
def _acos(x):  # pragma: no cover - compiled
    a = abs(x)
    p = _ACOS[7] * a + _ACOS[6]
    p = p * a + _ACOS[5]
    p = p * a + _ACOS[4]
    p = p * a + _ACOS[3]
    p = p * a + _ACOS[2]
    p = p * a + _ACOS[1]
    p = p * a + _ACOS[0]
    r = np.sqrt(1.0 - a) * p
    return r if x >= 0 else np.pi - r


def _falloff_terms(radius: float, falloff: float, thickness: float) -> tuple[float, float]:
    """``(1 / (falloff * radius)`` or 0 for a hard cut, ``1 / thickness^2 - 1)``, shared by both implementations."""
    inv = 1.0 / (falloff * radius) if falloff > 0 else 0.0
    return inv, 1.0 / (thickness * thickness) - 1.0


def _row_order(h: int) -> NDArray[np.int64]:
    """Even rows, then odd ones: the kernel's blocks of rows then each hold rows from all over the
    image, whose covered pixels are rarely spread evenly between its top and bottom."""
    return np.concatenate([np.arange(0, h, 2), np.arange(1, h, 2)]).astype(np.int64)


def gtao_reference(position: NDArray[np.float32], normal: NDArray[np.float32], projection: NDArray[np.float64], *,
                   slices: int = DEFAULT_SLICES, steps: int = DEFAULT_STEPS, radius: float = DEFAULT_RADIUS,
                   falloff: float = DEFAULT_FALLOFF, thickness: float = DEFAULT_THICKNESS,
                   noise_size: int = DEFAULT_NOISE_SIZE, seed: int = 0,
                   depth: NDArray[np.float32] | None = None, max_radius_px: float = math.inf,
                   image: tuple[int, int, int, int] | None = None) -> NDArray[np.float32]:
    """Ground-truth ambient occlusion, whole-buffer numpy (float64) formulation.

    Args:
        position: ``(H, W, 3) float32`` view-space positions (camera at the origin looking
            down -z, +y up), 0 where empty.
        normal: ``(H, W, 3) float32`` view-space unit normals, 0 where empty.
        projection: ``(4, 4)`` view-to-clip matrix of the camera that made the buffers
            (OpenGL perspective or orthographic; anything else is a ``ValueError``).
        slices: slice directions per pixel, in ``[1, 64]``.
        steps: samples per side of each slice, in ``[1, 256]``.
        radius: occluders farther than this from the pixel's point (view units) do not
            count, ``> 0``.
        falloff: fraction of ``radius`` over which an occluder's weight fades to 0 at
            ``radius``, in ``[0, 1]``; 0 is a hard cut.
        thickness: ``> 0``; the part of an occluder's offset along the view vector is
            divided by it before the falloff: 1 is the plain distance, ``> 1`` lets surfaces
            far in front of or behind the pixel count (thick objects), ``< 1`` is XeGTAO's
            thin-occluder compensation ``c = 1 / thickness - 1``.
        noise_size: side of the noise tile in pixels, in ``[1, 16]``; blur with this size.
        seed: noise seed; the output is a function of the inputs and the seed.
        depth: optional ``(H, W, 1)`` linear depth; empty pixels are where it is not finite
            and positive.  Without it, empty pixels are where the normal is zero.
        max_radius_px: the projected radius ``r_px`` is clamped to this many pixels, ``> 0``
            (``inf``: no clamp): samples then reach at most ``max_radius_px + 1.3`` pixels
            from the pixel, which bounds what a screen tile must render around it.
        image: ``(x0, y0, width, height)``: the buffers are the window of a ``width x height``
            image whose top-left pixel is ``(x0, y0)`` (a screen tile; ``None``: the whole
            image).  Noise, projection and the off-screen test are the whole image's, so
            each pixel farther than ``max_radius_px + 2`` from a window edge inside the image
            comes out as in the whole image; samples beyond the window count as off screen.

    Returns:
        ``(H, W, 1) float32`` ambient accessibility in ``[0, 1]``, 1 = unoccluded; 1 on
        empty pixels.
    """
    ortho = _check(position, normal, projection, slices, steps, radius, falloff, thickness, noise_size, depth)
    h, w = position.shape[:2]
    x0, y0, iw, ih = _image(image, w, h, max_radius_px)
    out = np.ones((h, w), dtype=np.float64)
    planes = tangent_planes(position, normal, covered_pixels(normal, depth))
    directions, spacing = slice_tables(slices, steps, noise_size, seed)
    jac = screen_jacobian(projection, iw, ih)
    inv_fall, thick_k = _falloff_terms(radius, falloff, thickness)
    pos64 = np.asarray(position).astype(np.float64)
    usable = (planes[..., 0] != 0) | (planes[..., 1] != 0) | (planes[..., 2] != 0)

    ii, jj = np.nonzero(usable)
    px, py, pz = pos64[ii, jj, 0], pos64[ii, jj, 1], pos64[ii, jj, 2]
    nx, ny, nz = planes[ii, jj, 0], planes[ii, jj, 1], planes[ii, jj, 2]
    if ortho:
        ok = np.isfinite(px) & np.isfinite(py) & np.isfinite(pz)
        vx, vy, vz = np.zeros_like(px), np.zeros_like(px), np.ones_like(px)
        inv_w = np.ones_like(px)
    else:
        ok = pz < 0  # in front of the eye; anything else is not a point this camera saw
        pl = np.sqrt(np.where(ok, px * px + py * py + pz * pz, 1.0))
        inv_pl = 1.0 / pl
        vx, vy, vz = -px * inv_pl, -py * inv_pl, -pz * inv_pl
        inv_w = 1.0 / np.where(ok, -pz, 1.0)
    ti, tj = (ii + y0) % noise_size, (jj + x0) % noise_size
    num, den = np.zeros(len(ii)), np.zeros(len(ii))
    for k in range(slices):
        c, s = directions[ti, tj, k, 0], directions[ti, tj, k, 1]
        gx = (jac[0, 0] * c + jac[0, 1] * s) * inv_w
        gy = (jac[1, 0] * c + jac[1, 1] * s) * inv_w
        glen = np.sqrt(gx * gx + gy * gy)
        dv = c * vx + s * vy
        ox, oy, oz = c - dv * vx, s - dv * vy, -dv * vz
        ax, ay, az = oy * vz - oz * vy, oz * vx - ox * vz, ox * vy - oy * vx
        al = np.sqrt(ax * ax + ay * ay + az * az)
        # A degenerate slice (no extent on screen, or d along V) carries no information: skipped.
        live = ok & (glen > 0) & (al > 0)
        glen = np.where(live, glen, 1.0)
        al = np.where(live, al, 1.0)
        inv_glen, inv_al = 1.0 / glen, 1.0 / al
        ux, uy = gx * inv_glen, gy * inv_glen
        r_px = np.minimum(radius * glen, max_radius_px)
        ax, ay, az = ax * inv_al, ay * inv_al, az * inv_al
        na = nx * ax + ny * ay + nz * az
        qx, qy, qz = nx - na * ax, ny - na * ay, nz - na * az
        ql = np.sqrt(qx * qx + qy * qy + qz * qz)
        live &= ql > 0  # the normal is perpendicular to the slice: zero cosine weight in it
        ql_safe = np.where(live, ql, 1.0)
        cos_n = np.minimum(np.maximum((qx * vx + qy * vy + qz * vz) / ql_safe, 0.0), 1.0)
        sin_n = np.where(ox * qx + oy * qy + oz * qz >= 0, 1.0, -1.0) * np.sqrt(1.0 - cos_n * cos_n)
        # Slice weight: d(psi)/d(phi) / V_z = 1 / |od|^2 = 1 / al^2, psi the slice's azimuth around V.
        wk = ql * inv_al * inv_al
        open_arc = cos_n + acos_reference(cos_n) * np.abs(sin_n)
        low = (-sin_n, sin_n)  # cos(n + pi/2), cos(n - pi/2): the tangent plane in the slice
        hc = [low[0].copy(), low[1].copy()]
        for st in range(steps):
            s_px = spacing[ti, tj, k, st] * r_px + MIN_OFFSET_PX
            a_v = s_px * inv_glen
            for side in (0, 1):
                sg = 1.0 if side == 0 else -1.0
                col = ((jj + x0) + 0.5) + sg * s_px * ux
                row = ((ii + y0) + 0.5) + sg * s_px * uy
                valid = live & (col >= 0) & (col < iw) & (row >= 0) & (row < ih)
                cq = np.floor(np.where(valid, col, 0.0)).astype(np.int64) - x0
                rq = np.floor(np.where(valid, row, 0.0)).astype(np.int64) - y0
                valid &= (cq >= 0) & (cq < w) & (rq >= 0) & (rq < h)  # beyond the window: as off screen
                cq, rq = np.where(valid, cq, 0), np.where(valid, rq, 0)
                mx, my, mz, moff = planes[rq, cq, 0], planes[rq, cq, 1], planes[rq, cq, 2], planes[rq, cq, 3]
                valid &= ~((cq == jj) & (rq == ii)) & ((mx != 0) | (my != 0) | (mz != 0))
                sx = px + sg * a_v * c
                sy = py + sg * a_v * s
                sz = pz
                if ortho:
                    pden = mz
                    hit = pden * pden > _GRAZING * _GRAZING
                    t = (moff - mx * sx - my * sy - mz * sz) / np.where(hit, pden, 1.0)
                    xx, xy, xz = sx, sy, sz + t
                else:
                    pden = mx * sx + my * sy + mz * sz
                    hit = pden * pden > (_GRAZING * _GRAZING) * (sx * sx + sy * sy + sz * sz)
                    t = moff / np.where(hit, pden, 1.0)
                    hit &= t > 0
                    xx, xy, xz = t * sx, t * sy, t * sz
                # Near grazing: the point of the neighbour's tangent plane nearest its own point
                # that lies in the slice plane (still exact on planes).  It is no sample when
                # that plane nearly is the slice plane, or when it lands on the other side of
                # P (a plane seen edge-on meets the slice plane in a line nearly along the
                # eye ray, and where along it the nearest point falls is then arbitrary).
                qpx, qpy, qpz = pos64[rq, cq, 0], pos64[rq, cq, 1], pos64[rq, cq, 2]
                e = (qpx - px) * ax + (qpy - py) * ay + (qpz - pz) * az
                mu = mx * ax + my * ay + mz * az
                det = 1.0 - mu * mu
                fit = det > _GRAZING
                rinv = 1.0 / np.where(fit, det, 1.0)
                l1, l2 = mu * e * rinv, -e * rinv
                fx, fy, fz = qpx + l1 * mx + l2 * ax, qpy + l1 * my + l2 * ay, qpz + l1 * mz + l2 * az
                fit &= sg * ((fx - px) * ox + (fy - py) * oy + (fz - pz) * oz) > 0
                valid &= hit | fit
                xx = np.where(hit, xx, fx)
                xy = np.where(hit, xy, fy)
                xz = np.where(hit, xz, fz)
                dx, dy, dz = xx - px, xy - py, xz - pz
                d2 = dx * dx + dy * dy + dz * dz
                dvv = dx * vx + dy * vy + dz * vz
                f2 = d2 + thick_k * dvv * dvv
                valid &= (d2 > 0) & (f2 < radius * radius)  # past the radius the weight is 0
                hcos = dvv / np.sqrt(np.where(valid, d2, 1.0))
                if inv_fall > 0:
                    wgt = np.minimum(np.maximum((radius - np.sqrt(np.maximum(np.where(valid, f2, 0.0), 0.0))) * inv_fall, 0.0), 1.0)
                else:
                    wgt = 1.0
                shc = low[side] + (hcos - low[side]) * wgt
                hc[side] = np.where(valid, np.maximum(hc[side], shc), hc[side])
        vis = np.zeros(len(ii))  # twice the visible arc from each horizon to V (module docstring, step 3)
        for side in (0, 1):
            ch = np.minimum(np.maximum(hc[side], -1.0), 1.0)
            sh = np.sqrt(1.0 - ch * ch)
            ang = acos_reference(ch)
            if side == 1:  # the horizon on the -d side has a negative angle
                sh, ang = -sh, -ang
            vis = vis + (cos_n * (sh * sh) + sin_n * (ang - sh * ch))
        num += np.where(live, wk * (vis * 0.5), 0.0)
        den += np.where(live, wk * open_arc, 0.0)
    ok &= den > 0
    out[ii, jj] = np.where(ok, np.minimum(np.maximum(num / np.where(ok, den, 1.0), 0.0), 1.0), 1.0)
    return out[..., None].astype(np.float32)


@njit(cache=True, nogil=True, error_model="numpy")
def _gtao_kernel(r0, r1, position, planes, rows, jac, directions, spacing, radius, inv_fall, thick_k, ortho,
                 max_r_px, x0, y0, iw, ih, out):  # pragma: no cover - compiled
    """The per-pixel loop of :func:`gtao_reference`, same operations in the same order.

    ``position`` ``(H, W, 3)`` view space; ``planes`` ``(H, W, 4) float64`` from
    :func:`tangent_planes`; ``rows`` ``(H,) int64`` the order rows are handed to threads in;
    ``jac`` ``(2, 2)`` :func:`screen_jacobian`; ``directions``/``spacing`` from
    :func:`slice_tables`; ``max_r_px`` the clamp of the projected radius; ``(x0, y0)`` where
    the buffers lie in the ``iw x ih`` image; ``out`` ``(H, W, 1) float32``, written everywhere.
    """
    h, w = position.shape[0], position.shape[1]
    ns = directions.shape[0]
    n_slices, n_steps = spacing.shape[2], spacing.shape[3]
    j00, j01, j10, j11 = jac[0, 0], jac[0, 1], jac[1, 0], jac[1, 1]
    g2 = _GRAZING * _GRAZING
    r2 = radius * radius
    for b in range(r0, r1):
        i = rows[b]
        for j in range(w):
            out[i, j, 0] = 1.0
            nx, ny, nz = planes[i, j, 0], planes[i, j, 1], planes[i, j, 2]
            if nx == 0.0 and ny == 0.0 and nz == 0.0:
                continue  # empty (or no normal): unoccluded
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            if ortho:
                if not (np.isfinite(px) and np.isfinite(py) and np.isfinite(pz)):
                    continue
                vx, vy, vz = 0.0, 0.0, 1.0
                inv_w = 1.0
            else:
                if not pz < 0.0:
                    continue
                pl = np.sqrt(px * px + py * py + pz * pz)
                inv_pl = 1.0 / pl
                vx, vy, vz = -px * inv_pl, -py * inv_pl, -pz * inv_pl
                inv_w = 1.0 / -pz
            ti, tj = (i + y0) % ns, (j + x0) % ns
            num, den = 0.0, 0.0
            for k in range(n_slices):
                c, s = directions[ti, tj, k, 0], directions[ti, tj, k, 1]
                gx = (j00 * c + j01 * s) * inv_w
                gy = (j10 * c + j11 * s) * inv_w
                glen = np.sqrt(gx * gx + gy * gy)
                dv = c * vx + s * vy
                ox, oy, oz = c - dv * vx, s - dv * vy, -dv * vz
                ax, ay, az = oy * vz - oz * vy, oz * vx - ox * vz, ox * vy - oy * vx
                al = np.sqrt(ax * ax + ay * ay + az * az)
                if not (glen > 0.0 and al > 0.0):
                    continue
                inv_glen, inv_al = 1.0 / glen, 1.0 / al
                ux, uy = gx * inv_glen, gy * inv_glen
                r_px = min(radius * glen, max_r_px)
                ax, ay, az = ax * inv_al, ay * inv_al, az * inv_al
                na = nx * ax + ny * ay + nz * az
                qx, qy, qz = nx - na * ax, ny - na * ay, nz - na * az
                ql = np.sqrt(qx * qx + qy * qy + qz * qz)
                if not ql > 0.0:
                    continue
                cos_n = min(max((qx * vx + qy * vy + qz * vz) / ql, 0.0), 1.0)
                sin_n = (1.0 if ox * qx + oy * qy + oz * qz >= 0 else -1.0) * np.sqrt(1.0 - cos_n * cos_n)
                wk = ql * inv_al * inv_al
                open_arc = cos_n + _acos(cos_n) * abs(sin_n)
                low0, low1 = -sin_n, sin_n
                hc0, hc1 = low0, low1
                for st in range(n_steps):
                    s_px = spacing[ti, tj, k, st] * r_px + MIN_OFFSET_PX
                    a_v = s_px * inv_glen
                    for side in range(2):
                        sg = 1.0 if side == 0 else -1.0
                        col = ((j + x0) + 0.5) + sg * s_px * ux
                        row = ((i + y0) + 0.5) + sg * s_px * uy
                        if not (col >= 0.0 and col < iw and row >= 0.0 and row < ih):
                            continue  # off screen: unknown, does not raise the horizon
                        cq, rq = int(col) - x0, int(row) - y0  # truncation is floor here: both are >= 0
                        if not (cq >= 0 and cq < w and rq >= 0 and rq < h):
                            continue  # beyond the window (only within the apron of a tile): as off screen
                        mx, my, mz, moff = planes[rq, cq, 0], planes[rq, cq, 1], planes[rq, cq, 2], planes[rq, cq, 3]
                        if (cq == j and rq == i) or (mx == 0.0 and my == 0.0 and mz == 0.0):
                            continue  # the pixel itself, or background infinitely far behind
                        sx = px + sg * a_v * c
                        sy = py + sg * a_v * s
                        sz = pz
                        hit = False
                        xx, xy, xz = 0.0, 0.0, 0.0
                        if ortho:
                            pden = mz
                            if pden * pden > g2:
                                t = (moff - mx * sx - my * sy - mz * sz) / pden
                                xx, xy, xz = sx, sy, sz + t
                                hit = True
                        else:
                            pden = mx * sx + my * sy + mz * sz
                            if pden * pden > g2 * (sx * sx + sy * sy + sz * sz):
                                t = moff / pden
                                if t > 0.0:
                                    xx, xy, xz = t * sx, t * sy, t * sz
                                    hit = True
                        if not hit:  # see gtao_reference
                            qpx = np.float64(position[rq, cq, 0])
                            qpy = np.float64(position[rq, cq, 1])
                            qpz = np.float64(position[rq, cq, 2])
                            e = (qpx - px) * ax + (qpy - py) * ay + (qpz - pz) * az
                            mu = mx * ax + my * ay + mz * az
                            det = 1.0 - mu * mu
                            if not det > _GRAZING:
                                continue
                            rinv = 1.0 / det
                            l1, l2 = mu * e * rinv, -e * rinv
                            xx, xy, xz = qpx + l1 * mx + l2 * ax, qpy + l1 * my + l2 * ay, qpz + l1 * mz + l2 * az
                            if not sg * ((xx - px) * ox + (xy - py) * oy + (xz - pz) * oz) > 0:
                                continue
                        dx, dy, dz = xx - px, xy - py, xz - pz
                        d2 = dx * dx + dy * dy + dz * dz
                        if not d2 > 0.0:
                            continue
                        dvv = dx * vx + dy * vy + dz * vz
                        f2 = d2 + thick_k * dvv * dvv
                        if not f2 < r2:
                            continue  # at or past the radius: weight 0, the horizon stays
                        hcos = dvv / np.sqrt(d2)
                        if inv_fall > 0.0:
                            wgt = min(max((radius - np.sqrt(max(f2, 0.0))) * inv_fall, 0.0), 1.0)
                        else:
                            wgt = 1.0
                        if side == 0:
                            hc0 = max(hc0, low0 + (hcos - low0) * wgt)
                        else:
                            hc1 = max(hc1, low1 + (hcos - low1) * wgt)
                # Twice the visible arc from each horizon to V (module docstring, step 3).
                ch = min(max(hc0, -1.0), 1.0)
                sh = np.sqrt(1.0 - ch * ch)
                vis = 0.0 + (cos_n * (sh * sh) + sin_n * (_acos(ch) - sh * ch))
                ch = min(max(hc1, -1.0), 1.0)
                sh = -np.sqrt(1.0 - ch * ch)
                vis = vis + (cos_n * (sh * sh) + sin_n * (-_acos(ch) - sh * ch))
                num += wk * (vis * 0.5)
                den += wk * open_arc
            if den > 0.0:
                out[i, j, 0] = min(max(num / den, 0.0), 1.0)


def gtao(position: NDArray[np.float32], normal: NDArray[np.float32], projection: NDArray[np.float64], *,
         slices: int = DEFAULT_SLICES, steps: int = DEFAULT_STEPS, radius: float = DEFAULT_RADIUS,
         falloff: float = DEFAULT_FALLOFF, thickness: float = DEFAULT_THICKNESS, noise_size: int = DEFAULT_NOISE_SIZE,
         seed: int = 0,
         depth: NDArray[np.float32] | None = None, max_radius_px: float = math.inf,
         image: tuple[int, int, int, int] | None = None) -> NDArray[np.float32]:
    """Same contract as :func:`gtao_reference`; one pass over the rows (numba, blocks of rows on threads).

    Cost: ``H * W * slices * 2 * steps`` buffer reads and tangent-plane intersections, plus
    two ``acos`` per pixel and slice, and a tangent-plane prepass.
    """
    ortho = _check(position, normal, projection, slices, steps, radius, falloff, thickness, noise_size, depth)
    h, w = position.shape[:2]
    x0, y0, iw, ih = _image(image, w, h, max_radius_px)
    position = np.ascontiguousarray(position)
    planes = np.empty((h, w, 4))
    for_blocks(_tangent_planes_kernel, h, position, np.ascontiguousarray(normal),
               np.ascontiguousarray(covered_pixels(normal, depth)), planes, block=8)
    directions, spacing = slice_tables(slices, steps, noise_size, seed)
    inv_fall, thick_k = _falloff_terms(radius, falloff, thickness)
    out = np.empty((h, w, 1), dtype=np.float32)
    for_blocks(_gtao_kernel, h, position, planes, _row_order(h), screen_jacobian(projection, iw, ih), directions,
               spacing, float(radius), float(inv_fall), float(thick_k), ortho, float(max_radius_px), x0, y0, iw, ih,
               out, block=4)
    return out

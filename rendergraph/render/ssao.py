"""``ssao``: screen-space ambient occlusion with a normal-oriented hemisphere kernel.

The method is the seed report's, which follows LearnOpenGL's SSAO chapter:

1. A kernel of ``N`` points in the unit +z hemisphere, point ``i`` scaled by
   ``lerp(0.1, 1, (i / N)^2)`` so that most lie near the origin (near occluders matter more).
2. A ``noise_size x noise_size`` tile of random unit rotation vectors in the xy plane,
   repeated over the image, so neighbouring pixels use differently rotated kernels (noise
   the ``blur`` pass then removes exactly, see ``docs/ao.md``).
3. Per covered pixel, an orthonormal tangent frame ``TBN`` from the normal and the pixel's
   noise vector by Gram-Schmidt.  Each kernel point ``s`` becomes the view-space sample
   ``S = P + TBN s * radius``, which is projected with the camera to a pixel; the scene's
   view-space z there is read from the position buffer (``lookup="pixel"``, the seed's way)
   or, by default, from that pixel's tangent plane along the eye ray through ``S``
   (``lookup="plane"``: exact on planes, so oblique open surfaces do not self-occlude).  The sample is occluded when that
   surface is in front of it by more than ``bias``; with ``range_check`` the occlusion is
   weighted by ``smoothstep(0, 1, radius / |P.z - scene_z|)`` so distant foreground objects
   do not darken the background.
4. ``ao = 1 - occlusion / N``: ``1`` is unoccluded.

Samples that project outside the image, behind the camera or onto empty pixels count as
unoccluded, and empty pixels get ``ao = 1``.  :func:`ssao_reference` is the float64 numpy
formulation the numba kernel behind :func:`ssao` is tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .parallel import for_blocks
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import NDArray

#: Default sampling radius in view-space units.  The built-in teapot is 6.4 units across and
#: 3.15 tall on a 16 x 16 floor, so 0.5 reaches into the spout, handle and lid creases and
#: the contact shadow on the floor without darkening whole faces.
DEFAULT_RADIUS = 0.5
#: Default depth tolerance in view units (LearnOpenGL's value, ~1/20 of the radius).
DEFAULT_BIAS = 0.025
#: Default clamp of the projected radius, a fraction of the image height (the ``ssao`` and
#: ``gtao`` passes' ``max_radius``): above what the shipped scenes project at the default
#: radius (0.079 of the height on the teapot and bunny, 0.102 on the seed's teapot, at 512 x
#: 512), so their AO is unchanged by it; it bounds what a screen tile renders around itself.
DEFAULT_MAX_RADIUS = 0.125

#: Ways of reading the scene's depth at a sample's pixel (see :func:`ssao_reference`).
LOOKUPS = ("plane", "pixel")
# cos(88.85 deg): closer to grazing than this, a tangent plane is not extrapolated.
_GRAZING = 0.02

# Below this length (relative to the unit noise vector) the noise vector is treated as
# parallel to the normal and a coordinate axis is used to build the tangent instead.
_PARALLEL_EPS = 1e-6


def ssao_kernel(samples: int, seed: int) -> NDArray[np.float64]:
    """The hemisphere sample kernel.

    Args:
        samples: ``N >= 1``.
        seed: any non-negative integer; the kernel depends on nothing else.

    Returns:
        ``(N, 3) float64`` points in tangent space with ``z >= 0`` and length ``<= 1``;
        point ``i`` has length ``u_i * lerp(0.1, 1, (i / N)^2)`` with ``u_i`` uniform in
        ``[0, 1)``.
    """
    if samples < 1:
        raise ValueError(f"ssao: samples must be >= 1, got {samples}")
    rng = np.random.default_rng([int(seed), 0])
    v = rng.random((samples, 3))
    v[:, :2] = v[:, :2] * 2.0 - 1.0
    length = np.linalg.norm(v, axis=1, keepdims=True)
    # A zero vector has probability zero; point it straight up rather than divide by zero.
    v = np.where(length > 0, v / np.where(length > 0, length, 1.0), np.array([0.0, 0.0, 1.0]))
    scale = np.arange(samples) / samples
    scale = 0.1 + 0.9 * scale * scale
    return v * rng.random((samples, 1)) * scale[:, None]


def ssao_noise(noise_size: int, seed: int) -> NDArray[np.float64]:
    """The tiled rotation noise.

    Returns:
        ``(noise_size, noise_size, 3) float64`` unit vectors with ``z = 0``; pixel ``(i, j)``
        uses entry ``[i % noise_size, j % noise_size]``.
    """
    if noise_size < 1:
        raise ValueError(f"ssao: noise_size must be >= 1, got {noise_size}")
    rng = np.random.default_rng([int(seed), 1])
    angle = rng.random((noise_size, noise_size)) * (2.0 * np.pi)
    return np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=-1)


def tbn_frame(normal: NDArray[np.floating], noise: NDArray[np.floating]) -> NDArray[np.float64]:
    """Orthonormal tangent frames by Gram-Schmidt (numpy; the kernel inlines the same steps).

    Args:
        normal: ``(..., 3)`` non-zero normals (renormalized here).
        noise: ``(..., 3)`` rotation vectors, broadcastable against ``normal``.

    Returns:
        ``(..., 3, 3) float64`` whose rows are ``T, B, N``: ``T`` is the noise vector with
        its normal component removed, ``B = N x T``.  Where the noise vector is parallel to
        the normal, ``T`` is built from the x axis (or the y axis when the normal is near x).
    """
    n = np.asarray(normal, dtype=np.float64)
    r = np.asarray(noise, dtype=np.float64)
    shape = np.broadcast_shapes(n.shape, r.shape)
    n = np.broadcast_to(n / np.linalg.norm(n, axis=-1, keepdims=True), shape)
    r = np.broadcast_to(r, shape)
    t = r - n * np.sum(r * n, axis=-1, keepdims=True)
    tl = np.linalg.norm(t, axis=-1, keepdims=True)
    rl = np.linalg.norm(r, axis=-1, keepdims=True)
    axis = np.where(np.abs(n[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    t_alt = axis - n * np.sum(axis * n, axis=-1, keepdims=True)
    parallel = ~(tl > _PARALLEL_EPS * rl)
    t = np.where(parallel, t_alt, t)
    t = t / np.linalg.norm(t, axis=-1, keepdims=True)
    b = np.cross(n, t)
    return np.stack([t, b, n], axis=-2)


def covered_pixels(normal: NDArray[np.floating], depth: NDArray[np.floating] | None = None) -> NDArray[np.bool_]:
    """``(H, W) bool``: finite positive depth where ``depth`` is given, else a non-zero normal."""
    if depth is not None:
        d = depth[..., 0]
        return np.isfinite(d) & (d > 0)
    return np.any(normal != 0, axis=-1)


def reach_px(max_radius_px: float) -> int:
    """The farthest, in whole pixels along each axis, a sample's pixel may be from the pixel
    when the projected radius is clamped to ``max_radius_px`` (samples beyond are skipped)."""
    return int(math.ceil(max_radius_px)) + 1


def _image(image: tuple[int, int, int, int] | None, w: int, h: int,
           max_radius_px: float) -> tuple[int, int, int, int, int]:
    """Validate ``image`` and ``max_radius_px``; ``(x0, y0, width, height, reach)``, ``reach``
    the pixel bound of :func:`reach_px` (``-1``: none)."""
    if not (max_radius_px > 0):  # inf is allowed (no clamp); nan is not
        raise ValueError(f"ssao: max_radius_px must be > 0, got {max_radius_px}")
    reach = reach_px(max_radius_px) if math.isfinite(max_radius_px) else -1
    if image is None:
        return 0, 0, w, h, reach
    x0, y0, iw, ih = (int(v) for v in image)
    if not (x0 >= 0 and y0 >= 0 and x0 + w <= iw and y0 + h <= ih):
        raise ValueError(f"ssao: a {w}x{h} window at ({x0}, {y0}) is not inside the {iw}x{ih} image {tuple(image)}")
    return x0, y0, iw, ih, reach


def _pixel_scale(pm: NDArray[np.float64], iw: int, ih: int) -> float:
    """Pixels per view unit at ``w = 1`` along the image's more magnified axis."""
    return max(abs(pm[0, 0]) * (0.5 * iw), abs(pm[1, 1]) * (0.5 * ih))


def _check(position: NDArray, normal: NDArray, projection: NDArray, samples: int, radius: float, bias: float,
           noise_size: int, lookup: str) -> bool:
    """Validate the arguments; returns whether ``projection`` is orthographic."""
    if position.ndim != 3 or position.shape[2] != 3 or normal.shape != position.shape:
        raise ValueError(f"ssao: position and normal must both be (H, W, 3), got {position.shape} and {normal.shape}")
    if np.shape(projection) != (4, 4):
        raise ValueError(f"ssao: projection must be (4, 4), got {np.shape(projection)}")
    if not 1 <= samples <= 256:
        raise ValueError(f"ssao: samples must be in [1, 256], got {samples}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"ssao: radius must be a finite number > 0, got {radius}")
    if not (np.isfinite(bias) and bias >= 0):
        raise ValueError(f"ssao: bias must be a finite number >= 0, got {bias}")
    if not 1 <= noise_size <= 16:
        raise ValueError(f"ssao: noise_size must be in [1, 16], got {noise_size}")
    if lookup not in LOOKUPS:
        raise ValueError(f"ssao: lookup must be one of {', '.join(LOOKUPS)}, got {lookup!r}")
    last = np.asarray(projection, dtype=np.float64)[3]
    if np.array_equal(last, [0.0, 0.0, -1.0, 0.0]):
        return False
    if np.array_equal(last, [0.0, 0.0, 0.0, 1.0]):
        return True
    raise ValueError(f"ssao: projection must be an OpenGL perspective or orthographic matrix, last row {last.tolist()}")


def tangent_planes(position: NDArray[np.floating], normal: NDArray[np.floating]) -> tuple[NDArray, NDArray]:
    """Per-pixel tangent planes for the ``"plane"`` lookup, computed once per call.

    Returns:
        ``(unit, offset)``: ``(H, W, 3) float64`` unit normals (0 where the normal is 0) and
        ``(H, W) float64`` ``unit . position``, so the per-sample intersection costs a dot
        product instead of a renormalization.
    """
    n = normal.astype(np.float64)
    length = np.sqrt(n[..., 0] * n[..., 0] + n[..., 1] * n[..., 1] + n[..., 2] * n[..., 2])[..., None]
    unit = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    q = position.astype(np.float64)
    offset = unit[..., 0] * q[..., 0] + unit[..., 1] * q[..., 1] + unit[..., 2] * q[..., 2]
    return np.ascontiguousarray(unit), np.ascontiguousarray(offset)


@njit(cache=True, nogil=True, error_model="numpy")
def _tangent_planes_kernel(r0, r1, position, normal, unit, offset):  # pragma: no cover - compiled
    """numba twin of :func:`tangent_planes` (same operations, same order, same bits)."""
    h, w = normal.shape[0], normal.shape[1]
    for i in range(r0, r1):
        for j in range(w):
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            length = np.sqrt(nx * nx + ny * ny + nz * nz)
            if length > 0:
                nx, ny, nz = nx / length, ny / length, nz / length
            else:
                nx, ny, nz = 0.0, 0.0, 0.0
            unit[i, j, 0] = nx
            unit[i, j, 1] = ny
            unit[i, j, 2] = nz
            offset[i, j] = (nx * np.float64(position[i, j, 0]) + ny * np.float64(position[i, j, 1])
                            + nz * np.float64(position[i, j, 2]))


def _plane_z_reference(unit_q, offset_q, sx, sy, sz, fallback, ortho):
    """numpy twin of :func:`_plane_z`, vectorized over samples."""
    nx, ny, nz = unit_q[:, 0], unit_q[:, 1], unit_q[:, 2]
    ok = (nx != 0) | (ny != 0) | (nz != 0)
    if ortho:
        den = -nz
        dl2 = np.ones_like(den)
        num = offset_q - nx * sx - ny * sy
    else:
        den = nx * sx + ny * sy + nz * sz
        dl2 = sx * sx + sy * sy + sz * sz
        num = offset_q
    ok &= den * den > (_GRAZING * _GRAZING) * dl2
    t = num / np.where(ok, den, 1.0)
    if ortho:
        z = -t
    else:
        ok &= t > 0
        z = t * sz
    return np.where(ok, z, fallback)


@njit(cache=True)
def _plane_z(unit, offset, fallback, r, c, sx, sy, sz, ortho):  # pragma: no cover - compiled
    """View z where the eye ray through sample ``S`` meets pixel ``(r, c)``'s tangent plane.

    Perspective: the ray is ``t * S``; orthographic: ``(S.x, S.y, 0) - t * z_axis``.  Falls
    back to the pixel-centre z (``fallback``) when the plane is within ``_GRAZING`` of
    containing the ray, or (perspective) lies behind the eye along it.  ``unit`` and
    ``offset`` come from :func:`tangent_planes`.
    """
    nx, ny, nz = unit[r, c, 0], unit[r, c, 1], unit[r, c, 2]
    if nx == 0.0 and ny == 0.0 and nz == 0.0:
        return fallback
    if ortho:
        den = -nz
        dl2 = 1.0
        num = offset[r, c] - nx * sx - ny * sy
    else:
        den = nx * sx + ny * sy + nz * sz
        dl2 = sx * sx + sy * sy + sz * sz
        num = offset[r, c]
    if not den * den > (_GRAZING * _GRAZING) * dl2:
        return fallback
    t = num / den
    if ortho:
        return -t
    if not t > 0.0:
        return fallback
    return t * sz


def ssao_reference(position: NDArray[np.float32], normal: NDArray[np.float32], projection: NDArray[np.float64], *,
                   samples: int = 16, radius: float = DEFAULT_RADIUS, bias: float = DEFAULT_BIAS,
                   noise_size: int = 4, seed: int = 0, range_check: bool = True, lookup: str = "plane",
                   depth: NDArray[np.float32] | None = None, max_radius_px: float = math.inf,
                   image: tuple[int, int, int, int] | None = None) -> NDArray[np.float32]:
    """Screen-space ambient occlusion, whole-buffer numpy (float64) formulation.

    Args:
        position: ``(H, W, 3) float32`` view-space positions, 0 where empty.
        normal: ``(H, W, 3) float32`` view-space unit normals, 0 where empty.
        projection: ``(4, 4)`` view-to-clip matrix of the camera that made the buffers.
        samples: kernel size ``N``, in ``[1, 256]``.
        radius: sampling radius in view-space units, ``> 0``.
        bias: depth tolerance in view units, ``>= 0``: a sample is occluded only when the
            surface at its pixel is in front of it by more than this.
        noise_size: side of the rotation-noise tile in pixels, in ``[1, 16]``.
        seed: kernel and noise seed; the output is a function of the inputs and the seed.
        range_check: weight occlusion by ``smoothstep(0, 1, radius / |P.z - scene_z|)``.
        lookup: how ``scene_z`` is read at the sample's pixel ``q``: ``"pixel"`` takes
            ``position[q].z`` (LearnOpenGL); ``"plane"`` (default) intersects the eye ray
            through the sample with the tangent plane ``(position[q], normal[q])``, which is
            exact for planar surfaces and removes the false occlusion that the half-pixel
            quantization of ``"pixel"`` causes on surfaces seen at grazing angles (within
            ~1 degree of grazing, and behind the eye, it falls back to ``"pixel"``).
        depth: optional ``(H, W, 1)`` linear depth; empty pixels are where it is ``+inf``.
            Without it, empty pixels are where the normal is zero.
        max_radius_px: clamp of the projected radius, ``> 0`` (``inf``: none).  Where
            ``radius`` projects (at the pixel's depth, along the more magnified image axis)
            to more than this many pixels, the kernel is shrunk to the radius that projects
            to it, and a sample whose pixel is still more than :func:`reach_px` pixels away
            along either axis (it came nearer the camera) counts as off screen.  This bounds
            what a screen tile must render around it.
        image: ``(x0, y0, width, height)``: the buffers are the window of a ``width x height``
            image whose top-left pixel is ``(x0, y0)`` (``None``: the whole image).  Noise,
            projection and the off-screen test are the whole image's, so each pixel farther
            than :func:`reach_px` from a window edge inside the image comes out as in the
            whole image; samples beyond the window count as off screen.

    Returns:
        ``(H, W, 1) float32`` AO in ``[0, 1]``, 1 = unoccluded; 1 on empty pixels.
    """
    ortho = _check(position, normal, projection, samples, radius, bias, noise_size, lookup)
    h, w = position.shape[:2]
    x0, y0, iw, ih, reach = _image(image, w, h, max_radius_px)
    kernel = ssao_kernel(samples, seed)
    noise = ssao_noise(noise_size, seed)
    cov = covered_pixels(normal, depth)
    out = np.ones((h, w), dtype=np.float64)
    ii, jj = np.nonzero(cov)
    if len(ii) == 0:
        return out[..., None].astype(np.float32)
    p = position[ii, jj].astype(np.float64)
    frame = tbn_frame(normal[ii, jj], noise[(ii + y0) % noise_size, (jj + x0) % noise_size])
    t, b, n = frame[:, 0], frame[:, 1], frame[:, 2]
    pm = np.asarray(projection, dtype=np.float64)
    # The kernel's radius, shrunk where it projects to more than max_radius_px.
    scale = _pixel_scale(pm, iw, ih)
    wz = np.ones(len(ii)) if ortho else np.maximum(-p[:, 2], 0.0)  # 0: a point at the eye (bad input)
    bites = (reach >= 0) & (radius * scale > max_radius_px * wz)
    rad = np.where(bites, max_radius_px * wz / scale, radius)
    unit, offset = tangent_planes(position, normal) if lookup == "plane" else (None, None)
    occlusion = np.zeros(len(ii))
    for s in kernel:
        # The same operation order as the kernel, so the two agree to the last bit.
        sx = p[:, 0] + (t[:, 0] * s[0] + b[:, 0] * s[1] + n[:, 0] * s[2]) * rad
        sy = p[:, 1] + (t[:, 1] * s[0] + b[:, 1] * s[1] + n[:, 1] * s[2]) * rad
        sz = p[:, 2] + (t[:, 2] * s[0] + b[:, 2] * s[1] + n[:, 2] * s[2]) * rad
        cx = pm[0, 0] * sx + pm[0, 1] * sy + pm[0, 2] * sz + pm[0, 3]
        cy = pm[1, 0] * sx + pm[1, 1] * sy + pm[1, 2] * sz + pm[1, 3]
        cw = pm[3, 0] * sx + pm[3, 1] * sy + pm[3, 2] * sz + pm[3, 3]
        front = cw > 0
        safe_w = np.where(front, cw, 1.0)
        with np.errstate(over="ignore", invalid="ignore"):
            inv_w = 1.0 / safe_w
            col = (cx * inv_w + 1.0) * (0.5 * iw)
            row = (1.0 - cy * inv_w) * (0.5 * ih)
        inside = front & (col >= 0) & (col < iw) & (row >= 0) & (row < ih)
        c = np.where(inside, np.floor(np.where(inside, col, 0.0)), 0).astype(np.int64) - x0
        r = np.where(inside, np.floor(np.where(inside, row, 0.0)), 0).astype(np.int64) - y0
        if reach >= 0:
            inside &= (np.abs(c - jj) <= reach) & (np.abs(r - ii) <= reach)
        inside &= (c >= 0) & (c < w) & (r >= 0) & (r < h)  # beyond the window: as off screen
        c, r = np.where(inside, c, 0), np.where(inside, r, 0)
        hit = inside & cov[r, c]
        scene_z = position[r, c, 2].astype(np.float64)
        if lookup == "plane":
            scene_z = _plane_z_reference(unit[r, c], offset[r, c], sx, sy, sz, scene_z, ortho)
        occluded = hit & (scene_z - sz > bias)
        weight = np.ones(len(ii))
        if range_check:
            dist = np.abs(p[:, 2] - scene_z)
            far = dist > rad
            x = np.where(far, rad / np.where(far, dist, 1.0), 1.0)
            weight = x * x * (3.0 - 2.0 * x)
        occlusion += np.where(occluded, weight, 0.0)
    out[ii, jj] = 1.0 - occlusion / samples
    return out[..., None].astype(np.float32)


@njit(cache=True, nogil=True, error_model="numpy")
def _ssao_kernel(r0, r1, position, normal, unit, offset, covered, pm, kernel, noise, radius, bias, range_check,
                 plane, ortho, max_r_px, scale, reach, x0, y0, iw, ih, out):  # pragma: no cover
    h, w = position.shape[0], position.shape[1]
    ns = noise.shape[0]
    n_samples = kernel.shape[0]
    half_w, half_h = 0.5 * iw, 0.5 * ih
    # The projection's rows as locals: the compiler cannot prove `out` does not alias `pm`.
    p00, p01, p02, p03 = pm[0, 0], pm[0, 1], pm[0, 2], pm[0, 3]
    p10, p11, p12, p13 = pm[1, 0], pm[1, 1], pm[1, 2], pm[1, 3]
    p30, p31, p32, p33 = pm[3, 0], pm[3, 1], pm[3, 2], pm[3, 3]
    for i in range(r0, r1):
        for j in range(w):
            if not covered[i, j]:
                out[i, j, 0] = 1.0
                continue
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            nl = np.sqrt(nx * nx + ny * ny + nz * nz)
            nx, ny, nz = nx / nl, ny / nl, nz / nl
            ni, nj = (i + y0) % ns, (j + x0) % ns
            rx, ry, rz = noise[ni, nj, 0], noise[ni, nj, 1], noise[ni, nj, 2]
            d = rx * nx + ry * ny + rz * nz
            tx, ty, tz = rx - nx * d, ry - ny * d, rz - nz * d
            tl = np.sqrt(tx * tx + ty * ty + tz * tz)
            rl = np.sqrt(rx * rx + ry * ry + rz * rz)
            if not tl > _PARALLEL_EPS * rl:
                ax, ay, az = (1.0, 0.0, 0.0) if abs(nx) < 0.9 else (0.0, 1.0, 0.0)
                d = ax * nx + ay * ny + az * nz
                tx, ty, tz = ax - nx * d, ay - ny * d, az - nz * d
                tl = np.sqrt(tx * tx + ty * ty + tz * tz)
            tx, ty, tz = tx / tl, ty / tl, tz / tl
            bx, by, bz = ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx
            wz = 1.0 if ortho else max(-pz, 0.0)
            rad = max_r_px * wz / scale if reach >= 0 and radius * scale > max_r_px * wz else radius
            occlusion = 0.0
            for k in range(n_samples):
                s0, s1, s2 = kernel[k, 0], kernel[k, 1], kernel[k, 2]
                sx = px + (tx * s0 + bx * s1 + nx * s2) * rad
                sy = py + (ty * s0 + by * s1 + ny * s2) * rad
                sz = pz + (tz * s0 + bz * s1 + nz * s2) * rad
                cx = p00 * sx + p01 * sy + p02 * sz + p03
                cy = p10 * sx + p11 * sy + p12 * sz + p13
                cw = p30 * sx + p31 * sy + p32 * sz + p33
                if not cw > 0.0:
                    continue  # behind the camera: nothing in the image can occlude it
                inv_w = 1.0 / cw  # one division for both coordinates
                col = (cx * inv_w + 1.0) * half_w
                row = (1.0 - cy * inv_w) * half_h
                if not (col >= 0.0 and col < iw and row >= 0.0 and row < ih):
                    continue  # off screen: unknown, counted as unoccluded
                c, r = int(np.floor(col)) - x0, int(np.floor(row)) - y0
                if reach >= 0 and (abs(c - j) > reach or abs(r - i) > reach):
                    continue  # past the clamp (the sample came nearer the camera): as off screen
                if not (c >= 0 and c < w and r >= 0 and r < h):
                    continue  # beyond the window (only within the apron of a tile): as off screen
                if not covered[r, c]:
                    continue  # background is infinitely far behind every sample
                if plane:
                    scene_z = _plane_z(unit, offset, np.float64(position[r, c, 2]), r, c, sx, sy, sz, ortho)
                else:
                    scene_z = np.float64(position[r, c, 2])
                if scene_z - sz > bias:
                    if range_check:
                        dist = abs(pz - scene_z)
                        x = rad / dist if dist > rad else 1.0
                        occlusion += x * x * (3.0 - 2.0 * x)
                    else:
                        occlusion += 1.0
            out[i, j, 0] = 1.0 - occlusion / n_samples


def ssao(position: NDArray[np.float32], normal: NDArray[np.float32], projection: NDArray[np.float64], *,
         samples: int = 16, radius: float = DEFAULT_RADIUS, bias: float = DEFAULT_BIAS, noise_size: int = 4,
         seed: int = 0, range_check: bool = True, lookup: str = "plane",
         depth: NDArray[np.float32] | None = None, max_radius_px: float = math.inf,
         image: tuple[int, int, int, int] | None = None) -> NDArray[np.float32]:
    """Same contract as :func:`ssao_reference`; one parallel pass over the rows (numba).

    Cost: ``H * W * samples`` projections and buffer reads.
    """
    ortho = _check(position, normal, projection, samples, radius, bias, noise_size, lookup)
    x0, y0, iw, ih, reach = _image(image, position.shape[1], position.shape[0], max_radius_px)
    kernel = ssao_kernel(samples, seed)
    noise = ssao_noise(noise_size, seed)
    cov = np.ascontiguousarray(covered_pixels(normal, depth))
    out = np.empty(position.shape[:2] + (1,), dtype=np.float32)
    if lookup == "plane":
        h, w = position.shape[:2]
        unit, offset = np.empty((h, w, 3)), np.empty((h, w))
        for_blocks(_tangent_planes_kernel, h, position, normal, unit, offset, block=8)
    else:  # never read
        unit, offset = np.zeros((1, 1, 3)), np.zeros((1, 1))
    for_blocks(_ssao_kernel, position.shape[0], np.ascontiguousarray(position), np.ascontiguousarray(normal), unit,
               offset, cov, np.ascontiguousarray(projection, dtype=np.float64), kernel, noise, float(radius),
               float(bias), bool(range_check), lookup == "plane", ortho, float(max_radius_px),
               float(_pixel_scale(np.asarray(projection, dtype=np.float64), iw, ih)), reach, x0, y0, iw, ih, out,
               block=4)
    return out

"""``blur``: smooth an AO or visibility buffer (box, depth- and normal-aware bilateral, or none).

**Why a centred box of width k.**  SSAO rotates its kernel with a noise tile that repeats
every ``k = noise_size`` pixels, so its noise is k-periodic.  The seed (LearnOpenGL) averages
the ``k x k`` pixels at offsets ``-k/2 .. k/2 - 1``: one full period, which cancels the
pattern exactly, but for even k the window is off-centre by half a pixel, shifting the image
by (0.5, 0.5) pixels.  Here the box is a width-``k`` window *centred on the pixel centre*,
integrated over pixel cells: for even k the taps are ``-k/2 .. k/2`` with the two end taps
half-weighted, e.g. k = 4 gives ``[0.5, 1, 1, 1, 0.5] / 4`` per axis; for odd k they are the
k full taps ``-(k-1)/2 .. (k-1)/2``.  The end taps of the even case are one period apart, so
every phase of the tile still gets weight exactly 1: the periodic noise still cancels
exactly, and nothing shifts.  The 2-D kernel is the outer product, applied as two 1-D passes.

**Empty pixels** (``+inf`` depth, or zero normal without depth) neither contribute nor change:
the output is the normalized convolution ``conv(v * m) / conv(m)`` with coverage ``m``, which
is still separable, and empty pixels keep their input value.  Taps past the image border
count as empty.

**Bilateral** multiplies each box tap by a plane weight and a normal weight, so the blur
stays on the surface the pixel belongs to: ``exp(-d^2 / 2)`` with
``d = |n_p . (P_q - P_p)| / (depth_sigma * |z_p|)`` (distance of the neighbour from the pixel's
tangent plane, relative to its depth: scale-invariant, and zero along any plane however
slanted), cut to 0 beyond ``d = 3``; times ``max(n_p . n_q, 0) ^ normal_power``.  A depth step
therefore stays a step.  Such weights are not separable, so bilateral runs the full 2-D
window (``(k + 1)^2`` taps for even k).

**Edge** (the default) is the same weights applied as two 1-D passes, which is cheap enough
to run always: ``2 (k + 1)`` taps instead of ``(k + 1)^2``, on guides unpacked once (unit
normals, float64 positions, the plane tolerance).  Pass 1 runs along each row and keeps the
weighted sums ``N1 = sum w(q, s) v_s`` and ``D1 = sum w(q, s)`` (not their ratio); pass 2 runs
along each column and gives ``sum w(p, q) N1_q / sum w(p, q) D1_q``.  A sample ``s`` thus
reaches ``p`` through ``q = (row of s, column of p)`` with weight ``w(p, q) w(q, s)``: zero
if either step crosses an edge.  Where the window lies on one plane every weight is the tap,
so the result *is* the box (the first pass carries sums, not ratios, so image borders change
nothing), and the noise period still cancels exactly.  Beside empty pixels the two differ:
the box reaches a sample through an empty pixel, the edge blur (no guide there) does not.  It
differs from the 2-D bilateral where a neighbour on the pixel's surface is reached only
through a pixel that is not (thin diagonal features): those taps are left out, which leaves
some noise unblurred there but never mixes in another surface.  Integer
``normal_power`` is evaluated by repeated squaring rather than ``pow``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .parallel import for_blocks
from .ssao import covered_pixels
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import NDArray

MODES = ("edge", "box", "bilateral", "none")
DEFAULT_MODE = "edge"
_CUTOFF = 3.0  # plane-distance weights beyond 3 sigma are exactly 0
_ROWS = 8  # smallest block of rows handed to a thread


def box_taps(size: int) -> NDArray[np.float64]:
    """1-D weights of a width-``size`` box centred on the pixel, summing to 1.

    ``size`` 4 -> ``[0.5, 1, 1, 1, 0.5] / 4``; ``size`` 3 -> ``[1, 1, 1] / 3``; ``size`` 1 -> ``[1]``.
    Tap ``t`` sits at offset ``t - (len - 1) / 2``.
    """
    if size < 1:
        raise ValueError(f"blur: size must be >= 1, got {size}")
    if size % 2:
        taps = np.ones(size)
    else:
        taps = np.ones(size + 1)
        taps[0] = taps[-1] = 0.5
    return taps / size


def _coverage(values: NDArray, normal: NDArray | None, depth: NDArray | None) -> NDArray[np.bool_]:
    if depth is None and normal is None:
        return np.ones(values.shape[:2], dtype=bool)
    return covered_pixels(normal if normal is not None else np.zeros(values.shape[:2] + (3,)), depth)


def _convolve_axis(a: NDArray[np.float64], taps: NDArray[np.float64], axis: int) -> NDArray[np.float64]:
    """Zero-padded 1-D correlation along ``axis`` (taps are symmetric); same shape out."""
    r = (len(taps) - 1) // 2
    pad = [(0, 0)] * a.ndim
    pad[axis] = (r, r)
    p = np.pad(a, pad)
    out = np.zeros_like(a)
    n = a.shape[axis]
    index = [slice(None)] * a.ndim
    for t, wt in enumerate(taps):  # a handful of taps; each is one whole-buffer multiply-add on a view
        index[axis] = slice(t, t + n)
        out += wt * p[tuple(index)]
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _correlate_rows(r0, r1, a, taps, out):  # pragma: no cover - compiled
    """Along axis 0 (zero-padded), tap by tap in order: the same sums as :func:`_convolve_axis`."""
    h, w = a.shape
    r = (taps.shape[0] - 1) // 2
    for i in range(r0, r1):
        for j in range(w):
            acc = 0.0
            for t in range(taps.shape[0]):
                k = i + t - r
                acc += taps[t] * (a[k, j] if 0 <= k < h else 0.0)
            out[i, j] = acc


@njit(cache=True, nogil=True, error_model="numpy")
def _correlate_cols(r0, r1, a, taps, out):  # pragma: no cover - compiled
    h, w = a.shape
    r = (taps.shape[0] - 1) // 2
    for i in range(r0, r1):
        for j in range(w):
            acc = 0.0
            for t in range(taps.shape[0]):
                k = j + t - r
                acc += taps[t] * (a[i, k] if 0 <= k < w else 0.0)
            out[i, j] = acc


def _separable(a: NDArray[np.float64], taps: NDArray[np.float64]) -> NDArray[np.float64]:
    """``_convolve_axis(_convolve_axis(a, taps, 0), taps, 1)`` as two kernels over blocks of rows."""
    tmp = np.empty_like(a)
    out = np.empty_like(a)
    for_blocks(_correlate_rows, a.shape[0], a, taps, tmp, block=_ROWS)
    for_blocks(_correlate_cols, a.shape[0], tmp, taps, out, block=_ROWS)
    return out


def box_blur_reference(values: NDArray[np.float32], *, size: int = 4, normal: NDArray[np.float32] | None = None,
                       depth: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
    """numpy twin of :func:`box_blur` (whole-buffer shifted sums; same arithmetic, same bits)."""
    taps = box_taps(size)
    cov = _coverage(values, normal, depth).astype(np.float64)
    v = values[..., 0].astype(np.float64) * cov
    num = _convolve_axis(_convolve_axis(v, taps, 0), taps, 1)
    den = _convolve_axis(_convolve_axis(cov, taps, 0), taps, 1)
    ok = (cov > 0) & (den > 0)
    out = np.where(ok, num / np.where(ok, den, 1.0), values[..., 0])
    return out[..., None].astype(np.float32)


def box_blur(values: NDArray[np.float32], *, size: int = 4, normal: NDArray[np.float32] | None = None,
             depth: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
    """Centred, coverage-normalized box blur, as two 1-D passes (numba, float64 inside).

    Args:
        values: ``(H, W, 1) float32`` buffer to blur (AO, visibility, ...).
        size: box width in pixels (see :func:`box_taps`), ``>= 1``.
        normal: optional ``(H, W, 3)`` view normals; zero marks empty pixels (without ``depth``).
        depth: optional ``(H, W, 1)`` linear depth; ``+inf`` marks empty pixels.

    Returns:
        ``(H, W, 1) float32``; empty pixels keep their input value.
    """
    taps = box_taps(size)
    cov = _coverage(values, normal, depth).astype(np.float64)
    v = values[..., 0].astype(np.float64) * cov
    num = _separable(v, taps)
    den = _separable(cov, taps)
    ok = (cov > 0) & (den > 0)
    out = np.where(ok, num / np.where(ok, den, 1.0), values[..., 0])
    return out[..., None].astype(np.float32)


def bilateral_blur_reference(values, position, normal, *, size=4, depth=None, depth_sigma=0.05, normal_power=8.0):
    """numpy twin of :func:`bilateral_blur` (same arithmetic, one tap at a time)."""
    taps = box_taps(size)
    r = (len(taps) - 1) // 2
    h, w = values.shape[:2]
    cov = _coverage(values, normal, depth)
    v = values[..., 0].astype(np.float64)
    p = position.astype(np.float64)
    nl = np.linalg.norm(normal.astype(np.float64), axis=-1, keepdims=True)
    n = normal.astype(np.float64) / np.where(nl > 0, nl, 1.0)
    num = np.zeros((h, w))
    den = np.zeros((h, w))
    scale = depth_sigma * np.abs(p[..., 2])
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            wt = taps[dy + r] * taps[dx + r]
            ys, xs = np.arange(h) + dy, np.arange(w) + dx
            iy, ix = (ys >= 0) & (ys < h), (xs >= 0) & (xs < w)
            ysc, xsc = np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1)
            q_ok = cov[np.ix_(ysc, xsc)] & iy[:, None] & ix[None, :]
            pq, nq, vq = p[np.ix_(ysc, xsc)], n[np.ix_(ysc, xsc)], v[np.ix_(ysc, xsc)]
            dist = np.abs(n[..., 0] * (pq[..., 0] - p[..., 0]) + n[..., 1] * (pq[..., 1] - p[..., 1])
                          + n[..., 2] * (pq[..., 2] - p[..., 2]))
            near = dist < _CUTOFF * scale
            d = dist / np.where(near, scale, 1.0)
            cosn = np.maximum(n[..., 0] * nq[..., 0] + n[..., 1] * nq[..., 1] + n[..., 2] * nq[..., 2], 0.0)
            with np.errstate(under="ignore"):
                wq = np.where(q_ok & near, wt * np.exp(-0.5 * d * d) * cosn ** normal_power, 0.0)
            num += wq * vq
            den += wq
    ok = cov & (den > 0)
    out = np.where(ok, num / np.where(ok, den, 1.0), v)
    return out[..., None].astype(np.float32)


@njit(cache=True, nogil=True, error_model="numpy")
def _bilateral_kernel(r0, r1, values, position, normal, cov, taps, depth_sigma, normal_power, cutoff,
                      out):  # pragma: no cover - compiled
    h, w = values.shape[0], values.shape[1]
    r = (taps.shape[0] - 1) // 2
    for i in range(r0, r1):
        for j in range(w):
            if not cov[i, j]:
                out[i, j, 0] = values[i, j, 0]
                continue
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            nl = np.sqrt(nx * nx + ny * ny + nz * nz)
            if nl > 0.0:
                nx, ny, nz = nx / nl, ny / nl, nz / nl
            scale = depth_sigma * abs(pz)
            num, den = 0.0, 0.0
            for dy in range(-r, r + 1):
                y = i + dy
                if y < 0 or y >= h:
                    continue
                for dx in range(-r, r + 1):
                    x = j + dx
                    if x < 0 or x >= w or not cov[y, x]:
                        continue
                    dist = abs(nx * (np.float64(position[y, x, 0]) - px) + ny * (np.float64(position[y, x, 1]) - py)
                               + nz * (np.float64(position[y, x, 2]) - pz))
                    if not dist < cutoff * scale:
                        continue
                    d = dist / scale
                    mx, my, mz = np.float64(normal[y, x, 0]), np.float64(normal[y, x, 1]), np.float64(normal[y, x, 2])
                    ml = np.sqrt(mx * mx + my * my + mz * mz)
                    if ml > 0.0:
                        mx, my, mz = mx / ml, my / ml, mz / ml
                    cosn = max(nx * mx + ny * my + nz * mz, 0.0)
                    wq = taps[dy + r] * taps[dx + r] * np.exp(-0.5 * d * d) * cosn ** normal_power
                    num += wq * np.float64(values[y, x, 0])
                    den += wq
            out[i, j, 0] = num / den if den > 0.0 else values[i, j, 0]


def bilateral_blur(values: NDArray[np.float32], position: NDArray[np.float32], normal: NDArray[np.float32], *,
                   size: int = 4, depth: NDArray[np.float32] | None = None, depth_sigma: float = 0.05,
                   normal_power: float = 8.0) -> NDArray[np.float32]:
    """Depth- and normal-aware blur over a centred width-``size`` window (numba).

    Args:
        values: ``(H, W, 1) float32`` buffer to blur.
        position: ``(H, W, 3) float32`` view-space positions.
        normal: ``(H, W, 3) float32`` view-space unit normals; zero marks empty pixels.
        size: window width in pixels (taps as :func:`box_taps`).
        depth: optional ``(H, W, 1)`` linear depth; ``+inf`` marks empty pixels.
        depth_sigma: plane-distance tolerance as a fraction of the pixel's view depth, ``> 0``.
        normal_power: exponent on ``max(n_p . n_q, 0)``, ``>= 0``.

    Returns:
        ``(H, W, 1) float32``; empty pixels keep their input value.  Equals :func:`box_blur`
        wherever the window lies on one plane (every weight 1).
    """
    if not depth_sigma > 0:
        raise ValueError(f"blur: depth_sigma must be > 0, got {depth_sigma}")
    taps = box_taps(size)
    cov = np.ascontiguousarray(_coverage(values, normal, depth))
    out = np.empty(values.shape, dtype=np.float32)
    for_blocks(_bilateral_kernel, values.shape[0], np.ascontiguousarray(values), np.ascontiguousarray(position),
               np.ascontiguousarray(normal), cov, taps, float(depth_sigma), float(normal_power), _CUTOFF, out,
               block=_ROWS)
    return out


# -- edge: bilateral weights, two 1-D passes ------------------------------------------------------


def _integer_power(normal_power: float) -> int:
    """``normal_power`` as an int when it is a whole number in ``[0, 256]`` (repeated squaring), else -1."""
    p = float(normal_power)
    return int(p) if p == int(p) and 0 <= p <= 256 else -1


def _guides(values, position, normal, depth, depth_sigma):
    """Coverage, float64 positions, unit normals and the plane tolerance ``depth_sigma |z|``, once."""
    cov = np.ascontiguousarray(_coverage(values, normal, depth))
    p = np.ascontiguousarray(position, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    nl = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.ascontiguousarray(n / np.where(nl > 0, nl, 1.0))
    return cov, p, n, np.ascontiguousarray(depth_sigma * np.abs(p[..., 2]))


@njit(cache=True, inline="always")
def _powi(c, k):  # pragma: no cover - compiled
    """``c ** k`` for an int ``k >= 0``, by repeated squaring (the numpy twin does the same)."""
    out = 1.0
    base = c
    while k > 0:
        if k & 1:
            out *= base
        base *= base
        k >>= 1
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _edge_prepare(r0, r1, values, normal, cov, depth_sigma, position, unit, scale, num, den):  # pragma: no cover
    """Unit normals, plane tolerances and the first pass's inputs (``v m``, ``m``), in one sweep."""
    h, w = cov.shape
    for i in range(r0, r1):
        for j in range(w):
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            nl = np.sqrt(nx * nx + ny * ny + nz * nz)
            if nl > 0.0:
                nx, ny, nz = nx / nl, ny / nl, nz / nl
            unit[i, j, 0] = nx
            unit[i, j, 1] = ny
            unit[i, j, 2] = nz
            scale[i, j] = depth_sigma * abs(np.float64(position[i, j, 2]))
            if cov[i, j]:
                num[i, j] = np.float64(values[i, j, 0])
                den[i, j] = 1.0
            else:
                num[i, j] = 0.0
                den[i, j] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _edge_pass(r0, r1, num_in, den_in, position, normal, cov, scale, taps, normal_power, power_int, cutoff, along_rows,
               num_out, den_out):  # pragma: no cover - compiled
    h, w = cov.shape
    r = (taps.shape[0] - 1) // 2
    sy = 0 if along_rows else 1
    sx = 1 - sy
    for i in range(r0, r1):
        for j in range(w):
            if not cov[i, j]:
                num_out[i, j] = 0.0
                den_out[i, j] = 0.0
                continue
            px, py, pz = np.float64(position[i, j, 0]), np.float64(position[i, j, 1]), np.float64(position[i, j, 2])
            nx, ny, nz = normal[i, j, 0], normal[i, j, 1], normal[i, j, 2]
            sc = scale[i, j]
            acc_n, acc_d = 0.0, 0.0
            for t in range(taps.shape[0]):
                y = i + sy * (t - r)
                x = j + sx * (t - r)
                if y < 0 or y >= h or x < 0 or x >= w or not cov[y, x]:
                    continue
                dist = abs(nx * (np.float64(position[y, x, 0]) - px) + ny * (np.float64(position[y, x, 1]) - py)
                           + nz * (np.float64(position[y, x, 2]) - pz))
                if not dist < cutoff * sc:
                    continue
                d = dist / sc
                cosn = max(nx * normal[y, x, 0] + ny * normal[y, x, 1] + nz * normal[y, x, 2], 0.0)
                wn = _powi(cosn, power_int) if power_int >= 0 else cosn ** normal_power
                # exp(-0.5 d^2) is exactly 1 at d == 0 (the centre tap always): no call then.
                wq = taps[t] * (1.0 if d == 0.0 else np.exp(-0.5 * d * d)) * wn
                acc_n += wq * num_in[y, x]
                acc_d += wq * den_in[y, x]
            num_out[i, j] = acc_n
            den_out[i, j] = acc_d


@njit(cache=True, nogil=True, error_model="numpy")
def _edge_finish(r0, r1, values, cov, num, den, out):  # pragma: no cover - compiled
    h, w = cov.shape
    for i in range(r0, r1):
        for j in range(w):
            if cov[i, j] and den[i, j] > 0.0:
                out[i, j, 0] = num[i, j] / den[i, j]
            else:
                out[i, j, 0] = values[i, j, 0]


def edge_blur(values: NDArray[np.float32], position: NDArray[np.float32], normal: NDArray[np.float32], *,
              size: int = 4, depth: NDArray[np.float32] | None = None, depth_sigma: float = 0.05,
              normal_power: float = 8.0) -> NDArray[np.float32]:
    """Edge-aware blur: the bilateral weights as two 1-D passes (numba, float64 inside).

    Args and returns as :func:`bilateral_blur`.  Equals :func:`box_blur` wherever the window
    lies on one plane with no empty pixel; keeps depth steps and creases as
    :func:`bilateral_blur` does (module docstring).  Cost: ``2 (size + 1)`` taps per pixel
    instead of ``(size + 1)^2``.
    """
    if not depth_sigma > 0:
        raise ValueError(f"blur: depth_sigma must be > 0, got {depth_sigma}")
    taps = box_taps(size)
    cov = np.ascontiguousarray(_coverage(values, normal, depth))
    vals = np.ascontiguousarray(values, dtype=np.float32)
    pos = np.ascontiguousarray(position, dtype=np.float32)
    h, w = cov.shape
    unit = np.empty((h, w, 3))
    scale, n0, d0, n1, d1 = (np.empty((h, w)) for _ in range(5))
    for_blocks(_edge_prepare, h, vals, np.ascontiguousarray(normal, dtype=np.float32), cov, float(depth_sigma), pos,
               unit, scale, n0, d0, block=_ROWS)
    k = _integer_power(normal_power)
    for_blocks(_edge_pass, h, n0, d0, pos, unit, cov, scale, taps, float(normal_power), k, _CUTOFF, True, n1, d1,
               block=_ROWS)
    for_blocks(_edge_pass, h, n1, d1, pos, unit, cov, scale, taps, float(normal_power), k, _CUTOFF, False, n0, d0,
               block=_ROWS)
    out = np.empty(vals.shape, dtype=np.float32)
    for_blocks(_edge_finish, h, vals, cov, n0, d0, out, block=_ROWS)
    return out


def edge_blur_reference(values, position, normal, *, size=4, depth=None, depth_sigma=0.05, normal_power=8.0):
    """numpy twin of :func:`edge_blur` (whole-buffer shifted arithmetic, one tap at a time)."""
    taps = box_taps(size)
    r = (len(taps) - 1) // 2
    cov, p, n, scale = _guides(values, position, normal, depth, depth_sigma)
    k = _integer_power(normal_power)
    h, w = cov.shape

    def power(c):
        if k < 0:
            return c ** normal_power
        out, base, e = np.ones_like(c), c.copy(), k
        while e > 0:
            if e & 1:
                out = out * base
            base = base * base
            e >>= 1
        return out

    def one_pass(num_in, den_in, along_rows):
        acc_n, acc_d = np.zeros((h, w)), np.zeros((h, w))
        for t in range(len(taps)):
            dy, dx = (0, t - r) if along_rows else (t - r, 0)
            ys, xs = np.arange(h) + dy, np.arange(w) + dx
            inside = ((ys >= 0) & (ys < h))[:, None] & ((xs >= 0) & (xs < w))[None, :]
            yc, xc = np.ix_(np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1))
            q_ok = inside & cov[yc, xc]
            dist = np.abs(n[..., 0] * (p[yc, xc, 0] - p[..., 0]) + n[..., 1] * (p[yc, xc, 1] - p[..., 1])
                          + n[..., 2] * (p[yc, xc, 2] - p[..., 2]))
            near = q_ok & (dist < _CUTOFF * scale)
            d = dist / np.where(near, scale, 1.0)
            cosn = np.maximum(n[..., 0] * n[yc, xc, 0] + n[..., 1] * n[yc, xc, 1] + n[..., 2] * n[yc, xc, 2], 0.0)
            with np.errstate(under="ignore"):
                wq = np.where(near, taps[t] * np.exp(-0.5 * d * d) * power(cosn), 0.0)
            acc_n += wq * num_in[yc, xc]
            acc_d += wq * den_in[yc, xc]
        return np.where(cov, acc_n, 0.0), np.where(cov, acc_d, 0.0)

    v = values[..., 0].astype(np.float64)
    n1, d1 = one_pass(np.where(cov, v, 0.0), cov.astype(np.float64), True)
    n2, d2 = one_pass(n1, d1, False)
    ok = cov & (d2 > 0)
    out = np.where(ok, n2 / np.where(ok, d2, 1.0), v)
    return out[..., None].astype(np.float32)


def blur(values: NDArray[np.float32], *, mode: str = DEFAULT_MODE, size: int = 4, position: NDArray | None = None,
         normal: NDArray | None = None, depth: NDArray | None = None, depth_sigma: float = 0.05,
         normal_power: float = 8.0) -> NDArray[np.float32]:
    """Dispatch on ``mode`` (``"edge"``, ``"box"``, ``"bilateral"``, ``"none"``); see the module docstring.

    ``"edge"`` and ``"bilateral"`` need ``position`` and ``normal``; ``"none"`` returns a copy
    of ``values``.
    """
    if mode == "none":
        return np.array(values, dtype=np.float32)
    if mode == "box":
        return box_blur(values, size=size, normal=normal, depth=depth)
    if mode in ("bilateral", "edge"):
        if position is None or normal is None:
            raise ValueError(f"blur: mode '{mode}' needs the position and normal buffers")
        fn = bilateral_blur if mode == "bilateral" else edge_blur
        return fn(values, position, normal, size=size, depth=depth, depth_sigma=depth_sigma,
                  normal_power=normal_power)
    raise ValueError(f"blur: mode must be one of {', '.join(MODES)}, got {mode!r}")

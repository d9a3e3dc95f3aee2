"""``depth_to_normal``: view-space normals reconstructed from a linear depth buffer.

The seed report's normal-map method (section 7): unproject every pixel with the camera's
projection, take differences of neighbouring positions along the screen's x and y, and cross
them.  Three ways to take the differences (``mode``):

* ``"central"`` -- ``p(j+1) - p(j-1)`` and ``p(i-1) - p(i+1)``: second-order accurate on
  smooth surfaces, but it straddles depth discontinuities, so silhouettes smear.
* ``"one_sided"`` -- per axis, the forward or the backward difference, whichever changes
  depth less: first-order accurate, and a pixel next to a silhouette takes its difference
  from its own surface, so edges stay sharp.
* ``"sobel"`` -- central differences of positions averaged over the 3x3 neighbourhood with
  weights (1, 2, 1): smoother on noisy (8-bit, stepped) depth, blurrier at edges.

Where a neighbour needed for a difference is empty (``+inf``) or off the image, a mode falls
back to the difference that exists (``sobel`` falls back to ``one_sided`` unless the whole 3x3
neighbourhood is covered); a pixel with no usable difference along an axis faces the eye
(``-p / |p|``).  Normals always face the eye's half-space.  Background pixels get 0.

Unprojection is numpy over whole buffers; the differences run in a numba kernel (rows split
across threads), tested against :func:`depth_to_normal_reference`, the same rules written as
numpy over shifted copies of the buffer.
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit

from ..errors import ParameterError
from .parallel import for_blocks

if TYPE_CHECKING:
    from numpy.typing import NDArray

MODES = ("central", "one_sided", "sobel")


def unproject_depth(depth: NDArray, projection: NDArray) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """View-space positions of the pixel centres of a linear depth buffer.

    Args:
        depth: ``(H, W, 1)`` linear view depth ``-z_view``, ``+inf`` (or non-positive) where empty.
        projection: ``(4, 4)`` view-to-clip matrix without x-y shear (``P[0, 1] = P[1, 0] = 0``):
            OpenGL perspective or orthographic, possibly off-centre.

    Returns:
        ``(positions (H, W, 3) float64, covered (H, W) bool)``; positions are 0 where empty.
        Pixel ``(i, j)`` has NDC ``x = 2 (j + 0.5) / W - 1``, ``y = 1 - 2 (i + 0.5) / H``; with
        ``z = -depth`` and ``w = P[3, 2] z + P[3, 3]``, ``x_view = (x w - P[0, 2] z - P[0, 3]) / P[0, 0]``
        (likewise y).
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim == 3:
        d = d[..., 0]
    p = np.asarray(projection, dtype=np.float64)
    if p.shape != (4, 4) or p[0, 0] == 0 or p[1, 1] == 0 or p[0, 1] != 0 or p[1, 0] != 0:
        raise ParameterError("projection must be a (4, 4) perspective or orthographic matrix without x-y shear",
                             param="projection")
    h, w = d.shape
    covered = np.isfinite(d) & (d > 0)
    z = -np.where(covered, d, 0.0)
    x_ndc = (2.0 * (np.arange(w) + 0.5) / w - 1.0)[None, :]
    y_ndc = (1.0 - 2.0 * (np.arange(h) + 0.5) / h)[:, None]
    wc = p[3, 2] * z + p[3, 3]
    x = (x_ndc * wc - p[0, 2] * z - p[0, 3]) / p[0, 0]
    y = (y_ndc * wc - p[1, 2] * z - p[1, 3]) / p[1, 1]
    pos = np.stack([x, y, z], axis=-1)
    pos[~covered] = 0.0
    return pos, covered


def _shift(a: NDArray, di: int, dj: int, fill: Any) -> NDArray:
    """``out[i, j] = a[i + di, j + dj]``, ``fill`` outside the image."""
    out = np.full_like(a, fill)
    h, w = a.shape[:2]
    src_i = slice(max(di, 0), h + min(di, 0))
    dst_i = slice(max(-di, 0), h + min(-di, 0))
    src_j = slice(max(dj, 0), w + min(dj, 0))
    dst_j = slice(max(-dj, 0), w + min(-dj, 0))
    out[dst_i, dst_j] = a[src_i, src_j]
    return out


def _axis_differences(pos: NDArray, covered: NDArray, di: int, dj: int, mode: str
                      ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The derivative of position along one screen direction ``(di, dj)`` (not normalized)."""
    fwd_p, fwd_ok = _shift(pos, di, dj, 0.0), _shift(covered, di, dj, False) & covered
    bwd_p, bwd_ok = _shift(pos, -di, -dj, 0.0), _shift(covered, -di, -dj, False) & covered
    forward = fwd_p - pos  # p(+1) - p(0)
    backward = pos - bwd_p  # p(0) - p(-1)
    if mode == "central":
        both = fwd_ok & bwd_ok
        d = np.where(both[..., None], 0.5 * (forward + backward), np.where(fwd_ok[..., None], forward, backward))
        return d, fwd_ok | bwd_ok
    # one_sided: the side whose depth changes less (ties: forward).
    dz_f = np.where(fwd_ok, np.abs(forward[..., 2]), np.inf)
    dz_b = np.where(bwd_ok, np.abs(backward[..., 2]), np.inf)
    take_fwd = dz_f <= dz_b
    d = np.where(take_fwd[..., None], forward, backward)
    return d, fwd_ok | bwd_ok


def _sobel_differences(pos: NDArray, covered: NDArray, di: int, dj: int) -> tuple[NDArray, NDArray]:
    """Sobel derivative along ``(di, dj)``: central differences weighted 1-2-1 across it."""
    ci, cj = dj, di  # the perpendicular direction
    total = np.zeros_like(pos)
    ok = covered.copy()
    for k, weight in ((-1, 1.0), (0, 2.0), (1, 1.0)):
        fp = _shift(pos, di + k * ci, dj + k * cj, 0.0)
        bp = _shift(pos, -di + k * ci, -dj + k * cj, 0.0)
        ok &= _shift(covered, di + k * ci, dj + k * cj, False) & _shift(covered, -di + k * ci, -dj + k * cj, False)
        total += weight * (fp - bp)
    return total / 8.0, ok


def depth_to_normal_reference(depth: NDArray, projection: NDArray, *, mode: str = "one_sided"
                              ) -> NDArray[np.float32]:
    """numpy formulation of :func:`depth_to_normal`, the reference its kernel is tested against.

    Args:
        depth: ``(H, W, 1)`` linear view depth, ``+inf`` where empty.
        projection: ``(4, 4)`` the camera's view-to-clip matrix for this image's aspect.
        mode: ``"central"``, ``"one_sided"`` or ``"sobel"``.

    Returns:
        ``(H, W, 3) float32`` unit normals facing the eye, 0 where ``depth`` is empty.
    """
    if mode not in MODES:
        raise ParameterError(f"mode must be one of {', '.join(MODES)}, got {mode!r}", param="mode")
    pos, covered = unproject_depth(depth, projection)
    # Screen x runs right (+j); screen "up" is -i, so cross(d/dx, d/dup) faces the eye.
    if mode == "sobel":
        dx, okx = _sobel_differences(pos, covered, 0, 1)
        dy, oky = _sobel_differences(pos, covered, -1, 0)
        fx, fokx = _axis_differences(pos, covered, 0, 1, "one_sided")
        fy, foky = _axis_differences(pos, covered, -1, 0, "one_sided")
        full = okx & oky
        dx = np.where(full[..., None], dx, fx)
        dy = np.where(full[..., None], dy, fy)
        okx, oky = np.where(full, okx, fokx), np.where(full, oky, foky)
    else:
        dx, okx = _axis_differences(pos, covered, 0, 1, mode)
        dy, oky = _axis_differences(pos, covered, -1, 0, mode)
    n = np.cross(dx, dy)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    eye = -pos
    eye_len = np.linalg.norm(eye, axis=-1, keepdims=True)
    to_eye = np.divide(eye, eye_len, out=np.zeros_like(eye), where=eye_len > 0)
    to_eye[(eye_len[..., 0] == 0) & covered] = (0.0, 0.0, 1.0)  # a point at the eye: face the view axis
    good = (okx & oky & (length[..., 0] > 0))[..., None]
    n = np.where(good, np.divide(n, length, out=np.zeros_like(n), where=length > 0), to_eye)
    # Orient into the eye's half-space (grazing, noisy differences can come out reversed).
    n = np.where((np.sum(n * to_eye, axis=-1, keepdims=True) < 0.0), -n, n)
    n[~covered] = 0.0
    return n.astype(np.float32)


_CENTRAL, _ONE_SIDED, _SOBEL = 0, 1, 2


@njit(cache=True)
def _axis(pos, covered, i, j, di, dj, mode, out):  # pragma: no cover - compiled
    """One axis's difference at (i, j) into out[0:3]; returns whether one exists."""
    h, w = covered.shape
    fi, fj, bi, bj = i + di, j + dj, i - di, j - dj
    fwd_ok = 0 <= fi < h and 0 <= fj < w and covered[fi, fj]
    bwd_ok = 0 <= bi < h and 0 <= bj < w and covered[bi, bj]
    if not (fwd_ok or bwd_ok):
        return False
    take_fwd = fwd_ok
    if mode == _CENTRAL and fwd_ok and bwd_ok:
        for k in range(3):
            out[k] = 0.5 * ((pos[fi, fj, k] - pos[i, j, k]) + (pos[i, j, k] - pos[bi, bj, k]))
        return True
    if mode != _CENTRAL and fwd_ok and bwd_ok:  # the side whose depth changes less; ties: forward
        take_fwd = abs(pos[fi, fj, 2] - pos[i, j, 2]) <= abs(pos[i, j, 2] - pos[bi, bj, 2])
    for k in range(3):
        out[k] = pos[fi, fj, k] - pos[i, j, k] if take_fwd else pos[i, j, k] - pos[bi, bj, k]
    return True


@njit(cache=True)
def _sobel(pos, covered, i, j, di, dj, out):  # pragma: no cover - compiled
    """Sobel difference along (di, dj) into out[0:3] if the whole 3x3 is covered."""
    h, w = covered.shape
    ci, cj = dj, di
    for k in range(3):
        out[k] = 0.0
    for m in range(-1, 2):
        fi, fj = i + di + m * ci, j + dj + m * cj
        bi, bj = i - di + m * ci, j - dj + m * cj
        if not (0 <= fi < h and 0 <= fj < w and 0 <= bi < h and 0 <= bj < w and covered[fi, fj] and covered[bi, bj]):
            return False
        weight = 2.0 if m == 0 else 1.0
        for k in range(3):
            out[k] += weight * (pos[fi, fj, k] - pos[bi, bj, k])
    for k in range(3):
        out[k] /= 8.0
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _normals_kernel(r0, r1, pos, covered, mode, out):  # pragma: no cover - compiled
    h, w = covered.shape
    for i in range(r0, r1):
        dx = np.zeros(3)
        dy = np.zeros(3)
        for j in range(w):
            if not covered[i, j]:
                for k in range(3):
                    out[i, j, k] = 0.0
                continue
            ok = False
            if mode == _SOBEL:
                ok = _sobel(pos, covered, i, j, 0, 1, dx) and _sobel(pos, covered, i, j, -1, 0, dy)
            if ok:
                okx = oky = True
            else:
                m = _ONE_SIDED if mode == _SOBEL else mode
                okx = _axis(pos, covered, i, j, 0, 1, m, dx)
                oky = _axis(pos, covered, i, j, -1, 0, m, dy)
            # Screen x runs right (+j), "up" is -i: cross(d/dx, d/dup) faces the eye.
            nx = dx[1] * dy[2] - dx[2] * dy[1]
            ny = dx[2] * dy[0] - dx[0] * dy[2]
            nz = dx[0] * dy[1] - dx[1] * dy[0]
            length = np.sqrt(nx * nx + ny * ny + nz * nz)
            px, py, pz = pos[i, j, 0], pos[i, j, 1], pos[i, j, 2]
            el = np.sqrt(px * px + py * py + pz * pz)
            ex, ey, ez = 0.0, 0.0, 1.0  # a point at the eye faces the view axis
            if el > 0.0:
                ex, ey, ez = -px / el, -py / el, -pz / el
            if okx and oky and length > 0.0:
                nx, ny, nz = nx / length, ny / length, nz / length
            else:
                nx, ny, nz = ex, ey, ez
            if nx * ex + ny * ey + nz * ez < 0.0:  # noisy grazing differences can come out reversed
                nx, ny, nz = -nx, -ny, -nz
            out[i, j, 0] = nx
            out[i, j, 1] = ny
            out[i, j, 2] = nz


def depth_to_normal(depth: NDArray, projection: NDArray, *, mode: str = "one_sided") -> NDArray[np.float32]:
    """View-space unit normals from linear depth (see the module docstring).

    Args:
        depth: ``(H, W, 1)`` linear view depth, ``+inf`` where empty.
        projection: ``(4, 4)`` the camera's view-to-clip matrix for this image's aspect.
        mode: ``"central"``, ``"one_sided"`` or ``"sobel"``.

    Returns:
        ``(H, W, 3) float32`` unit normals facing the eye, 0 where ``depth`` is empty.
    """
    if mode not in MODES:
        raise ParameterError(f"mode must be one of {', '.join(MODES)}, got {mode!r}", param="mode")
    pos, covered = unproject_depth(depth, projection)
    out = np.empty(pos.shape, dtype=np.float32)
    for_blocks(_normals_kernel, pos.shape[0], np.ascontiguousarray(pos), np.ascontiguousarray(covered),
               MODES.index(mode), out, block=8)
    return out

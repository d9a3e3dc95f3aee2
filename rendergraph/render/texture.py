"""Texture sampling: trilinear filtering with wrap modes, level of detail, analytic uv derivatives.

The textures come decoded, with their mip pyramids, from :mod:`rendergraph.scene.textures`;
the functions here take any object with the attributes they read (``levels``, ``n_levels``,
``wrap`` and ``packed``, see :func:`pack_levels`), so nothing here imports a loader.

* **Addressing**: ``uv`` has its origin at the image's **bottom-left** (OBJ, and glTF after
  trimesh's flip); texel ``(row r, col c)`` of a ``h x w`` level has its centre at
  ``u = (c + 0.5) / w``, ``v = 1 - (r + 0.5) / h``.  Wrap modes per axis: ``"repeat"``,
  ``"clamp"`` (to the edge texel) and ``"mirror"`` (mirrored repeat), as glTF samplers.
* **Filtering**: bilinear within a level and linear between the two levels around the LOD
  (trilinear).  The LOD is OpenGL's isotropic ``log2(rho)`` with ``rho`` the longer of the
  pixel's two screen-axis footprints in texels, ``rho_x = |(du/dx * w, dv/dx * h)|``
  (:func:`texture_lod`), clamped to ``[0, levels - 1]``.  The uv derivatives are analytic per
  pixel (:func:`uv_footprint`): exact derivatives of the perspective-correct uv of the
  pixel's own triangle, so there is no finite-difference error and no bleeding across uv
  seams or silhouettes.

The sampling and footprint kernels are numba (rows split across threads); each has a plain
numpy reference here (:func:`sample_reference`, :func:`uv_footprint_reference`) that the tests
compare against exactly.  Normal mapping is in :mod:`rendergraph.render.normal_map`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from .parallel import for_blocks

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from rendergraph.scene.textures import Texture

__all__ = [
    "WRAP_MODES",
    "pack_levels",
    "sample",
    "sample_reference",
    "texture_lod",
    "uv_footprint",
    "uv_footprint_reference",
    "wrap_codes",
]

#: Wrap modes, in the order the kernels number them.
WRAP_MODES = ("repeat", "clamp", "mirror")


def wrap_codes(wrap: tuple[str, str]) -> NDArray[np.int64]:
    """``(2,) int64``: the kernels' numbers for a ``(u, v)`` pair of :data:`WRAP_MODES`."""
    return np.array([WRAP_MODES.index(w) for w in wrap], dtype=np.int64)


def pack_levels(levels: tuple[NDArray[np.float32], ...]) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """A mip pyramid in the layout the sampling kernel reads.

    Args:
        levels: ``(h_k, w_k, 3) float32`` each, level 0 first.

    Returns:
        ``data``: every level's texels, row-major, one after the other, ``(sum h_k w_k 3,)
        float32``, read-only (a view of ``levels[0]`` when there is one read-only level, else a
        copy); ``table``: ``(levels, 3) int64`` rows of (offset into ``data``, height, width).
    """
    table = np.zeros((len(levels), 3), dtype=np.int64)
    offset = 0
    for k, lvl in enumerate(levels):
        table[k] = (offset, lvl.shape[0], lvl.shape[1])
        offset += lvl.size
    if len(levels) == 1 and not levels[0].flags.writeable:
        data = np.ascontiguousarray(levels[0], dtype=np.float32).reshape(-1)
    else:
        data = np.concatenate([np.asarray(lvl, dtype=np.float32).reshape(-1) for lvl in levels])
    data.flags.writeable = False
    table.flags.writeable = False
    return data, table


# -- level of detail -------------------------------------------------------------------------


def texture_lod(duv: NDArray[np.float64], width: int, height: int) -> NDArray[np.float64]:
    """OpenGL's isotropic level of detail for a ``width x height`` texture.

    Args:
        duv: ``(H, W, 4)`` ``(du/dx, dv/dx, du/dy, dv/dy)`` per pixel (x right, y down).

    Returns:
        ``(H, W) float64`` ``log2(max(rho_x, rho_y))`` with ``rho_x = |(du/dx w, dv/dx h)|``,
        ``rho_y`` likewise; at least 0 (magnification uses level 0).  Zero footprints give 0.
    """
    d = np.asarray(duv, dtype=np.float64)
    rx = (d[..., 0] * width) ** 2 + (d[..., 1] * height) ** 2
    ry = (d[..., 2] * width) ** 2 + (d[..., 3] * height) ** 2
    rho2 = np.maximum(np.maximum(rx, ry), 1.0)  # rho < 1 is magnification: level 0
    return np.minimum(0.5 * np.log2(rho2), 1e6)


# -- sampling --------------------------------------------------------------------------------


@njit(cache=True)
def _wrap_index(i, n, mode):  # pragma: no cover - compiled
    if mode == 0:  # repeat
        return i % n  # numba follows Python: the result has the sign of n
    if mode == 1:  # clamp to edge
        return min(max(i, 0), n - 1)
    p = i % (2 * n)  # mirrored repeat: period 2n, second half reversed
    return p if p < n else 2 * n - 1 - p


@njit(cache=True)
def _bilinear_add(data, table, level, u, v, wrap_u, wrap_v, weight, acc):  # pragma: no cover - compiled
    """Bilinear sample of ``level`` at (u, v), all three channels; ``acc = acc + weight (s - acc)``."""
    off, h, w = table[level, 0], table[level, 1], table[level, 2]
    # Texel centres at (c + 0.5) / w; v runs up the image, rows down it.  Clamping the
    # coordinate keeps int64 conversion defined for absurd uv without changing any real sample.
    x = min(max(u * w - 0.5, -1e15), 1e15)
    y = min(max((1.0 - v) * h - 0.5, -1e15), 1e15)
    x0f = np.floor(x)
    y0f = np.floor(y)
    fx = x - x0f
    fy = y - y0f
    x0 = np.int64(x0f)
    y0 = np.int64(y0f)
    c0 = _wrap_index(x0, w, wrap_u)
    c1 = _wrap_index(x0 + 1, w, wrap_u)
    r0 = _wrap_index(y0, h, wrap_v)
    r1 = _wrap_index(y0 + 1, h, wrap_v)
    i00 = off + (r0 * w + c0) * 3
    i01 = off + (r0 * w + c1) * 3
    i10 = off + (r1 * w + c0) * 3
    i11 = off + (r1 * w + c1) * 3
    for k in range(3):
        a = np.float64(data[i00 + k])
        b = np.float64(data[i01 + k])
        c = np.float64(data[i10 + k])
        d = np.float64(data[i11 + k])
        # a + t (b - a): exact for equal endpoints, so a constant texture samples as that constant.
        top = a + fx * (b - a)
        bottom = c + fx * (d - c)
        s = top + fy * (bottom - top)
        if weight == 1.0:
            acc[k] = s
        else:
            acc[k] = acc[k] + weight * (s - acc[k])


@njit(cache=True, nogil=True, error_model="numpy")
def _sample_kernel(r0, r1, uv, lod, duv, from_duv, select, which, data, table, wrap,
                   out):  # pragma: no cover - compiled
    h, w = uv.shape[0], uv.shape[1]
    n_levels = table.shape[0]
    tw, th = np.float64(table[0, 2]), np.float64(table[0, 1])
    for i in range(r0, r1):
        acc = np.zeros(3)
        for j in range(w):
            if select.shape[0] > 0 and select[i, j] != which:
                continue
            u, v = uv[i, j, 0], uv[i, j, 1]
            if from_duv:  # texture_lod, per pixel
                ax, ay = duv[i, j, 0] * tw, duv[i, j, 1] * th
                bx, by = duv[i, j, 2] * tw, duv[i, j, 3] * th
                rho2 = max(max(ax * ax + ay * ay, bx * bx + by * by), 1.0)
                lam = min(0.5 * np.log2(rho2), 1e6)
            else:
                lam = lod[i, j]
            lam = min(max(lam, 0.0), n_levels - 1.0)
            l0 = np.int64(np.floor(lam))
            f = lam - l0
            _bilinear_add(data, table, l0, u, v, wrap[0], wrap[1], 1.0, acc)
            if f > 0.0:
                _bilinear_add(data, table, l0 + 1, u, v, wrap[0], wrap[1], f, acc)
            for k in range(3):
                out[i, j, k] = acc[k]


def sample(texture: Texture, uv: ArrayLike, lod: ArrayLike | None = None, *, duv: ArrayLike | None = None,
           select: NDArray | None = None, which: int = 0, out: NDArray[np.float32] | None = None
           ) -> NDArray[np.float32]:
    """Trilinear, wrapped samples of ``texture`` (numba, rows split across threads).

    Args:
        texture: what to sample (a :class:`~rendergraph.scene.textures.Texture`, or anything
            with its ``packed`` and ``wrap``).
        uv: ``(H, W, 2)`` texture coordinates, bottom-left origin (float64 is used).
        lod: ``(H, W)`` level of detail (:func:`texture_lod`); clamped to ``[0, levels - 1]``.
        duv: instead of ``lod``, the ``(H, W, 4)`` uv derivatives (:func:`uv_footprint`); the
            kernel then evaluates :func:`texture_lod` per sampled pixel.
        select: optional ``(H, W)`` integer map; only pixels where ``select == which`` are
            sampled, the rest of ``out`` is left as it was.
        out: ``(H, W, 3) float32`` to write into; a new zero buffer by default.

    Returns:
        ``out``: per channel, bilinear at ``floor(lod)`` blended linearly with bilinear at
        ``floor(lod) + 1`` by the fractional part, computed in float64.
    """
    uv_a = np.ascontiguousarray(uv, dtype=np.float64)
    if uv_a.ndim != 3 or uv_a.shape[2] != 2:
        raise ValueError(f"uv must be (H, W, 2), got {uv_a.shape}")
    h, w = uv_a.shape[:2]
    if (lod is None) == (duv is None):
        raise ValueError("give exactly one of lod and duv")
    lod_a = np.zeros((1, 1)) if lod is None else np.ascontiguousarray(lod, dtype=np.float64)
    duv_a = np.zeros((1, 1, 4)) if duv is None else np.ascontiguousarray(duv, dtype=np.float64)
    if (lod is not None and lod_a.shape != (h, w)) or (duv is not None and duv_a.shape != (h, w, 4)):
        raise ValueError(f"lod must be (H, W) and duv (H, W, 4) for uv {uv_a.shape}")
    if out is None:
        out = np.zeros((h, w, 3), dtype=np.float32)
    sel = np.zeros((0, 0), dtype=np.int32) if select is None else np.ascontiguousarray(select, dtype=np.int32)
    data, table = texture.packed
    for_blocks(_sample_kernel, h, uv_a, lod_a, duv_a, duv is not None, sel, int(which), data, table,
               wrap_codes(texture.wrap), out, block=8)
    return out


def _wrap_reference(i: NDArray[np.int64], n: int, mode: str) -> NDArray[np.int64]:
    if mode == "repeat":
        return np.mod(i, n)
    if mode == "clamp":
        return np.clip(i, 0, n - 1)
    p = np.mod(i, 2 * n)
    return np.where(p < n, p, 2 * n - 1 - p)


def _bilinear_reference(level: NDArray[np.float32], u: NDArray[np.float64], v: NDArray[np.float64],
                        wrap: tuple[str, str]) -> NDArray[np.float64]:
    h, w = level.shape[:2]
    x = np.clip(u * w - 0.5, -1e15, 1e15)
    y = np.clip((1.0 - v) * h - 0.5, -1e15, 1e15)
    x0f, y0f = np.floor(x), np.floor(y)
    fx, fy = (x - x0f)[..., None], (y - y0f)[..., None]
    x0, y0 = x0f.astype(np.int64), y0f.astype(np.int64)
    c0, c1 = _wrap_reference(x0, w, wrap[0]), _wrap_reference(x0 + 1, w, wrap[0])
    r0, r1 = _wrap_reference(y0, h, wrap[1]), _wrap_reference(y0 + 1, h, wrap[1])
    lv = level.astype(np.float64)
    a, b, c, d = lv[r0, c0], lv[r0, c1], lv[r1, c0], lv[r1, c1]
    top = a + fx * (b - a)
    bottom = c + fx * (d - c)
    return top + fy * (bottom - top)


def sample_reference(texture: Texture, uv: ArrayLike, lod: ArrayLike) -> NDArray[np.float32]:
    """Plain numpy formulation of :func:`sample` (every pixel), the reference it is tested against."""
    uv_a = np.asarray(uv, dtype=np.float64)
    lam = np.clip(np.asarray(lod, dtype=np.float64), 0.0, texture.n_levels - 1.0)
    l0 = np.floor(lam).astype(np.int64)
    f = (lam - l0)[..., None]
    out = np.zeros(uv_a.shape[:-1] + (3,))
    for level in np.unique(l0):
        m = l0 == level
        u, v = uv_a[m][:, 0], uv_a[m][:, 1]
        s = _bilinear_reference(texture.levels[level], u, v, texture.wrap)
        if level + 1 < texture.n_levels:
            fm = f[m]
            s1 = _bilinear_reference(texture.levels[level + 1], u, v, texture.wrap)
            s = np.where(fm > 0.0, s + fm * (s1 - s), s)
        out[m] = s
    return out.astype(np.float32)


# -- analytic uv derivatives -----------------------------------------------------------------


@njit(cache=True, nogil=True, error_model="numpy")
def _footprint_kernel(r0, r1, face_id, bary, faces, uv, clip, face_select, sx, sy, out_uv, out_d):  # pragma: no cover
    h, w = face_id.shape
    for i in range(r0, r1):
        for j in range(w):
            f = face_id[i, j]
            if f < 0 or not face_select[f]:
                for k in range(2):
                    out_uv[i, j, k] = 0.0
                for k in range(4):
                    out_d[i, j, k] = 0.0
                continue
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            b0, b1, b2 = np.float64(bary[i, j, 0]), np.float64(bary[i, j, 1]), np.float64(bary[i, j, 2])
            u = b0 * uv[a, 0] + b1 * uv[b, 0] + b2 * uv[c, 0]
            v = b0 * uv[a, 1] + b1 * uv[b, 1] + b2 * uv[c, 1]
            out_uv[i, j, 0] = u
            out_uv[i, j, 1] = v
            # Rows of M = [X; Y; W] (columns are the corners' clip x, y, w).  M^-1 has columns
            # (Y x W, W x X, X x Y) / det; its first two give d(bary / w)/d(ndc x, ndc y).
            x0, x1, x2 = clip[a, 0], clip[b, 0], clip[c, 0]
            y0, y1, y2 = clip[a, 1], clip[b, 1], clip[c, 1]
            w0, w1, w2 = clip[a, 3], clip[b, 3], clip[c, 3]
            gx0, gx1, gx2 = y1 * w2 - y2 * w1, y2 * w0 - y0 * w2, y0 * w1 - y1 * w0  # Y x W
            gy0, gy1, gy2 = w1 * x2 - w2 * x1, w2 * x0 - w0 * x2, w0 * x1 - w1 * x0  # W x X
            det = x0 * gx0 + x1 * gx1 + x2 * gx2
            wp = b0 * w0 + b1 * w1 + b2 * w2  # the pixel's clip w (perspective-correct)
            if det == 0.0 or not np.isfinite(det):
                for k in range(4):
                    out_d[i, j, k] = 0.0
                continue
            s = wp / det
            # du/dndc = w * sum_k g_k (u_k - u); then ndc -> pixels (y down).
            dudx = s * (gx0 * (uv[a, 0] - u) + gx1 * (uv[b, 0] - u) + gx2 * (uv[c, 0] - u)) * sx
            dvdx = s * (gx0 * (uv[a, 1] - v) + gx1 * (uv[b, 1] - v) + gx2 * (uv[c, 1] - v)) * sx
            dudy = s * (gy0 * (uv[a, 0] - u) + gy1 * (uv[b, 0] - u) + gy2 * (uv[c, 0] - u)) * sy
            dvdy = s * (gy0 * (uv[a, 1] - v) + gy1 * (uv[b, 1] - v) + gy2 * (uv[c, 1] - v)) * sy
            if not (np.isfinite(dudx) and np.isfinite(dvdx) and np.isfinite(dudy) and np.isfinite(dvdy)):
                dudx, dvdx, dudy, dvdy = 0.0, 0.0, 0.0, 0.0
            out_d[i, j, 0] = dudx
            out_d[i, j, 1] = dvdx
            out_d[i, j, 2] = dudy
            out_d[i, j, 3] = dvdy


def uv_footprint(face_id: NDArray, bary: NDArray, faces: NDArray, uv: ArrayLike, clip: ArrayLike, width: int,
                 height: int, *, face_select: NDArray | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-pixel uv and its exact screen-space derivatives.

    Args:
        face_id, bary: the rasterizer's ``(H, W)`` and ``(H, W, 3)`` result.
        faces: ``(F, 3)`` the rasterized faces.
        uv: ``(V, 2)`` per-vertex texture coordinates.
        clip: ``(V, 4)`` the clip-space positions that were rasterized.
        width, height: the image size (NDC to pixel scale).
        face_select: ``(F,) bool``; pixels of other faces get zeros.  Default: all faces.

    Returns:
        ``(uv, duv)``: ``(H, W, 2) float64`` perspective-correct uv and ``(H, W, 4) float64``
        ``(du/dx, dv/dx, du/dy, dv/dy)`` in uv units per pixel, x right and y down; zeros
        where empty or unselected.

    The derivatives are those of the triangle's own rational uv(x, y) (homogeneous
    rasterization, Olano and Greer 1997): with ``M`` the 3x3 matrix of the corners' clip
    ``(x, y, w)`` as columns, ``bary / w = M^-1 (x_ndc, y_ndc, 1)``, so
    ``du/dx_ndc = w * sum_k (M^-1)[k, 0] (u_k - u)``; valid also for triangles clipped by the
    near plane.  Triangles whose plane passes through the eye (``det M = 0``) get zeros.
    """
    fid = np.ascontiguousarray(face_id, dtype=np.int32)
    h, w = fid.shape
    f = np.ascontiguousarray(faces, dtype=np.int64)
    sel = np.ones(len(f), dtype=np.bool_) if face_select is None else np.ascontiguousarray(face_select, dtype=np.bool_)
    out_uv = np.empty((h, w, 2))
    out_d = np.empty((h, w, 4))
    for_blocks(_footprint_kernel, h, fid, np.ascontiguousarray(bary, dtype=np.float32), f,
               np.ascontiguousarray(uv, dtype=np.float64), np.ascontiguousarray(clip, dtype=np.float64), sel,
               2.0 / width, -2.0 / height, out_uv, out_d, block=8)
    return out_uv, out_d


def uv_footprint_reference(face_id: NDArray, bary: NDArray, faces: NDArray, uv: ArrayLike, clip: ArrayLike,
                           width: int, height: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """numpy formulation of :func:`uv_footprint` (all faces selected), by explicit matrix inverse."""
    fid = np.asarray(face_id)
    h, w = fid.shape
    out_uv, out_d = np.zeros((h, w, 2)), np.zeros((h, w, 4))
    covered = fid >= 0
    corners = np.asarray(faces)[fid[covered]]  # (n, 3)
    b = np.asarray(bary, dtype=np.float64)[covered]  # (n, 3)
    uvc = np.asarray(uv, dtype=np.float64)[corners]  # (n, 3, 2)
    c = np.asarray(clip, dtype=np.float64)[corners]  # (n, 3, 4)
    m = np.stack([c[..., 0], c[..., 1], c[..., 3]], axis=1)  # rows X, Y, W; columns corners
    g = np.linalg.inv(m)  # (n, 3, 3); g[:, k, 0] = d(b_k / w)/dx_ndc
    p_uv = np.einsum("nk,nkc->nc", b, uvc)
    wp = np.einsum("nk,nk->n", b, c[..., 3])
    diff = uvc - p_uv[:, None, :]  # (n, 3, 2)
    ddx = wp[:, None] * np.einsum("nk,nkc->nc", g[:, :, 0], diff) * (2.0 / width)
    ddy = wp[:, None] * np.einsum("nk,nkc->nc", g[:, :, 1], diff) * (-2.0 / height)
    out_uv[covered] = p_uv
    out_d[covered] = np.concatenate([ddx, ddy], axis=1)
    return out_uv, out_d

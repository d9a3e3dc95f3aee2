"""Triangle scan conversion shared by every raster pass: ``rasterize`` and ``interpolate``.

Pipeline (``docs/rasterizer.md`` gives the reasoning and the measured precision):

1. **Vertex stage** (numba, per vertex): outcode each clip-space vertex against the near
   plane and a guard band; divide the ones inside by w, map them to screen space and
   snap x, y to a 1/4096-pixel grid (int64).
2. **Clipping** (numpy, only the triangles that need it): Sutherland-Hodgman in
   homogeneous coordinates, before the divide.  Each clipped polygon is fanned into
   pieces that remember their original face and their corners' barycentrics w.r.t. it.
3. **Triangle setup** (numba): cull by the sign of the snapped screen-space area, drop
   degenerate triangles and those that contain no pixel centre, keep the row range.
4. **Visibility** (numba, the live triangles binned by blocks of image rows, blocks taken
   by threads): exact integer edge functions with the top-left fill rule; NDC-z plane
   evaluated in float64 on the unsnapped positions; far-plane discard; depth test.
5. **Resolve** (numba, per block right after it is drawn, per pixel): perspective-correct
   barycentrics of the winner, mapped back to the original face.

:func:`rasterize_depth` runs stages 1-4 only and keeps the nearest depth (shadow maps).

Spaces follow :mod:`rendergraph.render.transforms`: OpenGL clip space and NDC; screen space has
its origin top-left, y down, pixel centres at +0.5.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...errors import ParameterError
from . import kernels
from .clip import clip_triangles, guard_planes

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

MAX_SIZE = 1 << 16
"""Largest accepted image width or height, in pixels."""
GUARD_PX = 1 << 17
"""Half-width of the guard band in pixels.  Snapped coordinates then stay within
+-2**17 px = 2**29 sub-pixel units (a clamp at 1.5x that absorbs rounding past a guard
plane), which keeps the int64 edge functions below 2**62.2."""
_CLAMP_PX = 1.5 * GUARD_PX

_CULL = {"none": kernels.CULL_NONE, "back": kernels.CULL_BACK, "front": kernels.CULL_FRONT}


@dataclass(frozen=True)
class Fragments:
    """Per-pixel result of rasterizing one triangle list. H rows, W columns, row 0 at top.

    Attributes:
        face_id: ``(H, W) int32`` index into ``faces`` of the nearest covering triangle,
            ``-1`` where empty.
        bary: ``(H, W, 3) float32`` perspective-correct barycentrics w.r.t.
            ``faces[face_id]``'s three vertices (they sum to 1), ``0`` where empty.
            Always w.r.t. the original face, also where it was clipped.
        ndc_z: ``(H, W) float64`` NDC depth of the nearest fragment, in ``[-1, 1]``,
            ``+inf`` where empty.
        overdraw: ``(H, W) int32`` number of fragments that survived clipping, culling,
            the fill rule and the far plane (before the depth test); ``None`` unless
            requested.
    """

    face_id: np.ndarray
    bary: np.ndarray
    ndc_z: np.ndarray
    overdraw: np.ndarray | None = None


def rasterize(
    clip: ArrayLike,
    faces: ArrayLike,
    width: int,
    height: int,
    *,
    cull: str = "back",
    overdraw: bool = False,
    barycentrics: bool = True,
    window: tuple[int, int, int, int] | None = None,
) -> Fragments:
    """Rasterize a triangle list given in clip space.

    Args:
        clip: ``(V, 4) float64`` clip-space positions (``p_clip = P @ V @ M @ p``), finite.
        faces: ``(F, 3)`` integer vertex indices into ``clip``.
        width, height: image size in pixels, each in ``[1, 65536]``.
        cull: ``"none"``, ``"back"`` or ``"front"``.  Front faces are counter-clockwise in
            NDC (y up), as in OpenGL.
        overdraw: also count the fragments per pixel (see :class:`Fragments`).
        barycentrics: resolve the winners' barycentrics; depth-only passes (shadow maps)
            pass ``False`` and get a ``(0, 0, 3)`` ``bary``, saving its memory and time.
        window: ``(x0, y0, w, h)``: rasterize only these pixels of the ``width`` x
            ``height`` image (a screen tile), each exactly as the whole image has it --
            ``rasterize(..., window=(x0, y0, w, h)).face_id`` equals
            ``rasterize(...).face_id[y0:y0 + h, x0:x0 + w]`` bit for bit, and so do ``bary``,
            ``ndc_z`` and ``overdraw``.  The viewport, the guard band and the snapping are
            the whole image's.

    Returns:
        :class:`Fragments` of shape ``(height, width)``, or ``(h, w)`` with a window.

    Triangles are clipped against the near plane (``z + w >= 0``) before the divide;
    fragments beyond the far plane (NDC z > 1) are discarded.  Works for perspective and
    orthographic projections alike.  Degenerate triangles cover nothing.  Sample points
    are the pixel centres; a centre on an edge shared by two triangles belongs to exactly
    one of them (top-left rule).  Ties in depth go to the lower face index.
    """
    window = _check_window(window, width, height)
    work = _prepare(clip, faces, width, height, cull, window)
    zbuf, face_id, bary, odraw = kernels.raster(*work, overdraw, None, None, barycentrics, window)
    return Fragments(face_id=face_id, bary=bary, ndc_z=zbuf, overdraw=odraw if overdraw else None)


def rasterize_depth(clip: ArrayLike, faces: ArrayLike, width: int, height: int, projection: ArrayLike, *,
                    cull: str = "back") -> np.ndarray:
    """The nearest surface's linear depth per pixel: :func:`rasterize` for depth-only passes.

    Args:
        clip, faces, width, height, cull: as :func:`rasterize`.
        projection: ``(4, 4)`` the view-to-clip matrix that made ``clip`` (OpenGL
            orthographic or perspective): its z row turns NDC z back into view depth.

    Returns:
        ``(height, width) float32`` linear depth ``-z_view`` of the fragment :func:`rasterize`
        would keep, clamped to >= 0; ``+inf`` where empty.  Equal to converting
        ``rasterize(...).ndc_z`` with the inverse of the projection's z row in float64, but
        without writing face ids, barycentrics or a full-size float64 depth buffer.
    """
    pm = np.asarray(projection, dtype=np.float64)
    work = _prepare(clip, faces, width, height, cull)
    live, live_rows, faces_a, pieces, _, _, XY, SF, w, h = work
    return kernels.raster_depth(live, live_rows, faces_a, pieces, XY, SF, w, h, float(pm[2, 2]), float(pm[2, 3]),
                                bool(pm[3, 2] == 0.0))


def _check_window(window: tuple[int, int, int, int] | None, width: int, height: int) -> tuple[int, int, int, int] | None:
    """``window`` as four ints inside the image, or a :class:`ParameterError`."""
    if window is None:
        return None
    try:
        x0, y0, w, h = (int(v) for v in window)
    except (TypeError, ValueError):
        raise ParameterError(f"window must be (x0, y0, width, height), got {window!r}", param="window") from None
    if not (0 <= x0 and 0 <= y0 and w >= 1 and h >= 1 and x0 + w <= width and y0 + h <= height):
        raise ParameterError(f"window {(x0, y0, w, h)} is not inside the {width}x{height} image",
                             param="window", hint="x0 + w <= width and y0 + h <= height, w and h >= 1")
    return x0, y0, w, h


def _prepare(clip: ArrayLike, faces: ArrayLike, width: int, height: int, cull: str,
             window: tuple[int, int, int, int] | None = None) -> tuple:
    """Stages 1-3 and the clipping: the live working triangles and everything the visibility
    kernels read, ``(live, live_rows, faces, pieces, piece_src, piece_bary, XY, SF, width, height)``."""
    clip_a, faces_a = _check_mesh(clip, faces)
    width, height = _check_size(width, "width"), _check_size(height, "height")
    if cull not in _CULL:
        raise ParameterError(f"cull must be one of 'none', 'back', 'front', got {cull!r}", param="cull")

    n_vert = clip_a.shape[0]
    gx = 2.0 * GUARD_PX / width - 1.0
    gy = 2.0 * GUARD_PX / height - 1.0
    code, XY, SF, n_bad = kernels.vertex_stage(clip_a, width, height, gx, gy, _CLAMP_PX, True)
    if n_bad:
        first = int(np.nonzero(~np.isfinite(clip_a).all(axis=1))[0][0])
        raise ParameterError(f"clip has {n_bad} vertices with non-finite coordinates (first: {first})", param="clip")
    cull_code = _CULL[cull]
    rows_f, state = kernels.triangle_setup(faces_a, code, XY, width, height, cull_code, window)

    pieces = np.zeros((0, 3), dtype=np.int64)
    piece_src = np.zeros(0, dtype=np.int64)
    piece_bary = np.zeros((0, 3, 3))
    to_clip = np.flatnonzero(state == kernels.STATE_CLIP)
    if to_clip.size:
        new_clip, new_bary, local, row = clip_triangles(clip_a, faces_a[to_clip], guard_planes(gx, gy))
        # The same projection as the original vertices: a corner shared by a clipped and
        # an unclipped triangle lands on the same grid point in both.
        n_code, n_XY, n_SF, _ = kernels.vertex_stage(new_clip, width, height, gx, gy, _CLAMP_PX, False)
        # The guard planes leave only w >= 0; a corner at w == 0 (or so close that 1 / w
        # overflows; x = y = 0 then too) has no projection: drop its whole triangle.
        bad = row[(n_code[local] != 0).any(axis=1)]
        keep = ~np.isin(row, bad)
        local, row = local[keep], row[keep]
        pieces = local + n_vert
        piece_src = to_clip[row]
        piece_bary = new_bary[local]
        code = np.concatenate([code, n_code])
        XY = np.concatenate([XY, n_XY])
        SF = np.concatenate([SF, n_SF])
        rows_p, _ = kernels.triangle_setup(pieces, code, XY, width, height, cull_code, window)
    else:
        rows_p = np.zeros((0, 2), dtype=np.int32)

    live, live_rows = kernels.live_triangles(rows_f, rows_p)
    return live, live_rows, faces_a, pieces, piece_src, piece_bary, XY, SF, width, height


def interpolate(attr: ArrayLike, faces: ArrayLike, frags: Fragments, *, fill: float = 0.0) -> np.ndarray:
    """Interpolate a per-vertex attribute at every covered pixel, perspective-correctly.

    Args:
        attr: ``(V, C)`` per-vertex attribute (any space; interpolated as given).
        faces: ``(F, 3)`` the faces that were passed to :func:`rasterize`.
        frags: its result.
        fill: value of empty pixels.

    Returns:
        ``(H, W, C) float32``: ``sum_k bary_k * attr[faces[face_id, k]]``, computed in
        float64; ``fill`` where no triangle covers the pixel.  One parallel gather over
        the pixels (numba), several times faster than numpy fancy indexing.
    """
    a = np.ascontiguousarray(attr, dtype=np.float64)
    if a.ndim != 2:
        raise ParameterError(f"attr must be (V, C) per-vertex values, got shape {a.shape}", param="attr")
    f = _check_faces(faces, a.shape[0])
    face_id = np.ascontiguousarray(frags.face_id, dtype=np.int32)
    bary = np.ascontiguousarray(frags.bary, dtype=np.float32)
    if face_id.size and face_id.max() >= len(f):
        raise ParameterError(
            f"frags refer to face {face_id.max()} but faces has {len(f)} rows: pass the faces that were rasterized",
            param="faces",
        )
    return kernels.interpolate_attribute(face_id, bary, f, a, float(fill))


def _check_size(n: int, name: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_SIZE:
        raise ParameterError(f"{name} must be an integer in [1, {MAX_SIZE}], got {n!r}", param=name)
    return int(n)


def _check_mesh(clip: ArrayLike, faces: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    c = np.ascontiguousarray(clip, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 4:
        raise ParameterError(f"clip must be (V, 4) clip-space positions, got shape {c.shape}", param="clip")
    return c, _check_faces(faces, c.shape[0])


def _check_faces(faces: ArrayLike, n_vert: int) -> NDArray[np.int64]:
    f = np.asarray(faces)
    if f.size == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or not (f.dtype.kind in "iu"):
        raise ParameterError(f"faces must be (F, 3) integer vertex indices, got {f.dtype} {f.shape}", param="faces")
    f = np.ascontiguousarray(f, dtype=np.int64)
    if f.size and (f.min() < 0 or f.max() >= n_vert):
        raise ParameterError(
            f"faces index vertices in [{f.min()}, {f.max()}] but there are {n_vert} vertices", param="faces"
        )
    return f

"""Homogeneous clipping of triangles against the near plane and a guard band, in numpy.

Clipping happens in clip space, before the perspective divide, so a vertex behind the
camera is never projected and a triangle crossing the near plane is never inverted.

Planes are 4-vectors ``c`` with a point ``p`` (clip space, ``(x, y, z, w)``) inside when
``c . p >= 0``:

* the near plane ``z + w >= 0`` (OpenGL: NDC z >= -1);
* a *guard band* ``|x| <= gx * w``, ``|y| <= gy * w``, far outside the image.  It is not
  needed for correctness of coverage -- pixels outside the image are never visited -- but
  it bounds the snapped integer coordinates so the int64 edge functions cannot overflow
  (see ``kernels.py``).  Vertices a hair in front of the near plane of a wide scene (a
  ground plane with a tiny near distance) would otherwise project millions of pixels
  away.  Together the four guard planes also imply ``w >= 0``.

Only the few triangles that have a vertex outside some plane are clipped; everything
else passes through untouched.
"""

from __future__ import annotations

import numpy as np
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import NDArray

NEAR_PLANE = np.array([0.0, 0.0, 1.0, 1.0])


def guard_planes(gx: float, gy: float) -> NDArray[np.float64]:
    """``(4, 4) float64`` guard-band planes ``gx w - x, gx w + x, gy w - y, gy w + y >= 0``."""
    return np.array(
        [[-1.0, 0.0, 0.0, gx], [1.0, 0.0, 0.0, gx], [0.0, -1.0, 0.0, gy], [0.0, 1.0, 0.0, gy]]
    )


def clip_polygons(
    poly: NDArray[np.float64], count: NDArray[np.int64], plane: NDArray[np.float64], *, on_near: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Clip convex polygons against one plane (Sutherland-Hodgman, vectorized over polygons).

    Args:
        poly: ``(K, M, 7) float64`` polygons; each vertex is clip-space ``(x, y, z, w)``
            followed by its barycentrics w.r.t. the original triangle.  Only the first
            ``count[k]`` vertices of polygon ``k`` are used; order is the winding.
        count: ``(K,) int64`` vertex counts (0 for an empty polygon).
        plane: ``(4,) float64`` plane, inside where ``plane . p >= 0``.
        on_near: the plane is the near plane; new vertices then get ``z = -w`` exactly, so
            their NDC z is exactly -1 rather than a rounding error either side of it.

    Returns:
        ``(K, M + 1, 7)`` polygons and their ``(K,)`` counts; winding is kept.  A polygon
        entirely outside has count 0.

    An edge's intersection is always computed from its inside vertex towards its outside
    one, never from the polygon's traversal direction, so two triangles sharing an edge
    produce bit-identical new vertices and stay watertight.
    """
    k_n, m, dim = poly.shape
    out = np.zeros((k_n, m + 1, dim))
    out_n = np.zeros(k_n, dtype=np.int64)
    if k_n == 0:
        return out, out_n
    rows = np.arange(k_n)
    # Elementwise in a fixed order, not a BLAS dot: a vertex shared by two polygons must
    # get the same distance wherever it sits in the batch, or shared edges could crack.
    dist = poly[:, :, 0] * plane[0] + poly[:, :, 1] * plane[1] + poly[:, :, 2] * plane[2] + poly[:, :, 3] * plane[3]
    for i in range(int(count.max())):
        valid = i < count
        j = np.where(i + 1 < count, i + 1, 0)
        p, q = poly[:, i], poly[rows, j]
        dp, dq = dist[:, i], dist[rows, j]
        p_in = dp >= 0.0
        keep = valid & p_in
        out[rows[keep], out_n[keep]] = p[keep]
        out_n += keep
        cross = valid & (p_in != (dq >= 0.0))
        if cross.any():
            a = np.where(p_in[cross, None], p[cross], q[cross])  # inside end
            b = np.where(p_in[cross, None], q[cross], p[cross])  # outside end
            da = np.where(p_in[cross], dp[cross], dq[cross])
            db = np.where(p_in[cross], dq[cross], dp[cross])
            # da >= 0 > db, so the denominator is positive: no division by zero.
            s = da / (da - db)
            x = a + s[:, None] * (b - a)
            if on_near:
                x[:, 2] = -x[:, 3]
            out[rows[cross], out_n[cross]] = x
            out_n += cross
    return out, out_n


def clip_triangles(
    clip: NDArray[np.float64], tris: NDArray[np.int64], planes: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Clip triangles against the near plane, then against ``planes``, and re-triangulate.

    Args:
        clip: ``(V, 4) float64`` clip-space vertex positions.
        tris: ``(K, 3) int64`` vertex indices of the triangles to clip.
        planes: ``(Q, 4)`` further planes to clip against after the near plane.

    Returns:
        new_clip: ``(N, 4) float64`` clip-space positions of the new vertices.
        new_bary: ``(N, 3) float64`` each new vertex's barycentrics w.r.t. its original face.
        pieces: ``(P, 3) int64`` fan triangles indexing ``new_clip`` (same winding as the
            original face); each clipped polygon of n vertices gives n - 2 pieces.
        piece_face: ``(P,) int64`` row of ``tris`` each piece comes from.
    """
    k_n = tris.shape[0]
    poly = np.zeros((k_n, 3, 7))
    poly[:, :, :4] = clip[tris]
    poly[:, :, 4:] = np.eye(3)
    count = np.full(k_n, 3, dtype=np.int64)
    poly, count = clip_polygons(poly, count, NEAR_PLANE, on_near=True)
    for plane in planes:
        poly, count = clip_polygons(poly, count, plane)
    # Pack the surviving vertices and fan-triangulate each polygon from its vertex 0.
    slot = np.arange(poly.shape[1])
    alive = slot[None, :] < count[:, None]
    start = np.cumsum(count) - count  # first packed vertex of each polygon
    new = poly[alive]
    pieces, piece_face = [], []
    for i in range(1, poly.shape[1] - 1):
        has = count > i + 1
        base = start[has]
        pieces.append(np.stack([base, base + i, base + i + 1], axis=1))
        piece_face.append(np.nonzero(has)[0])
    if pieces:
        tri = np.concatenate(pieces).reshape(-1, 3)
        src = np.concatenate(piece_face)
    else:
        tri = np.zeros((0, 3), dtype=np.int64)
        src = np.zeros(0, dtype=np.int64)
    return new[:, :4].copy(), new[:, 4:].copy(), tri.astype(np.int64), src.astype(np.int64)

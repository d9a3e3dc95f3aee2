"""Per-pixel gathers after rasterization, as parallel numba kernels.

Resolving a G-buffer is a gather: for every covered pixel, look up its face's three
vertices and blend their attributes with the pixel's barycentrics.  numpy's fancy indexing
does this in several passes over temporaries (about 25 ms per attribute at 512x512);
these kernels do it in one pass, rows split across threads.  Each has an exact numpy
reference test (``tests/test_gather.py``).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from .kernels import (
    interpolate_attribute,  # the rasterizer's own gather: one kernel serves both
)
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def interpolate_fast(attr: ArrayLike, faces: NDArray, face_id: NDArray, bary: NDArray, *,
                     fill: float = 0.0) -> NDArray[np.float32]:
    """``sum_k bary_k * attr[faces[face_id, k]]`` per pixel (:func:`rendergraph.render.raster.interpolate`
    for callers that hold ``face_id`` and ``bary`` rather than a ``Fragments``).

    Args:
        attr: ``(V, C)`` per-vertex values (computed in float64).
        faces: ``(F, 3)`` integer vertex indices.
        face_id: ``(H, W) int32``, -1 where empty.
        bary: ``(H, W, 3) float32`` barycentrics w.r.t. the face's vertices.
        fill: value of empty pixels.

    Returns:
        ``(H, W, C) float32``.
    """
    return interpolate_attribute(face_id, np.ascontiguousarray(bary, dtype=np.float32),
                                 np.ascontiguousarray(faces, dtype=np.int64),
                                 np.ascontiguousarray(attr, dtype=np.float64), float(fill))


@njit(cache=True, parallel=True)
def _per_face(face_id, face_index, table, fill, out):  # pragma: no cover - compiled
    h, w = face_id.shape
    c = table.shape[1]
    for i in prange(h):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                for k in range(c):
                    out[i, j, k] = fill
            else:
                m = face_index[f]
                for k in range(c):
                    out[i, j, k] = table[m, k]


def gather_per_face(face_id: NDArray, face_index: ArrayLike, table: ArrayLike, *, fill: float = 0.0,
                    dtype: type = np.float32) -> NDArray:
    """``table[face_index[face_id]]`` per pixel, ``fill`` where empty.

    Args:
        face_id: ``(H, W) int32``, -1 where empty.
        face_index: ``(F,)`` integer row of ``table`` for each face (e.g. its material).
        table: ``(M, C)`` values.
        dtype: output dtype (``float32`` or ``int32``).

    Returns:
        ``(H, W, C)`` of ``dtype``.
    """
    t = np.ascontiguousarray(table, dtype=np.float64 if dtype == np.float32 else np.int64)
    if t.ndim == 1:
        t = t[:, None]
    h, w = face_id.shape
    out = np.empty((h, w, t.shape[1]), dtype=dtype)
    _per_face(face_id, np.ascontiguousarray(face_index, dtype=np.int64), t,
              fill if dtype == np.float32 else int(fill), out)
    return out


@njit(cache=True, parallel=True)
def _normals(face_id, bary, faces, normals, positions, two_sided, out_n, out_p):  # pragma: no cover - compiled
    h, w = face_id.shape
    for i in prange(h):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                for k in range(3):
                    out_n[i, j, k] = 0.0
                    out_p[i, j, k] = 0.0
                continue
            a, b, d = faces[f, 0], faces[f, 1], faces[f, 2]
            b0, b1, b2 = np.float64(bary[i, j, 0]), np.float64(bary[i, j, 1]), np.float64(bary[i, j, 2])
            nx = b0 * normals[a, 0] + b1 * normals[b, 0] + b2 * normals[d, 0]
            ny = b0 * normals[a, 1] + b1 * normals[b, 1] + b2 * normals[d, 1]
            nz = b0 * normals[a, 2] + b1 * normals[b, 2] + b2 * normals[d, 2]
            px = b0 * positions[a, 0] + b1 * positions[b, 0] + b2 * positions[d, 0]
            py = b0 * positions[a, 1] + b1 * positions[b, 1] + b2 * positions[d, 1]
            pz = b0 * positions[a, 2] + b1 * positions[b, 2] + b2 * positions[d, 2]
            # Geometric (face) normal: counter-clockwise winding faces its front.
            e1x = positions[b, 0] - positions[a, 0]
            e1y = positions[b, 1] - positions[a, 1]
            e1z = positions[b, 2] - positions[a, 2]
            e2x = positions[d, 0] - positions[a, 0]
            e2y = positions[d, 1] - positions[a, 1]
            e2z = positions[d, 2] - positions[a, 2]
            gx = e1y * e2z - e1z * e2y
            gy = e1z * e2x - e1x * e2z
            gz = e1x * e2y - e1y * e2x
            gl = np.sqrt(gx * gx + gy * gy + gz * gz)
            if gl > 0.0:
                gx /= gl
                gy /= gl
                gz /= gl
            nl = np.sqrt(nx * nx + ny * ny + nz * nz)
            if nl > 1e-6:
                nx /= nl
                ny /= nl
                nz /= nl
            else:  # interpolated normals cancel (opposite normals at a pole): use the face's
                nx, ny, nz = gx, gy, gz
            # A visible back face (the eye is behind its plane) is shaded as its front side.
            if two_sided and (gx * -px + gy * -py + gz * -pz) < 0.0:
                nx, ny, nz = -nx, -ny, -nz
            out_n[i, j, 0] = nx
            out_n[i, j, 1] = ny
            out_n[i, j, 2] = nz
            out_p[i, j, 0] = px
            out_p[i, j, 1] = py
            out_p[i, j, 2] = pz


def shading_normals(face_id: NDArray, bary: NDArray, faces: NDArray, normals: ArrayLike, positions: ArrayLike, *,
                    two_sided: bool = True) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Interpolated, renormalized normals and interpolated positions, in one pass.

    Args:
        face_id, bary: the rasterizer's result, ``(H, W)`` and ``(H, W, 3)``.
        faces: ``(F, 3)`` vertex indices.
        normals: ``(V, 3)`` vertex normals, in the space the output should be in.
        positions: ``(V, 3)`` vertex positions in the same space, with the eye at the origin.
        two_sided: flip the normal of a visible back face toward the eye.

    Returns:
        ``(normal, position)``, each ``(H, W, 3) float32``, 0 where empty.  Normals are unit
        length; where the interpolated normals cancel, the face's geometric normal is used.
    """
    h, w = face_id.shape
    out_n = np.empty((h, w, 3), dtype=np.float32)
    out_p = np.empty((h, w, 3), dtype=np.float32)
    _normals(face_id, bary, np.ascontiguousarray(faces, dtype=np.int64), np.ascontiguousarray(normals, np.float64),
             np.ascontiguousarray(positions, np.float64), bool(two_sided), out_n, out_p)
    return out_n, out_p


def threads() -> int:
    """Threads the parallel kernels use (numba's setting, ``NUMBA_NUM_THREADS``)."""
    return numba.get_num_threads()

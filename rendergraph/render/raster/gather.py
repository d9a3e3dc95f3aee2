"""Per-pixel gathers after rasterization, as numba kernels over blocks of rows.

Resolving a G-buffer is a gather: for every covered pixel, look up its face's three
vertices and blend their attributes with the pixel's barycentrics.  numpy's fancy indexing
does this in several passes over temporaries (about 25 ms per attribute at 512x512);
these kernels do it in one pass, blocks of rows on threads
(:func:`rendergraph.render.parallel.for_blocks`), and :func:`surface_buffers` writes every
common G-buffer channel in one sweep.  Each has an exact numpy reference test
(``tests/test_gather.py``).

**Positions are not interpolated.**  The barycentrics are float32: their rounding error,
about ``2**-24``, multiplies the vertices' coordinates, so on a triangle whose corners lie
``L`` away from the eye the interpolated position is off by about ``2**-24 L`` -- on a
1e6-unit ground quad seen from 1.5 units up, 1.6% of the depth.  :func:`view_positions`
(and the position output of :func:`shading_normals`) instead intersect the eye ray through
the pixel centre with the face's plane, in float64: the error is then about ``2**-53`` times
the vertices' coordinates, rounded once to float32 (``docs/rasterizer.md``, "View-space
positions").
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..parallel import for_blocks
from ..parallel import threads as _threads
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


_NJIT = dict(cache=True, nogil=True, error_model="numpy")
_ROWS = 8  # smallest block of rows handed to a thread


@njit(**_NJIT)
def _per_face(r0, r1, face_id, face_index, table, fill, out):  # pragma: no cover - compiled
    w = face_id.shape[1]
    c = table.shape[1]
    for i in range(r0, r1):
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
    for_blocks(_per_face, h, face_id, np.ascontiguousarray(face_index, dtype=np.int64), t,
               fill if dtype == np.float32 else int(fill), out, block=_ROWS)
    return out


#: A ray meeting its face's plane at less than this sine of an angle (a face seen exactly
#: edge-on, which only snapping lets cover a pixel) takes the interpolated position instead.
GRAZING_SINE = 1e-9


@njit(cache=True, inline="always")
def _plane_point(proj, x, y, ax, ay, az, gx, gy, gz):  # pragma: no cover - compiled
    """The view-space point where the eye ray through NDC ``(x, y)`` meets the plane through
    ``a`` with normal ``g`` (any length), in float64; ``ok`` false when the ray grazes it.

    The ray is the set of points whose projection lands on ``(x, y)``: two linear equations
    ``(P_0 - x P_3) . (X, 1) = 0`` and ``(P_1 - y P_3) . (X, 1) = 0``; with the plane
    ``g . X = g . a`` they are a 3x3 system, solved by Cramer's rule.  Any projection works
    (perspective, orthographic, off-axis); nothing depends on near or far.
    """
    r0x = proj[0, 0] - x * proj[3, 0]
    r0y = proj[0, 1] - x * proj[3, 1]
    r0z = proj[0, 2] - x * proj[3, 2]
    c0 = x * proj[3, 3] - proj[0, 3]
    r1x = proj[1, 0] - y * proj[3, 0]
    r1y = proj[1, 1] - y * proj[3, 1]
    r1z = proj[1, 2] - y * proj[3, 2]
    c1 = y * proj[3, 3] - proj[1, 3]
    c2 = gx * ax + gy * ay + gz * az
    # d = r0 x r1 is the ray's direction; u = r1 x g and v = g x r0 carry the other two rows.
    dx = r0y * r1z - r0z * r1y
    dy = r0z * r1x - r0x * r1z
    dz = r0x * r1y - r0y * r1x
    det = gx * dx + gy * dy + gz * dz
    # |det| > GRAZING_SINE |d| |g|, squared (no square roots on the per-pixel path).
    if not det * det > (GRAZING_SINE * GRAZING_SINE) * (dx * dx + dy * dy + dz * dz) * (gx * gx + gy * gy + gz * gz):
        return 0.0, 0.0, 0.0, False
    ux = r1y * gz - r1z * gy
    uy = r1z * gx - r1x * gz
    uz = r1x * gy - r1y * gx
    vx = gy * r0z - gz * r0y
    vy = gz * r0x - gx * r0z
    vz = gx * r0y - gy * r0x
    inv = 1.0 / det  # one division, not three (a float64 ulp more, far below float32's)
    px = (c0 * ux + c1 * vx + c2 * dx) * inv
    py = (c0 * uy + c1 * vy + c2 * dy) * inv
    pz = (c0 * uz + c1 * vz + c2 * dz) * inv
    return px, py, pz, True


@njit(cache=True, inline="always")
def _surface_point(f, i, j, bary, faces, positions, proj, x0, y0, width, height, gx, gy, gz):  # pragma: no cover
    """Buffer pixel ``(i, j)``'s point on face ``f`` (view space): on the face's plane along the
    eye ray through image pixel ``(i + y0, j + x0)`` of the ``width x height`` image, or
    interpolated with the barycentrics where the ray grazes the plane."""
    a, b, d = faces[f, 0], faces[f, 1], faces[f, 2]
    x = (2.0 * (j + x0) + 1.0) / width - 1.0
    y = 1.0 - (2.0 * (i + y0) + 1.0) / height
    px, py, pz, ok = _plane_point(proj, x, y, positions[a, 0], positions[a, 1], positions[a, 2], gx, gy, gz)
    if ok:
        return px, py, pz
    b0, b1, b2 = np.float64(bary[i, j, 0]), np.float64(bary[i, j, 1]), np.float64(bary[i, j, 2])
    return (b0 * positions[a, 0] + b1 * positions[b, 0] + b2 * positions[d, 0],
            b0 * positions[a, 1] + b1 * positions[b, 1] + b2 * positions[d, 1],
            b0 * positions[a, 2] + b1 * positions[b, 2] + b2 * positions[d, 2])


@njit(cache=True, inline="always")
def _face_normal(f, faces, positions):  # pragma: no cover - compiled
    """Unnormalized geometric normal ``(b - a) x (c - a)`` of face ``f`` (counter-clockwise = front)."""
    a, b, d = faces[f, 0], faces[f, 1], faces[f, 2]
    e1x = positions[b, 0] - positions[a, 0]
    e1y = positions[b, 1] - positions[a, 1]
    e1z = positions[b, 2] - positions[a, 2]
    e2x = positions[d, 0] - positions[a, 0]
    e2y = positions[d, 1] - positions[a, 1]
    e2z = positions[d, 2] - positions[a, 2]
    return e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x


@njit(**_NJIT)
def _positions(r0, r1, face_id, bary, faces, positions, proj, frame, out):  # pragma: no cover - compiled
    h, w = face_id.shape
    x0, y0, width, height = frame[0], frame[1], frame[2], frame[3]
    for i in range(r0, r1):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                for k in range(3):
                    out[i, j, k] = 0.0
                continue
            gx, gy, gz = _face_normal(f, faces, positions)
            px, py, pz = _surface_point(f, i, j, bary, faces, positions, proj, x0, y0, width, height, gx, gy, gz)
            out[i, j, 0] = px
            out[i, j, 1] = py
            out[i, j, 2] = pz


def view_positions(face_id: NDArray, bary: NDArray, faces: NDArray, positions: ArrayLike,
                   projection: ArrayLike, *, window: tuple[int, int, int, int] | None = None) -> NDArray[np.float32]:
    """Each covered pixel's view-space surface point: its eye ray met with its face's plane.

    Args:
        face_id, bary: the rasterizer's result, ``(H, W)`` and ``(H, W, 3)``.
        faces: ``(F, 3)`` vertex indices.
        positions: ``(V, 3)`` view-space vertex positions (float64 is kept).
        projection: ``(4, 4)`` the view-to-clip matrix the faces were rasterized with.
        window: ``(x0, y0, image_width, image_height)`` when the buffers are a window of a
            larger image (the rasterizer's ``window``): pixel ``(i, j)`` is image pixel
            ``(i + y0, j + x0)``, so the result is the crop of the whole image's.

    Returns:
        ``(H, W, 3) float32``, 0 where empty.  Computed in float64 and rounded once, so each
        component is within about half a float32 ulp of the exact point of the face's plane
        on the ray through the pixel centre, whatever the triangle's size (module docstring).
    """
    h, w = face_id.shape
    out = np.empty((h, w, 3), dtype=np.float32)
    for_blocks(_positions, h, face_id, np.ascontiguousarray(bary, dtype=np.float32),
               np.ascontiguousarray(faces, dtype=np.int64), np.ascontiguousarray(positions, np.float64),
               np.ascontiguousarray(projection, np.float64), _frame(window, h, w), out, block=_ROWS)
    return out


@njit(cache=True, inline="always")
def _shading_normal(f, i, j, bary, faces, normals, two_sided, gx, gy, gz, px, py, pz):  # pragma: no cover - compiled
    """Pixel ``(i, j)``'s unit shading normal on face ``f`` (view space, float64), given the face's
    unnormalized geometric normal ``g`` and the pixel's surface point ``p`` on it."""
    a, b, d = faces[f, 0], faces[f, 1], faces[f, 2]
    b0, b1, b2 = np.float64(bary[i, j, 0]), np.float64(bary[i, j, 1]), np.float64(bary[i, j, 2])
    nx = b0 * normals[a, 0] + b1 * normals[b, 0] + b2 * normals[d, 0]
    ny = b0 * normals[a, 1] + b1 * normals[b, 1] + b2 * normals[d, 1]
    nz = b0 * normals[a, 2] + b1 * normals[b, 2] + b2 * normals[d, 2]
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
    return nx, ny, nz


@njit(**_NJIT)
def _normals(r0, r1, face_id, bary, faces, normals, positions, proj, two_sided, frame, out_n, out_p):  # pragma: no cover
    h, w = face_id.shape
    x0, y0, width, height = frame[0], frame[1], frame[2], frame[3]
    for i in range(r0, r1):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                for k in range(3):
                    out_n[i, j, k] = 0.0
                    out_p[i, j, k] = 0.0
                continue
            gx, gy, gz = _face_normal(f, faces, positions)
            px, py, pz = _surface_point(f, i, j, bary, faces, positions, proj, x0, y0, width, height, gx, gy, gz)
            nx, ny, nz = _shading_normal(f, i, j, bary, faces, normals, two_sided, gx, gy, gz, px, py, pz)
            out_n[i, j, 0] = nx
            out_n[i, j, 1] = ny
            out_n[i, j, 2] = nz
            out_p[i, j, 0] = px
            out_p[i, j, 1] = py
            out_p[i, j, 2] = pz


def shading_normals(face_id: NDArray, bary: NDArray, faces: NDArray, normals: ArrayLike, positions: ArrayLike,
                    projection: ArrayLike, *, two_sided: bool = True,
                    window: tuple[int, int, int, int] | None = None) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Interpolated, renormalized normals and exact view-space positions, in one pass.

    Args:
        face_id, bary: the rasterizer's result, ``(H, W)`` and ``(H, W, 3)``.
        faces: ``(F, 3)`` vertex indices.
        normals: ``(V, 3)`` vertex normals, in view space.
        positions: ``(V, 3)`` view-space vertex positions (the eye at the origin).
        projection: ``(4, 4)`` the view-to-clip matrix the faces were rasterized with.
        two_sided: flip the normal of a visible back face toward the eye.
        window: as :func:`view_positions`.

    Returns:
        ``(normal, position)``, each ``(H, W, 3) float32``, 0 where empty.  Normals are unit
        length; where the interpolated normals cancel, the face's geometric normal is used.
        Positions are those of :func:`view_positions`.
    """
    h, w = face_id.shape
    out_n = np.empty((h, w, 3), dtype=np.float32)
    out_p = np.empty((h, w, 3), dtype=np.float32)
    for_blocks(_normals, h, face_id, np.ascontiguousarray(bary, dtype=np.float32),
               np.ascontiguousarray(faces, dtype=np.int64), np.ascontiguousarray(normals, np.float64),
               np.ascontiguousarray(positions, np.float64), np.ascontiguousarray(projection, np.float64),
               bool(two_sided), _frame(window, h, w), out_n, out_p, block=_ROWS)
    return out_n, out_p


#: Material channels :func:`surface_buffers` gathers, in the column order of its ``table``.
MATERIAL_CHANNELS = (("albedo", 3), ("specular", 3), ("shininess", 1), ("ambient", 3))
_TINY32 = np.float32(np.finfo(np.float32).tiny)


@njit(**_NJIT)
def _surface(r0, r1, face_id, bary, faces, normals, positions, proj, two_sided, face_material, table, tiny,
             want, frame, out_n, out_p, out_d, out_m, out_a, out_s, out_e, out_b):  # pragma: no cover - compiled
    """Every common G-buffer channel of rows ``r0 .. r1 - 1`` in one sweep (see :func:`surface_buffers`).

    ``want``: ``(9,) uint8`` normal, position, depth, mask, then the four material channels.
    """
    h, w = face_id.shape
    x0, y0, width, height = frame[0], frame[1], frame[2], frame[3]
    geometry = want[0] != 0 or want[1] != 0 or want[2] != 0
    for i in range(r0, r1):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                if want[0]:
                    out_n[i, j, 0], out_n[i, j, 1], out_n[i, j, 2] = 0.0, 0.0, 0.0
                if want[1]:
                    out_p[i, j, 0], out_p[i, j, 1], out_p[i, j, 2] = 0.0, 0.0, 0.0
                if want[2]:
                    out_d[i, j, 0] = np.inf
                if want[3]:
                    out_m[i, j, 0] = 0.0
                if want[4]:
                    out_a[i, j, 0], out_a[i, j, 1], out_a[i, j, 2] = 0.0, 0.0, 0.0
                if want[5]:
                    out_s[i, j, 0], out_s[i, j, 1], out_s[i, j, 2] = 0.0, 0.0, 0.0
                if want[6]:
                    out_e[i, j, 0] = 0.0
                if want[7]:
                    out_b[i, j, 0], out_b[i, j, 1], out_b[i, j, 2] = 0.0, 0.0, 0.0
                continue
            if geometry:
                gx, gy, gz = _face_normal(f, faces, positions)
                px, py, pz = _surface_point(f, i, j, bary, faces, positions, proj, x0, y0, width, height, gx, gy, gz)
                if want[0]:
                    nx, ny, nz = _shading_normal(f, i, j, bary, faces, normals, two_sided, gx, gy, gz, px, py, pz)
                    out_n[i, j, 0] = nx
                    out_n[i, j, 1] = ny
                    out_n[i, j, 2] = nz
                if want[1]:
                    out_p[i, j, 0] = px
                    out_p[i, j, 1] = py
                    out_p[i, j, 2] = pz
                if want[2]:
                    # -z > 0 (the near plane clips the rest); the floor guards the last
                    # float32 ulp of triangles lying on the near plane.
                    d = -np.float32(pz)
                    out_d[i, j, 0] = d if d > tiny else tiny
            if want[3]:
                out_m[i, j, 0] = 1.0
            m = face_material[f]
            if want[4]:
                out_a[i, j, 0], out_a[i, j, 1], out_a[i, j, 2] = table[m, 0], table[m, 1], table[m, 2]
            if want[5]:
                out_s[i, j, 0], out_s[i, j, 1], out_s[i, j, 2] = table[m, 3], table[m, 4], table[m, 5]
            if want[6]:
                out_e[i, j, 0] = table[m, 6]
            if want[7]:
                out_b[i, j, 0], out_b[i, j, 1], out_b[i, j, 2] = table[m, 7], table[m, 8], table[m, 9]


def surface_buffers(face_id: NDArray, bary: NDArray, faces: NDArray, normals: ArrayLike, positions: ArrayLike,
                    projection: ArrayLike, face_material: ArrayLike, table: ArrayLike, want: set[str], *,
                    two_sided: bool = True, window: tuple[int, int, int, int] | None = None
                    ) -> dict[str, NDArray[np.float32]]:
    """The G-buffer's geometry, coverage and material channels, in one sweep over the pixels.

    Args:
        face_id, bary, faces, normals, positions, projection, two_sided, window: as
            :func:`shading_normals`.
        face_material: ``(F,)`` each face's material row in ``table``.
        table: ``(M, 10) float64`` per material: albedo, specular, shininess, ambient
            (:data:`MATERIAL_CHANNELS`).
        want: which of ``normal``, ``position``, ``depth``, ``mask``, ``albedo``,
            ``specular``, ``shininess``, ``ambient`` to return.

    Returns:
        The wanted ``(H, W, C) float32`` buffers, each exactly what its own gather gives:
        ``normal`` and ``position`` as :func:`shading_normals` (``position`` alone as
        :func:`view_positions`); ``depth`` ``max(-position_z, tiny)`` of the float32 position,
        ``+inf`` where empty; ``mask`` 1 where covered, else 0; the material channels as
        :func:`gather_per_face` of their columns, 0 where empty.
    """
    h, w = face_id.shape
    names = ("normal", "position", "depth", "mask", "albedo", "specular", "shininess", "ambient")
    chans = (3, 3, 1, 1, 3, 3, 1, 3)
    flags = np.array([name in want for name in names] + [False], dtype=np.uint8)
    outs = [np.empty((h, w, c) if flags[k] else (0, 0, c), dtype=np.float32) for k, c in enumerate(chans)]
    for_blocks(_surface, h, face_id, np.ascontiguousarray(bary, dtype=np.float32),
               np.ascontiguousarray(faces, dtype=np.int64), np.ascontiguousarray(normals, np.float64),
               np.ascontiguousarray(positions, np.float64), np.ascontiguousarray(projection, np.float64),
               bool(two_sided), np.ascontiguousarray(face_material, dtype=np.int64),
               np.ascontiguousarray(table, dtype=np.float64).reshape(-1, 10), _TINY32, flags, _frame(window, h, w),
               *outs, block=_ROWS)
    return {name: out for name, out, on in zip(names, outs, flags) if on}


def _frame(window: tuple[int, int, int, int] | None, h: int, w: int) -> NDArray[np.int64]:
    """``(x0, y0, image_width, image_height)`` as the kernels take it: the buffers' own size
    without a window."""
    return np.array((0, 0, w, h) if window is None else window, dtype=np.int64)


def threads() -> int:
    """Threads the kernels use (numba's setting, ``NUMBA_NUM_THREADS``)."""
    return _threads()

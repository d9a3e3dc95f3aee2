"""``raytraced_ao``: ground-truth ambient occlusion by casting rays against the scene's triangles.

Same inputs and output as ``ssao`` (so a graph swaps one for the other by the pass name),
plus an optional ``face_id`` for exact ray origins: from every covered pixel's surface point, ``samples`` cosine-weighted rays of length
``radius`` are cast over the hemisphere of its normal, and ``ao`` is the fraction that meet
no triangle.  For a point whose whole hemisphere is open this is exactly 1; in general it
estimates the cosine-weighted visible fraction of the hemisphere within ``radius`` (the
quantity ambient occlusion approximates), with standard error at most
``sqrt(ao (1 - ao) / samples)``.

Sampling: a Hammersley point set ``((k + 0.5) / N, radical_inverse_2(k))``, Cranley-Patterson
rotated by a per-pixel random offset (from ``seed``), mapped to the cosine-weighted hemisphere
by Malley's method (uniform on the disk, lifted).  Each pixel's estimate is unbiased, and the
stratification makes it less noisy than independent rays.

**Which normal.**  The hemisphere is the *shading* normal's (the G-buffer's ``normal``): the
one the lighting passes use and the one ``ssao`` samples around, so both estimate the same
quantity, and a normal map changes it for all of them alike.  The ray *origins* are another
matter: with the G-buffer's ``face_id``, each surface point is recomputed in float64 on its
triangle's plane and moved off it along the triangle's *geometric* normal, on the camera's
side, by a few float64 ulps of the point's and the triangle's own magnitudes
(:func:`rendergraph.render.raytrace.ray_starts`, after Waechter and Binder): an amount that
does not grow with the scene, so contact occlusion survives on a ground plane of any size.
Part of the shading hemisphere dips below the flat triangle's plane, where a ray would meet
the triangle itself (the "shadow terminator" of a coarse mesh: a convex ball came out
occluded); so the origin is first lifted to the smooth surface the vertex normals describe,
where the mesh is convex (:func:`rendergraph.render.raytrace.terminator_lift`).  Without
``face_id`` the origin moves along the shading normal by enough to cover the float32 rounding
of the G-buffer position (8 float32 ulps of its largest view coordinate), still scale-free,
with no lift.  ``bias`` adds a length of the user's choice.

Rays are cast with :mod:`rendergraph.render.raytrace` (``engine="numba"``, a float64 BVH, or
``"embree"`` through the optional ``embreex`` package; the latter is float32 over the scene's
extent and adds :data:`~rendergraph.render.raytrace.EMBREE_EPSILON` of the scene's diagonal).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit

from ..errors import ConnectionError_
from . import raytrace
from .parallel import for_blocks
from .ssao import DEFAULT_RADIUS, covered_pixels

if TYPE_CHECKING:
    from numpy.typing import NDArray

MAX_SAMPLES = 4096
_RAYS_PER_CHUNK = 1 << 20  # bounds the memory of one batch of rays (~50 MB)


def hammersley(samples: int) -> NDArray[np.float64]:
    """``(N, 2) float64`` Hammersley points ``((k + 0.5) / N, radical_inverse_2(k))`` in ``[0, 1)^2``."""
    k = np.arange(samples, dtype=np.uint64)
    bits = np.zeros(samples)
    scale = 0.5
    for _ in range(32):  # samples <= 4096 needs 12 bits; 32 is the radical inverse's full width
        bits += (k & np.uint64(1)).astype(np.float64) * scale
        k >>= np.uint64(1)
        scale *= 0.5
    return np.stack([(np.arange(samples) + 0.5) / samples, bits], axis=1)


def pixel_shifts(height: int, width: int, seed: int) -> NDArray[np.float64]:
    """``(H, W, 2) float64`` per-pixel Cranley-Patterson offsets in ``[0, 1)``, from ``seed``."""
    return np.random.default_rng([int(seed), 2]).random((height, width, 2))


@njit(cache=True, nogil=True, error_model="numpy")
def _make_rays(r0, r1, starts, normals, shifts, pattern, origins, dirs):  # pragma: no cover - compiled
    n_pix = starts.shape[0]
    n = pattern.shape[0]
    for p in range(r0, r1):
        nx, ny, nz = normals[p, 0], normals[p, 1], normals[p, 2]
        # Branchless orthonormal basis (Duff et al. 2017): exact at n = -z as well.
        sign = 1.0 if nz >= 0.0 else -1.0
        a = -1.0 / (sign + nz)
        b = nx * ny * a
        tx, ty, tz = 1.0 + sign * nx * nx * a, sign * b, -sign * nx
        bx, by, bz = b, sign + ny * ny * a, -ny
        ox, oy, oz = starts[p, 0], starts[p, 1], starts[p, 2]
        for k in range(n):
            u = pattern[k, 0] + shifts[p, 0]
            v = pattern[k, 1] + shifts[p, 1]
            u = u - 1.0 if u >= 1.0 else u
            v = v - 1.0 if v >= 1.0 else v
            r = np.sqrt(u)
            phi = 2.0 * np.pi * v
            lx, ly, lz = r * np.cos(phi), r * np.sin(phi), np.sqrt(max(0.0, 1.0 - u))
            q = p * n + k
            origins[q, 0], origins[q, 1], origins[q, 2] = ox, oy, oz
            dirs[q, 0] = tx * lx + bx * ly + nx * lz
            dirs[q, 1] = ty * lx + by * ly + ny * lz
            dirs[q, 2] = tz * lx + bz * ly + nz * lz


def ao_rays(points: NDArray[np.float64], normals: NDArray[np.float64], shifts: NDArray[np.float64], samples: int,
            offset: float | NDArray[np.float64] = 0.0, offset_normals: NDArray[np.float64] | None = None
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The AO rays of ``P`` surface points (numba).

    Args:
        points: ``(P, 3) float64`` world-space surface points.
        normals: ``(P, 3) float64`` unit world-space normals: the hemisphere of each point.
        shifts: ``(P, 2) float64`` Cranley-Patterson offsets in ``[0, 1)``.
        samples: rays per point, ``N``.
        offset: start offset, world units, scalar or ``(P,)``.
        offset_normals: ``(P, 3)`` unit directions of that offset; default ``normals``.

    Returns:
        ``origins, directions``, each ``(P * N, 3) float64``; ray ``p * N + k`` is point
        ``p``'s ``k``-th, from ``points[p] + offset[p] * offset_normals[p]``; directions are
        unit and in the closed hemisphere of ``normals[p]``.
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    along = nrm if offset_normals is None else np.asarray(offset_normals, dtype=np.float64)
    starts = np.ascontiguousarray(pts + np.asarray(offset, dtype=np.float64).reshape(-1, 1) * along)
    n_pix = pts.shape[0]
    origins = np.empty((n_pix * samples, 3))
    dirs = np.empty((n_pix * samples, 3))
    for_blocks(_make_rays, n_pix, starts, nrm, np.ascontiguousarray(shifts, dtype=np.float64), hammersley(samples),
               origins, dirs, block=4096)
    return origins, dirs


def ao_rays_reference(points, normals, shifts, samples, offset=0.0, offset_normals=None):
    """numpy twin of :func:`ao_rays` (agrees to a few ulps: numpy and LLVM round sin/cos differently)."""
    pat = hammersley(samples)
    n = np.asarray(normals, dtype=np.float64)
    along = n if offset_normals is None else np.asarray(offset_normals, dtype=np.float64)
    nx, ny, nz = n[:, 0:1], n[:, 1:2], n[:, 2:3]
    sign = np.where(nz >= 0, 1.0, -1.0)
    a = -1.0 / (sign + nz)
    b = nx * ny * a
    t = np.concatenate([1.0 + sign * nx * nx * a, sign * b, -sign * nx], axis=1)
    bb = np.concatenate([b, sign + ny * ny * a, -ny], axis=1)
    uv = pat[None, :, :] + shifts[:, None, :]
    uv = np.where(uv >= 1.0, uv - 1.0, uv)
    u, v = uv[..., 0], uv[..., 1]
    r, phi = np.sqrt(u), 2.0 * np.pi * v
    lx, ly, lz = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u))
    d = t[:, None, :] * lx[..., None] + bb[:, None, :] * ly[..., None] + n[:, None, :] * lz[..., None]
    start = np.asarray(points, dtype=np.float64) + np.asarray(offset, dtype=np.float64).reshape(-1, 1) * along
    o = np.broadcast_to(start[:, None, :], d.shape)
    return o.reshape(-1, 3), d.reshape(-1, 3)


def raytraced_ao(position: NDArray[np.float32], normal: NDArray[np.float32], view: NDArray[np.float64],
                 geometry: Any, *, samples: int = 64, radius: float = DEFAULT_RADIUS, bias: float = 0.0,
                 seed: int = 0, engine: str = "numba", depth: NDArray[np.float32] | None = None,
                 face_id: NDArray[np.int32] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> NDArray[np.float32]:
    """Ambient occlusion by ray casting from the G-buffer's surface points.

    Args:
        position: ``(H, W, 3) float32`` view-space positions, 0 where empty.
        normal: ``(H, W, 3) float32`` view-space unit normals, 0 where empty.
        view: ``(4, 4)`` rigid world-to-view matrix of the camera that made the buffers.
        geometry: the scene's :class:`~rendergraph.scene.geometry.SceneGeometry` (world space).
        samples: rays per pixel, in ``[1, 4096]``.
        radius: ray length in scene units, ``> 0``: occluders farther away do not count.
        bias: extra ray start offset, scene units, ``>= 0`` (occluders closer to the surface
            than this are ignored, as with ``ssao``'s ``bias``).
        seed: seed of the per-pixel sample rotation.
        engine: ``"numba"`` or ``"embree"`` (:mod:`rendergraph.render.raytrace`).
        depth: optional ``(H, W, 1)`` linear depth marking empty pixels (``+inf``); without
            it, empty pixels are where the normal is zero.
        face_id: optional ``(H, W, 1) int32`` the G-buffer's face ids (indices into
            ``geometry.faces``): ray origins are then recomputed on the faces in float64 and
            offset along their geometric normals (module docstring).
        progress: called as ``progress(done, total)`` with the covered pixels traced so far,
            after each chunk of about a million rays (a pass forwards it to
            :meth:`Pass.report_progress <rendergraph.passdef.Pass.report_progress>`).

    Returns:
        ``(H, W, 1) float32`` AO in ``[0, 1]``, a multiple of ``1 / samples``; 1 on empty
        pixels.
    """
    if position.ndim != 3 or position.shape[2] != 3 or normal.shape != position.shape:
        raise ValueError(f"raytraced_ao: position and normal must both be (H, W, 3), got {position.shape} "
                         f"and {normal.shape}")
    if not 1 <= samples <= MAX_SAMPLES:
        raise ValueError(f"raytraced_ao: samples must be in [1, {MAX_SAMPLES}], got {samples}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"raytraced_ao: radius must be a finite number > 0, got {radius}")
    if not (np.isfinite(bias) and bias >= 0):
        raise ValueError(f"raytraced_ao: bias must be a finite number >= 0, got {bias}")
    h, w = position.shape[:2]
    out = np.ones((h, w, 1), dtype=np.float32)
    cov = covered_pixels(normal, depth)
    ii, jj = np.nonzero(cov)
    if len(ii) == 0:
        return out
    fid = None if face_id is None else covered_face_ids(face_id, ii, jj, position.shape[:2], len(geometry.faces),
                                                        "raytraced_ao")
    starts = raytrace.ray_starts(geometry, view, position[ii, jj], normal[ii, jj], fid, bias=bias, engine=engine)
    shifts = pixel_shifts(h, w, seed)[ii, jj]
    visible = np.empty(len(ii))
    chunk = max(1, _RAYS_PER_CHUNK // samples)
    for s in range(0, len(ii), chunk):
        e = min(len(ii), s + chunk)
        origins, dirs = ao_rays(starts.origins[s:e], starts.shading_normals[s:e], shifts[s:e], samples)
        hit = raytrace.cast_any_hit(geometry, origins, dirs, radius, engine=engine)
        visible[s:e] = samples - hit.reshape(e - s, samples).sum(axis=1)
        if progress is not None:
            progress(e, len(ii))
    out[ii, jj, 0] = visible / samples
    return out


def covered_face_ids(face_id: NDArray, ii: NDArray, jj: NDArray, shape: tuple[int, int], n_faces: int,
                     who: str) -> NDArray[np.int64]:
    """The face ids of the covered pixels ``(ii, jj)``, checked against the image and the geometry.

    Raises:
        ConnectionError_: the buffer has the wrong shape, is -1 on a covered pixel, or names a
            face the geometry does not have (it belongs to another G-buffer or scene).
    """
    f = np.asarray(face_id)
    hint = "wire the face_id output of the G-buffer that made position and normal"
    if f.ndim != 3 or f.shape[:2] != tuple(shape) or f.shape[2] != 1:
        raise ConnectionError_(f"{who}: face_id must be ({shape[0]}, {shape[1]}, 1), got {f.shape}", port="face_id",
                               hint=hint)
    fid = f[ii, jj, 0].astype(np.int64)
    bad = (fid < 0) | (fid >= n_faces)
    if bad.any():
        raise ConnectionError_(f"{who}: face_id is -1 or not a face of the scene ({n_faces} faces) on "
                               f"{int(bad.sum())} covered pixel(s)", port="face_id", hint=hint)
    return fid

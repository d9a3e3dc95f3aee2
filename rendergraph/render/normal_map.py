"""Normal mapping: per-pixel tangent frames and the normals a tangent-space normal map implies.

:func:`tangent_frames` interpolates a face's corner tangents (MikkTSpace conventions,
:mod:`rendergraph.scene.tangents`), Gram-Schmidt orthogonalizes them against the shading
normal and, where the face is normal mapped, perturbs that normal by the sampled texel
(``docs/materials.md``).  The numba kernel is tested against
:func:`perturb_normals_reference`, its numpy formulation.

A module of its own (not :mod:`rendergraph.render.texture`): it samples nothing -- the
normal-map texels arrive already sampled -- and shares no kernel helper with the sampler.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from .parallel import for_blocks

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["perturb_normals_reference", "tangent_frames"]


@njit(cache=True, nogil=True, error_model="numpy")
def _frame_kernel(r0, r1, face_id, bary, faces, corner_t, positions, normal, nmap, face_nmap, face_scale, two_sided,
                  do_normal, do_tangent, out_n, out_t):  # pragma: no cover - compiled
    h, w = face_id.shape
    for i in range(r0, r1):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                if do_normal:
                    for k in range(3):
                        out_n[i, j, k] = 0.0
                if do_tangent:
                    for k in range(4):
                        out_t[i, j, k] = 0.0
                continue
            a, b, d = faces[f, 0], faces[f, 1], faces[f, 2]
            b0, b1, b2 = np.float64(bary[i, j, 0]), np.float64(bary[i, j, 1]), np.float64(bary[i, j, 2])
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            tx = b0 * corner_t[f, 0, 0] + b1 * corner_t[f, 1, 0] + b2 * corner_t[f, 2, 0]
            ty = b0 * corner_t[f, 0, 1] + b1 * corner_t[f, 1, 1] + b2 * corner_t[f, 2, 1]
            tz = b0 * corner_t[f, 0, 2] + b1 * corner_t[f, 1, 2] + b2 * corner_t[f, 2, 2]
            tw = b0 * corner_t[f, 0, 3] + b1 * corner_t[f, 1, 3] + b2 * corner_t[f, 2, 3]
            s = 1.0 if tw >= 0.0 else -1.0
            if two_sided:
                # The same test as the G-buffer's shading normals: a visible back face was
                # shaded as its front, so its whole frame turns round (T and B with N).
                px = b0 * positions[a, 0] + b1 * positions[b, 0] + b2 * positions[d, 0]
                py = b0 * positions[a, 1] + b1 * positions[b, 1] + b2 * positions[d, 1]
                pz = b0 * positions[a, 2] + b1 * positions[b, 2] + b2 * positions[d, 2]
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
                if (gx * -px + gy * -py + gz * -pz) < 0.0:
                    tx, ty, tz, s = -tx, -ty, -tz, -s
            # Gram-Schmidt against the shading normal.
            dot = nx * tx + ny * ty + nz * tz
            tx, ty, tz = tx - dot * nx, ty - dot * ny, tz - dot * nz
            tl = np.sqrt(tx * tx + ty * ty + tz * tz)
            if tl > 1e-12:
                tx, ty, tz = tx / tl, ty / tl, tz / tl
            else:  # no usable tangent: any unit perpendicular (Duff et al. 2017)
                sg = 1.0 if nz >= 0.0 else -1.0
                aa = -1.0 / (sg + nz)
                bb = nx * ny * aa
                tx, ty, tz = 1.0 + sg * nx * nx * aa, sg * bb, -sg * nx
                s = 1.0
            if do_tangent:
                out_t[i, j, 0] = tx
                out_t[i, j, 1] = ty
                out_t[i, j, 2] = tz
                out_t[i, j, 3] = s
            if not do_normal:
                continue
            if face_nmap[f]:
                mx = 2.0 * np.float64(nmap[i, j, 0]) - 1.0
                my = 2.0 * np.float64(nmap[i, j, 1]) - 1.0
                mz = 2.0 * np.float64(nmap[i, j, 2]) - 1.0
                mx *= face_scale[f]
                my *= face_scale[f]
                ml = np.sqrt(mx * mx + my * my + mz * mz)
                if ml > 0.0:
                    mx, my, mz = mx / ml, my / ml, mz / ml
                else:
                    mx, my, mz = 0.0, 0.0, 1.0
                bx = s * (ny * tz - nz * ty)
                by = s * (nz * tx - nx * tz)
                bz = s * (nx * ty - ny * tx)
                rx = tx * mx + bx * my + nx * mz
                ry = ty * mx + by * my + ny * mz
                rz = tz * mx + bz * my + nz * mz
                rl = np.sqrt(rx * rx + ry * ry + rz * rz)
                if rl > 0.0:
                    nx, ny, nz = rx / rl, ry / rl, rz / rl
            out_n[i, j, 0] = nx
            out_n[i, j, 1] = ny
            out_n[i, j, 2] = nz


def tangent_frames(face_id: NDArray, bary: NDArray, faces: NDArray, corner_tangents: ArrayLike,
                   positions: ArrayLike, normal: NDArray[np.float32], *, normal_map: NDArray[np.float32] | None = None,
                   face_normal_map: ArrayLike | None = None, face_scale: ArrayLike | None = None,
                   two_sided: bool = True, outputs: tuple[str, ...] = ("normal", "tangent")
                   ) -> dict[str, NDArray[np.float32]]:
    """Per-pixel tangent frames and normal-mapped normals (numba, rows split across threads).

    Args:
        face_id, bary: the rasterizer's ``(H, W)`` and ``(H, W, 3)`` result.
        faces: ``(F, 3)`` vertex indices.
        corner_tangents: ``(F, 3, 4)`` per-corner tangent (xyz in the output space) and
            handedness (:attr:`~rendergraph.scene.geometry.SceneGeometry.corner_tangents`).
        positions: ``(V, 3)`` vertex positions in the output space, eye at the origin (for the
            two-sided test).
        normal: ``(H, W, 3) float32`` unit shading normals, already turned toward the eye on
            visible back faces when ``two_sided``.
        normal_map: ``(H, W, 3) float32`` sampled normal-map texels (``0.5 + 0.5 n``, linear).
        face_normal_map: ``(F,) bool``, which faces are normal mapped.
        face_scale: ``(F,) float64`` ``normal_scale`` per face.
        outputs: any of ``"normal"``, ``"tangent"``.

    Returns:
        ``"normal"``: ``(H, W, 3) float32``: ``normalize(T m_x + B m_y + N m_z)`` with
        ``m = normalize((2 t - 1) * (scale, scale, 1))``, ``B = w cross(N, T)``, where the face
        is normal mapped; ``N`` elsewhere.  ``"tangent"``: ``(H, W, 4) float32``, the unit
        tangent Gram-Schmidt orthogonalized against ``N`` (unperturbed) and the handedness
        w = +-1; where the interpolated tangent vanishes, a fixed perpendicular with w = 1.
        Both 0 where empty.  On a visible back face (``two_sided``) T and w are negated with N,
        so the whole frame turns round and the normal map keeps its sense.
    """
    fid = np.ascontiguousarray(face_id, dtype=np.int32)
    h, w = fid.shape
    n_faces = len(faces)
    do_n, do_t = "normal" in outputs, "tangent" in outputs
    out_n = np.empty((h, w, 3), dtype=np.float32) if do_n else np.zeros((1, 1, 3), dtype=np.float32)
    out_t = np.empty((h, w, 4), dtype=np.float32) if do_t else np.zeros((1, 1, 4), dtype=np.float32)
    nmap = np.zeros((1, 1, 3), dtype=np.float32) if normal_map is None else np.ascontiguousarray(normal_map,
                                                                                                 np.float32)
    fmap = np.zeros(n_faces, dtype=np.bool_) if face_normal_map is None or normal_map is None else \
        np.ascontiguousarray(face_normal_map, dtype=np.bool_)
    fscale = np.ones(n_faces) if face_scale is None else np.ascontiguousarray(face_scale, dtype=np.float64)
    for_blocks(_frame_kernel, fid.shape[0], fid, np.ascontiguousarray(bary, dtype=np.float32),
               np.ascontiguousarray(faces, dtype=np.int64), np.ascontiguousarray(corner_tangents, dtype=np.float64),
               np.ascontiguousarray(positions, np.float64), np.ascontiguousarray(normal, dtype=np.float32), nmap, fmap,
               fscale, bool(two_sided), do_n, do_t, out_n, out_t, block=8)
    out = {}
    if do_n:
        out["normal"] = out_n
    if do_t:
        out["tangent"] = out_t
    return out


def perturb_normals_reference(normal: NDArray, tangent: NDArray, texel: NDArray, scale: ArrayLike) -> NDArray:
    """numpy formulation of the normal-map step of :func:`tangent_frames`.

    Args:
        normal: ``(..., 3)`` unit normals N; tangent: ``(..., 4)`` unit T (perpendicular to N)
        and w; texel: ``(..., 3)`` normal-map values; scale: ``(...)`` or a scalar.

    Returns:
        ``(..., 3) float64`` perturbed unit normals.
    """
    n = np.asarray(normal, dtype=np.float64)
    t = np.asarray(tangent, dtype=np.float64)
    m = 2.0 * np.asarray(texel, dtype=np.float64) - 1.0
    sc = np.asarray(scale, dtype=np.float64)[..., None]
    m = np.concatenate([m[..., :2] * sc, m[..., 2:]], axis=-1)
    ml = np.linalg.norm(m, axis=-1, keepdims=True)
    m = np.where(ml > 0, m / np.where(ml > 0, ml, 1.0), np.array([0.0, 0.0, 1.0]))
    b = t[..., 3:4] * np.cross(n, t[..., :3])
    r = t[..., :3] * m[..., 0:1] + b * m[..., 1:2] + n * m[..., 2:3]
    rl = np.linalg.norm(r, axis=-1, keepdims=True)
    return np.where(rl > 0, r / np.where(rl > 0, rl, 1.0), n)

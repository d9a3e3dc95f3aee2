"""Per-vertex tangent frames from uv, following the MikkTSpace conventions glTF requires.

For every triangle with a non-degenerate uv map, ``dP/du`` (the direction of increasing u on
the surface) is normalized; its handedness is the sign of the triangle's signed uv area (+1
when uv runs counter-clockwise like the positions, i.e. ``B = cross(N, T)`` points along +v;
-1 for mirrored uv).  At each corner that direction is projected into the plane of the
corner's vertex normal, normalized and weighted by the corner's angle measured in that plane
(MikkTSpace's angle weighting).  A vertex's corners are grouped by handedness, as MikkTSpace
splits a vertex whose triangles disagree: each group gets its own tangent, so opposite-handed
tangents are never averaged into garbage.  Finally each tangent is Gram-Schmidt
orthogonalized against the vertex normal and normalized.

What matches MikkTSpace and what does not:

* same per-triangle tangent, projection, angle weights, handedness sign and split by
  handedness; vertices with identical position, normal and uv are welded first, as
  MikkTSpace does;
* MikkTSpace also splits a vertex into separate fans when same-handed triangles around it are
  not connected by edges (non-manifold vertices); here they share one tangent;
* triangles with zero uv area (or zero projected tangent) contribute nothing; their corners
  take the tangent of the vertex's dominant group (MikkTSpace's "group with any"); a vertex
  with no usable triangle at all gets a fixed unit vector perpendicular to its normal
  (Duff et al. 2017), handedness +1.

The result does not depend on the order of faces or vertices: contributions are summed per
group in a canonical order (sorted by value), so permuting either gives bit-identical
tangents.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TangentFrames", "compute_tangents", "orthonormal_tangent"]

#: uv areas (twice the signed area, uv units squared) at or below this are degenerate.
MIN_UV_AREA = 1e-20


class TangentFrames:
    """Tangents of one mesh, per vertex and per face corner.

    Attributes:
        vertex: ``(V, 4) float64``: unit tangent xyz (perpendicular to the vertex normal) and
            handedness w in {-1, +1}; for a vertex split by handedness, the group with the
            larger total corner angle (ties: +1).
        corner: ``(F, 3, 4) float64``: the tangent of each face corner's group, the split
            MikkTSpace makes; what a rasterizer should interpolate.
    """

    def __init__(self, vertex: NDArray[np.float64], corner: NDArray[np.float64]) -> None:
        vertex.flags.writeable = False
        corner.flags.writeable = False
        self.vertex = vertex
        self.corner = corner


def orthonormal_tangent(normals: ArrayLike) -> NDArray[np.float64]:
    """``(N, 3)`` unit vectors perpendicular to unit ``normals`` ``(N, 3)``, continuous except at z = 0.

    The first basis vector of Duff et al., "Building an Orthonormal Basis, Revisited" (2017).
    """
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    sign = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    return np.stack([1.0 + sign * n[:, 0] * n[:, 0] * a, sign * b, -sign * n[:, 0]], axis=1)


def _normalize_rows(v: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = length[..., 0] > 1e-30
    return np.divide(v, length, out=np.zeros_like(v), where=length > 1e-30), ok


def _sum_canonically(keys: NDArray[np.int64], values: NDArray[np.float64], n_keys: int) -> NDArray[np.float64]:
    """``out[k] = sum of values[keys == k]``, adding each group's values in sorted-value order.

    The order of the input rows therefore cannot change a single bit of the result.
    """
    out = np.zeros((n_keys, values.shape[1]))
    if len(keys) == 0:
        return out
    order = np.lexsort(tuple(values[:, c] for c in reversed(range(values.shape[1]))) + (keys,))
    k, v = keys[order], values[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    out[k[starts]] = np.add.reduceat(v, starts, axis=0)
    return out


def compute_tangents(positions: ArrayLike, normals: ArrayLike, uv: ArrayLike, faces: ArrayLike) -> TangentFrames:
    """Tangent frames of a triangle mesh (see the module docstring for the rules).

    Args:
        positions: ``(V, 3)`` vertex positions (any space; the tangents come out in it).
        normals: ``(V, 3)`` unit vertex normals in the same space.
        uv: ``(V, 2)`` texture coordinates (bottom-left origin; u right, v up).
        faces: ``(F, 3)`` counter-clockwise vertex indices.

    Returns:
        :class:`TangentFrames` with ``vertex (V, 4)`` and ``corner (F, 3, 4)``.
    """
    p = np.asarray(positions, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    t = np.asarray(uv, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n_vert = len(p)
    n_face = len(f)

    # Weld vertices identical in position, normal and uv, as MikkTSpace does (np.unique
    # sorts, so the welded ids do not depend on vertex order).
    if n_vert:
        _, weld = np.unique(np.concatenate([p, n, t], axis=1), axis=0, return_inverse=True)
        weld = weld.reshape(-1).astype(np.int64)
        n_weld = int(weld.max()) + 1
    else:
        weld, n_weld = np.zeros(0, dtype=np.int64), 0

    p0, p1, p2 = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    t0, t1, t2 = t[f[:, 0]], t[f[:, 1]], t[f[:, 2]]
    d1, d2 = p1 - p0, p2 - p0
    s1, s2 = t1 - t0, t2 - t0
    area2 = s1[:, 0] * s2[:, 1] - s1[:, 1] * s2[:, 0]  # twice the signed uv area
    # dP/du times the signed uv area (MikkTSpace eq. 18); its sign is fixed below.
    os_ = s2[:, 1:2] * d1 - s1[:, 1:2] * d2
    orient = np.where(area2 > 0.0, 1.0, -1.0)
    tri_t, tri_ok = _normalize_rows(os_ * orient[:, None])
    good = tri_ok & (np.abs(area2) > MIN_UV_AREA)

    # Per corner: project into the vertex normal's plane; weight by the corner angle there.
    corners = f.reshape(-1)  # (3F,) corner c of face i is row 3 i + c
    cn = n[corners].reshape(n_face, 3, 3)
    proj = tri_t[:, None, :] - cn * np.einsum("fcx,fx->fc", cn, tri_t)[..., None]
    proj, proj_ok = _normalize_rows(proj)
    pos = np.stack([p0, p1, p2], axis=1)
    e1 = np.roll(pos, -1, axis=1) - pos  # to the next corner
    e2 = np.roll(pos, 1, axis=1) - pos  # to the previous corner
    e1 = e1 - cn * np.einsum("fcx,fcx->fc", cn, e1)[..., None]
    e2 = e2 - cn * np.einsum("fcx,fcx->fc", cn, e2)[..., None]
    e1, _ = _normalize_rows(e1)
    e2, _ = _normalize_rows(e2)
    angle = np.arccos(np.clip(np.einsum("fcx,fcx->fc", e1, e2), -1.0, 1.0))

    use = (good[:, None] & proj_ok).reshape(-1)
    groups = weld[corners] * 2 + (orient[:, None] < 0).repeat(3, axis=1).reshape(-1)  # (3F,)
    contrib = np.concatenate([proj.reshape(-1, 3) * angle.reshape(-1, 1), angle.reshape(-1, 1)], axis=1)
    sums = _sum_canonically(groups[use], contrib[use], 2 * n_weld)
    group_t, group_ok = _normalize_rows(sums[:, :3])
    group_weight = np.where(group_ok, sums[:, 3], 0.0)

    # The dominant group of each welded vertex: more total angle; ties go to +1 handedness.
    pos_w, neg_w = group_weight[0::2], group_weight[1::2]
    dominant = np.where(neg_w > pos_w, 1, 0)  # 0 -> +1 group, 1 -> -1 group
    has_any = (pos_w > 0.0) | (neg_w > 0.0)

    corner_group = groups.copy()
    fallback_corner = ~use | ~group_ok[corner_group]
    corner_group[fallback_corner] = weld[corners][fallback_corner] * 2 + dominant[weld[corners][fallback_corner]]
    corner_t = group_t[corner_group]
    corner_w = np.where(corner_group % 2 == 0, 1.0, -1.0)
    usable = group_ok[corner_group]

    vert_group = weld * 2 + dominant[weld]
    vert_t = group_t[vert_group]
    vert_w = np.where(dominant[weld] == 0, 1.0, -1.0)
    vert_usable = has_any[weld] & group_ok[vert_group]

    def finish(tan: NDArray[np.float64], w: NDArray[np.float64], ok: NDArray[np.bool_],
               nrm: NDArray[np.float64]) -> NDArray[np.float64]:
        # Gram-Schmidt against the normal; where nothing usable remains, a fixed perpendicular.
        tan = tan - nrm * np.einsum("ix,ix->i", nrm, tan)[:, None]
        tan, ok2 = _normalize_rows(tan)
        bad = ~(ok & ok2)
        if bad.any():
            tan[bad] = orthonormal_tangent(nrm[bad])
            w = np.where(bad, 1.0, w)
        return np.concatenate([tan, w[:, None]], axis=1)

    vertex = finish(vert_t, vert_w, vert_usable, n) if n_vert else np.zeros((0, 4))
    corner = finish(corner_t, corner_w, usable, n[corners]).reshape(n_face, 3, 4) if n_face else np.zeros((0, 3, 4))
    return TangentFrames(np.ascontiguousarray(vertex), np.ascontiguousarray(corner))

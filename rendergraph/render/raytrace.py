"""Ray casting against a scene's triangles: any-hit and first-hit queries for ray-traced passes.

Two engines answer the same two questions:

* ``"numba"`` (default, always available): a bounding-volume hierarchy built once per
  geometry (binned SAH, leaves of at most 4 triangles) and traversed in float64 with a
  division-free, two-sided Moller-Trumbore test.  Deterministic and exact to float64
  rounding; :func:`ray_triangle_reference` is the brute-force numpy version it is tested
  against, hit for hit.
* ``"embree"``: Intel Embree through the optional ``embreex`` package
  (``pip install rendergraph[embree]``), float32, several times faster.  Geometry is
  translated and scaled to a ~100-unit box first (as trimesh does) so float32 keeps its
  precision at any scene scale.

trimesh's own pure-numpy engine (``trimesh.ray.ray_triangle``) needs ``rtree`` and runs at
about 0.001 Mrays/s on the teapot, too slow for per-pixel ray tracing, so it is not used;
see ``docs/ao.md`` for the measurements.

Conventions: rays are ``origin + t * unit(direction)``; a ray hits when some triangle is met
at ``0 < t <= max_distance`` (distances are Euclidean, in scene units, because directions
are normalized here).  Triangles are hit from either side.  Accelerators are kept in the
process memo (:data:`rendergraph.memo.MEMO`, kinds ``"bvh"`` and ``"embree"``) by the
geometry's content key, so repeated queries pay for the build once.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit

from ..memo import MEMO
from .parallel import for_blocks

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["EMBREE_EPSILON", "ENGINES", "FLOAT32_POSITION_ULPS", "OFFSET_ULPS", "RayStarts", "SurfacePoints",
           "TriangleBVH", "available_engines", "build_bvh", "cast_any_hit", "first_hit_distance",
           "float32_position_offset", "ray_starts", "ray_starts_reference", "ray_triangle_reference",
           "self_hit_offset", "surface_points", "terminator_lift"]

ENGINES = ("numba", "embree")
LEAF_SIZE = 4
_BINS = 16
_CHUNK = 4096  # rays per parallel work item (each item allocates one traversal stack)


@dataclass(frozen=True, eq=False)
class TriangleBVH:
    """A bounding-volume hierarchy over a triangle soup (numba engine).

    Attributes:
        node_lo, node_hi: ``(M, 3) float64`` node boxes, padded outward by a few ulps so
            rounding in the slab test never drops a triangle touching a box face.
        node_first: ``(M,) int64``: for leaves, the first triangle (into ``triangles``); for
            inner nodes, the left child (the right child is ``node_first + 1``).
        node_count: ``(M,) int64`` triangles in a leaf; 0 for inner nodes.
        triangles: ``(F, 3, 3) float64`` corners, in leaf order.
        face_index: ``(F,) int64`` original face index of each entry of ``triangles``.
        depth: depth of the deepest leaf (sizes the traversal stack).
    """

    node_lo: NDArray[np.float64]
    node_hi: NDArray[np.float64]
    node_first: NDArray[np.int64]
    node_count: NDArray[np.int64]
    triangles: NDArray[np.float64]
    face_index: NDArray[np.int64]
    depth: int

    @property
    def n_nodes(self) -> int:
        return int(self.node_first.shape[0])


# -- build -------------------------------------------------------------------------------------


@njit(cache=True)
def _area(lo, hi):  # pragma: no cover - compiled
    dx, dy, dz = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    if dx < 0.0:
        return 0.0
    return dx * dy + dy * dz + dz * dx


@njit(cache=True)
def _build_kernel(tlo, thi, cen, leaf_size, n_bins):  # pragma: no cover - compiled
    n = tlo.shape[0]
    order = np.arange(n)
    cap = max(2 * n - 1, 1)
    node_lo = np.empty((cap, 3))
    node_hi = np.empty((cap, 3))
    node_first = np.zeros(cap, np.int64)
    node_count = np.zeros(cap, np.int64)
    st_node = np.empty(cap, np.int64)
    st_s = np.empty(cap, np.int64)
    st_e = np.empty(cap, np.int64)
    st_d = np.empty(cap, np.int64)
    top = 0
    st_node[0], st_s[0], st_e[0], st_d[0] = 0, 0, n, 0
    top = 1
    n_nodes = 1
    max_depth = 0
    bin_lo = np.empty((n_bins, 3))
    bin_hi = np.empty((n_bins, 3))
    bin_n = np.zeros(n_bins, np.int64)
    acc_lo = np.empty(3)
    acc_hi = np.empty(3)
    right_cost = np.empty(n_bins)
    keys = np.empty(n)
    while top > 0:
        top -= 1
        node, s, e, d = st_node[top], st_s[top], st_e[top], st_d[top]
        max_depth = max(max_depth, d)
        clo = np.full(3, np.inf)
        chi = np.full(3, -np.inf)
        for k in range(3):
            node_lo[node, k] = np.inf
            node_hi[node, k] = -np.inf
        for i in range(s, e):
            t = order[i]
            for k in range(3):
                node_lo[node, k] = min(node_lo[node, k], tlo[t, k])
                node_hi[node, k] = max(node_hi[node, k], thi[t, k])
                clo[k] = min(clo[k], cen[t, k])
                chi[k] = max(chi[k], cen[t, k])
        count = e - s
        axis = 0
        for k in range(1, 3):
            if chi[k] - clo[k] > chi[axis] - clo[axis]:
                axis = k
        extent = chi[axis] - clo[axis]
        if count <= leaf_size or not extent > 0.0:
            node_first[node] = s
            node_count[node] = count
            continue
        # Binned SAH along the widest centroid axis.
        for b in range(n_bins):
            bin_n[b] = 0
            for k in range(3):
                bin_lo[b, k] = np.inf
                bin_hi[b, k] = -np.inf
        scale = n_bins / extent
        for i in range(s, e):
            t = order[i]
            b = min(int((cen[t, axis] - clo[axis]) * scale), n_bins - 1)
            bin_n[b] += 1
            for k in range(3):
                bin_lo[b, k] = min(bin_lo[b, k], tlo[t, k])
                bin_hi[b, k] = max(bin_hi[b, k], thi[t, k])
        for k in range(3):
            acc_lo[k] = np.inf
            acc_hi[k] = -np.inf
        cnt = 0
        for b in range(n_bins - 1, 0, -1):
            cnt += bin_n[b]
            for k in range(3):
                acc_lo[k] = min(acc_lo[k], bin_lo[b, k])
                acc_hi[k] = max(acc_hi[k], bin_hi[b, k])
            right_cost[b] = cnt * _area(acc_lo, acc_hi)
        for k in range(3):
            acc_lo[k] = np.inf
            acc_hi[k] = -np.inf
        cnt = 0
        best, best_cost = -1, np.inf
        for b in range(n_bins - 1):
            cnt += bin_n[b]
            for k in range(3):
                acc_lo[k] = min(acc_lo[k], bin_lo[b, k])
                acc_hi[k] = max(acc_hi[k], bin_hi[b, k])
            if cnt == 0 or cnt == count:
                continue
            c = cnt * _area(acc_lo, acc_hi) + right_cost[b + 1]
            if c < best_cost:
                best, best_cost = b, c
        mid = s
        if best >= 0:
            # Partition order[s:e] so that triangles in bins <= best come first.
            j = e - 1
            i = s
            while i <= j:
                t = order[i]
                b = min(int((cen[t, axis] - clo[axis]) * scale), n_bins - 1)
                if b <= best:
                    i += 1
                else:
                    order[i] = order[j]
                    order[j] = t
                    j -= 1
            mid = i
        if mid == s or mid == e:
            # Every centroid fell into one bin: split at the median instead.
            for i in range(s, e):
                keys[i - s] = cen[order[i], axis]
            perm = np.argsort(keys[:count], kind="mergesort")
            seg = order[s:e].copy()
            for i in range(count):
                order[s + i] = seg[perm[i]]
            mid = s + count // 2
        left = n_nodes
        n_nodes += 2
        node_first[node] = left
        node_count[node] = 0
        st_node[top], st_s[top], st_e[top], st_d[top] = left + 1, mid, e, d + 1
        top += 1
        st_node[top], st_s[top], st_e[top], st_d[top] = left, s, mid, d + 1
        top += 1
    return node_lo[:n_nodes], node_hi[:n_nodes], node_first[:n_nodes], node_count[:n_nodes], order, max_depth


def build_bvh(positions: ArrayLike, faces: ArrayLike) -> TriangleBVH:
    """Build the numba engine's BVH.

    Args:
        positions: ``(V, 3)`` finite vertex positions (any space; rays must use the same).
        faces: ``(F, 3)`` integer vertex indices.

    Returns:
        A :class:`TriangleBVH`; with ``F == 0`` every ray misses.
    """
    pos = np.asarray(positions, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    tris = np.ascontiguousarray(pos[f]) if len(f) else np.zeros((0, 3, 3))
    if not np.isfinite(tris).all():
        raise ValueError("build_bvh: triangle corners must be finite")
    if len(tris) == 0:
        empty = np.zeros((0, 3))
        return TriangleBVH(empty, empty, np.zeros(0, np.int64), np.zeros(0, np.int64), tris,
                           np.zeros(0, np.int64), 0)
    tlo, thi = tris.min(axis=1), tris.max(axis=1)
    cen = (tlo + thi) * 0.5
    lo, hi, first, count, order, depth = _build_kernel(tlo, thi, cen, LEAF_SIZE, _BINS)
    # Pad boxes outward so a triangle lying in a box face survives the rounding of the slab test.
    pad = (hi - lo) * 1e-9 + np.maximum(np.abs(lo), np.abs(hi)) * 1e-12 + 1e-300
    return TriangleBVH(lo - pad, hi + pad, first, count, np.ascontiguousarray(tris[order]), order, int(depth))


# -- traversal ---------------------------------------------------------------------------------


@njit(cache=True)
def _box_entry(lo, hi, node, ox, oy, oz, dx, dy, dz, ix, iy, iz, tmax):  # pragma: no cover - compiled
    """Entry distance of the ray into box ``node`` within ``[0, tmax]``, or ``inf`` on a miss.

    Axes with a zero direction component are tested by containment, never by ``0 * inf``.
    """
    t0, t1 = 0.0, tmax
    if dx == 0.0:
        if ox < lo[node, 0] or ox > hi[node, 0]:
            return np.inf
    else:
        a, b = (lo[node, 0] - ox) * ix, (hi[node, 0] - ox) * ix
        if a > b:
            a, b = b, a
        t0, t1 = max(t0, a), min(t1, b)
    if dy == 0.0:
        if oy < lo[node, 1] or oy > hi[node, 1]:
            return np.inf
    else:
        a, b = (lo[node, 1] - oy) * iy, (hi[node, 1] - oy) * iy
        if a > b:
            a, b = b, a
        t0, t1 = max(t0, a), min(t1, b)
    if dz == 0.0:
        if oz < lo[node, 2] or oz > hi[node, 2]:
            return np.inf
    else:
        a, b = (lo[node, 2] - oz) * iz, (hi[node, 2] - oz) * iz
        if a > b:
            a, b = b, a
        t0, t1 = max(t0, a), min(t1, b)
    return t0 if t0 <= t1 else np.inf


@njit(cache=True)
def _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, tmax):  # pragma: no cover - compiled
    """Two-sided Moller-Trumbore without division until a hit is certain: ``t`` or ``inf``."""
    ax, ay, az = tri[k, 0, 0], tri[k, 0, 1], tri[k, 0, 2]
    e1x, e1y, e1z = tri[k, 1, 0] - ax, tri[k, 1, 1] - ay, tri[k, 1, 2] - az
    e2x, e2y, e2z = tri[k, 2, 0] - ax, tri[k, 2, 1] - ay, tri[k, 2, 2] - az
    px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return np.inf  # the ray is parallel to the triangle's plane (or the triangle is degenerate)
    sx, sy, sz = ox - ax, oy - ay, oz - az
    u = sx * px + sy * py + sz * pz
    qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
    v = dx * qx + dy * qy + dz * qz
    t = e2x * qx + e2y * qy + e2z * qz
    if det < 0.0:
        det, u, v, t = -det, -u, -v, -t
    # Barycentric bounds inclusive, so rays through a shared edge hit one of its triangles.
    if u < 0.0 or v < 0.0 or u + v > det or not t > 0.0 or t > tmax * det:
        return np.inf
    return t / det


@njit(cache=True)
def _trace(lo, hi, first, count, tri, stack, ox, oy, oz, dx, dy, dz, tmax, any_hit):  # pragma: no cover
    ix = 1.0 / dx if dx != 0.0 else 0.0
    iy = 1.0 / dy if dy != 0.0 else 0.0
    iz = 1.0 / dz if dz != 0.0 else 0.0
    best = np.inf
    limit = tmax
    if _box_entry(lo, hi, 0, ox, oy, oz, dx, dy, dz, ix, iy, iz, limit) == np.inf:
        return best
    top = 1
    stack[0] = 0
    while top > 0:
        top -= 1
        node = stack[top]
        c = count[node]
        if c > 0:
            f0 = first[node]
            for k in range(f0, f0 + c):
                t = _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, limit)
                if t < best:
                    best = t
                    limit = t
                    if any_hit:
                        return best
            continue
        left = first[node]
        tl = _box_entry(lo, hi, left, ox, oy, oz, dx, dy, dz, ix, iy, iz, limit)
        tr = _box_entry(lo, hi, left + 1, ox, oy, oz, dx, dy, dz, ix, iy, iz, limit)
        # Push the farther child first so the nearer one is visited first.
        if tl <= tr:
            if tr != np.inf:
                stack[top] = left + 1
                top += 1
            if tl != np.inf:
                stack[top] = left
                top += 1
        else:
            if tl != np.inf:
                stack[top] = left
                top += 1
            stack[top] = left + 1
            top += 1
    return best


@njit(cache=True, nogil=True, error_model="numpy")
def _trace_kernel(r0, r1, lo, hi, first, count, tri, depth, origins, dirs, tmax, any_hit, out):  # pragma: no cover
    n = origins.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for c in range(r0, r1):
        stack = np.empty(depth + 2, np.int64)
        for r in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            out[r] = _trace(lo, hi, first, count, tri, stack, origins[r, 0], origins[r, 1], origins[r, 2],
                            dirs[r, 0], dirs[r, 1], dirs[r, 2], tmax[r], any_hit)


# -- engines and caching -----------------------------------------------------------------------

def _triangles_of(geometry: Any) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    if hasattr(geometry, "geometry") and callable(geometry.geometry):  # a Scene
        geometry = geometry.geometry()
    return np.asarray(geometry.positions, dtype=np.float64), np.asarray(geometry.faces, dtype=np.int64)


def _geometry_key(geometry: Any) -> str:
    """The content key of the triangles: a ``SceneGeometry``'s ``content_key()``, else a digest
    of the positions and faces (for any other object that has them)."""
    geo = geometry.geometry() if hasattr(geometry, "geometry") and callable(geometry.geometry) else geometry
    key = getattr(geo, "content_key", None)
    if callable(key):
        return str(key())
    h = hashlib.sha256(b"rendergraph.raytrace.triangles/1")
    for a in _triangles_of(geo):
        h.update(f"{a.shape};".encode())
        h.update(np.ascontiguousarray(a))
    return h.hexdigest()


def bvh_for(geometry: Any) -> TriangleBVH:
    """The :class:`TriangleBVH` of ``geometry`` (a ``SceneGeometry``, a ``Scene`` or a BVH),
    built once per content and kept in the process memo (kind ``"bvh"``)."""
    if isinstance(geometry, TriangleBVH):
        return geometry
    return MEMO.get_or_build("bvh", _geometry_key(geometry), lambda: build_bvh(*_triangles_of(geometry)))


def available_engines() -> tuple[str, ...]:
    """The engines usable here: ``("numba",)`` plus ``"embree"`` when ``embreex`` imports."""
    try:
        import embreex.rtcore_scene  # noqa: F401
    except ImportError:
        return ("numba",)
    return ENGINES


class _Embree:
    """An embreex scene over the geometry, translated and scaled to a ~100-unit box (float32)."""

    def __init__(self, positions: NDArray[np.float64], faces: NDArray[np.int64]) -> None:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.origin = positions.min(axis=0) if len(positions) else np.zeros(3)
        extent = float(np.max(positions.max(axis=0) - self.origin)) if len(positions) else 0.0
        self.scale = 100.0 / extent if extent > 0 else 1.0
        self.empty = len(faces) == 0
        # Embree's copy of the geometry and its BVH are not visible from Python; for the memo's
        # budget, count the float32/int32 copy three times over.
        self.nbytes = 3 * (12 * len(positions) + 12 * len(faces))
        self.scene = rtcore_scene.EmbreeScene()
        if not self.empty:
            TriangleMesh(scene=self.scene, vertices=((positions - self.origin) * self.scale).astype(np.float32),
                         indices=faces.astype(np.int32))

    def occluded(self, origins: NDArray[np.float64], dirs: NDArray[np.float64],
                 tmax: NDArray[np.float64]) -> NDArray[np.bool_]:
        if self.empty:
            return np.zeros(len(origins), bool)
        o = ((origins - self.origin) * self.scale).astype(np.float32)
        t = np.minimum(tmax * self.scale, np.finfo(np.float32).max).astype(np.float32)
        return self.scene.run(o, dirs.astype(np.float32), dists=t, query="OCCLUDED") >= 0

    def first(self, origins: NDArray[np.float64], dirs: NDArray[np.float64],
              tmax: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.empty:
            return np.full(len(origins), np.inf)
        o = ((origins - self.origin) * self.scale).astype(np.float32)
        t = np.minimum(tmax * self.scale, np.finfo(np.float32).max).astype(np.float32)
        res = self.scene.run(o, dirs.astype(np.float32), dists=t, output=1)
        hit = res["geomID"] >= 0
        return np.where(hit, res["tfar"].astype(np.float64) / self.scale, np.inf)


def _embree_for(geometry: Any) -> _Embree:
    if "embree" not in available_engines():
        raise ImportError("the 'embree' ray engine needs the embreex package: pip install 'rendergraph[embree]'")
    return MEMO.get_or_build("embree", _geometry_key(geometry), lambda: _Embree(*_triangles_of(geometry)))


def _rays(origins: ArrayLike, directions: ArrayLike, max_distance: ArrayLike):
    o = np.ascontiguousarray(np.asarray(origins, dtype=np.float64).reshape(-1, 3))
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    if d.shape != o.shape:
        raise ValueError(f"origins {o.shape} and directions {d.shape} must both be (N, 3)")
    if not (np.isfinite(o).all() and np.isfinite(d).all()):
        raise ValueError("ray origins and directions must be finite")
    length = np.linalg.norm(d, axis=1, keepdims=True)
    if (length == 0).any():
        raise ValueError(f"{int((length == 0).sum())} ray direction(s) are zero vectors")
    d = np.ascontiguousarray(d / length)
    t = np.ascontiguousarray(np.broadcast_to(np.asarray(max_distance, dtype=np.float64), (len(o),)))
    if np.isnan(t).any() or (t < 0).any():
        raise ValueError("max_distance must be >= 0 (inf allowed), never NaN")
    return o, d, t


def _check_engine(engine: str) -> None:
    if engine not in ENGINES:
        raise ValueError(f"unknown ray engine {engine!r}; use one of {', '.join(ENGINES)}")


def first_hit_distance(scene_geometry: Any, origins: ArrayLike, directions: ArrayLike,
                       max_distance: ArrayLike = np.inf, *, engine: str = "numba") -> NDArray[np.float64]:
    """Distance to the nearest triangle along each ray.

    Args:
        scene_geometry: a :class:`~rendergraph.scene.geometry.SceneGeometry` (or a ``Scene``,
            or a :class:`TriangleBVH` for the numba engine); rays are in its space (world).
        origins: ``(N, 3)`` ray origins.
        directions: ``(N, 3)`` non-zero directions (normalized here).
        max_distance: ``(N,)`` or scalar, ``>= 0``; ``inf`` for unbounded rays.
        engine: ``"numba"`` or ``"embree"``.

    Returns:
        ``(N,) float64``: the smallest ``t`` with ``0 < t <= max_distance`` where the ray meets a
        triangle, ``inf`` where it meets none.
    """
    _check_engine(engine)
    o, d, t = _rays(origins, directions, max_distance)
    if engine == "embree":
        return _embree_for(scene_geometry).first(o, d, t)
    bvh = bvh_for(scene_geometry)
    out = np.full(len(o), np.inf)
    if bvh.n_nodes and len(o):
        for_blocks(_trace_kernel, -(-len(o) // _CHUNK), bvh.node_lo, bvh.node_hi, bvh.node_first, bvh.node_count,
                   bvh.triangles, bvh.depth, o, d, t, False, out)
    return out


def cast_any_hit(scene_geometry: Any, origins: ArrayLike, directions: ArrayLike, max_distance: ArrayLike,
                 *, engine: str = "numba") -> NDArray[np.bool_]:
    """Whether each ray meets any triangle at ``0 < t <= max_distance`` (shadow / AO rays).

    Arguments as :func:`first_hit_distance`; stops at the first triangle found, so it is
    cheaper.  Returns ``(N,) bool``.
    """
    _check_engine(engine)
    o, d, t = _rays(origins, directions, max_distance)
    if engine == "embree":
        return _embree_for(scene_geometry).occluded(o, d, t)
    bvh = bvh_for(scene_geometry)
    out = np.full(len(o), np.inf)
    if bvh.n_nodes and len(o):
        for_blocks(_trace_kernel, -(-len(o) // _CHUNK), bvh.node_lo, bvh.node_hi, bvh.node_first, bvh.node_count,
                   bvh.triangles, bvh.depth, o, d, t, True, out)
    return out < np.inf


def ray_triangle_reference(triangles: ArrayLike, origins: ArrayLike, directions: ArrayLike,
                           max_distance: ArrayLike = np.inf) -> NDArray[np.float64]:
    """Brute force, every ray against every triangle, in numpy: the numba engine's reference.

    Args:
        triangles: ``(F, 3, 3)`` corners.
        origins, directions, max_distance: as :func:`first_hit_distance`.

    Returns:
        ``(N,) float64`` nearest hit distance or ``inf``, by the same arithmetic as the numba
        kernel, so the two agree exactly.  Memory is ``O(N * F)``: small inputs only.
    """
    o, d, tmax = _rays(origins, directions, max_distance)
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    if len(tri) == 0 or len(o) == 0:
        return np.full(len(o), np.inf)
    a = tri[None, :, 0, :]
    e1 = tri[None, :, 1, :] - a
    e2 = tri[None, :, 2, :] - a
    dx, dy, dz = (d[:, None, k] for k in range(3))
    px = dy * e2[..., 2] - dz * e2[..., 1]
    py = dz * e2[..., 0] - dx * e2[..., 2]
    pz = dx * e2[..., 1] - dy * e2[..., 0]
    det = e1[..., 0] * px + e1[..., 1] * py + e1[..., 2] * pz
    s = o[:, None, :] - a
    sx, sy, sz = s[..., 0], s[..., 1], s[..., 2]
    u = sx * px + sy * py + sz * pz
    qx = sy * e1[..., 2] - sz * e1[..., 1]
    qy = sz * e1[..., 0] - sx * e1[..., 2]
    qz = sx * e1[..., 1] - sy * e1[..., 0]
    v = dx * qx + dy * qy + dz * qz
    t = e2[..., 0] * qx + e2[..., 1] * qy + e2[..., 2] * qz
    sign = np.where(det < 0, -1.0, 1.0)
    det, u, v, t = det * sign, u * sign, v * sign, t * sign
    with np.errstate(over="ignore", invalid="ignore"):
        ok = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= det) & (t > 0) & (t <= tmax[:, None] * det)
        dist = np.where(ok, t / np.where(ok, det, 1.0), np.inf)
    return dist.min(axis=1)


# -- ray origins on a surface ----------------------------------------------------------------------
#
# A secondary ray leaving a surface point must not meet the surface it leaves.  Moving the
# origin by a fixed fraction of the scene's size does that, but also skips every occluder
# nearer than that length, which grows with the scene (a ground plane 2e5 units wide then hides
# a teapot's contact shadow).  Following Waechter and Binder ("A Fast and Robust Method for
# Avoiding Self-Intersection", Ray Tracing Gems, ch. 6), the offset here is instead derived
# from the rounding error that can actually put the origin on the wrong side: a number of
# float64 ulps of the magnitudes that enter the arithmetic near that point (the point's and
# its triangle's coordinates, and the triangle's size over the sine of its corner angle, which
# bounds the rounding of the Moller-Trumbore determinants), applied along the triangle's
# geometric normal.  The point itself is first recomputed in float64 on the triangle's plane,
# so the float32 rounding of a G-buffer position does not enter at all.

#: Ray origins move off the recomputed surface point by this many float64 ulps
#: (``2**-52``) of :attr:`SurfacePoints.scale`.  ``tests/test_raytraced_ao.py`` finds no
#: self-hit on random flat fans and convex spheres from 1e-5 to 1e5 units (float32-rounded
#: inputs, rays down to 1e-8 rad from grazing) already at 1 ulp; 256 leaves room for rounding
#: paths the tests do not take, and is still a relative offset of 6e-14.
OFFSET_ULPS = 256.0
#: When only a float32 position is known (no face id), its rounding is up to half an ulp per
#: component, ``sqrt(3) * 2**-24`` of its largest coordinate in all: the origin moves this many
#: ``2**-24`` of that coordinate along the normal, enough for a normal up to 77 degrees from
#: the face's.
FLOAT32_POSITION_ULPS = 8.0
_SLIVER_CAP = 1e4  # 1 / sin of the sharpest corner that is still honoured (0.006 degrees)
#: The ``embree`` engine is float32 in a box scaled to the scene's extent, so its rounding is a
#: fraction of the whole scene, not of the point: its rays start this fraction of the scene's
#: bounding-box diagonal farther out (not scale-free; the numba engine needs none of it).
EMBREE_EPSILON = 1e-4


@dataclass(frozen=True)
class SurfacePoints:
    """Surface points recomputed in float64 on their triangles (see :func:`surface_points`).

    Attributes:
        points: ``(N, 3) float64`` the given points moved onto their face's plane.
        normals: ``(N, 3) float64`` unit geometric normals, ``(b - a) x (c - a)`` (the face's
            front side); 0 for a degenerate face.
        scale: ``(N,) float64`` length whose float64 ulps bound the rounding near the point:
            the largest absolute coordinate of the point and of the face's corners, plus the
            face's longest edge over the sine of its corner at ``a`` (capped at 1e4).
        valid: ``(N,) bool``, false for a degenerate face (no plane: point and scale as given).
    """

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    scale: NDArray[np.float64]
    valid: NDArray[np.bool_]


def surface_points(geometry: Any, face_id: ArrayLike, points: ArrayLike) -> SurfacePoints:
    """Project each point onto the plane of its face, in float64, with the face's normal.

    Args:
        geometry: a ``SceneGeometry`` (or a ``Scene``) whose ``faces`` the ids index; world space.
        face_id: ``(N,)`` integer face indices (the G-buffer's ``face_id``), all valid.
        points: ``(N, 3)`` points near those faces, same space (e.g. G-buffer positions, whose
            float32 rounding this removes).

    Returns:
        :class:`SurfacePoints`.

    Raises:
        ValueError: a face id is out of range (the buffer belongs to other geometry).
    """
    positions, faces = _triangles_of(geometry)
    fid = np.asarray(face_id, dtype=np.int64).reshape(-1)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if fid.size and (fid.min() < 0 or fid.max() >= len(faces)):
        raise ValueError(f"face ids run from {int(fid.min())} to {int(fid.max())} but the geometry has "
                         f"{len(faces)} faces: pass the face_id buffer of a G-buffer of this scene")
    tri = positions[faces[fid]]  # (N, 3, 3)
    a = tri[:, 0]
    e1, e2 = tri[:, 1] - a, tri[:, 2] - a
    g = np.cross(e1, e2)
    gl = np.linalg.norm(g, axis=1)
    l1, l2 = np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1)
    valid = gl > 0.0
    n = np.divide(g, gl[:, None], out=np.zeros_like(g), where=valid[:, None])
    on_plane = p - np.sum((p - a) * n, axis=1, keepdims=True) * n
    longest = np.maximum(np.maximum(l1, l2), np.linalg.norm(tri[:, 2] - tri[:, 1], axis=1))
    inv_sin = np.divide(l1 * l2, gl, out=np.full_like(gl, _SLIVER_CAP), where=valid)
    scale = (np.maximum(np.abs(on_plane).max(axis=1), np.abs(tri).max(axis=(1, 2)))
             + longest * np.minimum(inv_sin, _SLIVER_CAP))
    return SurfacePoints(points=np.where(valid[:, None], on_plane, p), normals=n, scale=scale, valid=valid)


def self_hit_offset(scale: ArrayLike) -> NDArray[np.float64]:
    """The origin offset for :attr:`SurfacePoints.scale`: ``OFFSET_ULPS * 2**-52 * scale``."""
    return OFFSET_ULPS * 2.0 ** -52 * np.asarray(scale, dtype=np.float64)


def float32_position_offset(view_points: ArrayLike) -> NDArray[np.float64]:
    """Offset covering the float32 rounding of ``(N, 3)`` view-space points (no face known):
    ``FLOAT32_POSITION_ULPS * 2**-24 * max |coordinate|`` per point."""
    return FLOAT32_POSITION_ULPS * 2.0 ** -24 * np.abs(np.asarray(view_points, dtype=np.float64)).max(axis=1)


def terminator_lift(geometry: Any, face_id: ArrayLike, points: ArrayLike, side: ArrayLike) -> NDArray[np.float64]:
    """Points on flat triangles lifted to the smooth surface their vertex normals describe.

    Shading normals belong to a smooth surface; the triangles are flat.  Near a curved
    object's terminator the shading normal still faces a light that the triangle's own plane
    hides, and a ray from the flat triangle meets the triangle (or its neighbour) at once:
    a dark fringe that neither the shading nor a shadow map shows (the "shadow terminator"
    problem).  Following Hanika ("Hacking the Shadow Terminator", *Ray Tracing Gems II*,
    ch. 4), each point is moved, for each corner ``i``, onto the tangent plane of that
    corner's normal where it lies below it, and the three are blended with the point's
    barycentrics: ``p' = sum_i b_i (p - min(0, (p - v_i) . n_i) n_i)``.  Where the mesh is
    convex this lifts the point by about ``edge^2 / (8 radius of curvature)``; where it is
    flat or concave it moves nothing.  The lift is the mesh's own geometry, so it scales with
    the object, not the scene.

    Args:
        geometry: a ``SceneGeometry`` with per-vertex ``normals``; without them (or for a
            corner with a zero normal) nothing moves.
        face_id: ``(N,)`` face of each point.
        points: ``(N, 3) float64`` points on those faces' planes.
        side: ``(N,)`` +1 or -1: which side of the face is the outside (its front, or the
            back seen by the camera); the corner normals are turned to it.

    Returns:
        ``(N, 3) float64``.
    """
    geo = geometry.geometry() if hasattr(geometry, "geometry") and callable(geometry.geometry) else geometry  # a Scene
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = getattr(geo, "normals", None)
    if normals is None or len(p) == 0:
        return p
    positions, faces = _triangles_of(geo)
    f = faces[np.asarray(face_id, dtype=np.int64).reshape(-1)]
    v = positions[f]  # (N, 3, 3)
    n = np.asarray(normals, dtype=np.float64)[f] * np.asarray(side, dtype=np.float64).reshape(-1, 1, 1)
    e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    g = np.cross(e1, e2)
    gg = np.sum(g * g, axis=1)
    ok = gg > 0.0
    d = p - v[:, 0]
    b1 = np.sum(np.cross(d, e2) * g, axis=1) / np.where(ok, gg, 1.0)
    b2 = np.sum(np.cross(e1, d) * g, axis=1) / np.where(ok, gg, 1.0)
    b = np.clip(np.stack([1.0 - b1 - b2, b1, b2], axis=1), 0.0, 1.0)
    b /= np.maximum(b.sum(axis=1, keepdims=True), 1e-300)
    below = np.minimum(np.sum((p[:, None, :] - v) * n, axis=2), 0.0)  # (N, 3): height under each tangent plane
    lifted = np.sum(b[:, :, None] * (p[:, None, :] - below[:, :, None] * n), axis=1)
    return np.where(ok[:, None], lifted, p)


@dataclass(frozen=True)
class RayStarts:
    """Where the secondary rays of ``N`` G-buffer pixels start (see :func:`ray_starts`).

    Attributes:
        origins: ``(N, 3) float64`` world-space ray origins, already offset off the surface.
        shading_normals: ``(N, 3) float64`` the pixels' (G-buffer) normals in world space, unit:
            what N.L tests and AO hemispheres use.
        offset_normals: ``(N, 3) float64`` unit direction each origin was moved along: the
            face's geometric normal on the camera's side where a face id is known, else the
            shading normal.
        offsets: ``(N,) float64`` how far it was moved, scene units.
    """

    origins: NDArray[np.float64]
    shading_normals: NDArray[np.float64]
    offset_normals: NDArray[np.float64]
    offsets: NDArray[np.float64]


@njit(cache=True, nogil=True, error_model="numpy")
def _starts_kernel(r0, r1, p_view, n_view, rot, shift, pos, faces, normals, fid, use_fid, extra, origins, shading,
                   along, offsets):  # pragma: no cover - compiled
    """:func:`ray_starts_reference`'s arithmetic per pixel, in one parallel pass."""
    u64 = OFFSET_ULPS * 2.0 ** -52
    u32 = FLOAT32_POSITION_ULPS * 2.0 ** -24
    ex = -(shift[0] * rot[0, 0] + shift[1] * rot[1, 0] + shift[2] * rot[2, 0])
    ey = -(shift[0] * rot[0, 1] + shift[1] * rot[1, 1] + shift[2] * rot[2, 1])
    ez = -(shift[0] * rot[0, 2] + shift[1] * rot[1, 2] + shift[2] * rot[2, 2])
    lift = normals.shape[0] > 0
    for k in range(r0, r1):
        px, py, pz = np.float64(p_view[k, 0]), np.float64(p_view[k, 1]), np.float64(p_view[k, 2])
        nx, ny, nz = np.float64(n_view[k, 0]), np.float64(n_view[k, 1]), np.float64(n_view[k, 2])
        nl = np.sqrt(nx * nx + ny * ny + nz * nz)
        nx, ny, nz = nx / nl, ny / nl, nz / nl
        dx, dy, dz = px - shift[0], py - shift[1], pz - shift[2]
        wx = dx * rot[0, 0] + dy * rot[1, 0] + dz * rot[2, 0]
        wy = dx * rot[0, 1] + dy * rot[1, 1] + dz * rot[2, 1]
        wz = dx * rot[0, 2] + dy * rot[1, 2] + dz * rot[2, 2]
        sx = nx * rot[0, 0] + ny * rot[1, 0] + nz * rot[2, 0]
        sy = nx * rot[0, 1] + ny * rot[1, 1] + nz * rot[2, 1]
        sz = nx * rot[0, 2] + ny * rot[1, 2] + nz * rot[2, 2]
        sl = np.sqrt(sx * sx + sy * sy + sz * sz)
        sx, sy, sz = sx / sl, sy / sl, sz / sl
        off = u32 * max(abs(px), abs(py), abs(pz)) + u64 * max(abs(wx), abs(wy), abs(wz))
        gx, gy, gz = sx, sy, sz
        if use_fid:
            i0, i1, i2 = faces[fid[k], 0], faces[fid[k], 1], faces[fid[k], 2]
            ax, ay, az = pos[i0, 0], pos[i0, 1], pos[i0, 2]
            e1x, e1y, e1z = pos[i1, 0] - ax, pos[i1, 1] - ay, pos[i1, 2] - az
            e2x, e2y, e2z = pos[i2, 0] - ax, pos[i2, 1] - ay, pos[i2, 2] - az
            cx, cy, cz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
            gg = cx * cx + cy * cy + cz * cz
            gl = np.sqrt(gg)
            if gl > 0.0:
                ux, uy, uz = cx / gl, cy / gl, cz / gl
                h = (wx - ax) * ux + (wy - ay) * uy + (wz - az) * uz
                qx, qy, qz = wx - h * ux, wy - h * uy, wz - h * uz
                l1 = np.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
                l2 = np.sqrt(e2x * e2x + e2y * e2y + e2z * e2z)
                fx, fy, fz = pos[i2, 0] - pos[i1, 0], pos[i2, 1] - pos[i1, 1], pos[i2, 2] - pos[i1, 2]
                longest = max(l1, l2, np.sqrt(fx * fx + fy * fy + fz * fz))
                corners = 0.0
                for v in (i0, i1, i2):
                    corners = max(corners, abs(pos[v, 0]), abs(pos[v, 1]), abs(pos[v, 2]))
                scale = max(max(abs(qx), abs(qy), abs(qz)), corners) + longest * min(l1 * l2 / gl, _SLIVER_CAP)
                side = np.sign(ux * (ex - qx) + uy * (ey - qy) + uz * (ez - qz))
                if side == 0.0:
                    side = np.sign(ux * sx + uy * sy + uz * sz)
                if side == 0.0:
                    side = 1.0
                gx, gy, gz = ux * side, uy * side, uz * side
                if lift:
                    rx, ry, rz = qx - ax, qy - ay, qz - az
                    b1 = ((ry * e2z - rz * e2y) * cx + (rz * e2x - rx * e2z) * cy + (rx * e2y - ry * e2x) * cz) / gg
                    b2 = ((e1y * rz - e1z * ry) * cx + (e1z * rx - e1x * rz) * cy + (e1x * ry - e1y * rx) * cz) / gg
                    c0 = min(max(1.0 - b1 - b2, 0.0), 1.0)
                    c1 = min(max(b1, 0.0), 1.0)
                    c2 = min(max(b2, 0.0), 1.0)
                    total = max(c0 + c1 + c2, 1e-300)
                    lx = ly = lz = 0.0
                    for v, c in ((i0, c0), (i1, c1), (i2, c2)):
                        mx, my, mz = normals[v, 0] * side, normals[v, 1] * side, normals[v, 2] * side
                        below = min((qx - pos[v, 0]) * mx + (qy - pos[v, 1]) * my + (qz - pos[v, 2]) * mz, 0.0)
                        lx += c / total * (qx - below * mx)
                        ly += c / total * (qy - below * my)
                        lz += c / total * (qz - below * mz)
                    qx, qy, qz = lx, ly, lz
                wx, wy, wz = qx, qy, qz
                off = u64 * max(scale, max(abs(qx), abs(qy), abs(qz)))
        off += extra
        origins[k, 0] = wx + off * gx
        origins[k, 1] = wy + off * gy
        origins[k, 2] = wz + off * gz
        shading[k, 0], shading[k, 1], shading[k, 2] = sx, sy, sz
        along[k, 0], along[k, 1], along[k, 2] = gx, gy, gz
        offsets[k] = off


def ray_starts(geometry: Any, view: ArrayLike, position: ArrayLike, normal: ArrayLike,
               face_id: ArrayLike | None = None, *, bias: float = 0.0, engine: str = "numba") -> RayStarts:
    """Ray origins for secondary rays from G-buffer pixels, off their surface by a scale-free amount.

    Args:
        geometry: the scene's ``SceneGeometry`` (world space), which ``face_id`` indexes.
        view: ``(4, 4)`` rigid world-to-view matrix of the camera that made the buffers.
        position: ``(N, 3)`` view-space positions of the pixels (float32 G-buffer values).
        normal: ``(N, 3)`` their view-space shading normals (non-zero).
        face_id: ``(N,)`` their faces (the G-buffer's ``face_id``), or ``None``.
        bias: extra offset along the offset normal, scene units, ``>= 0``.
        engine: the engine the rays go to (``"embree"`` adds :data:`EMBREE_EPSILON`).

    With ``face_id``, each point is recomputed in float64 on its face's plane
    (:func:`surface_points`), lifted to the smooth surface of the face's vertex normals where
    the mesh is convex (:func:`terminator_lift`), and moved :func:`self_hit_offset`
    (``OFFSET_ULPS`` float64 ulps of its scale) along the face's geometric normal, turned to
    the camera's side (the side the pixel sees).  Without it, the point is moved along the shading normal by
    :func:`float32_position_offset` (the float32 rounding of a view-space position) plus the
    same float64 term.  Neither depends on the scene's extent.
    """
    v = np.asarray(view, dtype=np.float64)
    rot, shift = v[:3, :3], v[:3, 3]
    p_view = np.ascontiguousarray(np.asarray(position).reshape(-1, 3), dtype=np.float32)
    n_view = np.ascontiguousarray(np.asarray(normal).reshape(-1, 3), dtype=np.float32)
    positions, faces = _triangles_of(geometry)
    use_fid = face_id is not None
    fid = np.ascontiguousarray(np.asarray(face_id, dtype=np.int64).reshape(-1) if use_fid else np.zeros(0, np.int64))
    geo = geometry.geometry() if hasattr(geometry, "geometry") and callable(geometry.geometry) else geometry
    normals = getattr(geo, "normals", None)
    normals = np.ascontiguousarray(normals if normals is not None and use_fid else np.zeros((0, 3)), np.float64)
    extra = float(bias)
    if engine == "embree":
        diagonal = float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0))) if len(positions) else 0.0
        extra += EMBREE_EPSILON * diagonal
    n = len(p_view)
    origins, shading, along, offsets = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
    for_blocks(_starts_kernel, n, p_view, n_view, np.ascontiguousarray(rot), np.ascontiguousarray(shift),
               np.ascontiguousarray(positions), np.ascontiguousarray(faces), normals, fid, use_fid, extra, origins,
               shading, along, offsets, block=1 << 14)
    return RayStarts(origins=origins, shading_normals=shading, offset_normals=along, offsets=offsets)


def ray_starts_reference(geometry: Any, view: ArrayLike, position: ArrayLike, normal: ArrayLike,
               face_id: ArrayLike | None = None, *, bias: float = 0.0, engine: str = "numba") -> RayStarts:
    """numpy twin of :func:`ray_starts`, built from :func:`surface_points` and :func:`terminator_lift`
    (agrees to a few ulps: numpy and LLVM sum some products in another order)."""
    v = np.asarray(view, dtype=np.float64)
    rot, shift = v[:3, :3], v[:3, 3]
    p_view = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    n_view = np.asarray(normal, dtype=np.float64).reshape(-1, 3)
    n_view = n_view / np.linalg.norm(n_view, axis=1, keepdims=True)
    # The view matrix is rigid: its inverse is the transpose of the rotation.
    points = (p_view - shift) @ rot
    shading = n_view @ rot
    shading /= np.linalg.norm(shading, axis=1, keepdims=True)
    offsets = float32_position_offset(p_view) + self_hit_offset(np.abs(points).max(axis=1, initial=0.0))
    along = shading
    if face_id is not None:
        fid = np.asarray(face_id, dtype=np.int64).reshape(-1)
        sp = surface_points(geometry, fid, points)
        eye = -(shift @ rot)
        side = np.sign(np.sum(sp.normals * (eye - sp.points), axis=1))
        side = np.where(side == 0.0, np.sign(np.sum(sp.normals * shading, axis=1)), side)  # seen edge-on
        side = np.where(side == 0.0, 1.0, side)
        along = np.where(sp.valid[:, None], sp.normals * side[:, None], shading)
        points = np.where(sp.valid[:, None], terminator_lift(geometry, fid, sp.points, side), sp.points)
        offsets = np.where(sp.valid, self_hit_offset(np.maximum(sp.scale, np.abs(points).max(axis=1))), offsets)
    if engine == "embree":
        pos = _triangles_of(geometry)[0]
        diagonal = float(np.linalg.norm(pos.max(axis=0) - pos.min(axis=0))) if len(pos) else 0.0
        offsets = offsets + EMBREE_EPSILON * diagonal
    offsets = offsets + float(bias)
    return RayStarts(origins=points + offsets[:, None] * along, shading_normals=shading, offset_normals=along,
                     offsets=offsets)

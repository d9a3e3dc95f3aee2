"""Line drawing for the stylized passes: Bresenham segments, mesh edges, homogeneous clipping.

Pipeline of a wireframe (each step a pure function here, numba where it loops):

1. :func:`scene_topology` (:func:`weld_vertices`, :func:`unique_edges`): the undirected
   edges of a scene's triangles, each once, also where faces are split at seams
   (coincident object-space positions are one vertex); kept in the process memo per geometry.
2. :func:`to_clip` and :func:`project_edges` / :func:`project_segments`: clip the 3-D
   segments in clip space, before the divide, against the near and far planes and a guard
   band (Liang-Barsky in homogeneous coordinates, so a segment crossing the near plane is
   shortened, never inverted), then round the projected endpoints to pixel indices.
3. :func:`draw_packed` / :func:`draw_segments`: integer Bresenham for all octants (numba),
   clipped to the image without changing which pixels the unclipped line has, with an
   optional hidden-line test against a depth buffer.
4. :func:`dilate`: widen the one-pixel lines with a square or disk footprint.

Each numba kernel has a plain reference it is tested against: :func:`bresenham_reference`,
:func:`project_segments_reference`, :func:`dilate_reference`.

**Rounding.** A projected point at screen position ``(x, y)`` (pixels, origin top-left, y
down; see docs/conventions.md) is drawn in pixel ``(row, col) = (floor(y), floor(x))``:
the pixel whose centre ``(col + 0.5, row + 0.5)`` is nearest.  Endpoints are integer pixel
indices from then on.

**The Bresenham pixel set** of integer endpoints ``a, b`` is defined canonically: order the
endpoints so that ``a`` is the lexicographically smaller ``(x, y)``; let the major axis be
the one with the larger extent ``n = max(|dx|, |dy|)`` (x on ties) and ``d`` the other
extent.  Step ``k = 0..n`` draws the pixel at major offset ``k`` and minor offset
``floor((2 k d + n) / (2 n))``, i.e. ``k d / n`` rounded half up.  So a segment has exactly
``n + 1`` pixels, is 8-connected, and drawing ``a -> b`` or ``b -> a`` gives the same
pixels (the textbook loop is not symmetric where ``k d / n`` is exactly half-integer).
:func:`bresenham_reference` is the textbook decision-variable loop with this ordering.
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit

from ..errors import ParameterError
from ..memo import MEMO
from .parallel import for_blocks

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

#: Line coverage in [0, 1] (the ``lines`` semantic); the wireframe and outline masks.

GUARD_PX = 1 << 17
"""Half-width of the guard band, in pixels: projected endpoints are clipped to within
``+-2**17`` px of the image centre, which keeps every Bresenham product below ``2**40``
(int64) while being far enough out that the clipped part is never visible."""

_FOOTPRINTS = ("square", "disk")


# ---------------------------------------------------------------------------- Bresenham


def bresenham_reference(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """The pixels ``(x, y)`` of the segment, by the textbook Bresenham loop (pure Python).

    The reference that :func:`draw_segments` is tested against, pixel for pixel.  The
    endpoints are put in lexicographic ``(x, y)`` order first, so the result does not depend
    on the direction; the decision rule ``D >= 0`` rounds half-way cases up (away from the
    first endpoint), as the module docstring defines.
    """
    if (x1, y1) < (x0, y0):
        x0, y0, x1, y1 = x1, y1, x0, y0
    steep = abs(y1 - y0) > abs(x1 - x0)
    u0, v0, u1, v1 = (y0, x0, y1, x1) if steep else (x0, y0, x1, y1)
    du, dv = abs(u1 - u0), abs(v1 - v0)
    su = 1 if u1 >= u0 else -1
    sv = 1 if v1 >= v0 else -1
    d = 2 * dv - du
    v = v0
    out = []
    for k in range(du + 1):
        u = u0 + su * k
        out.append((v, u) if steep else (u, v))
        if d >= 0:
            v += sv
            d -= 2 * du
        d += 2 * dv
    return out


@njit(cache=True)
def _draw_kernel(seg, attr, keep, depth, tolerance, use_depth, out):  # pragma: no cover - compiled
    """Draw every segment of ``seg`` into ``out`` (see :func:`draw_segments`).

    ``seg`` (S, 4) int64 ``x0, y0, x1, y1``; ``keep`` (S,) bool, segments to draw;
    ``attr`` (S, 4) float64 ``q0, q1, r0, r1`` with
    ``q = 1 / w`` and ``r = depth / w`` at the endpoints (affine in screen space, so the
    depth at step ``k`` is ``lerp(r) / lerp(q)``, perspective-correct).
    """
    height, width = out.shape
    for s in range(seg.shape[0]):
        if not keep[s]:
            continue
        x0, y0, x1, y1 = seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3]
        q0, q1, r0, r1 = attr[s, 0], attr[s, 1], attr[s, 2], attr[s, 3]
        if x1 < x0 or (x1 == x0 and y1 < y0):  # canonical order: the pixel set is symmetric
            x0, y0, x1, y1 = x1, y1, x0, y0
            q0, q1, r0, r1 = q1, q0, r1, r0
        dx = x1 - x0  # >= 0
        dy = y1 - y0
        x_major = dx >= abs(dy)
        if x_major:
            u0, su, n, v0, dm, u_size, v_size = x0, 1, dx, y0, abs(dy), width, height
            sv = 1 if dy >= 0 else -1
        else:
            u0, n, v0, sv, dm, u_size, v_size = y0, abs(dy), x0, 1, dx, height, width
            su = 1 if dy >= 0 else -1
        # Steps whose major coordinate lies in the image.
        if su == 1:
            k_lo, k_hi = max(0, -u0), min(n, u_size - 1 - u0)
        else:
            k_lo, k_hi = max(0, u0 - u_size + 1), min(n, u0)
        # Steps whose minor offset m_k = floor((2 k dm + n) / 2n) lies in [lo, hi]; m_k is
        # non-decreasing in k, so each bound is one inequality solved in integers.
        if sv == 1:
            lo, hi = -v0, v_size - 1 - v0
        else:
            lo, hi = v0 - v_size + 1, v0
        if hi < 0 or lo > dm:
            continue
        if lo > 0:  # m_k >= lo  <=>  k >= (2 lo - 1) n / (2 dm)
            a, b = (2 * lo - 1) * n, 2 * dm
            k_lo = max(k_lo, (a + b - 1) // b)
        if hi < dm:  # m_k <= hi  <=>  k < (2 hi + 1) n / (2 dm)
            a, b = (2 * hi + 1) * n, 2 * dm
            k_hi = min(k_hi, (a + b - 1) // b - 1)
        if k_lo > k_hi:
            continue
        two_n = 2 * n
        if n == 0:
            m, rem = 0, 0
            two_n = 1
        else:
            num = 2 * k_lo * dm + n
            m = num // two_n
            rem = num - m * two_n
        inv_n = 1.0 / n if n > 0 else 0.0
        for k in range(k_lo, k_hi + 1):
            u = u0 + su * k
            v = v0 + sv * m
            if x_major:
                x, y = u, v
            else:
                x, y = v, u
            visible = True
            if use_depth:
                t = k * inv_n
                z = (r0 + t * (r1 - r0)) / (q0 + t * (q1 - q0))
                # inf * (1 + tol) is inf: the background never hides a line.
                visible = not (z > depth[y, x] * (1.0 + tolerance))
            if visible:
                out[y, x] = 1
            rem += 2 * dm
            if rem >= two_n:
                rem -= two_n
                m += 1


def draw_segments(p0: ArrayLike, p1: ArrayLike, width: int, height: int, *, depth: np.ndarray | None = None,
                  inv_w: ArrayLike | None = None, depth_over_w: ArrayLike | None = None,
                  tolerance: float = 0.01) -> NDArray[np.bool_]:
    """Bresenham segments into a ``height x width`` mask, clipped to the image.

    Args:
        p0, p1: ``(S, 2)`` integer pixel endpoints ``(x, y)`` = ``(col, row)``, any value
            (off-image endpoints are fine; only the pixels inside the image are visited).
        width, height: image size in pixels.
        depth: optional ``(H, W)`` or ``(H, W, 1)`` linear view depth, ``+inf`` where empty:
            a pixel of a segment is drawn only if the segment's depth there is at most
            ``depth * (1 + tolerance)`` (hidden-line removal).
        inv_w, depth_over_w: ``(S, 2)`` per-endpoint ``1 / w_clip`` and
            ``linear depth / w_clip`` (both affine in screen space); required with ``depth``.
            For a perspective camera ``w_clip`` is the linear depth, so ``depth_over_w`` is 1.
        tolerance: relative depth tolerance (fraction of the depth) of the hidden-line test.

    Returns:
        ``(H, W) bool``: the union of the segments' Bresenham pixel sets (module docstring)
        restricted to the image, minus the hidden pixels.
    """
    seg = np.concatenate([np.asarray(p0, dtype=np.int64).reshape(-1, 2), np.asarray(p1, dtype=np.int64).reshape(-1, 2)],
                         axis=1)
    attr = None
    if depth is not None:
        if inv_w is None or depth_over_w is None:
            raise ParameterError("hidden-line removal needs inv_w and depth_over_w per endpoint", param="depth")
        attr = np.concatenate([np.asarray(inv_w, dtype=np.float64).reshape(-1, 2),
                               np.asarray(depth_over_w, dtype=np.float64).reshape(-1, 2)], axis=1)
    return draw_packed(seg, width, height, attr=attr, depth=depth, tolerance=tolerance)


def draw_packed(seg: NDArray[np.int64], width: int, height: int, *, attr: NDArray[np.float64] | None = None,
                keep: NDArray[np.bool_] | None = None, depth: np.ndarray | None = None,
                tolerance: float = 0.01) -> NDArray[np.bool_]:
    """:func:`draw_segments` on packed arrays (as :func:`project_edges` returns them).

    Args:
        seg: ``(S, 4) int64`` ``x0, y0, x1, y1``.
        attr: ``(S, 4) float64`` ``1/w0, 1/w1, depth0/w0, depth1/w1``; needed with ``depth``.
        keep: ``(S,) bool``, which rows to draw (default all).
        depth, tolerance: the hidden-line test of :func:`draw_segments`.
    """
    seg = np.ascontiguousarray(seg, dtype=np.int64)
    n = seg.shape[0]
    out = np.zeros((height, width), dtype=np.uint8)
    use_depth = depth is not None
    if use_depth:
        if attr is None:
            raise ParameterError("hidden-line removal needs the per-endpoint attributes", param="depth")
        d = np.ascontiguousarray(np.asarray(depth, dtype=np.float32).reshape(height, width))
        a = np.ascontiguousarray(attr, dtype=np.float64)
    else:
        d = np.zeros((1, 1), dtype=np.float32)
        a = np.zeros((n, 4))
    k = np.ones(n, dtype=np.bool_) if keep is None else np.ascontiguousarray(keep, dtype=np.bool_)
    _draw_kernel(seg, a, k, d, float(tolerance), use_depth, out)
    return out.view(np.bool_)


# ---------------------------------------------------------------------------- footprints


def footprint(width: int, shape: str = "square") -> NDArray[np.bool_]:
    """``(width, width) bool`` stamp of a line ``width`` pixels wide.

    ``"square"`` is all true; ``"disk"`` keeps the pixels whose centres lie within
    ``width / 2`` of the stamp's centre.  The stamp's origin is at index ``(width - 1) // 2``,
    so even widths grow one pixel more to the right and down.
    """
    if shape not in _FOOTPRINTS:
        raise ParameterError(f"footprint must be one of {', '.join(_FOOTPRINTS)}, got {shape!r}", param="shape")
    if width < 1:
        raise ParameterError(f"line width must be >= 1 pixel, got {width}", param="width")
    if shape == "square":
        return np.ones((width, width), dtype=bool)
    c = (width - 1) / 2.0
    i, j = np.mgrid[0:width, 0:width]
    return (i - c) ** 2 + (j - c) ** 2 <= (width / 2.0) ** 2


@njit(cache=True)
def _stamp_kernel(mask, offsets, out):  # pragma: no cover - compiled
    # Scatter (stamp) rather than gather: lines are sparse, so this costs
    # (line pixels x stamp size), not (image pixels x stamp size).
    h, w = mask.shape
    for i in range(h):
        for j in range(w):
            if mask[i, j]:
                for o in range(offsets.shape[0]):
                    y, x = i + offsets[o, 0], j + offsets[o, 1]
                    if 0 <= y < h and 0 <= x < w:
                        out[y, x] = 1


def dilate(mask: np.ndarray, width: int, shape: str = "square") -> NDArray[np.bool_]:
    """Widen a ``(H, W) bool`` line mask to ``width`` pixels with :func:`footprint`.

    Returns ``(H, W) bool``: true wherever the stamp placed at some true pixel of ``mask``
    (at the stamp's origin) covers it.  ``width == 1`` returns a copy of ``mask``.
    """
    fp = footprint(width, shape)
    m = np.ascontiguousarray(mask, dtype=bool)
    if width == 1:
        return m.copy()
    offsets = np.argwhere(fp).astype(np.int64) - (width - 1) // 2
    out = np.zeros(m.shape, dtype=np.uint8)
    _stamp_kernel(m.view(np.uint8), offsets, out)
    return out.view(np.bool_)


def dilate_reference(mask: np.ndarray, width: int, shape: str = "square") -> NDArray[np.bool_]:
    """:func:`dilate` as shifted ORs in numpy (the reference it is tested against)."""
    fp = footprint(width, shape)
    h, w = mask.shape
    out = np.zeros((h, w), dtype=bool)
    for di, dj in np.argwhere(fp) - (width - 1) // 2:
        src = mask[max(0, -di):h - max(0, di), max(0, -dj):w - max(0, dj)]
        out[max(0, di):max(0, di) + src.shape[0], max(0, dj):max(0, dj) + src.shape[1]] |= src
    return out


# ---------------------------------------------------------------------------- mesh topology


def weld_vertices(positions: ArrayLike, group: ArrayLike | None = None) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Which vertices share a position (within the same ``group``, e.g. object).

    Args:
        positions: ``(V, 3) float64``.
        group: ``(V,)`` integer label; vertices of different groups are never merged.

    Returns:
        ``inverse``: ``(V,) int64`` weld-class id of each vertex, in ``[0, U)``;
        ``representative``: ``(U,) int64`` the lowest vertex index of each class.

    Positions merge only when bitwise equal (``-0.0`` counts as ``0.0``): duplicated
    vertices at seams and hard edges are exact copies, and a tolerance would merge
    vertices that merely lie close.
    """
    p = np.asarray(positions, dtype=np.float64) + 0.0  # -0.0 + 0.0 == +0.0
    g = np.zeros(len(p)) if group is None else np.asarray(group, dtype=np.float64)
    rows = np.ascontiguousarray(np.column_stack([g, p]))
    keys = rows.view(np.dtype((np.void, rows.dtype.itemsize * 4))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return inverse.astype(np.int64).ravel(), first.astype(np.int64)


def unique_edges(faces: ArrayLike, weld: ArrayLike | None = None) -> NDArray[np.int64]:
    """The undirected edges of a triangle list, each once.

    Args:
        faces: ``(F, 3)`` vertex indices.
        weld: optional ``(V,)`` map from vertex to a canonical vertex index (e.g.
            ``representative[inverse]`` of :func:`weld_vertices`); edges are compared and
            returned in canonical indices.

    Returns:
        ``(E, 2) int64`` canonical vertex pairs with ``a < b``, sorted; edges whose ends
        weld together (zero length) are dropped.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if weld is not None:
        f = np.asarray(weld, dtype=np.int64)[f]
    e = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    a, b = np.minimum(e[:, 0], e[:, 1]), np.maximum(e[:, 0], e[:, 1])
    keep = a != b
    a, b = a[keep], b[keep]
    if a.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    n = int(b.max()) + 1
    # a < b < n, so the key is one-to-one.  Sort and keep first occurrences: np.unique
    # (numpy 2.4) is ~30x slower than this on millions of int64 keys.
    key = np.sort(a * n + b)
    key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    return np.stack([key // n, key % n], axis=1)


def object_positions(scene: Any) -> NDArray[np.float64]:
    """``(V, 3) float64`` object-space positions in the vertex order of ``scene.geometry()``."""
    if not scene.objects:
        return np.zeros((0, 3))
    return np.concatenate([o.positions for o in scene.objects])


def scene_topology(scene: Any) -> dict[str, NDArray[np.int64]]:
    """Weld classes and unique edges of ``scene.geometry()``.

    Returns a dict with ``inverse`` ``(V,)`` and ``representative`` ``(U,)`` from
    :func:`weld_vertices` and ``edges`` ``(E, 2)`` from :func:`unique_edges` in
    representative vertex indices.  Vertices weld per object and by their **object-space**
    positions: a transform can round two distinct positions to the same world position
    (a sphere's seam, 1 ulp apart, after a translation), which would make the result
    depend on where the object stands.  The result is kept in the process memo (kind
    ``"topology"``) by the geometry's ``content_key()``, which covers the object-space
    positions, and shared by the wireframe and outline passes and by every scene derived with
    another camera.  Its arrays are read-only.
    """
    geometry = scene.geometry()

    def build() -> dict[str, NDArray[np.int64]]:
        inverse, rep = weld_vertices(object_positions(scene), geometry.vertex_object)
        edges = unique_edges(geometry.faces, rep[inverse])
        topology = {"inverse": inverse, "representative": rep, "edges": edges}
        for a in topology.values():
            a.flags.writeable = False
        return topology

    return MEMO.get_or_build("topology", geometry.content_key(), build)


# ---------------------------------------------------------------------------- projection


@njit(cache=True, nogil=True, error_model="numpy")
def _to_clip_kernel(r0, r1, points, view, proj, clip, depth):  # pragma: no cover - compiled
    for v in range(r0, r1):
        x, y, z = points[v, 0], points[v, 1], points[v, 2]
        vx = view[0, 0] * x + view[0, 1] * y + view[0, 2] * z + view[0, 3]
        vy = view[1, 0] * x + view[1, 1] * y + view[1, 2] * z + view[1, 3]
        vz = view[2, 0] * x + view[2, 1] * y + view[2, 2] * z + view[2, 3]
        for k in range(4):
            clip[v, k] = proj[k, 0] * vx + proj[k, 1] * vy + proj[k, 2] * vz + proj[k, 3]
        depth[v] = -vz


def to_clip(points: ArrayLike, view: ArrayLike, proj: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World-space points to clip space and linear view depth, one parallel pass.

    Args:
        points: ``(V, 3) float64`` world-space positions.
        view, proj: ``(4, 4)`` world-to-view (rigid or affine) and view-to-clip matrices.

    Returns:
        ``clip``: ``(V, 4) float64`` ``proj @ (view @ p)``; ``depth``: ``(V,) float64`` the
        linear view depth ``-z_view``.

    Same values as :func:`rendergraph.render.transforms.transform_points` applied twice, up to
    rounding (BLAS sums in another order); here because a ``(V, 3) @ (3, 4)`` matmul
    through a multithreaded BLAS costs 60 to 400 ms for 470k points on a loaded 2-core
    machine, and this 3 ms.
    """
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    clip = np.empty((p.shape[0], 4))
    depth = np.empty(p.shape[0])
    for_blocks(_to_clip_kernel, p.shape[0], p, np.ascontiguousarray(view, dtype=np.float64),
               np.ascontiguousarray(proj, dtype=np.float64), clip, depth, block=1 << 14)
    return clip, depth


def _segment_planes(width: int, height: int) -> NDArray[np.float64]:
    """``(6, 4)`` clip-space planes, inside where ``plane . p >= 0``: near, far, guard band."""
    gx = 2.0 * GUARD_PX / width - 1.0
    gy = 2.0 * GUARD_PX / height - 1.0
    return np.array([[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, -1.0, 1.0],
                     [-1.0, 0.0, 0.0, gx], [1.0, 0.0, 0.0, gx], [0.0, -1.0, 0.0, gy], [0.0, 1.0, 0.0, gy]])


def _plane_distance(c: NDArray[np.float64], plane: NDArray[np.float64]) -> NDArray[np.float64]:
    # Elementwise in a fixed order, not a BLAS dot, so the numba kernel can match it bit
    # for bit.
    return c[:, 0] * plane[0] + c[:, 1] * plane[1] + c[:, 2] * plane[2] + c[:, 3] * plane[3]


def clip_segments(c0: NDArray[np.float64], c1: NDArray[np.float64],
                  planes: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Liang-Barsky clipping of clip-space segments against half-spaces, before the divide.

    Args:
        c0, c1: ``(S, 4) float64`` clip-space endpoints.
        planes: ``(Q, 4)``; a point ``p`` is inside where ``plane . p >= 0``.

    Returns:
        ``t0, t1``: ``(S,) float64`` the kept parameter interval of ``c0 + t (c1 - c0)``;
        ``keep``: ``(S,) bool``, false where nothing of the segment is inside.

    Clip-space coordinates are linear along a 3-D segment, so the interval is exact in 3-D
    too (the part behind the camera is cut off, not projected through the eye).
    """
    n = c0.shape[0]
    t0, t1 = np.zeros(n), np.ones(n)
    keep = np.ones(n, dtype=bool)
    for plane in planes:
        d0 = _plane_distance(c0, plane)
        d1 = _plane_distance(c1, plane)
        out0, out1 = d0 < 0.0, d1 < 0.0
        keep &= ~(out0 & out1)
        cross = out0 != out1
        # Exactly one end is outside, so d0 - d1 != 0 where the division happens.
        t = np.divide(d0, d0 - d1, out=np.zeros(n), where=cross)
        t0 = np.where(out0 & ~out1, np.maximum(t0, t), t0)
        t1 = np.where(out1 & ~out0, np.minimum(t1, t), t1)
    keep &= t0 <= t1
    return t0, t1, keep


def project_segments_reference(clip: ArrayLike, view_depth: ArrayLike, edges: ArrayLike, width: int,
                               height: int) -> dict[str, NDArray[Any]]:
    """:func:`project_segments` in numpy (the reference the numba kernels are tested against)."""
    c = np.asarray(clip, dtype=np.float64)
    z = np.asarray(view_depth, dtype=np.float64)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    c0, c1 = c[e[:, 0]], c[e[:, 1]]
    t0, t1, keep = clip_segments(c0, c1, _segment_planes(width, height))
    idx = np.flatnonzero(keep)
    c0, c1, t0, t1 = c0[idx], c1[idx], t0[idx, None], t1[idx, None]
    z0, z1 = z[e[idx, 0]], z[e[idx, 1]]
    # An end that was not clipped is the vertex itself, not c0 + 1 * (c1 - c0) (which can
    # round differently): every edge at a vertex then starts in the same pixel.
    a = np.where(t0 == 0.0, c0, c0 + t0 * (c1 - c0))
    b = np.where(t1 == 1.0, c1, c0 + t1 * (c1 - c0))
    za = np.where(t0[:, 0] == 0.0, z0, z0 + t0[:, 0] * (z1 - z0))
    zb = np.where(t1[:, 0] == 1.0, z1, z0 + t1[:, 0] * (z1 - z0))
    # On and inside the near and far planes w >= 0; w == 0 is only the clip-space origin,
    # which has no projection (degenerate projections only).
    ok = (a[:, 3] > 0.0) & (b[:, 3] > 0.0)
    idx, a, b, za, zb = idx[ok], a[ok], b[ok], za[ok], zb[ok]
    ends, inv_w = [], []
    for p in (a, b):
        q = 1.0 / p[:, 3]
        sx = (p[:, 0] * q + 1.0) * (0.5 * width)
        sy = (1.0 - p[:, 1] * q) * (0.5 * height)
        ends.append(np.stack([np.floor(sx), np.floor(sy)], axis=1).astype(np.int64))
        inv_w.append(q)
    w_inv = np.stack(inv_w, axis=1)
    return {"p0": ends[0], "p1": ends[1], "inv_w": w_inv, "depth_over_w": np.stack([za, zb], axis=1) * w_inv,
            "edge": idx}


@njit(cache=True)
def _project_point(x, y, w, z, width, height):  # pragma: no cover - compiled
    q = 1.0 / w
    return (np.int64(np.floor((x * q + 1.0) * (0.5 * width))), np.int64(np.floor((1.0 - y * q) * (0.5 * height))),
            q, z * q)


@njit(cache=True, nogil=True, error_model="numpy")
def _vertex_kernel(r0, r1, clip, z, planes, width, height, code, seg, attr):  # pragma: no cover - compiled
    # Per vertex: which planes it is outside of, and (when inside all) its projection.
    for v in range(r0, r1):
        c = 0
        for p in range(planes.shape[0]):
            d = clip[v, 0] * planes[p, 0] + clip[v, 1] * planes[p, 1] + clip[v, 2] * planes[p, 2] \
                + clip[v, 3] * planes[p, 3]
            if d < 0.0:
                c |= 1 << p
        if c == 0 and not clip[v, 3] > 0.0:
            c = 1 << planes.shape[0]  # w == 0: no projection
        code[v] = c
        if c == 0:
            seg[v, 0], seg[v, 1], attr[v, 0], attr[v, 1] = _project_point(clip[v, 0], clip[v, 1], clip[v, 3], z[v],
                                                                           width, height)


@njit(cache=True, nogil=True, error_model="numpy")
def _edge_kernel(r0, r1, clip, z, edges, planes, width, height, code, vseg, vattr, seg, attr, keep):  # pragma: no cover
    # project_segments_reference per edge, the same operations in the same order; edges
    # with both ends inside every plane (most of them) copy the vertex stage's projections.
    for e in range(r0, r1):
        i, j = edges[e, 0], edges[e, 1]
        ci, cj = code[i], code[j]
        if ci & cj:
            keep[e] = False  # both ends outside one plane (or both at w == 0)
            continue
        if ci == 0 and cj == 0:
            keep[e] = True
            seg[e, 0], seg[e, 1], seg[e, 2], seg[e, 3] = vseg[i, 0], vseg[i, 1], vseg[j, 0], vseg[j, 1]
            attr[e, 0], attr[e, 1], attr[e, 2], attr[e, 3] = vattr[i, 0], vattr[j, 0], vattr[i, 1], vattr[j, 1]
            continue
        t0, t1 = 0.0, 1.0
        ok = True
        for p in range(planes.shape[0]):
            d0 = clip[i, 0] * planes[p, 0] + clip[i, 1] * planes[p, 1] + clip[i, 2] * planes[p, 2] \
                + clip[i, 3] * planes[p, 3]
            d1 = clip[j, 0] * planes[p, 0] + clip[j, 1] * planes[p, 1] + clip[j, 2] * planes[p, 2] \
                + clip[j, 3] * planes[p, 3]
            out0, out1 = d0 < 0.0, d1 < 0.0
            if out0 and out1:
                ok = False
                break
            if out0 != out1:
                t = d0 / (d0 - d1)
                if out0:
                    t0 = max(t0, t)
                else:
                    t1 = min(t1, t)
        if not ok or t0 > t1:
            keep[e] = False
            continue
        if t0 == 0.0:
            ax, ay, aw, az = clip[i, 0], clip[i, 1], clip[i, 3], z[i]
        else:
            ax = clip[i, 0] + t0 * (clip[j, 0] - clip[i, 0])
            ay = clip[i, 1] + t0 * (clip[j, 1] - clip[i, 1])
            aw = clip[i, 3] + t0 * (clip[j, 3] - clip[i, 3])
            az = z[i] + t0 * (z[j] - z[i])
        if t1 == 1.0:
            bx, by, bw, bz = clip[j, 0], clip[j, 1], clip[j, 3], z[j]
        else:
            bx = clip[i, 0] + t1 * (clip[j, 0] - clip[i, 0])
            by = clip[i, 1] + t1 * (clip[j, 1] - clip[i, 1])
            bw = clip[i, 3] + t1 * (clip[j, 3] - clip[i, 3])
            bz = z[i] + t1 * (z[j] - z[i])
        if not (aw > 0.0 and bw > 0.0):
            keep[e] = False
            continue
        keep[e] = True
        seg[e, 0], seg[e, 1], attr[e, 0], attr[e, 2] = _project_point(ax, ay, aw, az, width, height)
        seg[e, 2], seg[e, 3], attr[e, 1], attr[e, 3] = _project_point(bx, by, bw, bz, width, height)


def project_edges(clip: ArrayLike, view_depth: ArrayLike, edges: ArrayLike, width: int,
                  height: int) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`project_segments` without compaction: per edge, packed, with a keep flag.

    Returns ``seg`` ``(E, 4) int64`` (``x0, y0, x1, y1``), ``attr`` ``(E, 4) float64``
    (``1/w0, 1/w1, depth0/w0, depth1/w1``) and ``keep`` ``(E,) bool``; rows with ``keep``
    false are undefined.  This is what :func:`draw_packed` takes.
    """
    c = np.ascontiguousarray(clip, dtype=np.float64)
    z = np.ascontiguousarray(view_depth, dtype=np.float64)
    e = np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2)
    planes = _segment_planes(width, height)
    code = np.empty(c.shape[0], dtype=np.int64)
    vseg = np.empty((c.shape[0], 2), dtype=np.int64)
    vattr = np.empty((c.shape[0], 2))
    for_blocks(_vertex_kernel, c.shape[0], c, z, planes, width, height, code, vseg, vattr, block=1 << 14)
    seg = np.empty((e.shape[0], 4), dtype=np.int64)
    attr = np.empty((e.shape[0], 4))
    keep = np.empty(e.shape[0], dtype=np.bool_)
    for_blocks(_edge_kernel, e.shape[0], c, z, e, planes, width, height, code, vseg, vattr, seg, attr, keep,
               block=1 << 14)
    return seg, attr, keep


def project_segments(clip: ArrayLike, view_depth: ArrayLike, edges: ArrayLike, width: int,
                     height: int) -> dict[str, NDArray[Any]]:
    """Clip mesh edges in clip space and round their ends to pixel indices.

    Args:
        clip: ``(V, 4) float64`` clip-space vertex positions.
        view_depth: ``(V,) float64`` linear view depth ``-z_view`` of each vertex.
        edges: ``(E, 2)`` vertex index pairs.
        width, height: image size.

    Returns:
        A dict of the ``S <= E`` segments that survive clipping (near, far, guard band,
        :func:`clip_segments`): ``p0``, ``p1`` ``(S, 2) int64`` pixel endpoints
        ``(col, row)``, rounded as the module docstring says; ``inv_w`` and
        ``depth_over_w`` ``(S, 2) float64`` (see :func:`draw_segments`); ``edge`` ``(S,)
        int64`` the row of ``edges`` of each.  An end that is not clipped is its vertex's
        own projection, so all edges at a vertex start in the same pixel.

    Two parallel numba passes (vertices, then edges; only edges crossing a plane are
    clipped), equal bit for bit to :func:`project_segments_reference`.
    """
    seg, attr, keep = project_edges(clip, view_depth, edges, width, height)
    idx = np.flatnonzero(keep)
    seg, attr = seg[idx], attr[idx]
    return {"p0": seg[:, :2], "p1": seg[:, 2:], "inv_w": attr[:, :2], "depth_over_w": attr[:, 2:], "edge": idx}


# ---------------------------------------------------------------------------- compositing


def compose_lines(mask: np.ndarray, color: ArrayLike, background: ArrayLike | np.ndarray) -> NDArray[np.float32]:
    """Lines over a background: ``background * (1 - mask) + color * mask``.

    Args:
        mask: ``(H, W)`` or ``(H, W, 1)`` coverage in [0, 1]; bool masks take a faster path
            (a copy and a masked assignment) with the same result.
        color: ``(3,)`` linear RGB of the lines.
        background: ``(3,)`` linear RGB, or an ``(H, W, 3)`` linear colour image.

    Returns:
        ``(H, W, 3) float32`` linear colour.
    """
    h, w = mask.shape[0], mask.shape[1]
    c = np.asarray(color, dtype=np.float64)
    bg = np.asarray(background)
    if mask.dtype == np.bool_:
        out = np.empty((h, w, 3), dtype=np.float32)
        out[...] = bg
        out[mask.reshape(h, w)] = c.astype(np.float32)
        return out
    m = np.asarray(mask, dtype=np.float64).reshape(h, w, 1)
    out = bg.astype(np.float64) * (1.0 - m) + c * m
    return np.broadcast_to(out, (h, w, 3)).astype(np.float32)

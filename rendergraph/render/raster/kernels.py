"""Numba kernels of the scan converter: vertex stage, triangle setup, visibility, resolve.

Data passed between them (prepared by :mod:`rendergraph.render.raster.rasterize`):

* ``XY``: ``(Vw, 2) int64`` screen-space vertex positions snapped to the sub-pixel grid,
  in units of ``1 / SUBPIXEL`` pixel (origin top-left, y down, pixel centres at +0.5).
* ``SF``: ``(Vw, 4) float64`` per vertex: unsnapped screen ``x, y`` (pixels), NDC ``z``
  and ``1 / w_clip``.
* ``faces``: ``(F, 3) int64`` the caller's faces; ``pieces``: ``(P, 3) int64`` faces made
  by clipping (indexing the same vertex arrays, whose tail holds the clip-made vertices);
  ``piece_src``: ``(P,) int64`` each piece's original face; ``piece_bary``:
  ``(P, 3, 3) float64``, row ``k`` the barycentrics of the piece's corner ``k`` w.r.t. the
  original face's three vertices.
* ``rows_f``, ``rows_p``: ``(F, 2)``, ``(P, 2) int32`` the first and last image row a
  triangle can cover, from :func:`triangle_setup`; first > last for a triangle that draws
  nothing (culled, degenerate, clipped away, or too small to contain a pixel centre).

A *working triangle* ``t`` is face ``t`` for ``t < F`` and piece ``t - F`` otherwise.

**Coverage** is decided exactly with int64 edge functions on the snapped vertices, so the
fill rule is exact and shared edges never crack.  The integer budget: the guard band and
a clamp bound vertex coordinates by ``L = 1.5 * 2**29`` units (see ``rasterize.py``), so
an edge function ``(bx-ax)(py-ay) - (by-ay)(px-ax)`` is at most ``8 L**2 < 2**62.2`` in
magnitude and cannot overflow int64.

**Depth and barycentrics** are evaluated in float64 on the *unsnapped* vertex positions
(:func:`_attribute_frame`), so snapping (at most 2**-13 px per coordinate) moves coverage
by a hair but does not bias depth or interpolation.  Only for slivers whose float and
snapped areas disagree by more than 25% -- where the float plane would be
ill-conditioned -- are the snapped positions used instead.

**Scheduling.**  Kernels are serial ``nogil`` functions over a range of items, run on
threads by :func:`rendergraph.render.parallel.for_blocks` (no ``parallel=True``: compiling
parfors costs twice the time).  Visibility works on *blocks* of image rows: the live
triangles are binned by the blocks their rows touch (:func:`bin_triangles`, in increasing
order), and each block is drawn, then resolved, by one thread while its rows are in cache.
The Python wrappers :func:`vertex_stage`, :func:`triangle_setup` and :func:`raster` keep the
whole-array contracts the tests check.

No kernel uses ``fastmath``: results must be reproducible bit for bit (the tests compare
them with plain-Python references for equality).  ``error_model="numpy"`` only drops the
division-by-zero checks (no division here can be by zero; see each kernel).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..parallel import for_blocks, threads

SUBPIXEL_BITS = 12
"""Sub-pixel precision of the snapped vertex grid: positions are multiples of 1/4096 px."""
SUBPIXEL = 1 << SUBPIXEL_BITS
_HALF = SUBPIXEL // 2  # pixel centres sit at +0.5 px, an integer number of units
_UNIT = 1.0 / SUBPIXEL

CULL_NONE, CULL_BACK, CULL_FRONT = 0, 1, 2
OUT_NEAR, OUT_GUARD_X_POS, OUT_GUARD_X_NEG, OUT_GUARD_Y_POS, OUT_GUARD_Y_NEG = 1, 2, 4, 8, 16
OUT_PLANES = 31  # the bits above: a triangle with all three corners outside one plane is invisible
OUT_W = 32  # inside every plane but w not a positive normal float (x = y = 0): dropped
OUT_BAD = 64  # a non-finite coordinate: the caller raises
_W_MIN = 2.2250738585072014e-308  # smallest normal float64: below it 1 / w overflows
STATE_DRAW, STATE_CLIP = 0, 1
#: Rows per visibility block (a multiple keeps a block's buffers in cache while it is drawn).
BLOCK_ROWS = 8
# Items per work block of the per-vertex and per-face stages: fewer run on the calling thread
# alone (a thread hand-off costs more than the work).
_VERTEX_BLOCK = 1 << 14
_NJIT = dict(cache=True, nogil=True, error_model="numpy")


def vertex_stage(clip, width, height, gx, gy, clamp_px, classify):
    """Classify clip-space vertices and project the visible ones to the snapped grid.

    Args:
        clip: ``(V, 4) float64`` clip-space positions.
        width, height: image size in pixels.
        gx, gy: guard band, ``|x| <= gx w`` and ``|y| <= gy w`` (NDC units).
        clamp_px: screen coordinates are clamped to ``[-clamp_px, clamp_px]`` before
            snapping; a no-op except for rounding just past a guard plane.
        classify: test the vertices against the planes.  False for vertices made by
            clipping: they lie on or inside every plane by construction, and re-testing
            them would reject some for a rounding error (then only ``w`` is checked).

    Returns:
        code: ``(V,) uint8`` outcode (``OUT_*`` bits); 0 means inside, and only those
            vertices are projected -- the others get zeros.
        XY: ``(V, 2) int64`` snapped screen position.
        SF: ``(V, 4) float64`` screen x, y (pixels, clamped like XY), NDC z, ``1 / w``.
        n_bad: number of vertices with a non-finite coordinate (code ``OUT_BAD``; all
            outputs are then meaningless and the caller raises).
    """
    n = clip.shape[0]
    code = np.empty(n, dtype=np.uint8)
    XY = np.empty((n, 2), dtype=np.int64)
    SF = np.empty((n, 4), dtype=np.float64)
    for_blocks(_vertex_rows, n, clip, float(width), float(height), float(gx), float(gy), float(clamp_px),
               bool(classify), code, XY, SF, block=_VERTEX_BLOCK)
    return code, XY, SF, int(np.count_nonzero(code == OUT_BAD))


@njit(**_NJIT)
def _vertex_rows(v0, v1, clip, width, height, gx, gy, clamp_px, classify, code, XY, SF):  # pragma: no cover
    half_w = 0.5 * width
    half_h = 0.5 * height
    scale = float(SUBPIXEL)
    for i in range(v0, v1):
        x = clip[i, 0]
        y = clip[i, 1]
        z = clip[i, 2]
        w = clip[i, 3]
        c = 0
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z) and np.isfinite(w)):
            c = OUT_BAD
        elif classify:
            if z + w < 0.0:
                c |= OUT_NEAR
            if x > gx * w:
                c |= OUT_GUARD_X_POS
            if -x > gx * w:
                c |= OUT_GUARD_X_NEG
            if y > gy * w:
                c |= OUT_GUARD_Y_POS
            if -y > gy * w:
                c |= OUT_GUARD_Y_NEG
        if c == 0 and not w >= _W_MIN:
            c = OUT_W
        code[i] = c
        if c == 0:
            sx = min(max((x / w + 1.0) * half_w, -clamp_px), clamp_px)
            sy = min(max((1.0 - y / w) * half_h, -clamp_px), clamp_px)
            XY[i, 0] = np.int64(np.rint(sx * scale))
            XY[i, 1] = np.int64(np.rint(sy * scale))
            SF[i, 0] = sx
            SF[i, 1] = sy
            SF[i, 2] = z / w
            SF[i, 3] = 1.0 / w
        else:
            XY[i, 0] = 0
            XY[i, 1] = 0
            SF[i, 0] = 0.0
            SF[i, 1] = 0.0
            SF[i, 2] = 0.0
            SF[i, 3] = 0.0


@njit(cache=True, inline="always")
def _ceil_div(a, b):
    return -((-a) // b)


@njit(cache=True, inline="always")
def _pixel_range(a, b, c, first, limit):
    # Pixels whose centre (i*S + H) lies in [min, max] of a, b, c, clamped to [first, limit).
    lo = _ceil_div(min(a, b, c) - _HALF, SUBPIXEL)
    hi = (max(a, b, c) - _HALF) // SUBPIXEL
    return max(lo, first), min(hi, limit - 1)


def triangle_setup(tris, code, XY, width, height, cull, window=None):
    """Per-triangle triage: cull, reject, or find the rows it may cover.

    Args:
        tris: ``(T, 3) int64`` vertex indices (already range-checked by the caller).
        code, XY: from :func:`vertex_stage`.
        cull: ``CULL_NONE``, ``CULL_BACK`` or ``CULL_FRONT``.
        window: ``(x0, y0, w, h)`` the pixels drawn (default: the whole image); rows and
            columns outside it count as not covered.

    Returns:
        rows: ``(T, 2) int32`` first and last row (image rows, not window rows) whose pixel
            centres the bounding box spans within the window; first > last when the
            triangle draws nothing there.
        state: ``(T,) uint8``, ``STATE_CLIP`` for triangles that cross a clip plane (their
            rows are empty: clipping replaces them by pieces), else ``STATE_DRAW``.
    """
    n = tris.shape[0]
    rows = np.empty((n, 2), dtype=np.int32)
    state = np.empty(n, dtype=np.uint8)
    x0, y0, w, h = (0, 0, width, height) if window is None else window
    for_blocks(_setup_rows, n, tris, code, XY, int(x0), int(y0), int(x0 + w), int(y0 + h), int(cull), rows, state,
               block=_VERTEX_BLOCK)
    return rows, state


@njit(**_NJIT)
def _setup_rows(t0, t1, tris, code, XY, col0, row0, col1, row1, cull, rows, state):  # pragma: no cover - compiled
    for t in range(t0, t1):
        i0 = tris[t, 0]
        i1 = tris[t, 1]
        i2 = tris[t, 2]
        rows[t, 0] = 1
        rows[t, 1] = 0
        state[t] = STATE_DRAW
        c0 = code[i0]
        c1 = code[i1]
        c2 = code[i2]
        if (c0 | c1 | c2) != 0:
            if (c0 & c1 & c2 & OUT_PLANES) == 0:
                state[t] = STATE_CLIP
            continue
        x0 = XY[i0, 0]
        x1 = XY[i1, 0]
        x2 = XY[i2, 0]
        y0 = XY[i0, 1]
        y1 = XY[i1, 1]
        y2 = XY[i2, 1]
        area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
        if area == 0:
            continue  # degenerate after snapping: covers nothing, by definition
        # Screen y points down, so a counter-clockwise (front) face in NDC has area < 0.
        front = area < 0
        if (cull == CULL_BACK and not front) or (cull == CULL_FRONT and front):
            continue
        ca, cb = _pixel_range(x0, x1, x2, col0, col1)
        ra, rb = _pixel_range(y0, y1, y2, row0, row1)
        if ca > cb or ra > rb:
            continue
        rows[t, 0] = ra
        rows[t, 1] = rb


@njit(cache=True, inline="always")
def _is_top_left(dx, dy):
    # Edge a->b of a triangle whose interior has E >= 0 (E grows towards the interior).
    # Screen y points down.  A left edge has its interior at larger x (dy < 0); a top edge
    # is horizontal with its interior below it, at larger y (dx > 0).
    return dy < 0 or (dy == 0 and dx > 0)


@njit(cache=True, inline="always")
def _corner_ids(t, faces, pieces):
    n = faces.shape[0]
    if t < n:
        return faces[t, 0], faces[t, 1], faces[t, 2]
    k = t - n
    return pieces[k, 0], pieces[k, 1], pieces[k, 2]


@njit(cache=True, inline="always")
def _source_face(t, n_faces, piece_src):
    return t if t < n_faces else piece_src[t - n_faces]


@njit(cache=True, inline="always")
def _attribute_frame(i0, i1, i2, XY, SF):
    """Screen positions (pixels) that depth and barycentrics of a triangle are evaluated on.

    The unsnapped float positions, unless the triangle is a sliver whose float area
    differs from its snapped area by more than 25% (then the snapped positions, exactly
    as float).  Returns ``ax, ay, bx, by, cx, cy, det`` with ``det`` the doubled signed
    area ``(b - a) x (c - a)`` of the chosen positions, never zero for a triangle the
    visibility pass draws (its snapped area is non-zero).
    """
    ax = SF[i0, 0]
    ay = SF[i0, 1]
    bx = SF[i1, 0]
    by = SF[i1, 1]
    cx = SF[i2, 0]
    cy = SF[i2, 1]
    det = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    x0 = XY[i0, 0]
    y0 = XY[i0, 1]
    x1 = XY[i1, 0]
    y1 = XY[i1, 1]
    x2 = XY[i2, 0]
    y2 = XY[i2, 1]
    snapped = float((x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)) * (_UNIT * _UNIT)
    if abs(det - snapped) <= 0.25 * abs(snapped):
        return ax, ay, bx, by, cx, cy, det
    return x0 * _UNIT, y0 * _UNIT, x1 * _UNIT, y1 * _UNIT, x2 * _UNIT, y2 * _UNIT, snapped


@njit(**_NJIT)
def _resolve_row(r, wx, wy, tbuf, bary, faces, pieces, piece_src, piece_bary, XY, SF):
    """Barycentrics of row ``r``'s visible fragments; ``tbuf[r]`` becomes original face ids
    (buffer row ``r`` and column ``c`` are image pixel ``(wx + c, wy + r)``).

    Evaluates, once per covered pixel, the winning triangle's screen-space barycentrics
    ``b_k`` at the pixel centre on its attribute frame, clamped to >= 0 (a centre covered
    by the snapped triangle may lie up to ~1e-4 px outside the unsnapped one), and makes
    them perspective-correct: ``lambda_k = (b_k / w_k) / sum_j (b_j / w_j)``.  Clipped
    pieces map theirs back to the original face through ``piece_bary``.
    """
    n_faces = faces.shape[0]
    py = (r + wy) + 0.5
    for c in range(tbuf.shape[1]):
        t = tbuf[r, c]
        if t < 0:
            bary[r, c, 0] = 0.0
            bary[r, c, 1] = 0.0
            bary[r, c, 2] = 0.0
            continue
        i0, i1, i2 = _corner_ids(t, faces, pieces)
        ax, ay, bx, by, cx, cy, det = _attribute_frame(i0, i1, i2, XY, SF)
        px = (c + wx) + 0.5
        s0 = max(((cx - bx) * (py - by) - (cy - by) * (px - bx)) / det, 0.0)
        s1 = max(((ax - cx) * (py - cy) - (ay - cy) * (px - cx)) / det, 0.0)
        s2 = max(((bx - ax) * (py - ay) - (by - ay) * (px - ax)) / det, 0.0)
        q0 = s0 * SF[i0, 3]
        q1 = s1 * SF[i1, 3]
        q2 = s2 * SF[i2, 3]
        s = q0 + q1 + q2
        l0 = q0 / s
        l1 = q1 / s
        l2 = q2 / s
        if t < n_faces:
            bary[r, c, 0] = l0
            bary[r, c, 1] = l1
            bary[r, c, 2] = l2
        else:
            k = t - n_faces
            tbuf[r, c] = piece_src[k]
            for j in range(3):
                bary[r, c, j] = (l0 * piece_bary[k, 0, j] + l1 * piece_bary[k, 1, j]
                                 + l2 * piece_bary[k, 2, j])


def live_triangles(rows_f, rows_p):
    """Working triangles that may draw something, in increasing order, with their rows.

    Returns ``(N,) int64`` working-triangle ids and their ``(N, 2) int32`` row ranges.
    Compacting once, serially and without branches, spares every visibility worker an
    unpredictable branch on each culled or pixel-less triangle.
    """
    n_total = rows_f.shape[0] + rows_p.shape[0]
    live = np.empty(n_total, dtype=np.int64)
    rows = np.empty((n_total, 2), dtype=np.int32)
    n = _compact(rows_f, rows_p, live, rows)
    return live[:n], rows[:n]


@njit(**_NJIT)
def _compact(rows_f, rows_p, live, rows):  # pragma: no cover - compiled
    n_faces = rows_f.shape[0]
    n = 0
    for t in range(live.shape[0]):
        if t < n_faces:
            r0 = rows_f[t, 0]
            r1 = rows_f[t, 1]
        else:
            r0 = rows_p[t - n_faces, 0]
            r1 = rows_p[t - n_faces, 1]
        live[n] = t
        rows[n, 0] = r0
        rows[n, 1] = r1
        n += r0 <= r1
    return n


def bin_triangles(live_rows, height, n_threads, block_rows=None):
    """The live triangles of each block of rows, in increasing order (CSR).

    Args:
        live_rows: ``(N, 2) int32`` first and last row of each live triangle.
        height: image rows.
        n_threads: threads that will take the blocks.
        block_rows: rows per block; by default :data:`BLOCK_ROWS`, unless the triangles are
            so tall that each would be listed in many blocks: then blocks of about
            ``height / (4 * n_threads)`` rows (each triangle listed at most ``4 * n_threads``
            times, as often as that many threads would walk it).

    Returns:
        ``(block_rows, start, items)``: block ``k``'s triangles are
        ``items[start[k]:start[k + 1]]`` (``(n_blocks + 1,) int64`` and ``int32`` indices into
        ``live``).
    """
    n = live_rows.shape[0]
    rows = BLOCK_ROWS if block_rows is None else int(block_rows)
    start = np.zeros(-(-height // rows) + 1, dtype=np.int64)
    _bin(live_rows, rows, start, np.empty(0, dtype=np.int32), False)
    if block_rows is None and start[-1] > 4 * n + (1 << 16):
        rows = max(BLOCK_ROWS, -(-height // (4 * n_threads)))
        start = np.zeros(-(-height // rows) + 1, dtype=np.int64)
        _bin(live_rows, rows, start, np.empty(0, dtype=np.int32), False)
    items = np.empty(start[-1], dtype=np.int32)
    _bin(live_rows, rows, start, items, True)
    return rows, start, items


@njit(**_NJIT)
def _bin(live_rows, block_rows, start, items, fill):  # pragma: no cover - compiled
    """Count the entries per block into ``start`` (a prefix sum, ``fill`` false), or fill ``items``."""
    n = live_rows.shape[0]
    n_blocks = start.shape[0] - 1
    if not fill:
        for j in range(n):
            for k in range(live_rows[j, 0] // block_rows, live_rows[j, 1] // block_rows + 1):
                start[k + 1] += 1
        for k in range(n_blocks):
            start[k + 1] += start[k]
        return
    for j in range(n):  # start[k] is the next free slot of block k while filling
        for k in range(live_rows[j, 0] // block_rows, live_rows[j, 1] // block_rows + 1):
            items[start[k]] = j
            start[k] += 1
    # Filling moved every start[k] to start[k + 1]'s value: shift them back.
    for k in range(n_blocks, 0, -1):
        start[k] = start[k - 1]
    start[0] = 0


@njit(cache=True, inline="always")
def _edges(t, faces, pieces, XY, SF, col0, col1):
    """Edge functions' setup, column range and NDC-z plane of working triangle ``t``."""
    i0, i1, i2 = _corner_ids(t, faces, pieces)
    x0 = XY[i0, 0]
    x1 = XY[i1, 0]
    x2 = XY[i2, 0]
    y0 = XY[i0, 1]
    y1 = XY[i1, 1]
    y2 = XY[i2, 1]
    c0, c1 = _pixel_range(x0, x1, x2, col0, col1)
    # Edge k is opposite vertex k; E_k(p) = (b - a) x (p - a) for edge a->b.
    dx0 = x2 - x1
    dy0 = y2 - y1
    dx1 = x0 - x2
    dy1 = y0 - y2
    dx2 = x1 - x0
    dy2 = y1 - y0
    if dx2 * (y2 - y0) - dy2 * (x2 - x0) < 0:
        # Reverse every edge (negating E) so the interior has E >= 0.
        dx0, dy0, dx1, dy1, dx2, dy2 = -dx0, -dy0, -dx1, -dy1, -dx2, -dy2
    b0 = 0 if _is_top_left(dx0, dy0) else -1
    b1 = 0 if _is_top_left(dx1, dy1) else -1
    b2 = 0 if _is_top_left(dx2, dy2) else -1
    ax, ay, bx, by, cx, cy, det = _attribute_frame(i0, i1, i2, XY, SF)
    z0 = SF[i0, 2]
    dz1 = SF[i1, 2] - z0
    dz2 = SF[i2, 2] - z0
    zx = (dz1 * (cy - ay) - dz2 * (by - ay)) / det
    zy = (dz2 * (bx - ax) - dz1 * (cx - ax)) / det
    return (x0, y0, x1, y1, x2, y2, c0, c1, dx0, dy0, dx1, dy1, dx2, dy2, b0, b1, b2, ax, ay, z0, zx, zy)


@njit(**_NJIT)
def _raster_blocks(k0, k1, start, items, live, live_rows, faces, pieces, piece_src, piece_bary, XY, SF, wx, wy,
                   width, height, block_rows, count_overdraw, want_bary, zbuf, tbuf, bary,
                   overdraw):  # pragma: no cover
    """Draw and resolve blocks ``k0 .. k1 - 1`` of rows (see :func:`raster`).

    The buffers are the window's (``height`` x ``width``, its top-left pixel at image pixel
    ``(wx, wy)``); ``live_rows`` and the blocks count window rows; every edge function, depth
    and barycentric is evaluated at the image pixel's centre, as without a window.
    """
    n_faces = faces.shape[0]
    S = SUBPIXEL
    H = _HALF
    for k in range(k0, k1):
        top = k * block_rows
        bottom = min(height, top + block_rows) - 1
        for r in range(top, bottom + 1):
            zbuf[r, :] = np.inf
            tbuf[r, :] = -1
            if count_overdraw:
                overdraw[r, :] = 0
        for e in range(start[k], start[k + 1]):
            j = items[e]
            t = live[j]
            ra = max(live_rows[j, 0], top)
            rb = min(live_rows[j, 1], bottom)
            (x0, y0, x1, y1, x2, y2, c0, c1, dx0, dy0, dx1, dy1, dx2, dy2, b0, b1, b2, ax, ay, z0, zx,
             zy) = _edges(t, faces, pieces, XY, SF, wx, wx + width)
            src = _source_face(t, n_faces, piece_src)
            px = c0 * S + H
            py = (ra + wy) * S + H
            e0_row = dx0 * (py - y1) - dy0 * (px - x1)
            e1_row = dx1 * (py - y2) - dy1 * (px - x2)
            e2_row = dx2 * (py - y0) - dy2 * (px - x0)
            for r in range(ra, rb + 1):
                e0 = e0_row
                e1 = e1_row
                e2 = e2_row
                z_row = z0 + zy * (((r + wy) + 0.5) - ay)
                for gc in range(c0, c1 + 1):
                    c = gc - wx
                    # e + bias >= 0 is "e > 0, or e == 0 on a top or left edge".
                    if ((e0 + b0) | (e1 + b1) | (e2 + b2)) >= 0:
                        z = z_row + zx * ((gc + 0.5) - ax)
                        if z <= 1.0:
                            if z < -1.0:  # just past the (clipped) near plane
                                z = -1.0
                            if count_overdraw:
                                overdraw[r, c] += 1
                            zb = zbuf[r, c]
                            # Equal depths go to the lower original face id, so the image
                            # does not depend on the processing order.
                            if z < zb or (z == zb and src < _source_face(tbuf[r, c], n_faces, piece_src)):
                                zbuf[r, c] = z
                                tbuf[r, c] = t
                    e0 -= dy0 * S
                    e1 -= dy1 * S
                    e2 -= dy2 * S
                e0_row += dx0 * S
                e1_row += dx1 * S
                e2_row += dx2 * S
        for r in range(top, bottom + 1):
            if want_bary:
                _resolve_row(r, wx, wy, tbuf, bary, faces, pieces, piece_src, piece_bary, XY, SF)
            else:
                for c in range(width):
                    if tbuf[r, c] >= n_faces:
                        tbuf[r, c] = piece_src[tbuf[r, c] - n_faces]


def raster(live, live_rows, faces, pieces, piece_src, piece_bary, XY, SF, width, height, count_overdraw,
           n_workers=None, block_rows=None, want_bary=True, window=None):
    """Coverage, far-plane discard and depth test of the working triangles ``live``, then
    the resolve of the winners' barycentrics.

    ``live``, ``live_rows``: from :func:`live_triangles` (ids in increasing order).

    The image is cut into blocks of ``block_rows`` rows (default: see :func:`bin_triangles`);
    the triangles are binned by block in increasing order (:func:`bin_triangles`) and
    ``n_workers`` threads (default :func:`~rendergraph.render.parallel.threads`) take the
    blocks one after another, each drawing a block's triangles and then resolving its rows
    while they are in cache.  No two threads write one pixel, and each pixel sees its
    triangles in increasing order, so the result does not depend on ``n_workers`` or
    ``block_rows``.

    Depth is the triangle's NDC-z plane over the attribute frame, evaluated at the pixel
    centre: ``z0 + dz/dx (px - ax) + dz/dy (py - ay)``.

    Returns:
        zbuf: ``(H, W) float64`` nearest NDC z (clamped to >= -1), ``+inf`` where empty.
        face_id: ``(H, W) int32`` original face of that fragment, ``-1`` where empty.
        bary: ``(H, W, 3) float32`` its perspective-correct barycentrics w.r.t. the
            original face's vertices, 0 where empty.
        overdraw: ``(H, W) int32`` fragments that passed the fill rule and the far plane
            (``(0, 0)`` unless ``count_overdraw``).

    With ``want_bary`` false (depth-only passes such as shadow maps) ``bary`` is
    ``(0, 0, 3)`` and only the face ids of clipped pieces are mapped back.

    With ``window`` ``(x0, y0, w, h)`` (``live_rows`` then from :func:`triangle_setup` with
    the same window) the buffers are ``(h, w)``: the window's pixels, each exactly as the
    whole image has it (the same integer edge functions at the same image pixel centre, the
    same float depth and barycentric formulas).
    """
    wx, wy, width, height = (0, 0, width, height) if window is None else (int(v) for v in window)
    n_threads = threads() if n_workers is None else int(n_workers)
    local_rows = live_rows - np.int32(wy) if wy else live_rows
    block_rows, start, items = bin_triangles(local_rows, height, n_threads, block_rows)
    n_blocks = start.shape[0] - 1
    zbuf = np.empty((height, width), dtype=np.float64)
    tbuf = np.empty((height, width), dtype=np.int32)
    bary = np.empty((height, width, 3) if want_bary else (0, 0, 3), dtype=np.float32)
    overdraw = np.empty((height, width) if count_overdraw else (0, 0), dtype=np.int32)
    for_blocks(_raster_blocks, n_blocks, start, items, live, local_rows, faces, pieces, piece_src, piece_bary, XY, SF,
               wx, wy, width, height, block_rows, bool(count_overdraw), bool(want_bary), zbuf, tbuf, bary, overdraw,
               threads_=n_threads)
    return zbuf, tbuf, bary, overdraw


@njit(**_NJIT)
def _depth_blocks(k0, k1, start, items, live, live_rows, faces, pieces, XY, SF, width, height, block_rows, p22, p23,
                  ortho, out):  # pragma: no cover - compiled
    """:func:`_raster_blocks` keeping only the nearest NDC z, converted to linear depth."""
    S = SUBPIXEL
    H = _HALF
    zrow = np.empty((block_rows, width), dtype=np.float64)
    for k in range(k0, k1):
        top = k * block_rows
        bottom = min(height, top + block_rows) - 1
        zrow[:, :] = np.inf
        for e in range(start[k], start[k + 1]):
            j = items[e]
            t = live[j]
            ra = max(live_rows[j, 0], top)
            rb = min(live_rows[j, 1], bottom)
            (x0, y0, x1, y1, x2, y2, c0, c1, dx0, dy0, dx1, dy1, dx2, dy2, b0, b1, b2, ax, ay, z0, zx,
             zy) = _edges(t, faces, pieces, XY, SF, 0, width)
            px = c0 * S + H
            py = ra * S + H
            e0_row = dx0 * (py - y1) - dy0 * (px - x1)
            e1_row = dx1 * (py - y2) - dy1 * (px - x2)
            e2_row = dx2 * (py - y0) - dy2 * (px - x0)
            for r in range(ra, rb + 1):
                e0 = e0_row
                e1 = e1_row
                e2 = e2_row
                z_row = z0 + zy * ((r + 0.5) - ay)
                zr = zrow[r - top]
                for c in range(c0, c1 + 1):
                    if ((e0 + b0) | (e1 + b1) | (e2 + b2)) >= 0:
                        z = z_row + zx * ((c + 0.5) - ax)
                        if z <= 1.0:
                            if z < -1.0:
                                z = -1.0
                            if z < zr[c]:
                                zr[c] = z
                    e0 -= dy0 * S
                    e1 -= dy1 * S
                    e2 -= dy2 * S
                e0_row += dx0 * S
                e1_row += dx1 * S
                e2_row += dx2 * S
        for r in range(top, bottom + 1):
            zr = zrow[r - top]
            for c in range(width):
                z = zr[c]
                if z == np.inf:
                    out[r, c] = np.inf
                elif ortho:  # ndc = p22 * z_view + p23
                    out[r, c] = max((z - p23) / -p22, 0.0)
                else:  # ndc = (p22 * z_view + p23) / -z_view
                    # Near-plane clipping can leave a hair of negative depth.
                    out[r, c] = max(p23 / (z + p22), 0.0)


def raster_depth(live, live_rows, faces, pieces, XY, SF, width, height, p22, p23, ortho, n_workers=None,
                 block_rows=None):
    """Depth-only :func:`raster`: ``(H, W) float32`` linear depth of the nearest fragment.

    The depth test is the same float64 NDC-z test (the nearest z wins; with depth alone,
    which of two equal depths wins does not matter), kept per block in a block-sized buffer
    and converted at the end of each block, so no full-size float64 buffer, face ids or
    barycentrics are written.  ``p22``, ``p23``: the projection's z row; ``ortho``: its w
    row is ``(0, 0, 0, 1)``.  Linear depth is ``(z - p23) / -p22`` (orthographic) or
    ``p23 / (z + p22)`` (perspective), clamped to >= 0; ``+inf`` where nothing was drawn.
    """
    n_threads = threads() if n_workers is None else int(n_workers)
    block_rows, start, items = bin_triangles(live_rows, height, n_threads, block_rows)
    n_blocks = start.shape[0] - 1
    out = np.empty((height, width), dtype=np.float32)
    for_blocks(_depth_blocks, n_blocks, start, items, live, live_rows, faces, pieces, XY, SF, width, height,
               block_rows, float(p22), float(p23), bool(ortho), out, threads_=n_threads)
    return out


def interpolate_attribute(face_id, bary, faces, attr, fill):
    """``sum_k bary_k * attr[faces[face_id, k]]`` per pixel, in float64, stored as float32.

    Args:
        face_id: ``(H, W) int32``, -1 where empty; every other value indexes ``faces``.
        bary: ``(H, W, 3) float32``.  faces: ``(F, 3) int64``.  attr: ``(V, C) float64``.
        fill: value of empty pixels.

    Returns:
        ``(H, W, C) float32``.
    """
    height, width = face_id.shape
    out = np.empty((height, width, attr.shape[1]), dtype=np.float32)
    for_blocks(_interpolate_rows, height, face_id, bary, faces, attr, float(fill), out, block=8)
    return out


@njit(**_NJIT)
def _interpolate_rows(r0, r1, face_id, bary, faces, attr, fill, out):  # pragma: no cover - compiled
    width = face_id.shape[1]
    n_chan = attr.shape[1]
    for r in range(r0, r1):
        for c in range(width):
            f = face_id[r, c]
            if f < 0:
                for k in range(n_chan):
                    out[r, c, k] = fill
                continue
            i0 = faces[f, 0]
            i1 = faces[f, 1]
            i2 = faces[f, 2]
            l0 = np.float64(bary[r, c, 0])
            l1 = np.float64(bary[r, c, 1])
            l2 = np.float64(bary[r, c, 2])
            for k in range(n_chan):
                out[r, c, k] = l0 * attr[i0, k] + l1 * attr[i1, k] + l2 * attr[i2, k]

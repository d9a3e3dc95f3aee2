"""Each numba kernel of ``rendergraph.render.raster`` against a plain-Python reference, exactly.

The references loop over pixels and triangles one at a time, use Python integers and
``fractions.Fraction`` for everything that decides coverage, and state the fill rule
geometrically ("a top edge is horizontal with the triangle below it; a left edge has the
triangle to its right") rather than through the kernels' sign trick.  Float results
(depth, barycentrics) are computed with the same formula as the kernels, so they must
agree bit for bit; where an independent exact value exists it is checked too.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from rendergraph.render.raster import kernels
from rendergraph.render.raster.clip import (
    NEAR_PLANE,
    clip_polygons,
    clip_triangles,
    guard_planes,
)
from rendergraph.render.transforms import ndc_to_screen

S = kernels.SUBPIXEL
HALF = S // 2


# ----------------------------------------------------------------------------- references


def ref_vertex_stage(clip, width, height, gx, gy, clamp_px, classify=True):
    n = len(clip)
    code = np.zeros(n, np.uint8)
    XY = np.zeros((n, 2), np.int64)
    SF = np.zeros((n, 4))
    for i, (x, y, z, w) in enumerate(clip.tolist()):
        c = 0
        if classify:
            c |= kernels.OUT_NEAR if z + w < 0 else 0
            c |= kernels.OUT_GUARD_X_POS if x > gx * w else 0
            c |= kernels.OUT_GUARD_X_NEG if -x > gx * w else 0
            c |= kernels.OUT_GUARD_Y_POS if y > gy * w else 0
            c |= kernels.OUT_GUARD_Y_NEG if -y > gy * w else 0
        if c == 0 and not w >= np.finfo(np.float64).tiny:  # 1 / w must not overflow
            c = kernels.OUT_W
        code[i] = c
        if c == 0:
            sx, sy = ndc_to_screen([x / w, y / w], width, height)  # the project's convention
            sx = min(max(float(sx), -clamp_px), clamp_px)
            sy = min(max(float(sy), -clamp_px), clamp_px)
            XY[i] = round(sx * S), round(sy * S)
            SF[i] = sx, sy, z / w, 1.0 / w
    return code, XY, SF


def ref_attribute_frame(ids, XY, SF):
    """The positions depth and barycentrics are evaluated on (see kernels._attribute_frame)."""
    f = [(float(SF[i, 0]), float(SF[i, 1])) for i in ids]
    det = (f[1][0] - f[0][0]) * (f[2][1] - f[0][1]) - (f[1][1] - f[0][1]) * (f[2][0] - f[0][0])
    p = [(int(XY[i, 0]), int(XY[i, 1])) for i in ids]
    snapped = float(signed_area(*p)) * (1.0 / S) ** 2
    if abs(det - snapped) <= 0.25 * abs(snapped):
        return f, det
    return [(x / S, y / S) for x, y in p], snapped


def centre_range(lo_units: int, hi_units: int, limit: int) -> tuple[int, int]:
    """Pixels i in [0, limit) with centre (i + 1/2) px inside [lo, hi] (sub-pixel units)."""
    lo = math.ceil(Fraction(lo_units, S) - Fraction(1, 2))
    hi = math.floor(Fraction(hi_units, S) - Fraction(1, 2))
    return max(lo, 0), min(hi, limit - 1)


def signed_area(p0, p1, p2) -> int:
    return (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0])


def ref_triangle_setup(tris, code, XY, width, height, cull):
    rows = np.tile(np.array([1, 0], np.int32), (len(tris), 1))
    state = np.zeros(len(tris), np.uint8)
    for t, (i0, i1, i2) in enumerate(tris.tolist()):
        cs = [int(code[i]) for i in (i0, i1, i2)]
        if any(cs):
            if not (cs[0] & cs[1] & cs[2] & kernels.OUT_PLANES):
                state[t] = kernels.STATE_CLIP
            continue
        p = [(int(XY[i, 0]), int(XY[i, 1])) for i in (i0, i1, i2)]
        a = signed_area(*p)
        # Front = counter-clockwise in NDC (y up) = negative area in y-down screen space.
        if a == 0 or (cull == kernels.CULL_BACK and a > 0) or (cull == kernels.CULL_FRONT and a < 0):
            continue
        c0, c1 = centre_range(min(q[0] for q in p), max(q[0] for q in p), width)
        r0, r1 = centre_range(min(q[1] for q in p), max(q[1] for q in p), height)
        if c0 <= c1 and r0 <= r1:
            rows[t] = (r0, r1)
    return rows, state


def owns_sample(p, q, other, sample) -> bool | None:
    """Whether edge p->q claims a sample exactly on its line: None if not on the line.

    Geometric statement of the top-left rule, in screen space (y down): a sample on an
    edge belongs to the triangle if the edge is a *top* edge (horizontal, the rest of the
    triangle below it) or a *left* edge (not horizontal, the triangle to its right).
    """
    if signed_area(p, q, sample) != 0:
        return None
    if p[1] == q[1]:
        return other[1] > p[1]
    # x of the edge's line at the height of the opposite vertex
    x_line = p[0] + Fraction((other[1] - p[1]) * (q[0] - p[0]), q[1] - p[1])
    return other[0] > x_line


def covers(tri, sample) -> bool:
    a = signed_area(*tri)
    for k in range(3):
        p, q, other = tri[(k + 1) % 3], tri[(k + 2) % 3], tri[k]
        on = owns_sample(p, q, other, sample)
        if on is None:
            if signed_area(p, q, sample) * a < 0:  # strictly on the outer side
                return False
        elif not on:
            return False
    return True


def ref_visibility(faces, pieces, piece_src, XY, SF, width, height):
    """Returns zbuf, tbuf, overdraw for all working triangles (culling is setup's job)."""
    work = [tuple(f) for f in faces.tolist()] + [tuple(f) for f in pieces.tolist()]
    src = list(range(len(faces))) + piece_src.tolist()
    zbuf = np.full((height, width), np.inf)
    tbuf = np.full((height, width), -1, np.int32)
    odraw = np.zeros((height, width), np.int32)
    for t, ids in enumerate(work):
        tri = [(int(XY[i, 0]), int(XY[i, 1])) for i in ids]
        if signed_area(*tri) == 0:
            continue
        # Depth: the NDC-z plane through the attribute frame, same formula as the kernel.
        (a, b, c), det = ref_attribute_frame(ids, XY, SF)
        z0 = float(SF[ids[0], 2])
        dz1, dz2 = float(SF[ids[1], 2]) - z0, float(SF[ids[2], 2]) - z0
        zx = (dz1 * (c[1] - a[1]) - dz2 * (b[1] - a[1])) / det
        zy = (dz2 * (b[0] - a[0]) - dz1 * (c[0] - a[0])) / det
        for r in range(height):
            for col in range(width):
                if not covers(tri, (col * S + HALF, r * S + HALF)):
                    continue
                z = (z0 + zy * ((r + 0.5) - a[1])) + zx * ((col + 0.5) - a[0])
                if z > 1.0:
                    continue
                z = max(z, -1.0)
                odraw[r, col] += 1
                if z < zbuf[r, col] or (z == zbuf[r, col] and src[t] < src[tbuf[r, col]]):
                    zbuf[r, col] = z
                    tbuf[r, col] = t
    return zbuf, tbuf, odraw


def exact_bary(v, p, inv_w) -> list[float]:
    """Perspective-correct barycentrics of point p in triangle v, in exact arithmetic."""
    fv = [(Fraction(x), Fraction(y)) for x, y in v]
    fp = (Fraction(p[0]), Fraction(p[1]))
    det = (fv[1][0] - fv[0][0]) * (fv[2][1] - fv[0][1]) - (fv[1][1] - fv[0][1]) * (fv[2][0] - fv[0][0])
    b = []
    for k in range(3):
        a, c = fv[(k + 1) % 3], fv[(k + 2) % 3]
        b.append(max(((c[0] - a[0]) * (fp[1] - a[1]) - (c[1] - a[1]) * (fp[0] - a[0])) / det, Fraction(0)))
    q = [b[k] * Fraction(inv_w[k]) for k in range(3)]
    return [float(x / sum(q)) for x in q]


def ref_resolve(tbuf, faces, pieces, piece_src, piece_bary, XY, SF):
    work = faces.tolist() + pieces.tolist()
    height, width = tbuf.shape
    face_id = np.full((height, width), -1, np.int32)
    bary = np.zeros((height, width, 3), np.float32)
    exact = np.zeros((height, width, 3))
    for r in range(height):
        for c in range(width):
            t = int(tbuf[r, c])
            if t < 0:
                continue
            ids = work[t]
            v, det = ref_attribute_frame(ids, XY, SF)
            p = (c + 0.5, r + 0.5)
            e = [(v[(k + 2) % 3][0] - v[(k + 1) % 3][0]) * (p[1] - v[(k + 1) % 3][1])
                 - (v[(k + 2) % 3][1] - v[(k + 1) % 3][1]) * (p[0] - v[(k + 1) % 3][0]) for k in range(3)]
            q = [max(e[k] / det, 0.0) * float(SF[ids[k], 3]) for k in range(3)]
            s = q[0] + q[1] + q[2]
            lam = [x / s for x in q]
            # The exact rational value of the same quantity, for an independent check.
            lam_exact = exact_bary(v, p, [float(SF[i, 3]) for i in ids])
            if t < len(faces):
                face_id[r, c] = t
                bary[r, c] = lam
                exact[r, c] = lam_exact
            else:
                k = t - len(faces)
                face_id[r, c] = piece_src[k]
                B = piece_bary[k]
                bary[r, c] = [lam[0] * B[0, j] + lam[1] * B[1, j] + lam[2] * B[2, j] for j in range(3)]
                exact[r, c] = np.array(lam_exact) @ B
    return face_id, bary, exact


def ref_clip_polygon(verts: list[list[float]], plane, on_near: bool) -> list[list[float]]:
    out = []
    n = len(verts)
    for i in range(n):
        p, q = np.array(verts[i]), np.array(verts[(i + 1) % n])
        dp = p[0] * plane[0] + p[1] * plane[1] + p[2] * plane[2] + p[3] * plane[3]
        dq = q[0] * plane[0] + q[1] * plane[1] + q[2] * plane[2] + q[3] * plane[3]
        if dp >= 0:
            out.append(p.tolist())
        if (dp >= 0) != (dq >= 0):
            a, b, da, db = (p, q, dp, dq) if dp >= 0 else (q, p, dq, dp)
            x = a + (da / (da - db)) * (b - a)
            if on_near:
                x[2] = -x[3]
            out.append(x.tolist())
    return out


# ----------------------------------------------------------------------------- fixtures


def random_working_set(rng, width, height, n_tris, coarse):
    """Snapped and float vertices, and triangles that exercise edges and vertices on pixel
    centres, equal depths, and slivers whose float area is far from the snapped one."""
    n_vert = 3 * n_tris
    if coarse:  # multiples of half a pixel: pixel centres and corners
        X = rng.integers(-2, 2 * width + 3, n_vert) * HALF
        Y = rng.integers(-2, 2 * height + 3, n_vert) * HALF
    else:
        X = rng.integers(-S, (width + 1) * S, n_vert)
        Y = rng.integers(-S, (height + 1) * S, n_vert)
    XY = np.stack([X, Y], axis=1).astype(np.int64)
    SF = np.zeros((n_vert, 4))
    # The float position lies within half a grid step of the snapped one, as in real use.
    SF[:, :2] = XY / S + rng.uniform(-0.5, 0.5, (n_vert, 2)) / S
    SF[:, 2] = rng.uniform(-0.95, 1.1, n_vert)  # some beyond the far plane
    SF[: n_vert // 3, 2] = 0.25  # equal depths: the tie-break decides
    SF[:, 3] = rng.uniform(0.2, 5.0, n_vert)
    # Two slivers across the pixel centres of rows 2 and 4, two grid steps high: the
    # first one's float area is half its snapped area (the attribute frame falls back to
    # the snapped positions), the second one's is close.  Nearest, so they show.
    XY[-6:] = [[S // 5, 5 * HALF - 1], [39 * S // 5, 5 * HALF - 1], [4 * S, 5 * HALF + 1],
               [S // 5, 9 * HALF - 1], [39 * S // 5, 9 * HALF - 1], [4 * S, 9 * HALF + 1]]
    SF[-6:, :2] = XY[-6:] / S
    SF[-6:, 1] += np.array([0.5, 0.5, -0.5, 0.1, -0.1, 0.05]) / S
    SF[-6:, 2] = [-0.99, -0.98, -0.97, -0.99, -0.97, -0.98]
    tris = np.arange(n_vert, dtype=np.int64).reshape(-1, 3)
    return XY, SF, tris


def split_pieces(rng, tris):
    """Treat the last third of the triangles as clip pieces of random original faces."""
    n_faces = len(tris) - len(tris) // 3
    faces, pieces = tris[:n_faces].copy(), tris[n_faces:].copy()
    piece_src = rng.integers(0, n_faces, len(pieces)).astype(np.int64)
    b = rng.uniform(0, 1, (len(pieces), 3, 3))
    piece_bary = b / b.sum(axis=2, keepdims=True)
    return faces, pieces, piece_src, piece_bary


# ----------------------------------------------------------------------------- tests


@pytest.mark.parametrize("classify", [True, False])
def test_vertex_stage_matches_reference(classify):
    rng = np.random.default_rng(1)
    width, height = 7, 5
    gx, gy = 3.0, 4.0
    clip = rng.uniform(-6, 6, (300, 4))
    clip[:20, 3] = 0.0  # w == 0
    clip[20:40] = 0.0  # the all-zero vertex: inside every plane, but w == 0
    clip[30:35, 3] = 1e-310  # ... or w subnormal
    clip[40:60, 3] = rng.uniform(1e-9, 1e-6, 20)  # huge NDC: outside the guard band
    clip[60:80, :2] = rng.uniform(-1, 1, (20, 2)) * clip[60:80, 3:4]  # w may be < 0 here
    got = kernels.vertex_stage(clip, width, height, gx, gy, 10.0, classify)
    want = ref_vertex_stage(clip, width, height, gx, gy, 10.0, classify)
    assert got[3] == 0
    for g, w in zip(got[:3], want):
        np.testing.assert_array_equal(g, w)
    assert 50 < (got[0] == 0).sum() < len(clip)  # the test exercises both branches
    assert (np.abs(got[2][:, :2]) == 10.0).any()  # and the clamp


def test_vertex_stage_counts_non_finite():
    clip = np.array([[0, 0, 0, 1], [np.nan, 0, 0, 1], [0, np.inf, 0, 1]], float)
    assert kernels.vertex_stage(clip, 4, 4, 3.0, 3.0, 50.0, True)[3] == 2


@pytest.mark.parametrize("cull", [kernels.CULL_NONE, kernels.CULL_BACK, kernels.CULL_FRONT])
def test_triangle_setup_matches_reference(cull):
    rng = np.random.default_rng(2)
    width, height = 8, 6
    XY, _, tris = random_working_set(rng, width, height, 60, coarse=True)
    code = rng.choice(np.array([0, 0, 0, 1, 2, 17, 32], np.uint8), len(XY))
    tris[:5, 2] = tris[:5, 1]  # repeated vertex
    got = kernels.triangle_setup(tris, code, XY, width, height, cull)
    want = ref_triangle_setup(tris, code, XY, width, height, cull)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_live_triangles_matches_reference():
    rng = np.random.default_rng(3)
    rows_f = rng.integers(0, 5, (40, 2)).astype(np.int32)
    rows_p = rng.integers(0, 5, (9, 2)).astype(np.int32)
    live, rows = kernels.live_triangles(rows_f, rows_p)
    all_rows = np.concatenate([rows_f, rows_p])
    want = np.flatnonzero(all_rows[:, 0] <= all_rows[:, 1])
    np.testing.assert_array_equal(live, want)
    np.testing.assert_array_equal(rows, all_rows[want])


@pytest.mark.parametrize("coarse", [True, False])
@pytest.mark.parametrize(("n_workers", "block_rows"), [(1, 8), (2, 1), (3, 2)])
def test_visibility_matches_reference(coarse, n_workers, block_rows):
    rng = np.random.default_rng(4 + coarse)
    width, height = 8, 7
    XY, SF, tris = random_working_set(rng, width, height, 24, coarse)
    faces, pieces, piece_src, piece_bary = split_pieces(rng, tris)
    code = np.zeros(len(XY), np.uint8)
    rows_f, _ = kernels.triangle_setup(faces, code, XY, width, height, kernels.CULL_NONE)
    rows_p, _ = kernels.triangle_setup(pieces, code, XY, width, height, kernels.CULL_NONE)
    live, live_rows = kernels.live_triangles(rows_f, rows_p)
    zbuf, face_id, bary, odraw = kernels.raster(
        live, live_rows, faces, pieces, piece_src, piece_bary, XY, SF, width, height, True, n_workers, block_rows
    )
    zr, tr, odr = ref_visibility(faces, pieces, piece_src, XY, SF, width, height)
    fr, br, exact = ref_resolve(tr, faces, pieces, piece_src, piece_bary, XY, SF)
    np.testing.assert_array_equal(odraw, odr)
    np.testing.assert_array_equal(zbuf, zr)
    np.testing.assert_array_equal(face_id, fr)
    np.testing.assert_array_equal(bary, br)
    np.testing.assert_allclose(bary, exact, rtol=0, atol=1e-6)  # float32 of the exact value
    assert odr.max() >= 2 and (tr >= 0).any()  # overlapping triangles were exercised
    n_work = len(faces) + len(pieces)
    assert (tr == n_work - 2).any() and (tr == n_work - 1).any()  # both slivers show
    assert not (ref_attribute_frame(tris[-2], XY, SF)[0] == SF[tris[-2], :2]).all()  # fallback
    assert (ref_attribute_frame(tris[-1], XY, SF)[0] == SF[tris[-1], :2]).all()  # float frame


def test_visibility_clamps_near_and_discards_far():
    # Depths as they only arise from rounding: just below -1 (clamped) and above 1 (cut).
    XY = np.array([[0, 0], [8 * S, 0], [0, 8 * S], [8 * S, 8 * S]], np.int64)
    SF = np.zeros((4, 4))
    SF[:, :2] = XY / S
    SF[:, 3] = 1.0
    SF[:, 2] = [-1.5, -1.5, -1.5, 3.0]
    tris = np.array([[0, 1, 2], [1, 3, 2]], np.int64)
    code = np.zeros(4, np.uint8)
    rows_f, _ = kernels.triangle_setup(tris, code, XY, 8, 8, kernels.CULL_NONE)
    live, live_rows = kernels.live_triangles(rows_f, np.zeros((0, 2), np.int32))
    empty = np.zeros((0, 3), np.int64)
    no_src, no_bary = np.zeros(0, np.int64), np.zeros((0, 3, 3))
    zbuf, tbuf, _, odraw = kernels.raster(live, live_rows, tris, empty, no_src, no_bary, XY, SF, 8, 8, True, 2, 3)
    zr, tr, odr = ref_visibility(tris, empty, no_src, XY, SF, 8, 8)
    np.testing.assert_array_equal(zbuf, zr)
    np.testing.assert_array_equal(tbuf, tr)
    np.testing.assert_array_equal(odraw, odr)
    # The shared diagonal is triangle 1's left edge: 28 centres for triangle 0, 36 for 1.
    assert (zbuf[tbuf == 0] == -1.0).all() and (tbuf == 0).sum() == 28
    # Triangle 1 spans z from -1.5 to 3: only its part with z <= 1 stays.
    assert 0 < (tbuf == 1).sum() < 36 and (zbuf[tbuf == 1] <= 1.0).all() and (zbuf == -1.0).sum() > 28


def test_visibility_without_overdraw_is_the_same_image():
    rng = np.random.default_rng(5)
    XY, SF, tris = random_working_set(rng, 8, 8, 20, coarse=True)
    code = np.zeros(len(XY), np.uint8)
    rows_f, _ = kernels.triangle_setup(tris, code, XY, 8, 8, kernels.CULL_NONE)
    rows_p = np.zeros((0, 2), np.int32)
    live, live_rows = kernels.live_triangles(rows_f, rows_p)
    empty, no_src, no_bary = np.zeros((0, 3), np.int64), np.zeros(0, np.int64), np.zeros((0, 3, 3))
    a = kernels.raster(live, live_rows, tris, empty, no_src, no_bary, XY, SF, 8, 8, True, 2, 2)
    b = kernels.raster(live, live_rows, tris, empty, no_src, no_bary, XY, SF, 8, 8, False, 2, 2)
    for k in range(3):
        np.testing.assert_array_equal(a[k], b[k])
    assert b[3].shape == (0, 0)


def test_resolve_row_matches_reference():
    rng = np.random.default_rng(6)
    width, height = 8, 6
    XY, SF, tris = random_working_set(rng, width, height, 18, coarse=False)
    faces, pieces, piece_src, piece_bary = split_pieces(rng, tris)
    _, tbuf, _ = ref_visibility(faces, pieces, piece_src, XY, SF, width, height)
    face_id, bary, exact = ref_resolve(tbuf, faces, pieces, piece_src, piece_bary, XY, SF)
    t = tbuf.copy()
    got = np.full((height, width, 3), np.nan, np.float32)
    for r in range(height):
        kernels._resolve_row(r, 0, 0, t, got, faces, pieces, piece_src, piece_bary, XY, SF)
    np.testing.assert_array_equal(t, face_id)
    np.testing.assert_array_equal(got, bary)
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-6)  # float32 of the exact value
    assert (tbuf >= len(faces)).any() and (tbuf >= 0).mean() > 0.5


@pytest.mark.parametrize("on_near", [True, False])
def test_clip_polygons_matches_reference(on_near):
    rng = np.random.default_rng(7)
    k, m = 40, 5
    # Convex planar polygons (the function's contract): points on a circle in angle order,
    # mapped affinely to the 7 features (clip x, y, z, w and barycentrics).
    ang = np.sort(rng.uniform(0, 2 * np.pi, (k, m)), axis=1)
    uv1 = np.stack([np.cos(ang), np.sin(ang), np.ones_like(ang)], axis=-1)
    poly = np.einsum("kmi,kfi->kmf", uv1, rng.normal(size=(k, 7, 3)))
    count = rng.integers(0, m + 1, k)
    plane = NEAR_PLANE if on_near else np.array([1.0, -0.5, 0.0, 0.3])
    got, got_n = clip_polygons(poly, count, plane, on_near=on_near)
    for i in range(k):
        want = ref_clip_polygon(poly[i, : count[i]].tolist(), plane, on_near)
        assert got_n[i] == len(want)
        np.testing.assert_array_equal(got[i, : got_n[i]], np.array(want).reshape(-1, 7))


def test_clip_triangles_fans_and_carries_barycentrics():
    rng = np.random.default_rng(8)
    clip = rng.normal(size=(60, 4)) * [3, 3, 3, 1]
    tris = rng.integers(0, 60, (20, 3)).astype(np.int64)
    planes = guard_planes(1.5, 2.0)
    new_clip, new_bary, pieces, piece_row = clip_triangles(clip, tris, planes)
    for r in range(len(tris)):
        poly = [np.r_[clip[v], np.eye(3)[k]].tolist() for k, v in enumerate(tris[r])]
        poly = ref_clip_polygon(poly, NEAR_PLANE, True)
        for plane in planes:
            poly = ref_clip_polygon(poly, plane, False) if poly else poly
        mine = pieces[piece_row == r]
        assert len(mine) == max(len(poly) - 2, 0)
        for j, tri in enumerate(mine):  # fan from the polygon's first vertex
            want = np.array([poly[0], poly[j + 1], poly[j + 2]])
            np.testing.assert_array_equal(new_clip[tri], want[:, :4])
            np.testing.assert_array_equal(new_bary[tri], want[:, 4:])
    # Barycentrics reproduce the clip-space position from the original corners.
    orig = clip[tris[piece_row]]  # (P, 3, 4)
    np.testing.assert_allclose(np.einsum("pkj,pjc->pkc", new_bary[pieces], orig), new_clip[pieces], atol=1e-12)


def test_interpolate_attribute_matches_reference():
    rng = np.random.default_rng(9)
    height, width, n_faces, n_vert, n_chan = 5, 6, 7, 10, 4
    face_id = rng.integers(-1, n_faces, (height, width)).astype(np.int32)
    bary = rng.uniform(0, 1, (height, width, 3)).astype(np.float32)
    faces = rng.integers(0, n_vert, (n_faces, 3)).astype(np.int64)
    attr = rng.normal(size=(n_vert, n_chan))
    got = kernels.interpolate_attribute(face_id, bary, faces, attr, -3.5)
    want = np.full((height, width, n_chan), -3.5, np.float32)
    for r in range(height):
        for c in range(width):
            f = face_id[r, c]
            if f >= 0:
                b = [float(x) for x in bary[r, c]]
                v0, v1, v2 = faces[f]
                for k in range(n_chan):
                    want[r, c, k] = b[0] * attr[v0, k] + b[1] * attr[v1, k] + b[2] * attr[v2, k]
    np.testing.assert_array_equal(got, want)

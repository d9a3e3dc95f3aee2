"""Bresenham lines, clipping, footprints and mesh edges (``rendergraph.render.lines``) against closed forms.

The kernel is compared pixel for pixel with :func:`bresenham_reference`, the textbook
decision-variable loop in pure Python.
"""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.render.lines import (
    bresenham_reference,
    clip_segments,
    compose_lines,
    dilate,
    dilate_reference,
    draw_segments,
    footprint,
    project_segments,
    unique_edges,
    weld_vertices,
)
from rendergraph.scene.primitives import box


def draw_one(a, b, width, height, **kw):
    return draw_segments([a], [b], width, height, **kw)


def reference_mask(a, b, width, height):
    m = np.zeros((height, width), dtype=bool)
    for x, y in bresenham_reference(*a, *b):
        if 0 <= x < width and 0 <= y < height:
            m[y, x] = True
    return m


# Segments in all eight octants, on the axes and diagonals, and with half-way ties
# (k * d / n exactly x.5: (0,0)-(2,1), (0,0)-(6,3), (0,0)-(1,2)).
OCTANTS = [((10, 10), (10 + dx, 10 + dy)) for dx, dy in
           [(7, 3), (3, 7), (-3, 7), (-7, 3), (-7, -3), (-3, -7), (3, -7), (7, -3), (8, 0), (0, 8), (-8, 0),
            (0, -8), (6, 6), (-6, 6), (2, 1), (6, 3), (1, 2), (-2, 1), (3, -6), (0, 0)]]


@pytest.mark.parametrize("a,b", OCTANTS)
def test_pixel_count_is_max_extent_plus_one(a, b, errstate):
    # Rule: a segment inside the image has exactly max(|dx|, |dy|) + 1 pixels, one per step
    # of the major axis.
    m = draw_one(a, b, 24, 24)
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
    assert m.sum() == n + 1
    ys, xs = np.nonzero(m)
    major = xs if abs(b[0] - a[0]) >= abs(b[1] - a[1]) else ys
    assert len(np.unique(major)) == n + 1
    assert m[a[1], a[0]] and m[b[1], b[0]]  # both endpoints are drawn


def _eight_connected(ys, xs):
    """Whether the pixel set is one 8-connected component (flood fill over a set)."""
    todo = set(zip(ys.tolist(), xs.tolist()))
    stack = [todo.pop()]
    while stack:
        y, x = stack.pop()
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if (y + dy, x + dx) in todo:
                    todo.remove((y + dy, x + dx))
                    stack.append((y + dy, x + dx))
    return not todo


def test_random_segments_are_8_connected_and_close_to_the_ideal_line(errstate):
    # Rule: the pixels form one 8-connected component, and each is the rounding of the
    # ideal line at its major coordinate: |minor - ideal| <= 1/2.
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b = rng.integers(0, 40, 2), rng.integers(0, 40, 2)
        m = draw_one(a, b, 40, 40)
        ys, xs = np.nonzero(m)
        assert _eight_connected(ys, xs)
        dx, dy = int(b[0] - a[0]), int(b[1] - a[1])
        if dx == dy == 0:
            continue
        if abs(dx) >= abs(dy):
            ideal = a[1] + (xs - a[0]) * dy / dx
            assert np.all(np.abs(ys - ideal) <= 0.5)
        else:
            ideal = a[0] + (ys - a[1]) * dx / dy
            assert np.all(np.abs(xs - ideal) <= 0.5)


def test_symmetric_in_its_endpoints_including_ties(errstate):
    # Rule: a -> b and b -> a draw the same pixels, also where k d / n is half-integer (the
    # textbook loop rounds those towards its start point).
    rng = np.random.default_rng(4)
    pairs = [(a, b) for a, b in OCTANTS] + [(tuple(rng.integers(-5, 30, 2)), tuple(rng.integers(-5, 30, 2)))
                                             for _ in range(300)]
    for a, b in pairs:
        np.testing.assert_array_equal(draw_one(a, b, 25, 25), draw_one(b, a, 25, 25))


def test_kernel_matches_the_textbook_reference_exactly(errstate):
    # Rule: on random small segments, partly off-screen, the kernel's pixels are exactly
    # the reference's pixels that lie in the image.
    rng = np.random.default_rng(5)
    for _ in range(500):
        a, b = tuple(rng.integers(-10, 26, 2)), tuple(rng.integers(-10, 26, 2))
        np.testing.assert_array_equal(draw_one(a, b, 16, 12), reference_mask(a, b, 16, 12))


def test_clipping_keeps_the_unclipped_pixel_set(errstate):
    # Rule: clipping to the image changes nothing but which pixels are visited: long lines
    # with both ends far off-screen have exactly the unclipped line's pixels inside.
    rng = np.random.default_rng(6)
    for _ in range(100):
        a, b = tuple(rng.integers(-1500, 1500, 2)), tuple(rng.integers(-1500, 1500, 2))
        np.testing.assert_array_equal(draw_one(a, b, 64, 48), reference_mask(a, b, 64, 48))
    # The same line drawn in a big image, then cropped, agrees too.
    a, b = (-37, 5), (90, 61)
    big = draw_one((a[0] + 100, a[1] + 100), (b[0] + 100, b[1] + 100), 300, 300)
    np.testing.assert_array_equal(draw_one(a, b, 40, 30), big[100:130, 100:140])


def test_lines_entirely_off_screen_draw_nothing(errstate):
    for a, b in [((-5, -5), (-1, -9)), ((20, 3), (30, 9)), ((-3, 2), (2, -3)), ((-10, 25), (-1, 12)),
                 ((12, 20), (30, 5))]:
        # (-3, 2)-(2, -3) passes the top-left corner one pixel outside: nothing is drawn.
        assert not draw_one(a, b, 16, 12).any(), (a, b)


def test_line_through_corners_and_along_the_borders(errstate):
    w, h = 16, 12
    m = draw_one((-4, -4), (4, 4), w, h)  # through the top-left corner pixel
    assert m[0, 0] and m.sum() == 5
    m = draw_one((w - 3, h - 3), (w + 5, h + 5), w, h)  # through the bottom-right corner pixel
    assert m[h - 1, w - 1] and m.sum() == 3
    # First and last rows and columns are inside the image.
    for a, b in [((-9, 0), (w + 9, 0)), ((-9, h - 1), (w + 9, h - 1))]:
        m = draw_one(a, b, w, h)
        assert m[b[1]].all() and m.sum() == w
    for a, b in [((0, -9), (0, h + 9)), ((w - 1, -9), (w - 1, h + 9))]:
        m = draw_one(a, b, w, h)
        assert m[:, a[0]].all() and m.sum() == h


def test_degenerate_segment_is_one_pixel(errstate):
    m = draw_one((3, 4), (3, 4), 8, 8)
    assert m.sum() == 1 and m[4, 3]
    assert not draw_one((-1, 4), (-1, 4), 8, 8).any()


def test_many_segments_are_the_union(errstate):
    rng = np.random.default_rng(7)
    a, b = rng.integers(-5, 25, (50, 2)), rng.integers(-5, 25, (50, 2))
    expected = np.zeros((20, 20), dtype=bool)
    for p, q in zip(a, b):
        expected |= reference_mask(tuple(p), tuple(q), 20, 20)
    np.testing.assert_array_equal(draw_segments(a, b, 20, 20), expected)


def test_hidden_line_test_uses_perspective_correct_depth(errstate):
    # Rule: along a segment from depth 2 to depth 6 (1/w affine in screen space), the depth
    # at step k of n is 1 / lerp(1/2, 1/6, k/n); a buffer holding exactly that hides
    # nothing at tolerance 0, and a buffer a hair nearer hides everything.
    n = 8
    k = np.arange(n + 1)
    z = 1.0 / (0.5 + k / n * (1.0 / 6.0 - 0.5))
    depth = np.full((1, n + 1), np.inf, dtype=np.float32)
    kw = dict(inv_w=[[0.5, 1.0 / 6.0]], depth_over_w=[[1.0, 1.0]], tolerance=0.0)
    depth[0] = (z * (1 + 1e-6)).astype(np.float32)
    assert draw_one((0, 0), (n, 0), n + 1, 1, depth=depth, **kw).all()
    depth[0] = (z * (1 - 1e-6)).astype(np.float32)
    assert not draw_one((0, 0), (n, 0), n + 1, 1, depth=depth, **kw).any()
    # Drawn backwards the depths follow the pixels, not the drawing direction.
    kw_rev = dict(inv_w=[[1.0 / 6.0, 0.5]], depth_over_w=[[1.0, 1.0]], tolerance=0.0)
    assert not draw_one((n, 0), (0, 0), n + 1, 1, depth=depth, **kw_rev).any()
    # Empty pixels (+inf) never hide a line; the tolerance is relative.
    depth[0, :4] = np.inf
    assert draw_one((0, 0), (n, 0), n + 1, 1, depth=depth, **kw).sum() == 4
    assert draw_one((0, 0), (n, 0), n + 1, 1, depth=depth, **{**kw, "tolerance": 1e-5}).all()


# ------------------------------------------------------------------------- footprints


@pytest.mark.parametrize("shape", ["square", "disk"])
@pytest.mark.parametrize("width", range(1, 9))
def test_dilate_matches_the_numpy_reference(shape, width, errstate):
    rng = np.random.default_rng(width)
    mask = rng.random((23, 31)) < 0.05
    mask[0, 0] = mask[-1, -1] = True  # stamps reaching past the borders are clipped
    np.testing.assert_array_equal(dilate(mask, width, shape), dilate_reference(mask, width, shape))
    one = np.zeros((17, 17), dtype=bool)
    one[8, 8] = True
    o = (width - 1) // 2
    expected = np.zeros_like(one)
    expected[8 - o:8 - o + width, 8 - o:8 - o + width] = footprint(width, shape)
    np.testing.assert_array_equal(dilate(one, width, shape), expected)


def test_footprint_closed_forms():
    assert [footprint(w, "square").sum() for w in range(1, 9)] == [w * w for w in range(1, 9)]
    # Pixel centres within w/2 of the centre: 1, 4, 9, 12, 21, 32, 37, 52.
    assert [int(footprint(w, "disk").sum()) for w in range(1, 9)] == [1, 4, 9, 12, 21, 32, 37, 52]
    line = np.zeros((20, 30), dtype=bool)
    line[10, 5:25] = True
    assert (dilate(line, 3).any(axis=1)).sum() == 3  # a 3-px line is 3 rows tall


def test_compose_lines(errstate):
    mask = np.array([[True, False]])
    out = compose_lines(mask, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    assert out.dtype == np.float32 and out.tolist() == [[[1, 0, 0], [0, 0, 1]]]
    bg = np.full((1, 2, 3), 0.5, np.float32)
    assert compose_lines(mask[..., None], (0, 0, 0), bg).tolist() == [[[0, 0, 0], [0.5, 0.5, 0.5]]]


# ------------------------------------------------------------------------- topology


def test_unique_edges_of_a_quad_and_a_split_cube():
    # Two triangles sharing an edge: 5 edges, the shared one once.
    np.testing.assert_array_equal(unique_edges([[0, 1, 2], [0, 2, 3]]),
                                  [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]])
    # A flat-shaded cube has 24 vertices (4 per face).  Unwelded, each face's 5 edges
    # count: 30.  Welded: 12 cube edges + 6 face diagonals.
    cube = box(2.0)
    assert len(unique_edges(cube.faces)) == 30
    inverse, rep = weld_vertices(cube.positions)
    assert len(rep) == 8
    assert len(unique_edges(cube.faces, rep[inverse])) == 18


def test_weld_merges_signed_zeros_but_not_across_groups():
    p = np.array([[0.0, 1.0, 2.0], [-0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [0.0, 1.0, 2.0 + 1e-15]])
    inverse, rep = weld_vertices(p)
    assert inverse[0] == inverse[1] == inverse[2] != inverse[3] and rep.tolist() == sorted(rep.tolist())
    inverse, _ = weld_vertices(p, group=[0, 0, 1, 1])
    assert inverse[0] == inverse[1] != inverse[2]


def test_zero_length_edges_are_dropped():
    assert len(unique_edges([[0, 1, 2]], [0, 0, 2])) == 1


# ------------------------------------------------------------------------- projection


def test_segment_crossing_the_near_plane_is_clipped_not_inverted(errstate):
    # Rule: the clipped end lies on the near plane (z_clip = -w_clip, w = near for a
    # perspective camera); nothing behind it is projected.
    from rendergraph.render.transforms import perspective, transform_points

    near = 0.5
    proj = perspective(90.0, 1.0, near, 100.0)
    view = np.array([[0.5, -1.0, -5.0], [0.5, -1.0, 5.0]])  # the second point is behind the eye
    clip = transform_points(proj, view)
    t0, t1, keep = clip_segments(clip[:1], clip[1:], np.array([[0.0, 0.0, 1.0, 1.0]]))
    assert keep[0] and t0[0] == 0.0
    np.testing.assert_allclose(t1[0], (5.0 - near) / 10.0, rtol=1e-12)  # z_view = -near there
    seg = project_segments(clip, -view[:, 2], [[0, 1]], 64, 64)
    # The visible end is (0.5, -1, -near) projected: x = 0.5/near, y = -1/near in NDC, i.e.
    # far to the lower right; the line runs from the far point's pixel down and right.
    p0, p1 = seg["p0"][0], seg["p1"][0]
    assert p0.tolist() == [int(np.floor((0.5 / 5 + 1) * 32)), int(np.floor((1 + 1 / 5) * 32))]
    assert p1[0] > p0[0] and p1[1] > p0[1]
    assert seg["inv_w"][0, 1] == pytest.approx(1.0 / near) and seg["depth_over_w"][0].tolist() == [1.0, 1.0]
    m = draw_segments(seg["p0"], seg["p1"], 64, 64)
    ys, xs = np.nonzero(m)
    assert ys.min() == p0[1] and xs.min() == p0[0] and m[63].any()  # reaches the bottom row
    # Entirely behind the eye: nothing.
    behind = transform_points(proj, np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 3.0]]))
    assert len(project_segments(behind, [-1.0, -3.0], [[0, 1]], 64, 64)["p0"]) == 0


def test_endpoint_rounding_is_floor_of_the_screen_position(errstate):
    # Rule: screen (x, y) lands in pixel (floor(y), floor(x)), the nearest pixel centre.
    w, h = 10, 8
    sx, sy = np.array([0.0, 3.999, 9.999]), np.array([0.0, 2.0, 7.5])
    clip = np.stack([sx / w * 2 - 1, 1 - sy / h * 2, np.zeros(3), np.ones(3)], axis=1)
    seg = project_segments(clip, np.ones(3), [[0, 1], [1, 2]], w, h)
    assert seg["p0"].tolist() == [[0, 0], [3, 2]] and seg["p1"].tolist() == [[3, 2], [9, 7]]


def test_projection_kernel_matches_the_numpy_reference(errstate):
    # Random segments round a perspective camera, many crossing the near plane, the far
    # plane or the guard band, or lying behind the eye: bit-for-bit the same result.
    from rendergraph.render.lines import project_segments_reference
    from rendergraph.render.transforms import perspective, transform_points

    rng = np.random.default_rng(8)
    view = rng.uniform(-30.0, 30.0, (400, 3))
    view[:50, 2] = rng.uniform(-0.6, 0.6, 50)  # straddling the near plane (0.5)
    clip = transform_points(perspective(60.0, 1.5, 0.5, 40.0), view)
    edges = rng.integers(0, 400, (2000, 2))
    got = project_segments(clip, -view[:, 2], edges, 48, 32)
    want = project_segments_reference(clip, -view[:, 2], edges, 48, 32)
    assert 100 < len(got["edge"]) < 1900
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)


def test_to_clip_is_projection_after_view(errstate):
    from rendergraph.render.lines import to_clip
    from rendergraph.render.transforms import look_at, perspective, transform_points

    rng = np.random.default_rng(9)
    p = rng.uniform(-5, 5, (300, 3))
    view, proj = look_at((3.0, 2.0, 7.0), (0.0, 0.5, 0.0)), perspective(50.0, 1.3, 0.2, 30.0)
    clip, depth = to_clip(p, view, proj)
    pv = transform_points(view, p)
    np.testing.assert_allclose(clip, transform_points(proj, pv[:, :3]), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(depth, -pv[:, 2], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(depth, clip[:, 3], rtol=1e-13)  # perspective: w = -z_view

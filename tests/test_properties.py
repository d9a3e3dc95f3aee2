"""Property tests (Hypothesis) for invariants that must hold for any input, not just chosen ones."""

from __future__ import annotations

import json

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rendergraph import Graph  # noqa: E402
from rendergraph.render.raster import rasterize  # noqa: E402
from rendergraph.render.tonemap import tonemap  # noqa: E402

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)
coord = st.floats(-1.5, 1.5, allow_nan=False, allow_infinity=False)


@SETTINGS
@given(st.lists(st.tuples(coord, coord), min_size=4, max_size=4), st.integers(1, 24), st.integers(1, 24))
def test_a_convex_quad_split_either_way_covers_each_pixel_at_most_once(corners, w, h):
    # Rule: two triangles sharing an edge never double-draw (top-left fill rule), whatever
    # the vertex positions; and the two diagonal splits of a convex quad cover the same pixels.
    # (A concave quad's fan really overlaps itself, so only convex ones are drawn.)
    xy = np.array(corners)
    order = np.argsort(np.arctan2(xy[:, 1] - xy[:, 1].mean(), xy[:, 0] - xy[:, 0].mean()))
    xy = xy[order]  # counter-clockwise around the centroid
    hypothesis.assume(_convex(xy))
    clip = np.column_stack([xy, np.zeros(4), np.ones(4)])
    results = []
    for faces in ([[0, 1, 2], [0, 2, 3]], [[0, 1, 3], [1, 2, 3]]):
        f = rasterize(clip, np.array(faces), w, h, cull="none", overdraw=True)
        assert f.overdraw.max() <= 1
        covered = f.face_id >= 0
        assert np.isfinite(f.bary).all()
        np.testing.assert_allclose(f.bary[covered].sum(axis=1), 1.0, atol=1e-5)
        results.append(covered)
    np.testing.assert_array_equal(results[0], results[1])


@SETTINGS
@given(st.lists(st.one_of(st.floats(-10, 1e6, width=32), st.sampled_from([np.nan, np.inf, -np.inf])),
                min_size=1, max_size=64))
def test_tonemap_is_monotonic_and_total(values):
    # Rule: any float (NaN and infinities included) encodes to a byte, and order is kept.
    x = np.array(values, dtype=np.float32)
    out = tonemap(np.repeat(x[None, :, None], 3, axis=2))[0, :, 0].astype(int)
    finite = np.nan_to_num(x, nan=0.0)
    order = np.argsort(finite, kind="stable")
    assert np.all(np.diff(out[order]) >= 0)


ids = st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True)


@SETTINGS
@given(st.lists(ids, min_size=1, max_size=8, unique=True), st.floats(-50, 50, allow_nan=False),
       st.data())
def test_graph_json_round_trip(names, k, data):
    # Rule: any graph saved to JSON loads back identical, and the text is stable.
    g = Graph("prop", scene="builtin:teapot")
    g.add(names[0], "toy_source", width=3, height=2)
    for i, name in enumerate(names[1:], 1):
        src = data.draw(st.sampled_from(names[:i]))
        port = "out"
        g.add(name, "toy_add", {"a": f"{src}.{port}"}, k=k)
    g.request(f"{names[-1]}.out")
    text = json.dumps(g.to_json())
    back = Graph.loads(text)
    assert back == g and json.dumps(back.to_json()) == text


def _convex(xy):
    """Counter-clockwise, strictly convex (every turn left) quadrilateral."""
    def turn(a, b, c):  # z of (b - a) x (c - b)
        return (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])

    return all(turn(xy[i], xy[(i + 1) % 4], xy[(i + 2) % 4]) > 1e-6 for i in range(4))

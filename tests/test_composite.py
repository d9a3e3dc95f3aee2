"""Composite modes against their formulas, and composites wired in graphs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph, compile_graph
from rendergraph.buffers import COVERAGE, MASK, BufferSpec
from rendergraph.render.composite import MODES, composite, composite_reference

GRAPHS = Path(__file__).parent.parent / "graphs"

A = np.float32([[[0.8, 0.4, 0.0], [2.0, 0.5, 1.0]]])  # (1, 2, 3); the second pixel is HDR
B = np.float32([[[0.2, 0.5, 1.0], [3.0, 0.25, 0.0]]])
HALF = np.float32([[[0.5], [0.25]]])


def test_over_is_straight_alpha_porter_duff(errstate):
    # Rule: a over an opaque b with straight alpha = alpha a + (1 - alpha) b
    # (= premultiplied a_pre + (1 - alpha) b with a_pre = alpha a).
    np.testing.assert_allclose(composite(A, B, mask=HALF), HALF * A + (1 - HALF) * B, rtol=1e-6)
    np.testing.assert_array_equal(composite(A, B), A)  # no mask: fully opaque
    np.testing.assert_array_equal(composite(A, B, mask=np.zeros_like(HALF)), B)
    premultiplied = HALF * A
    np.testing.assert_allclose(composite(A, B, mask=HALF), premultiplied + (1 - HALF) * B, rtol=1e-6)


def test_multiply_and_screen(errstate):
    # Rule: multiply = a b; screen = 1 - (1 - a')(1 - b') on inputs clipped to [0, 1]; the
    # mask blends the result over b.
    np.testing.assert_allclose(composite(A, B, mode="multiply"), A * B, rtol=1e-6)
    ca, cb = np.clip(A, 0, 1), np.clip(B, 0, 1)
    np.testing.assert_allclose(composite(A, B, mode="screen"), 1 - (1 - ca) * (1 - cb), rtol=1e-6)
    np.testing.assert_allclose(composite(A, B, mode="multiply", mask=HALF), (1 - HALF) * B + HALF * A * B, rtol=1e-6)
    # Screen never darkens display-range inputs.
    assert (composite(ca, cb, mode="screen") >= np.maximum(ca, cb) - 1e-7).all()


def test_mix_picks_b_where_the_mask_is_one(errstate):
    np.testing.assert_allclose(composite(A, B, mode="mix", mask=HALF), (1 - HALF) * A + HALF * B, rtol=1e-6)
    np.testing.assert_array_equal(composite(A, B, mode="mix"), B)
    np.testing.assert_array_equal(composite(A, B, mode="mix", mask=np.zeros_like(HALF)), A)


def test_opacity_and_clipped_mask(errstate):
    wild = np.float32([[[2.0], [-1.0]]])  # a coverage outside [0, 1] is clipped
    np.testing.assert_allclose(composite(A, B, mask=wild, opacity=0.5),
                               np.where(wild > 0, 0.5 * A + 0.5 * B, B), rtol=1e-6)
    np.testing.assert_array_equal(composite(A, B, opacity=0.0), B)


def test_constant_foreground_colour(errstate):
    lines = np.float32([[[1.0], [0.0]]])
    out = composite((0.0, 0.0, 1.0), B, mask=lines)
    np.testing.assert_array_equal(out[0, 0], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(out[0, 1], B[0, 1])


def test_degenerate_inputs(errstate):
    one = np.float32([[[0.3, 0.6, 0.9]]])
    for mode in ("over", "multiply", "screen", "mix"):
        out = composite(one, one, mask=np.float32([[[0.5]]]), mode=mode)
        assert out.shape == (1, 1, 3) and out.dtype == np.float32 and np.isfinite(out).all()
    big = np.full((1, 1, 3), np.finfo(np.float32).max, np.float32)
    assert np.isfinite(composite(big, big, mode="multiply")).all()  # clamped, not inf
    with pytest.raises(ValueError, match="same size"):
        composite(A, B[:, :1])
    with pytest.raises(ValueError, match="mode"):
        composite(A, B, mode="add")


def test_kernel_matches_reference(errstate):
    rng = np.random.default_rng(11)
    a = rng.uniform(-0.5, 3.0, (17, 23, 3)).astype(np.float32)
    b = rng.uniform(0.0, 2.0, (17, 23, 3)).astype(np.float32)
    m = rng.uniform(-0.2, 1.2, (17, 23, 1)).astype(np.float32)
    for mode in MODES:
        for kw in ({}, {"mask": m}, {"mask": m, "opacity": 0.3}):
            np.testing.assert_allclose(composite(a, b, mode=mode, **kw), composite_reference(a, b, mode=mode, **kw),
                                       rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(composite((0.2, 1.5, 0.0), b, mode=mode, **kw),
                                       composite_reference((0.2, 1.5, 0.0), b, mode=mode, **kw), rtol=1e-6, atol=1e-7)


def test_mask_port_accepts_any_single_channel_coverage():
    assert MASK.satisfies(COVERAGE)
    assert BufferSpec("float32", 1, "lines").satisfies(COVERAGE)
    assert not BufferSpec("float32", 3, "color").satisfies(COVERAGE)


def _stylized(kind: str) -> Graph:
    g = Graph.load(GRAPHS / f"{kind}.json")
    g.request(f"{kind}.color")
    return g


def test_mask_mix_of_toon_and_halftone_in_a_graph():
    # toon where the G-buffer mask is 1, halftone's paper elsewhere.
    g = _stylized("toon")
    g.add("ht", "halftone", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                             "albedo": "gb.albedo", "mask": "gb.mask"})
    g.add("mix", "composite", {"a": "ht.color", "b": "toon.color", "mask": "gb.mask"}, mode="mix")
    g.request("mix.color", "gb.mask", "ht.color")
    compile_graph(g)
    r = Executor().run(g, overrides=["scene.width=40", "scene.height=32"])
    covered = r["gb.mask"][..., 0] > 0
    np.testing.assert_array_equal(r["mix.color"][covered], r["toon.color"][covered])
    np.testing.assert_array_equal(r["mix.color"][~covered], r["ht.color"][~covered])


def test_wireframe_lines_over_toon():
    pytest.importorskip("rendergraph.render.wireframe")
    g = _stylized("toon")
    g.add("wire", "wireframe", {"scene": "scene.scene", "depth": "gb.depth"})
    g.add("over", "composite", {"b": "toon.color", "mask": "wire.lines"}, a_color=[1.0, 0.0, 0.0])
    g.request("over.color", "wire.lines")
    r = Executor().run(g, overrides=["scene.width=40", "scene.height=32"])
    on = r["wire.lines"][..., 0] > 0
    assert on.any() and (~on).any()
    np.testing.assert_array_equal(r["over.color"][on], np.broadcast_to(np.float32([1, 0, 0]), (int(on.sum()), 3)))
    np.testing.assert_array_equal(r["over.color"][~on], r["toon.color"][~on])

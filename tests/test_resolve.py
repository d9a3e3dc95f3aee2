"""Supersampling resolve: box and tent filters."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.render.resolve import filter_weights, resolve


@pytest.mark.parametrize("factor", [1, 2, 4])
@pytest.mark.parametrize("kind", ["box", "tent"])
def test_weights_sum_to_one_and_are_symmetric(factor, kind):
    w = filter_weights(factor, kind)
    assert abs(w.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(w, w[::-1])


@pytest.mark.parametrize("kind", ["box", "tent"])
def test_constant_stays_constant(kind, errstate):
    c = np.full((8, 12, 3), 0.25, np.float32)
    np.testing.assert_allclose(resolve(c, 4, kind), 0.25, rtol=1e-7)


def test_box_is_block_mean(errstate):
    rng = np.random.default_rng(0)
    c = rng.random((6, 9, 3)).astype(np.float32)
    expected = c.reshape(2, 3, 3, 3, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(resolve(c, 3, "box"), expected, rtol=1e-6)


def test_half_covered_edge_resolves_to_half(errstate):
    # Rule: a vertical edge through the middle of an output pixel gives 0.5 with a box.
    c = np.zeros((4, 8, 1), np.float32)
    c[:, 6:] = 1.0
    out = resolve(c, 4, "box")
    np.testing.assert_allclose(out[0, :, 0], [0.0, 0.5])


def test_size_must_be_a_multiple():
    with pytest.raises(ValueError, match="multiple"):
        resolve(np.zeros((5, 4, 3), np.float32), 2)


def test_supersampled_graph_matches_reference_size():
    g = Graph("aa", scene="builtin:teapot")
    g.add("scene", "scene", width=24, height=16, supersample=2)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.add("lit", "phong", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                           "albedo": "gb.albedo", "specular": "gb.specular", "shininess": "gb.shininess",
                           "mask": "gb.mask"})
    g.add("aa", "resolve", {"color": "lit.color"}, factor=2, filter="tent")
    g.request("aa.out", "gb.mask")
    r = Executor().run(g)
    assert r["gb.mask"].shape == (32, 48, 1)
    assert r["aa.out"].shape == (16, 24, 3)
    assert np.isfinite(r["aa.out"]).all()

"""The blur pass: centred box taps, exact cancellation of the SSAO noise period, empty pixels,
bilateral edge preservation, the numba kernel against its numpy twin, and the pass."""

from __future__ import annotations

import numpy as np
import pytest
from test_ssao import gbuf, plane_scene

from rendergraph import Executor, Graph
from rendergraph.errors import ConnectionError_
from rendergraph.render.blur import (
    DEFAULT_MODE,
    bilateral_blur,
    bilateral_blur_reference,
    blur,
    box_blur,
    box_taps,
    edge_blur,
    edge_blur_reference,
)
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.scene import builtin_scene


def box_2d_reference(values, cov, size):
    """Direct 2-D normalized convolution, one tap pair at a time (the separable version's twin)."""
    taps = box_taps(size)
    r = (len(taps) - 1) // 2
    h, w = cov.shape
    v = values[..., 0].astype(np.float64)
    num, den = np.zeros((h, w)), np.zeros((h, w))
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            wt = taps[dy + r] * taps[dx + r]
            for i in range(h):  # tiny test images; clarity over speed
                for j in range(w):
                    y, x = i + dy, j + dx
                    if 0 <= y < h and 0 <= x < w and cov[y, x]:
                        num[i, j] += wt * v[y, x]
                        den[i, j] += wt
    out = np.where(cov & (den > 0), num / np.where(den > 0, den, 1), v)
    return out[..., None]


def test_box_taps():
    # Rule: a width-k box centred on the pixel, integrated over pixel cells.
    assert box_taps(1).tolist() == [1.0]
    np.testing.assert_allclose(box_taps(3), [1 / 3] * 3)
    assert box_taps(4).tolist() == [0.125, 0.25, 0.25, 0.25, 0.125]
    assert box_taps(2).tolist() == [0.25, 0.5, 0.25]
    for k in range(1, 9):
        assert box_taps(k).sum() == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("size", [2, 3, 4, 5])
def test_box_cancels_the_noise_period_exactly(size, errstate):
    # Rule: every phase of a size-periodic pattern gets total weight 1, so a constant plus
    # zero-mean periodic noise blurs to the constant (away from the border).
    rng = np.random.default_rng(size)
    tile = rng.normal(size=(size, size))
    tile -= tile.mean()
    img = 0.6 + 0.1 * np.tile(tile, (8, 8))[..., None].astype(np.float32)
    out = box_blur(img, size=size)
    r = size // 2 + 1
    np.testing.assert_allclose(out[r:-r, r:-r], 0.6, atol=1e-6)


def test_box_does_not_shift(errstate):
    # Rule: the centred box is symmetric: an impulse spreads evenly around its own pixel.
    img = np.zeros((9, 9, 1), np.float32)
    img[4, 4] = 1.0
    out = box_blur(img, size=4)[..., 0].astype(np.float64)
    np.testing.assert_array_equal(out, out[::-1, ::-1])
    np.testing.assert_allclose(out[4, 4], 0.25 ** 2)
    ii, jj = np.mgrid[0:9, 0:9]
    assert (out * ii).sum() / out.sum() == pytest.approx(4.0) and (out * jj).sum() / out.sum() == pytest.approx(4.0)


@pytest.mark.parametrize("size", [1, 3, 4])
def test_separable_equals_direct_with_empty_pixels(size, errstate):
    rng = np.random.default_rng(0)
    v = rng.random((11, 13, 1)).astype(np.float32)
    depth = np.where(rng.random((11, 13, 1)) < 0.3, np.inf, 1.0).astype(np.float32)
    cov = np.isfinite(depth[..., 0])
    out = box_blur(v, size=size, depth=depth)
    np.testing.assert_allclose(out, box_2d_reference(v, cov, size), rtol=1e-6, atol=1e-7)
    # Rule: empty pixels neither change nor contribute.
    np.testing.assert_array_equal(out[~cov], v[~cov])
    poisoned = v.copy()
    poisoned[~cov] = 1e6
    np.testing.assert_array_equal(box_blur(poisoned, size=size, depth=depth)[cov], out[cov])


def test_none_is_a_copy(errstate):
    v = np.random.default_rng(1).random((4, 5, 1)).astype(np.float32)
    out = blur(v, mode="none")
    np.testing.assert_array_equal(out, v)
    assert out is not v


def _step_buffers():
    """Two walls facing the camera, at depth 5 (left half) and 10 (right half), AO 0.3 and 0.9."""
    h, w = 12, 16
    pos = np.zeros((h, w, 3), np.float32)
    pos[..., 0] = np.arange(w)[None, :] * 0.05 - 0.4
    pos[..., 1] = np.arange(h)[:, None] * -0.05
    pos[..., 2] = np.where(np.arange(w)[None, :] < w // 2, -5.0, -10.0)
    nrm = np.zeros((h, w, 3), np.float32)
    nrm[..., 2] = 1.0
    ao = np.where(np.arange(w)[None, :, None] < w // 2, 0.3, 0.9) * np.ones((h, w, 1))
    return ao.astype(np.float32), pos, nrm


def test_bilateral_keeps_a_depth_step(errstate):
    # Rule: no weight crosses a silhouette: a depth step in AO stays an exact step.
    ao, pos, nrm = _step_buffers()
    out = bilateral_blur(ao, pos, nrm, size=4)
    np.testing.assert_array_equal(out, ao)
    assert not np.array_equal(box_blur(ao, size=4), ao)  # the plain box does bleed
    np.testing.assert_allclose(out, bilateral_blur_reference(ao, pos, nrm, size=4), rtol=1e-7)


def test_bilateral_rejects_creases(errstate):
    ao, pos, nrm = _step_buffers()
    pos[..., 2] = -5.0
    nrm[:, 8:] = [0.0, 0.0, -1.0]  # same depth, opposite normal: a crease, not a step
    out = bilateral_blur(ao, pos, nrm, size=4)
    np.testing.assert_array_equal(out, ao)


def test_bilateral_equals_box_on_one_plane(errstate):
    # Rule: on a single plane (however slanted) every bilateral weight is 1: it is the box.
    s = plane_scene(60, 24)
    g = gbuf(s)
    v = np.random.default_rng(2).random(g["depth"].shape).astype(np.float32)
    a = bilateral_blur(v, g["position"], g["normal"], size=4, depth=g["depth"])
    b = box_blur(v, size=4, depth=g["depth"])
    cov = np.isfinite(g["depth"][..., 0])
    np.testing.assert_allclose(a[cov], b[cov], atol=1e-4)


def test_bilateral_kernel_matches_reference_on_teapot(errstate):
    s = builtin_scene("teapot").with_resolution(40, 32)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    v = np.random.default_rng(3).random(g["depth"].shape).astype(np.float32)
    for size in (3, 4):
        a = bilateral_blur(v, g["position"], g["normal"], size=size, depth=g["depth"], depth_sigma=0.03,
                           normal_power=4.0)
        b = bilateral_blur_reference(v, g["position"], g["normal"], size=size, depth=g["depth"], depth_sigma=0.03,
                                     normal_power=4.0)
        # numpy and LLVM may round exp() differently in the last bit.
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)
        assert np.isfinite(a).all()


# -- edge: the bilateral weights in two 1-D passes (the default) -------------------------------


def test_default_mode_is_edge_aware():
    assert DEFAULT_MODE == "edge"
    from rendergraph.passes.blur import BlurPass

    assert BlurPass.Params().mode == "edge"


def test_edge_keeps_a_depth_step_and_rejects_creases(errstate):
    # Rule: no weight crosses a silhouette or a crease, in either pass: the step stays exact.
    ao, pos, nrm = _step_buffers()
    np.testing.assert_array_equal(edge_blur(ao, pos, nrm, size=4), ao)
    pos[..., 2] = -5.0
    nrm[:, 8:] = [0.0, 0.0, -1.0]
    np.testing.assert_array_equal(edge_blur(ao, pos, nrm, size=4), ao)


@pytest.mark.parametrize("size", [3, 4])
def test_edge_equals_box_on_one_plane(size, errstate):
    # Rule: on one plane (however slanted) every weight is the tap, and the passes carry sums,
    # not ratios, so the result is the box's normalized convolution, image borders included.
    # (Beside empty pixels it is not: the box reaches a sample through an empty pixel, the
    # edge blur, which has no guide there, does not.)
    s = plane_scene(60, 24)
    g = gbuf(s)
    v = np.random.default_rng(2).random(g["depth"].shape).astype(np.float32)
    cov = np.isfinite(g["depth"][..., 0])
    assert cov.all()
    a = edge_blur(v, g["position"], g["normal"], size=size, depth=g["depth"])
    np.testing.assert_allclose(a, box_blur(v, size=size, depth=g["depth"]), atol=2e-6)


@pytest.mark.parametrize("size", [2, 4])
def test_edge_cancels_the_noise_period_on_a_plane(size, errstate):
    # Rule: as the box, on a plane a constant plus size-periodic zero-mean noise blurs to the constant.
    s = plane_scene(0, 8 * size)
    g = gbuf(s)
    rng = np.random.default_rng(size)
    tile = rng.normal(size=(size, size))
    tile -= tile.mean()
    img = (0.6 + 0.1 * np.tile(tile, (8, 8)))[..., None].astype(np.float32)
    out = edge_blur(img, g["position"], g["normal"], size=size, depth=g["depth"])
    r = size // 2 + 1
    np.testing.assert_allclose(out[r:-r, r:-r], 0.6, atol=1e-6)


def test_edge_kernel_matches_reference_and_stays_near_bilateral(errstate):
    s = builtin_scene("teapot").with_resolution(40, 32)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    v = np.random.default_rng(3).random(g["depth"].shape).astype(np.float32)
    for size, sigma, power in ((3, 0.03, 4.0), (4, 0.05, 8.0), (4, 0.05, 2.5)):
        kw = dict(size=size, depth=g["depth"], depth_sigma=sigma, normal_power=power)
        a = edge_blur(v, g["position"], g["normal"], **kw)
        # numpy and LLVM may round exp() and pow() differently in the last bit.
        np.testing.assert_allclose(a, edge_blur_reference(v, g["position"], g["normal"], **kw), rtol=1e-6, atol=1e-7)
        assert np.isfinite(a).all()
    # Near the 2-D bilateral on SSAO's own output (same weights, reached through one
    # intermediate pixel), far nearer than the box, which bleeds across every silhouette.
    from rendergraph.render.ssao import ssao

    s = builtin_scene("teapot").with_resolution(96, 96)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    v = ssao(g["position"], g["normal"], s.camera.projection_matrix(), depth=g["depth"], samples=8)
    kw = dict(size=4, depth=g["depth"])
    bil = bilateral_blur(v, g["position"], g["normal"], **kw)
    cov = np.isfinite(g["depth"][..., 0])
    edge_err = np.abs(edge_blur(v, g["position"], g["normal"], **kw) - bil)[cov].mean()
    box_err = np.abs(box_blur(v, **kw) - bil)[cov].mean()
    assert edge_err < 0.3 * box_err


def test_one_pixel_and_all_empty(errstate):
    v = np.full((1, 1, 1), 0.5, np.float32)
    for mode in ("edge", "box", "bilateral", "none"):
        out = blur(v, mode=mode, position=np.zeros((1, 1, 3), np.float32),
                   normal=np.array([[[0, 0, 1]]], np.float32))
        assert out.tolist() == [[[0.5]]]
    empty = np.full((3, 3, 1), np.inf, np.float32)
    v = np.full((3, 3, 1), 0.25, np.float32)
    assert (box_blur(v, depth=empty) == 0.25).all()


def _graph(**params):
    graph = Graph("blur")
    graph.add("scene", "scene", path="builtin:teapot", width=24, height=20)
    graph.add("gb", "gbuffer", {"scene": "scene.scene"})
    graph.add("ao", "ssao", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                             "depth": "gb.depth"}, samples=8)
    return graph


def test_pass_keeps_types_and_reports_missing_inputs(errstate):
    graph = _graph()
    graph.add("bl", "blur", {"ao_in": "ao.ao", "position": "gb.position", "normal": "gb.normal",
                             "depth": "gb.depth"}, mode="bilateral")
    graph.add("lit", "phong", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                               "albedo": "gb.albedo", "specular": "gb.specular", "shininess": "gb.shininess",
                               "ao": "bl.ao"})
    graph.request("lit.color")
    graph.request("bl.ao")
    r = Executor().run(graph)
    assert r["bl.ao"].shape == (20, 24, 1) and np.isfinite(r["lit.color"]).all()

    for mode in ({}, {"mode": "bilateral"}):  # the default (edge) needs the guides too
        bad = _graph()
        bad.add("bl", "blur", {"ao_in": "ao.ao"}, **mode)
        bad.request("bl.ao")
        with pytest.raises(ConnectionError_, match="position and normal"):
            Executor().run(bad)
    bad = _graph()
    bad.add("bl", "blur", {"ao_in": "ao.ao"}, mode="box")
    bad.request("bl.ao")
    assert Executor().run(bad)["bl.ao"].shape == (20, 24, 1)  # the box needs no guides
    bad = _graph()
    bad.add("bl", "blur", {"ao_in": "ao.ao"})
    bad.request("bl.visibility")
    with pytest.raises(ConnectionError_, match="visibility_in"):
        Executor().run(bad)


@pytest.mark.parametrize("size", [1, 2, 4, 5])
def test_box_kernel_matches_numpy_reference(size):
    from rendergraph.render.blur import box_blur_reference

    rng = np.random.default_rng(size)
    v = rng.random((9, 11, 1)).astype(np.float32)
    depth = np.where(rng.random((9, 11, 1)) < 0.2, np.inf, 1.0).astype(np.float32)
    np.testing.assert_array_equal(box_blur(v, size=size, depth=depth), box_blur_reference(v, size=size, depth=depth))
    np.testing.assert_array_equal(box_blur(v, size=size), box_blur_reference(v, size=size))

"""Textures: decoding, the box mip pyramid, trilinear sampling, wrap modes, analytic uv derivatives."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.imageio import srgb_to_linear
from rendergraph.render.raster import rasterize
from rendergraph.render.texture import sample, sample_reference, texture_lod, uv_footprint, uv_footprint_reference
from rendergraph.render.transforms import look_at, perspective, transform_points
from rendergraph.scene.textures import Texture, _box_weights, build_mips, height_to_normal_map, load_texture

RNG = np.random.default_rng(580)


def random_texture(h: int, w: int, wrap: str | tuple[str, str] = "repeat") -> Texture:
    return Texture.from_array(RNG.random((h, w, 3)), wrap=wrap)


# -- decoding --------------------------------------------------------------------------------


def test_base_colour_is_srgb_decoded_and_normal_maps_are_not(tmp_path):
    rgb = np.array([[[0, 128, 255], [10, 20, 30]]], dtype=np.uint8)
    Image.fromarray(rgb, "RGB").save(tmp_path / "a.png")
    base = load_texture(tmp_path / "a.png", srgb=True)
    normal = load_texture(tmp_path / "a.png", srgb=False, normal_map=True)
    np.testing.assert_array_equal(base.levels[0], srgb_to_linear(rgb / 255.0).astype(np.float32))
    np.testing.assert_array_equal(normal.levels[0], (rgb / 255.0).astype(np.float32))
    assert base.colorspace == "srgb" and normal.colorspace == "linear"


def test_alpha_is_dropped_grey_is_repeated_and_16_bit_keeps_precision(tmp_path):
    Image.fromarray(np.full((2, 2, 4), [255, 0, 0, 7], np.uint8), "RGBA").save(tmp_path / "rgba.png")
    assert load_texture(tmp_path / "rgba.png", srgb=False).levels[0][0, 0].tolist() == [1.0, 0.0, 0.0]
    Image.fromarray(np.full((2, 2), 51, np.uint8), "L").save(tmp_path / "grey.png")
    assert load_texture(tmp_path / "grey.png", srgb=False).levels[0][0, 0].tolist() == pytest.approx([0.2] * 3)
    Image.fromarray(np.full((2, 2), 1000, np.uint16)).save(tmp_path / "deep.png")
    value = load_texture(tmp_path / "deep.png", srgb=False).levels[0][0, 0, 0]
    assert value == pytest.approx(1000 / 65535, rel=1e-6)  # not rounded to 8 bits


def test_a_single_channel_normal_map_is_a_height_map(tmp_path):
    # Rule: a grey image in a normal slot is converted; a constant height is a flat normal map.
    Image.fromarray(np.full((4, 4), 90, np.uint8), "L").save(tmp_path / "bump.png")
    tex = load_texture(tmp_path / "bump.png", srgb=False, normal_map=True)
    np.testing.assert_allclose(tex.levels[0], np.broadcast_to([0.5, 0.5, 1.0], (4, 4, 3)))


def test_height_to_normal_map_slopes(errstate):
    # Rule: a ramp rising by s per column (u) tilts the normal to -u: n = (-s, 0, 1) / |.|.
    s = 0.1
    h = np.tile(np.arange(8) * s, (4, 1))
    n = 2.0 * height_to_normal_map(h, wrap=("clamp", "clamp")) - 1.0
    inner = n[:, 1:-1]
    np.testing.assert_allclose(inner, np.broadcast_to(np.array([-s, 0, 1]) / np.hypot(s, 1), inner.shape))
    # Rows run down the image while v runs up: heights growing downward mean dh/dv < 0.
    n = 2.0 * height_to_normal_map(h.T, wrap=("clamp", "clamp")) - 1.0
    assert (n[1:-1, :, 1] > 0).all()


def test_missing_and_unreadable_files_are_reported(tmp_path):
    with pytest.raises(SceneFileNotFoundError, match="gone.png"):
        load_texture(tmp_path / "gone.png", srgb=True)
    (tmp_path / "junk.png").write_bytes(b"\x89PNG but not really")
    with pytest.raises(SceneError, match=r"cannot read texture '.*junk.png' \(UnidentifiedImageError"):
        load_texture(tmp_path / "junk.png", srgb=True)


def test_cache_returns_the_same_texture_until_the_file_changes(tmp_path):
    path = tmp_path / "c.png"
    Image.new("RGB", (2, 2), (1, 2, 3)).save(path)
    first = load_texture(path, srgb=True)
    assert load_texture(path, srgb=True) is first
    assert load_texture(path, srgb=False) is not first  # a different decoding
    Image.new("RGB", (3, 2), (1, 2, 3)).save(path)
    assert load_texture(path, srgb=True).width == 3


# -- mip pyramid -----------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 8, 13, 64])
def test_box_weights_cover_each_source_texel_equally(n):
    # Rule: an exact-area box filter weights every source texel the same in total (n/m / n).
    idx, w = _box_weights(n)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    total = np.zeros(n)
    np.add.at(total, idx.ravel(), w.ravel())
    np.testing.assert_allclose(total, idx.shape[0] / n)


@pytest.mark.parametrize("shape", [(1, 1), (2, 2), (5, 7), (16, 3), (1, 9), (64, 64)])
def test_mip_sizes_and_means(shape):
    img = RNG.random(shape + (3,))
    levels = build_mips(img)
    h, w = shape
    for lvl in levels:
        assert lvl.shape == (h, w, 3) and lvl.dtype == np.float32
        # Rule: a box filter keeps the mean (to float32 storage).
        np.testing.assert_allclose(lvl.reshape(-1, 3).mean(axis=0), img.reshape(-1, 3).mean(axis=0), rtol=1e-5)
        h, w = max(1, h // 2), max(1, w // 2)
    assert levels[-1].shape[:2] == (1, 1)
    assert len(levels) == int(np.floor(np.log2(max(shape)))) + 1


def test_even_levels_are_2x2_averages_and_constants_stay_constant():
    img = RNG.random((4, 6, 3))
    lvl1 = build_mips(img)[1].astype(np.float64)
    expected = 0.25 * (img[0::2, 0::2] + img[1::2, 0::2] + img[0::2, 1::2] + img[1::2, 1::2])
    np.testing.assert_allclose(lvl1, expected, rtol=1e-6)
    for lvl in build_mips(np.full((7, 5, 3), 0.3)):
        assert (lvl == np.float32(0.3)).all()  # exactly, also through the odd (3-tap) levels


# -- sampling --------------------------------------------------------------------------------


@pytest.mark.parametrize("wrap", ["repeat", "clamp", "mirror", ("clamp", "mirror")])
@pytest.mark.parametrize("shape", [(5, 7), (8, 8), (1, 3)])
def test_kernel_matches_numpy_reference_exactly(wrap, shape):
    tex = random_texture(*shape, wrap=wrap)
    uv = RNG.uniform(-3.0, 4.0, (17, 23, 2))
    lod = RNG.uniform(-1.0, tex.n_levels + 1.0, (17, 23))
    lod[0, :5] = [0.0, 1.0, 0.5, 2.0, 0.999]
    np.testing.assert_array_equal(sample(tex, uv, lod), sample_reference(tex, uv, lod))


def test_constant_texture_samples_as_that_constant(errstate):
    tex = Texture.from_array(np.full((5, 3, 3), [0.25, 0.5, 0.125]))
    uv = RNG.uniform(-50.0, 50.0, (9, 9, 2))
    lod = RNG.uniform(0.0, 5.0, (9, 9))
    out = sample(tex, uv, lod)
    assert (out == np.array([0.25, 0.5, 0.125], np.float32)).all()


def test_texel_centres_return_texels():
    tex = random_texture(4, 6)
    r, c = np.mgrid[0:4, 0:6]
    uv = np.stack([(c + 0.5) / 6, 1.0 - (r + 0.5) / 4], -1)  # v = 1 is the top row
    np.testing.assert_array_equal(sample(tex, uv, np.zeros((4, 6))), tex.levels[0])


def test_wrap_modes():
    tex_r = random_texture(4, 4, wrap="repeat")
    tex_c = Texture(tex_r.levels, wrap="clamp")
    tex_m = Texture(tex_r.levels, wrap="mirror")
    uv = RNG.uniform(0.0, 1.0, (6, 6, 2))
    lod = np.zeros((6, 6))
    base = sample(tex_r, uv, lod)
    # repeat: period 1 in u and v
    np.testing.assert_array_equal(sample(tex_r, uv + [2.0, -3.0], lod), base)
    # mirror: [1, 2] is [0, 1] reversed
    np.testing.assert_allclose(sample(tex_m, np.stack([2.0 - uv[..., 0], uv[..., 1]], -1), lod),
                               sample(tex_m, uv, lod), atol=1e-7)
    # clamp: beyond the edge, the edge texel
    far = np.full((1, 1, 2), [-5.0, 7.0])  # left of the image, above the top
    np.testing.assert_array_equal(sample(tex_c, far, np.zeros((1, 1)))[0, 0], tex_r.levels[0][0, 0])


def test_lod_picks_and_blends_levels():
    tex = Texture.from_array(RNG.random((8, 8, 3)))
    uv = np.full((1, 1, 2), 0.5)
    for k in range(tex.n_levels):
        expect = sample_reference(Texture(tex.levels[k:]), uv, np.zeros((1, 1)))
        np.testing.assert_array_equal(sample(tex, uv, np.full((1, 1), float(k))), expect)
    half = sample(tex, uv, np.full((1, 1), 1.5)).astype(np.float64)
    lo, hi = (sample(tex, uv, np.full((1, 1), v)).astype(np.float64) for v in (1.0, 2.0))
    np.testing.assert_allclose(half, 0.5 * (lo + hi), atol=1e-7)


def test_select_writes_only_chosen_pixels():
    tex = Texture.from_array(np.ones((2, 2, 3)))
    select = np.array([[0, 1], [1, -1]], np.int32)
    out = np.full((2, 2, 3), 7.0, np.float32)
    sample(tex, np.zeros((2, 2, 2)), np.zeros((2, 2)), select=select, which=1, out=out)
    assert out[..., 0].tolist() == [[7.0, 1.0], [1.0, 7.0]]


def test_texture_lod_rules(errstate):
    # Rule: one texel per pixel or less is level 0; 2^k texels per pixel is level k.
    d = np.zeros((1, 3, 4))
    d[0, 0] = [0.5 / 64, 0.0, 0.0, 0.5 / 64]  # half a texel per pixel: magnified
    d[0, 1] = [4 / 64, 0.0, 0.0, 1 / 64]  # the longer axis counts
    d[0, 2] = [0.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(texture_lod(d, 64, 64), [[0.0, 2.0, 0.0]])


# -- analytic uv derivatives -----------------------------------------------------------------


def _plane_frags(width=48, height=40, tilt=70.0):
    """A textured square receding from a perspective camera, rasterized."""
    pos = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], float) * 3.0
    uv = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    faces = np.array([[0, 2, 1], [0, 3, 2]])
    t = np.radians(tilt)
    view = look_at([0.0, 3.0 * np.sin(t) + 0.5, 3.0 * np.cos(t) + 2.0], [0.0, 0.0, -0.5])
    clip = transform_points(perspective(50.0, width / height, 0.1, 50.0) @ view, pos)
    return rasterize(clip, faces, width, height, cull="none"), faces, uv, clip


def test_uv_footprint_matches_reference_and_finite_differences(errstate):
    frags, faces, uv, clip = _plane_frags()
    uvp, duv = uv_footprint(frags.face_id, frags.bary, faces, uv, clip, 48, 40)
    ref_uv, ref_d = uv_footprint_reference(frags.face_id, frags.bary, faces, uv, clip, 48, 40)
    np.testing.assert_allclose(uvp, ref_uv, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(duv, ref_d, rtol=1e-9, atol=1e-12)
    # Against central differences of uv between neighbours on the same face.
    fid = frags.face_id
    same = (fid[:, 1:-1] >= 0) & (fid[:, 2:] == fid[:, 1:-1]) & (fid[:, :-2] == fid[:, 1:-1])
    assert same.sum() > 500
    fd = 0.5 * (uvp[:, 2:, 0] - uvp[:, :-2, 0])
    np.testing.assert_allclose(duv[:, 1:-1, 0][same], fd[same], rtol=2e-2, atol=1e-5)
    same_y = (fid[1:-1] >= 0) & (fid[2:] == fid[1:-1]) & (fid[:-2] == fid[1:-1])
    fd_y = 0.5 * (uvp[2:, :, 1] - uvp[:-2, :, 1])
    np.testing.assert_allclose(duv[1:-1, :, 3][same_y], fd_y[same_y], rtol=2e-2, atol=1e-5)


def test_uv_footprint_is_zero_where_empty_or_unselected():
    frags, faces, uv, clip = _plane_frags()
    uvp, duv = uv_footprint(frags.face_id, frags.bary, faces, uv, clip, 48, 40,
                            face_select=np.array([True, False]))
    off = (frags.face_id != 0)
    assert (duv[off] == 0).all() and (uvp[off] == 0).all()
    assert (np.abs(duv[frags.face_id == 0]).sum(axis=-1) > 0).all()


def test_lod_from_derivatives_in_the_kernel_matches_texture_lod():
    tex = random_texture(32, 16, wrap="mirror")
    uv = RNG.uniform(-1.0, 2.0, (11, 13, 2))
    duv = RNG.normal(scale=0.05, size=(11, 13, 4))
    duv[0, 0] = 0.0  # no footprint: level 0
    expect = sample_reference(tex, uv, texture_lod(duv, tex.width, tex.height))
    # The only difference allowed is log2 rounding inside the kernel.
    np.testing.assert_allclose(sample(tex, uv, duv=duv), expect, atol=1e-6)
    with pytest.raises(ValueError, match="exactly one of lod and duv"):
        sample(tex, uv)

"""rendergraph.imageio: sRGB transfer, 8-bit encoding, PNG files, channel previews."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph.imageio import (
    ImageFileError,
    ImageFileNotFoundError,
    encode_srgb8,
    linear_to_srgb,
    preview_channel,
    read_png,
    srgb_to_linear,
    write_png,
)


@pytest.fixture(autouse=True)
def _fp_errors_raise():
    with np.errstate(all="raise"):
        yield


def _files_in(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


# -- sRGB transfer ------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_srgb_end_points_are_exact(dtype):
    # Rule: 0 <-> 0 and 1 <-> 1 exactly, in both directions.
    x = np.array([0.0, 1.0], dtype)
    np.testing.assert_array_equal(linear_to_srgb(x), x)
    np.testing.assert_array_equal(srgb_to_linear(x), x)


def test_srgb_of_half_linear_is_0_7354():
    # 1.055 * 0.5 ** (1 / 2.4) - 0.055 = 0.735356983...
    assert linear_to_srgb(0.5) == pytest.approx(0.7353569830524495, abs=1e-12)
    assert srgb_to_linear(0.7353569830524495) == pytest.approx(0.5, abs=1e-12)


def test_srgb_linear_segment_below_the_knee():
    # Rule: below 0.0031308 the curve is 12.92 * x; below 0.04045 its inverse is x / 12.92.
    x = np.array([1e-6, 1e-4, 0.0031308])
    np.testing.assert_allclose(linear_to_srgb(x), 12.92 * x, rtol=1e-15)
    y = np.array([1e-5, 0.01, 0.04045])
    np.testing.assert_allclose(srgb_to_linear(y), y / 12.92, rtol=1e-15)


def test_srgb_is_continuous_at_the_knee():
    # Rule: the two pieces of IEC 61966-2-1 meet to within 3e-8 (they are not exactly equal).
    eps = 1e-12
    assert abs(float(linear_to_srgb(0.0031308 + eps)) - float(linear_to_srgb(0.0031308))) < 1e-7
    assert abs(float(srgb_to_linear(0.04045 + eps)) - float(srgb_to_linear(0.04045))) < 1e-8


@pytest.mark.parametrize(("dtype", "tol"), [(np.float64, 1e-12), (np.float32, 2e-6)])
def test_srgb_round_trip(dtype, tol):
    # Rule: each function inverts the other, except that sRGB values in the standard's
    # knee gap (0.04045 maps to linear 0.00313080495 > 0.0031308) come back 3e-8 off.
    x = np.linspace(0.0, 1.0, 100_001, dtype=dtype)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=tol, rtol=0)
    back = linear_to_srgb(srgb_to_linear(x))
    gap = (x > 0.0404499) & (x <= 0.04045)
    np.testing.assert_allclose(back[~gap], x[~gap], atol=tol, rtol=0)
    np.testing.assert_allclose(back[gap], x[gap], atol=3e-8, rtol=0)


def test_srgb_is_monotonic():
    x = np.linspace(0.0, 1.0, 100_001)
    assert np.all(np.diff(linear_to_srgb(x)) >= 0)
    assert np.all(np.diff(srgb_to_linear(x)) >= 0)


@pytest.mark.parametrize("f", [linear_to_srgb, srgb_to_linear])
def test_srgb_non_finite_and_out_of_range_inputs(f):
    # Rule: NaN -> 0, then clip to [0, 1]; no RuntimeWarning (errstate raises here).
    x = np.array([np.nan, np.inf, -np.inf, -0.5, 2.0, 1e300], np.float64)
    np.testing.assert_array_equal(f(x), [0.0, 1.0, 0.0, 0.0, 1.0, 1.0])


@pytest.mark.parametrize(("dtype", "result"), [(np.float16, np.float32), (np.float32, np.float32),
                                               (np.float64, np.float64), (np.int64, np.float64)])
def test_srgb_result_dtype(dtype, result):
    assert linear_to_srgb(np.zeros((2, 2), dtype)).dtype == result
    assert srgb_to_linear(np.zeros((2, 2), dtype)).dtype == result


def test_srgb_keeps_shape_and_accepts_scalars():
    assert linear_to_srgb(np.zeros((2, 3, 4))).shape == (2, 3, 4)
    assert np.ndim(linear_to_srgb(0.25)) == 0


# -- encode_srgb8 -------------------------------------------------------------------------------


def test_encode_srgb8_known_values():
    color = np.array([[[0.0, 1.0, 0.5], [np.nan, np.inf, -1.0]]], np.float32)
    # 0.5 linear -> 0.73536 sRGB -> 187.52 -> 188 (rounded, not truncated to 187).
    np.testing.assert_array_equal(encode_srgb8(color), [[[0, 255, 188], [0, 255, 0]]])
    assert encode_srgb8(color).dtype == np.uint8


def test_encode_srgb8_exposure_is_in_stops():
    assert encode_srgb8(np.full((1, 1, 3), 0.25), exposure_stops=1.0)[0, 0, 0] == 188
    assert encode_srgb8(np.full((1, 1, 3), 1.0), exposure_stops=-1.0)[0, 0, 0] == 188
    assert encode_srgb8(np.full((1, 1, 3), 1e300, np.float64), exposure_stops=10.0)[0, 0, 0] == 255


def test_encode_srgb8_alpha_is_linear_and_not_exposed():
    rgba = np.array([[[0.5, 0.5, 0.5, 0.5]]], np.float32)
    out = encode_srgb8(rgba, exposure_stops=1.0)
    assert out[0, 0].tolist() == [255, 255, 255, 128]


def test_encode_srgb8_rejects_wrong_rank():
    with pytest.raises(ValueError, match=r"\(H, W, C\)"):
        encode_srgb8(np.zeros(3))


# -- PNG files ----------------------------------------------------------------------------------


@pytest.mark.parametrize(("shape", "read_shape"), [
    ((4, 5), (4, 5, 1)), ((4, 5, 1), (4, 5, 1)), ((4, 5, 2), (4, 5, 2)), ((4, 5, 3), (4, 5, 3)),
    ((4, 5, 4), (4, 5, 4)), ((1, 1, 3), (1, 1, 3)),
])
def test_png_round_trip_is_exact_and_always_3d(tmp_path, shape, read_shape):
    image = np.random.default_rng(1).integers(0, 256, shape, dtype=np.uint8)
    path = tmp_path / "out.png"
    write_png(path, image)
    got = read_png(path)
    assert got.dtype == np.uint8 and got.shape == read_shape
    np.testing.assert_array_equal(got.reshape(shape), image)


def test_write_png_from_a_strided_view(tmp_path):
    rgba = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    write_png(tmp_path / "rgb.png", rgba[..., :3])
    np.testing.assert_array_equal(read_png(tmp_path / "rgb.png"), rgba[..., :3])


@pytest.mark.parametrize(("image", "fragment"), [
    (np.zeros((2, 2, 3), np.float32), "must be uint8"),
    (np.zeros((2, 2, 5), np.uint8), "expected an"),
    (np.zeros(4, np.uint8), "expected an"),
    (np.zeros((0, 2), np.uint8), "expected an"),
])
def test_write_png_rejects_non_images(tmp_path, image, fragment):
    path = tmp_path / "bad.png"
    with pytest.raises(ImageFileError, match=fragment) as info:
        write_png(path, image)
    assert str(path) in str(info.value)
    assert _files_in(tmp_path) == []


def test_failed_png_write_leaves_no_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    path = tmp_path / "out.png"
    write_png(path, np.zeros((2, 2), np.uint8))
    before = path.read_bytes()

    def failing_save(self, fp, *args, **kwargs):
        Path(fp).write_bytes(b"\x89PNG\r\n\x1a\n half")
        raise OSError("No space left on device")

    monkeypatch.setattr(Image.Image, "save", failing_save)
    with pytest.raises(ImageFileError, match="could not write") as info:
        write_png(path, np.ones((2, 2), np.uint8))
    assert str(path) in str(info.value)
    assert path.read_bytes() == before
    with pytest.raises(ImageFileError):
        write_png(tmp_path / "new.png", np.ones((2, 2), np.uint8))
    assert _files_in(tmp_path) == ["out.png"]


def test_read_png_missing_file(tmp_path):
    with pytest.raises(ImageFileNotFoundError) as info:
        read_png(tmp_path / "nope.png")
    assert isinstance(info.value, FileNotFoundError)
    assert "nope.png" in str(info.value)


def test_read_png_refuses_other_formats(tmp_path):
    path = tmp_path / "image.png"
    Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(path, format="BMP")
    with pytest.raises(ImageFileError, match="not a PNG file"):
        read_png(path)


@pytest.mark.parametrize("keep", [0.0, 0.01, 0.05, 0.5, 0.95])
def test_read_png_truncated_is_an_image_file_error(tmp_path, keep):
    good = tmp_path / "good.png"
    write_png(good, np.random.default_rng(0).integers(0, 256, (32, 32, 3), dtype=np.uint8))
    data = good.read_bytes()
    path = tmp_path / "cut.png"
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ImageFileError) as info:
        read_png(path)
    assert str(path) in str(info.value)


def test_read_png_expands_palettes(tmp_path):
    path = tmp_path / "p.png"
    rgb = np.array([[[255, 0, 0], [0, 0, 255]]], np.uint8)
    Image.fromarray(rgb).convert("P").save(path)
    np.testing.assert_array_equal(read_png(path), rgb)


def test_read_png_rounds_16_bit_grey_to_8_bits(tmp_path):
    path = tmp_path / "g16.png"
    Image.fromarray(np.array([[0, 257, 65535, 32896]], np.uint16)).save(path)
    np.testing.assert_array_equal(read_png(path), [[[0], [1], [255], [128]]])


# -- preview_channel ----------------------------------------------------------------------------


def test_preview_depth_with_inf_background():
    # Rule: finite values span 0..255; +inf background is white, NaN black.
    depth = np.array([[1.0, 2.0, np.inf], [3.0, np.inf, np.nan]], np.float32)
    np.testing.assert_array_equal(preview_channel(depth), [[0, 128, 255], [255, 255, 0]])


def test_preview_negative_inf_is_black():
    np.testing.assert_array_equal(preview_channel(np.array([[-np.inf, 0.0, 1.0]])), [[0, 0, 255]])


@pytest.mark.parametrize(("value", "expected"), [(0.0, 128), (1.0, 128), (-3e38, 128)])
def test_preview_constant_image_is_mid_grey(value, expected):
    assert np.all(preview_channel(np.full((2, 2), value, np.float32)) == expected)


def test_preview_without_finite_values():
    np.testing.assert_array_equal(preview_channel(np.array([[np.inf, np.nan, -np.inf]])), [[255, 0, 0]])


def test_preview_explicit_range_clips():
    a = np.array([[-1.0, 0.0, 0.5, 1.0, 2.0]])
    np.testing.assert_array_equal(preview_channel(a, lo=0.0, hi=1.0), [[0, 0, 128, 255, 255]])
    np.testing.assert_array_equal(preview_channel(a, lo=1.0), [[0, 0, 0, 0, 255]])  # hi from the data


def test_preview_range_equal_bounds():
    np.testing.assert_array_equal(preview_channel(np.array([[0.0, 1.0, 2.0]]), lo=1.0, hi=1.0), [[0, 128, 255]])


@pytest.mark.parametrize(("lo", "hi"), [(1.0, 0.0), (np.nan, 1.0), (0.0, np.inf)])
def test_preview_rejects_bad_range(lo, hi):
    with pytest.raises(ValueError, match="finite lo <= hi"):
        preview_channel(np.zeros((1, 1)), lo=lo, hi=hi)


def test_preview_of_ids_and_extreme_floats_does_not_overflow():
    ids = np.array([[-1, 0, 2**31 - 1]], np.int32)
    assert preview_channel(ids).tolist() == [[0, 0, 255]]
    big = np.array([[-1.7e308, 0.0, 1.7e308]])
    assert preview_channel(big).tolist() == [[0, 128, 255]]
    assert preview_channel(big, lo=0.0, hi=1e-300).tolist() == [[0, 0, 255]]


def test_preview_one_by_one_and_shape_check():
    assert preview_channel(np.ones((1, 1))).shape == (1, 1)
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        preview_channel(np.ones((1, 1, 1)))

"""rendergraph.exr (write_exr / read_exr) and rendergraph.cli.inspect, one rule per test."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from rendergraph import exr
from rendergraph.cli.inspect import channel_stats, format_stats
from rendergraph.errors import ExrError
from rendergraph.exr import ExrFileNotFoundError, ExrImage, read_exr, write_exr

# Names the binding would merge into "RGB", "RGBA", "color" ... without separate_channels.
GBUFFER_NAMES = ["normal.X", "normal.Y", "normal.Z", "depth.Z", "mask.Y", "color.R", "color.G", "color.B",
                 "color.A", "gbuffer.albedo.R", "gbuffer.albedo.G", "R", "G", "B", "A", "Z"]


@pytest.fixture(autouse=True)
def _fp_errors_raise():
    with np.errstate(all="raise"):
        yield


def _round_trip(tmp_path: Path, channels, **kwargs) -> ExrImage:
    path = tmp_path / "image.exr"
    write_exr(path, channels, **kwargs)
    return read_exr(path)


def _tricky_floats(shape=(5, 7)) -> np.ndarray:
    rng = np.random.default_rng(7)
    a = (rng.standard_normal(shape) * 10.0 ** rng.integers(-30, 30, shape)).astype(np.float32)
    a.flat[:6] = [np.nan, np.inf, -np.inf, -0.0, np.finfo(np.float32).smallest_subnormal, np.finfo(np.float32).max]
    return a


def _files_in(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


# -- values -------------------------------------------------------------------------------------


def test_float32_round_trip_is_bit_exact(tmp_path):
    # Rule: FLOAT channels store every float32 bit pattern, incl. NaN, +-inf, -0, subnormals.
    a = _tricky_floats()
    img = _round_trip(tmp_path, {"v": a})
    assert img.dtypes["v"] == np.float32
    np.testing.assert_array_equal(img.channels["v"].view(np.uint32), a.view(np.uint32))


def test_half_channels_round_trip_within_half_precision(tmp_path):
    # Rule: names in half= are stored as float16; the read value is the float16 rounding.
    a = np.linspace(-2.0, 2.0, 35, dtype=np.float32).reshape(5, 7)
    img = _round_trip(tmp_path, {"h": a, "f": a}, half=["h"])
    assert img.dtypes == {"h": np.float16, "f": np.float32}
    np.testing.assert_array_equal(img.channels["h"], a.astype(np.float16))
    np.testing.assert_allclose(img.channels["h"].astype(np.float32), a, rtol=2.0 ** -11, atol=2.0 ** -24)


def test_nan_and_inf_survive_half_and_float(tmp_path):
    a = np.array([[np.nan, np.inf, -np.inf, 1.0]], dtype=np.float32)
    img = _round_trip(tmp_path, {"f": a, "h": a}, half=["h"])
    for name in ("f", "h"):
        got = img.channels[name]
        assert np.isnan(got[0, 0]) and got[0, 1] == np.inf and got[0, 2] == -np.inf and got[0, 3] == 1.0


def test_uint32_ids_round_trip_exactly(tmp_path):
    ids = np.array([[0, 1, 2**31, 2**32 - 1]], dtype=np.uint32)
    img = _round_trip(tmp_path, {"id": ids})
    assert img.dtypes["id"] == np.uint32
    np.testing.assert_array_equal(img.channels["id"], ids)


def test_int32_ids_with_minus_one_background_round_trip(tmp_path):
    # Rule: EXR has no signed ints; int32 bits are stored as UINT and viewed back as int32.
    ids = np.array([[-1, 0, 7], [2**31 - 1, -(2**31), -1]], dtype=np.int32)
    img = _round_trip(tmp_path, {"id": ids})
    assert img.dtypes["id"] == np.int32
    np.testing.assert_array_equal(img.channels["id"], ids)
    raw = OpenEXR.File(str(tmp_path / "image.exr"), separate_channels=True)
    assert raw.channels()["id"].type() == OpenEXR.UINT
    assert raw.channels()["id"].pixels[0, 0] == 2**32 - 1


@pytest.mark.parametrize(("dtype", "values", "stored"), [
    (np.int64, [0, 5, -1], np.int32),        # numpy's default int, e.g. np.arange
    (np.int64, [0, 2**32 - 1, 5], np.uint32),  # non-negative, beyond int32
    (np.uint64, [0, 2**32 - 1, 5], np.uint32),
    (np.uint8, [0, 255, 5], np.uint32),
    (np.int16, [-5, 0, 5], np.int32),
])
def test_other_integer_dtypes_are_stored_as_32_bit(tmp_path, dtype, values, stored):
    a = np.array([values], dtype=dtype)
    img = _round_trip(tmp_path, {"id": a})
    assert img.dtypes["id"] == stored
    np.testing.assert_array_equal(img.channels["id"].astype(np.int64), a.astype(np.int64))


def test_float64_is_stored_as_float32_and_overflow_becomes_inf_without_warning(tmp_path):
    a = np.array([[0.1, 1e300, -1e300]], dtype=np.float64)
    img = _round_trip(tmp_path, {"v": a})
    assert img.dtypes["v"] == np.float32
    np.testing.assert_array_equal(img.channels["v"], np.array([[np.float32(0.1), np.inf, -np.inf]]))


def test_half_accepts_a_single_name(tmp_path):
    img = _round_trip(tmp_path, {"mask.Y": np.ones((1, 1)), "v": np.ones((1, 1))}, half="mask.Y")
    assert img.dtypes == {"mask.Y": np.float16, "v": np.float32}


def test_callers_arrays_are_left_alone(tmp_path):
    # Rule: the binding replaces the values of the dict it is given; ours is a private copy.
    a = np.zeros((2, 2), np.float64)
    channels = {"v": a}
    write_exr(tmp_path / "x.exr", channels)
    assert channels["v"] is a and a.dtype == np.float64


def test_one_by_one_image(tmp_path):
    img = _round_trip(tmp_path, {"depth.Z": np.full((1, 1), 2.5, np.float32),
                                 "id": np.zeros((1, 1), np.uint32)}, half=[])
    assert img.shape == (1, 1)
    assert img.channels["depth.Z"].shape == (1, 1) and img.channels["depth.Z"][0, 0] == 2.5


def test_non_contiguous_input_is_written_correctly(tmp_path):
    # Rule: a strided view (img[..., 0]) is written as its values (the binding alone gets it wrong).
    rgb = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)
    img = _round_trip(tmp_path, {f"c.{k}": rgb[..., i] for i, k in enumerate("RGB")})
    for i, k in enumerate("RGB"):
        np.testing.assert_array_equal(img.channels[f"c.{k}"], rgb[..., i])


def test_non_square_shape_is_h_by_w(tmp_path):
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    img = _round_trip(tmp_path, {"v": a})
    assert img.shape == (2, 3)
    np.testing.assert_array_equal(img.channels["v"], a)


@pytest.mark.parametrize("compression", sorted(exr.LOSSLESS_COMPRESSIONS))
def test_lossless_compressions_round_trip_exactly(tmp_path, compression):
    a = _tricky_floats((17, 19))
    ids = np.arange(17 * 19, dtype=np.uint32).reshape(17, 19)
    img = _round_trip(tmp_path, {"v": a, "h": a, "id": ids}, half=["h"], compression=compression)
    np.testing.assert_array_equal(img.channels["v"].view(np.uint32), a.view(np.uint32))
    with np.errstate(over="ignore", under="ignore"):
        np.testing.assert_array_equal(img.channels["h"].view(np.uint16), a.astype(np.float16).view(np.uint16))
    np.testing.assert_array_equal(img.channels["id"], ids)


# -- names and order ----------------------------------------------------------------------------


def test_dotted_names_and_given_order_survive(tmp_path):
    # Rule: every channel comes back separately, under its own name, in the order given.
    names = list(reversed(GBUFFER_NAMES))
    channels = {n: np.full((2, 3), float(i), np.float32) for i, n in enumerate(names)}
    img = _round_trip(tmp_path, channels)
    assert list(img.channels) == names
    assert list(img.dtypes) == names
    for i, n in enumerate(names):
        assert img.channels[n].shape == (2, 3)
        assert np.all(img.channels[n] == i), n


def test_file_is_a_plain_exr_for_other_tools(tmp_path):
    path = tmp_path / "plain.exr"
    write_exr(path, {"depth.Z": np.ones((2, 2)), "mask.Y": np.ones((2, 2)), "id": np.ones((2, 2), np.uint32)},
              header={"camera": "persp"}, half=["mask.Y"], compression="piz")
    raw = OpenEXR.File(str(path), separate_channels=True)
    types = {n: c.type() for n, c in raw.channels().items()}
    assert types == {"depth.Z": OpenEXR.FLOAT, "mask.Y": OpenEXR.HALF, "id": OpenEXR.UINT}
    attrs = raw.header()
    assert attrs["compression"] == OpenEXR.PIZ_COMPRESSION
    assert attrs["rendergraph/camera"] == "persp"
    assert attrs[exr.ORDER_ATTRIBUTE] == ["depth.Z", "mask.Y", "id"]


def test_file_from_another_tool_reads_in_file_order_with_empty_header(tmp_path):
    path = tmp_path / "other.exr"
    OpenEXR.File({"comment": "made elsewhere"}, {n: np.zeros((1, 2), np.float32) for n in ("R", "G", "B", "A")}
                 ).write(str(path))
    img = read_exr(path)
    assert list(img.channels) == ["A", "B", "G", "R"]  # EXR's own (sorted) order
    assert img.header == {}


def test_order_attribute_naming_absent_channels_is_tolerated(tmp_path):
    path = tmp_path / "edited.exr"
    OpenEXR.File({exr.ORDER_ATTRIBUTE: ["z", "ghost", "x"]},
                 {n: np.zeros((1, 1), np.float32) for n in ("x", "y", "z")}).write(str(path))
    assert list(read_exr(path).channels) == ["z", "x", "y"]


# -- header attributes --------------------------------------------------------------------------


def test_header_values_round_trip(tmp_path):
    header = {"camera": "persp", "note": "", "unicode": "héllo", "spp": 16, "neg": -(2**31), "exposure": 0.5,
              "np_int": np.int64(3), "np_float": np.float64(0.25), "inf": float("inf")}
    img = _round_trip(tmp_path, {"v": np.zeros((1, 1))}, header=header)
    assert img.header == {k: (int(v) if isinstance(v, np.integer) else v) for k, v in header.items()}
    assert type(img.header["spp"]) is int and type(img.header["exposure"]) is float


def test_header_float_is_stored_as_float32(tmp_path):
    # Rule (binding limit): Python floats become 32-bit EXR floats; the value read is rounded.
    img = _round_trip(tmp_path, {"v": np.zeros((1, 1))}, header={"f": 0.1})
    assert img.header["f"] == float(np.float32(0.1))


@pytest.mark.parametrize("key", ["comment", "owner", "compression", "channels", "dataWindow", "type"])
def test_header_keys_never_clash_with_standard_attributes(tmp_path, key):
    img = _round_trip(tmp_path, {"v": np.zeros((1, 1))}, header={key: "mine"})
    assert img.header == {key: "mine"}
    raw = OpenEXR.File(str(tmp_path / "image.exr")).header()
    assert raw[exr.HEADER_PREFIX + key] == "mine"
    assert key not in raw or raw[key] != "mine"


@pytest.mark.parametrize(("header", "fragment"), [
    ({"flag": True}, "is a bool"),
    ({"big": 2**31}, "outside the 32-bit EXR int range"),
    ({"small": -(2**31) - 1}, "outside the 32-bit EXR int range"),
    ({"huge": 1e300}, "beyond the 32-bit EXR float range"),
    ({"list": [1, 2]}, "is a list"),
    ({"none": None}, "is a NoneType"),
    ({"": "x"}, "not a non-empty string"),
    ({"k" * 250: "x"}, "too long"),
])
def test_bad_header_values_are_refused_before_writing(tmp_path, header, fragment):
    path = tmp_path / "bad.exr"
    with pytest.raises(ExrError, match=fragment) as info:
        write_exr(path, {"v": np.zeros((1, 1))}, header=header)
    assert str(path) in str(info.value)
    assert _files_in(tmp_path) == []


def test_longest_allowed_header_key(tmp_path):
    key = "k" * (exr.MAX_ATTRIBUTE_NAME_BYTES - len(exr.HEADER_PREFIX))
    assert _round_trip(tmp_path, {"v": np.zeros((1, 1))}, header={key: 1}).header == {key: 1}


# -- bad channels -------------------------------------------------------------------------------


@pytest.mark.parametrize(("channels", "kwargs", "fragment"), [
    ({}, {}, "no channels"),
    ({"a": np.zeros((2, 2)), "b": np.zeros((2, 3))}, {}, "all channels must be the same size"),
    ({"rgb": np.zeros((2, 2, 3))}, {}, r"expected a non-empty \(H, W\) array"),
    ({"e": np.zeros((0, 2))}, {}, "non-empty"),
    ({"": np.zeros((1, 1))}, {}, "channel name"),
    ({"a": np.zeros((1, 1))}, {"half": ["b"]}, "half= names channel"),
    ({"id": np.zeros((1, 1), np.uint32)}, {"half": ["id"]}, "cannot be stored as half"),
    ({"m": np.zeros((1, 1), bool)}, {}, "has dtype bool"),
    ({"c": np.zeros((1, 1), complex)}, {}, "has dtype complex128"),
    ({"id": np.array([[-1, 2**32]])}, {}, "fit neither int32 nor uint32"),
    ({"a": np.zeros((1, 1))}, {"compression": "zip9"}, "unknown EXR compression"),
])
def test_bad_channels_are_refused_before_writing(tmp_path, channels, kwargs, fragment):
    path = tmp_path / "bad.exr"
    with pytest.raises(ExrError, match=fragment) as info:
        write_exr(path, channels, **kwargs)
    assert str(path) in str(info.value)
    assert _files_in(tmp_path) == []


# -- atomic writes ------------------------------------------------------------------------------


class _FailingFile:
    """Stands in for OpenEXR.File: writes half a file, then fails like a full disk."""

    def __init__(self, *args, **kwargs):
        pass

    def write(self, filename):
        Path(filename).write_bytes(b"v/1\x01" + b"\0" * 100)
        raise OSError("No space left on device")


def test_failed_write_leaves_no_file_and_no_temp(tmp_path, monkeypatch):
    monkeypatch.setattr(exr.OpenEXR, "File", _FailingFile)
    path = tmp_path / "out.exr"
    with pytest.raises(ExrError, match="cannot write .*: no space left on the device") as info:
        write_exr(path, {"v": np.zeros((2, 2))})
    assert str(path) in str(info.value) and ".partial" not in str(info.value)
    assert _files_in(tmp_path) == []


def test_failed_write_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "out.exr"
    write_exr(path, {"v": np.full((2, 2), 3.0)})
    before = path.read_bytes()
    monkeypatch.setattr(exr.OpenEXR, "File", _FailingFile)
    with pytest.raises(ExrError):
        write_exr(path, {"v": np.zeros((2, 2))})
    assert path.read_bytes() == before
    assert _files_in(tmp_path) == ["out.exr"]


def test_write_replaces_an_existing_file_and_creates_directories(tmp_path):
    path = tmp_path / "a" / "b" / "out.exr"
    write_exr(path, {"v": np.zeros((2, 2))})
    write_exr(path, {"w": np.ones((1, 1))})
    assert list(read_exr(path).channels) == ["w"]
    assert _files_in(path.parent) == ["out.exr"]


# -- reading bad files --------------------------------------------------------------------------


def _valid_file(tmp_path: Path) -> Path:
    path = tmp_path / "valid.exr"
    rng = np.random.default_rng(0)
    write_exr(path, {"v": rng.random((64, 32), dtype=np.float32), "id": np.arange(64 * 32, dtype=np.uint32).reshape(64, 32)},
              header={"note": "x"})
    return path


def test_missing_file_is_a_file_not_found_exr_error(tmp_path):
    path = tmp_path / "nope.exr"
    with pytest.raises(ExrFileNotFoundError) as info:
        read_exr(path)
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, ExrError)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(("content", "fragment"), [
    (b"", "empty"),
    (b"P1\n1 1\n0\n", "not an OpenEXR file"),
    (b"v/1\x01" + bytes(range(256)) * 4, "truncated or corrupt"),
])
def test_non_exr_content_is_an_exr_error(tmp_path, content, fragment):
    path = tmp_path / "bad.exr"
    path.write_bytes(content)
    with pytest.raises(ExrError, match=fragment) as info:
        read_exr(path)
    assert str(path) in str(info.value)


def test_directory_is_an_exr_error(tmp_path):
    with pytest.raises(ExrError, match="directory"):
        read_exr(tmp_path)


@pytest.mark.parametrize("keep", [3, 4, 40, 200, 0.5, 0.9, -1])
def test_truncated_file_is_a_clean_exr_error(tmp_path, capfd, keep):
    # Rule: a cut file raises ExrError naming the path, and the library's chatter on
    # stdout/stderr ends up in the message instead of on the terminal.
    data = _valid_file(tmp_path).read_bytes()
    n = int(len(data) * keep) if isinstance(keep, float) else keep % len(data)
    path = tmp_path / "cut.exr"
    path.write_bytes(data[:n])
    capfd.readouterr()
    with pytest.raises(ExrError) as info:
        read_exr(path)
    assert str(path) in str(info.value)
    assert capfd.readouterr() == ("", "")


def test_scrambled_pixel_data_is_a_clean_exr_error(tmp_path):
    # Rule: same length, last half overwritten: the chunk leaders / zip streams are invalid.
    path = _valid_file(tmp_path)
    data = path.read_bytes()
    half = len(data) // 2
    path.write_bytes(data[:half] + b"\xff" * (len(data) - half))
    with pytest.raises(ExrError) as info:
        read_exr(path)
    assert str(path) in str(info.value)


def test_subsampled_channel_is_refused(tmp_path):
    path = tmp_path / "sub.exr"
    OpenEXR.File({}, {"Y": OpenEXR.Channel(np.zeros((4, 4), np.float32)),
                      "chroma.C": OpenEXR.Channel(np.zeros((4, 4), np.float32), 2, 2)}).write(str(path))
    with pytest.raises(ExrError, match="channel 'chroma.C' is 2x2") as info:
        read_exr(path)
    assert str(path) in str(info.value)


def test_multi_part_file_is_refused_by_read_exr(tmp_path):
    path = tmp_path / "multi.exr"
    parts = [OpenEXR.Part({}, {"Z": np.zeros((2, 2), np.float32)}, name) for name in ("left", "right")]
    OpenEXR.File(parts).write(str(path))
    with pytest.raises(ExrError, match="2 parts.*read_exr_parts"):
        read_exr(path)


def test_multi_part_round_trip_with_different_sizes(tmp_path):
    # Rule: each part keeps its name, size, channels, header and attributes; the display
    # window is shared (OpenEXR requires it), the data window is each part's own.
    path = tmp_path / "multi.exr"
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    b = np.full((4, 4), 0.5, np.float32)
    exr.write_exr_parts(path, [exr.ExrPart("main", {"x.Y": a}, {"node": "x"}, {"screenWindowWidth": 2.0}),
                               exr.ExrPart("big", {"y.Y": b}, {"node": "y"}, half=["y.Y"])])
    main, big = exr.read_exr_parts(path)
    assert (main.name, main.shape, main.header, big.name, big.shape, big.header) == (
        "main", (2, 3), {"node": "x"}, "big", (4, 4), {"node": "y"})
    np.testing.assert_array_equal(main.channels["x.Y"], a)
    assert big.dtypes["y.Y"] == np.float16 and main.attributes["screenWindowWidth"] == 2.0
    with OpenEXR.File(str(path)) as raw:
        windows = [(tuple(p.header["displayWindow"][1]), tuple(p.header["dataWindow"][1])) for p in raw.parts]
    assert windows == [((2, 1), (2, 1)), ((2, 1), (3, 3))]


def test_multi_part_needs_unique_names(tmp_path):
    with pytest.raises(ExrError, match="unique non-empty names"):
        exr.write_exr_parts(tmp_path / "m.exr", [exr.ExrPart("a", {"v": np.zeros((1, 1))}),
                                                 exr.ExrPart("a", {"w": np.zeros((1, 1))})])
    assert _files_in(tmp_path) == []


def test_standard_attributes_are_stored_unprefixed_with_their_exr_types(tmp_path):
    # Rule: a (4, 4) matrix is an M44f, a 2-vector a V2f, floats and strings as themselves.
    m = np.arange(16, dtype=np.float64).reshape(4, 4) / 7.0
    img = _round_trip(tmp_path, {"v": np.zeros((1, 1))},
                      attributes={"worldToCamera": m, "screenWindowCenter": (0.25, -0.5),
                                  "screenWindowWidth": 1.5, "cryptomatte/abc1234/name": "CryptoObject"})
    np.testing.assert_array_equal(img.attributes["worldToCamera"], m.astype(np.float32))
    np.testing.assert_array_equal(img.attributes["screenWindowCenter"], [0.25, -0.5])
    assert img.attributes["screenWindowWidth"] == 1.5
    assert img.attributes["cryptomatte/abc1234/name"] == "CryptoObject" and img.header == {}


@pytest.mark.parametrize(("attributes", "fragment"), [
    ({"compression": "zip"}, "cannot be set directly"),
    ({"rendergraph/x": "y"}, "cannot be set directly"),
    ({"m": np.full((4, 4), np.nan)}, "cannot be stored"),
    ({"m": np.zeros((3, 3))}, "cannot be stored"),
    ({"b": True}, "is a bool"),
])
def test_bad_standard_attributes_are_refused(tmp_path, attributes, fragment):
    with pytest.raises(ExrError, match=fragment):
        write_exr(tmp_path / "bad.exr", {"v": np.zeros((1, 1))}, attributes=attributes)
    assert _files_in(tmp_path) == []


def test_reserved_header_keys_are_refused(tmp_path):
    with pytest.raises(ExrError, match="reserved"):
        write_exr(tmp_path / "bad.exr", {"v": np.zeros((1, 1))}, header={"channelOrder": "x"})


def test_files_with_the_legacy_prefixes_still_read(tmp_path):
    # Rule: dumps written before the prefix was unified ("rendergraph:" user keys,
    # "rendergraph." internal attributes) read back with their header, order and int32 ids.
    path = tmp_path / "old.exr"
    ids = np.array([[-1, 3]], np.int32)
    OpenEXR.File({"rendergraph:node": "gb", "rendergraph.channelOrder": ["z", "id"],
                  "rendergraph.int32Channels": ["id"]},
                 {"id": ids.view(np.uint32), "z": np.zeros((1, 2), np.float32)}).write(str(path))
    img = read_exr(path)
    assert img.header == {"node": "gb"} and list(img.channels) == ["z", "id"]
    np.testing.assert_array_equal(img.channels["id"], ids)


def test_library_output_of_a_successful_call_is_passed_through(capfd):
    with exr._native_output() as said:
        os.write(1, b"to stdout\n")
        os.write(2, b"to stderr\n")
        assert "to stdout" in said()
    assert capfd.readouterr() == ("to stdout\n", "to stderr\n")


# -- inspect ------------------------------------------------------------------------------------


def _inspect_image() -> ExrImage:
    depth = np.array([[1.0, 2.0, np.inf], [np.nan, -np.inf, 3.0]], np.float32)
    ids = np.array([[-1, 0, 1], [2, 2, 7]], np.int32)
    empty = np.full((2, 3), np.nan, np.float16)
    channels = {"depth.Z": depth, "id": ids, "void": empty}
    return ExrImage(channels=channels, header={"camera": "persp", "spp": 16, "exposure": 0.5}, shape=(2, 3),
                    dtypes={n: a.dtype for n, a in channels.items()})


def test_channel_stats_use_finite_values_only():
    stats = {s.name: s for s in channel_stats(_inspect_image())}
    assert list(stats) == ["depth.Z", "id", "void"]
    d = stats["depth.Z"]
    assert (d.min, d.max, d.mean) == (1.0, 3.0, 2.0)
    assert (d.finite, d.nan, d.posinf, d.neginf) == (3, 1, 1, 1)
    assert d.dtype == np.float32 and d.shape == (2, 3)
    i = stats["id"]
    assert (i.min, i.max, i.mean, i.nan) == (-1.0, 7.0, 11 / 6, 0)
    v = stats["void"]
    assert (v.min, v.max, v.mean, v.finite, v.nan) == (None, None, None, 0, 6)


def test_format_stats_lists_channels_and_header():
    image = _inspect_image()
    text = format_stats(channel_stats(image), "shots/a.exr", image.header)
    lines = text.splitlines()
    assert lines[0] == "shots/a.exr: 2x3 (H x W), 3 channels"
    assert lines[1].split() == ["channel", "dtype", "min", "max", "mean", "nan", "+inf", "-inf"]
    assert lines[2].split() == ["depth.Z", "float32", "1", "3", "2", "1", "1", "1"]
    assert lines[3].split() == ["id", "int32", "-1", "7", "1.83333", "0", "0", "0"]
    assert lines[4].split() == ["void", "float16", "-", "-", "-", "6", "0", "0"]
    assert lines[5:] == ["header:", "  camera = 'persp'", "  exposure = 0.5", "  spp = 16"]


def test_format_stats_of_a_read_file(tmp_path):
    path = _valid_file(tmp_path)
    image = read_exr(path)
    text = format_stats(channel_stats(image), path, image.header)
    assert text.startswith(f"{path}: 64x32 (H x W), 2 channels")
    assert "  note = 'x'" in text
    assert "header: (no custom attributes)" in format_stats(channel_stats(image), path, {})

"""EXR dumps of node outputs and replay through the ``exr`` source pass."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.errors import ExrError, RenderGraphError
from rendergraph.exr import read_exr


def color_graph():
    g = Graph("dumps")
    g.add("src", "toy_source", width=5, height=4)
    g.add("c", "toy_color", {"src": "src.out"})
    g.add("w", "toy_finite", {"src": "c.depth"})
    g.request("c.normal", "c.half", "w.out")
    return g


def test_dump_channels_header_and_values(tmp_path):
    r = Executor().run(color_graph(), dump_dir=tmp_path, dump_precision="float")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.exr", "src.exr", "w.exr"]
    im = read_exr(tmp_path / "c.exr")
    assert list(im.channels) == ["normal.X", "normal.Y", "normal.Z", "depth.Z", "half.Y"]
    assert im.dtypes["half.Y"] == np.float16 and im.dtypes["normal.X"] == np.float32
    assert im.header["node"] == "c" and im.header["pass"] == "toy_color"
    assert im.header["key"] == next(n.key for n in r.nodes if n.node == "c")
    assert json.loads(im.header["params"]) == {}
    np.testing.assert_array_equal(im.channels["normal.Z"], r["c.normal"][..., 2])
    assert np.isinf(im.channels["depth.Z"][0, 0])


def test_dump_nodes_selects(tmp_path):
    Executor().run(color_graph(), dump_dir=tmp_path, dump_nodes=["c"])
    assert [p.name for p in tmp_path.iterdir()] == ["c.exr"]
    with pytest.raises(RenderGraphError, match="unknown node"):
        Executor().run(color_graph(), dump_dir=tmp_path, dump_nodes=["nope"])


def test_replay_from_dump_gives_identical_downstream_result(tmp_path):
    original = Executor().run(color_graph(), dump_dir=tmp_path)
    g = Graph("replay")
    rec = g.add("rec", "exr", path=str(tmp_path / "c.exr"))
    g.add("w", "toy_finite", {"src": rec.depth})
    g.request("w.out", "rec.half", "rec.normal")
    r = Executor().run(g)
    np.testing.assert_array_equal(r["w.out"], original["w.out"])
    assert r["rec.half"].dtype == np.float16
    # The replayed buffers carry their original types: a type mismatch is still caught.
    g2 = Graph()
    rec = g2.add("rec", "exr", path=str(tmp_path / "c.exr"))
    g2.add("x", "toy_needs_world", {"normal": rec.normal})
    g2.request("x.out")
    with pytest.raises(TypeError, match="expects float32x3 normal/world, got float32x3 normal/view"):
        Executor().run(g2)


def test_replay_relative_path_and_content_key(tmp_path):
    Executor().run(color_graph(), dump_dir=tmp_path / "d")
    g = Graph("replay")
    g.add("rec", "exr", path="d/c.exr")
    g.add("w", "toy_finite", {"src": "rec.depth"})
    g.request("w.out")
    g.source = str(tmp_path / "replay.json")
    ex = Executor()
    ex.run(g)
    assert ex.run(g).status("w") == "cached"
    # New file content -> new key -> re-run.
    Executor().run(color_graph(), dump_dir=tmp_path / "d", overrides=["src.value=3"])
    assert ex.run(g).status("w") == "ran"


def test_replay_missing_file_is_a_clear_error(tmp_path):
    g = Graph()
    g.add("rec", "exr", path=str(tmp_path / "nope.exr"))
    g.request("rec.x")
    # The file first, then the node: the location is filled in once, not prefixed again.
    with pytest.raises(ExrError, match=r"node 'rec' \(exr\): .*nope\.exr: no such EXR file"):
        Executor().run(g)


# -- encoding rules ------------------------------------------------------------------------------

from pathlib import Path  # noqa: E402

from rendergraph.buffers import (  # noqa: E402
    ALBEDO, COLOR, DEPTH, MASK, NORMAL_VIEW, OBJECT_ID, POSITION_VIEW, SRGB8, UV)
from rendergraph.dump import HALF_SEMANTICS, ID_EXACT_LIMIT, encode_port, read_dump  # noqa: E402
from rendergraph.exr import read_exr_parts  # noqa: E402
from rendergraph.resources import known_resources  # noqa: E402

GRAPHS = Path(__file__).parent.parent / "graphs"


@pytest.mark.parametrize(("spec", "precision", "stored"), [
    (COLOR, "auto", "half"), (ALBEDO, "auto", "half"), (NORMAL_VIEW, "auto", "half"), (MASK, "auto", "half"),
    (DEPTH, "auto", "float"), (POSITION_VIEW, "auto", "float"), (UV, "auto", "float"),
    (COLOR, "float", "float"), (DEPTH, "half", "half"),
])
def test_precision_policy(spec, precision, stored):
    # Rule: auto is half exactly for the meanings in HALF_SEMANTICS; float and half force it.
    value = np.full((2, 2, spec.channels), 0.5, np.float32)
    layer = encode_port("", "p", spec, value, precision=precision)
    assert layer.info["encoding"] == stored and bool(layer.half) == (stored == "half")
    assert (spec.semantic in HALF_SEMANTICS) == (encode_port("", "p", spec, value).info["encoding"] == "half")


def test_auto_keeps_float_where_half_would_overflow_and_half_refuses():
    bright = np.full((1, 1, 3), 1e6, np.float32)  # HDR beyond half's 65504
    assert encode_port("", "c", COLOR, bright).info["encoding"] == "float"
    with pytest.raises(ExrError, match="beyond half's range"):
        encode_port("", "c", COLOR, bright, precision="half")


def test_ids_are_exact_floats_with_minus_one_background():
    ids = np.array([[[-1], [0]], [[7], [ID_EXACT_LIMIT]]], np.int32)
    layer = encode_port("", "object_id", OBJECT_ID, ids)
    (ch,) = layer.channels.values()
    assert ch.dtype == np.float32 and layer.info["encoding"] == "float_int"
    np.testing.assert_array_equal(ch, ids[..., 0].astype(np.float64))


def test_ids_beyond_2_to_24_switch_to_two_exact_layers(tmp_path):
    # Rule: |id| > 2**24 is not exact in float32; it is split as hi * 65536 + lo, both exact.
    ids = np.array([[[-1], [ID_EXACT_LIMIT + 1]], [[2**31 - 1], [-(2**31)]]], np.int32)
    layer = encode_port("", "face_id", OBJECT_ID, ids)
    assert layer.info["encoding"] == "float_int_hi_lo" and list(layer.channels) == ["face_id.hi.Y", "face_id.lo.Y"]
    hi, lo = (c.astype(np.int64) for c in layer.channels.values())
    np.testing.assert_array_equal(hi * 65536 + lo, ids[..., 0])
    assert lo.min() >= 0 and lo.max() < 65536
    from rendergraph.dump import _decode_buffer

    np.testing.assert_array_equal(_decode_buffer(OBJECT_ID, layer.info, layer.channels), ids)


@pytest.mark.parametrize("precision", ["auto", "float"])
def test_every_srgb_code_survives_as_linear_colour(precision):
    # Rule: uint8 sRGB is stored as the linear colour it encodes (HALF under auto) and replays exactly.
    from rendergraph.dump import _decode_buffer
    from rendergraph.imageio import srgb_to_linear

    codes = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    layer = encode_port("", "image", SRGB8, codes, precision=precision)
    assert layer.info["encoding"] == "srgb8_linear" and bool(layer.half) == (precision == "auto")
    stored = {n: (a.astype(np.float16) if n in layer.half else a) for n, a in layer.channels.items()}
    np.testing.assert_allclose(stored["image.R"], srgb_to_linear(codes[..., 0] / 255.0), rtol=1e-3, atol=1e-7)
    np.testing.assert_array_equal(_decode_buffer(SRGB8, layer.info, stored), codes)


def test_nodes_with_nothing_to_show_are_not_dumped(tmp_path):
    r = Executor().run(Graph.load(GRAPHS / "phong.json"), overrides=["scene.width=8", "scene.height=8"],
                       dump_dir=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gb.exr", "lit.exr", "tm.exr"]
    assert read_exr(tmp_path / "gb.exr").header["skipped"] == ""
    assert r.dumped == [str(tmp_path / f"{n}.exr") for n in ("gb", "lit", "tm")]


# -- camera attributes ----------------------------------------------------------------------------


def _gb_graph(w=24, h=16):
    g = Graph("gb", scene="builtin:teapot")
    g.add("scene", "scene", width=w, height=h)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.request("gb.position", "gb.depth", "gb.mask", "gb.object_id")
    return g


def test_camera_attributes_reproject_view_positions_to_pixel_centres(tmp_path):
    # worldToCamera and worldToNDC follow OpenEXR's conventions: camera space +z forward
    # (z = our linear depth), NDC (0, 0) top-left to (1, 1) bottom-right, row vectors.
    from rendergraph.scene import load_scene

    r = Executor().run(_gb_graph(), dump_dir=tmp_path)
    image = read_exr(tmp_path / "gb.exr")
    w2c = image.attributes["worldToCamera"].astype(np.float64)
    w2n = image.attributes["worldToNDC"].astype(np.float64)
    cam = load_scene("builtin:teapot").camera.with_resolution(24, 16)
    covered = r["gb.mask"][..., 0] > 0
    view_pos = r["gb.position"][covered].astype(np.float64)
    world = (np.linalg.inv(cam.view_matrix()) @ np.c_[view_pos, np.ones(len(view_pos))].T).T
    camera = world @ w2c
    np.testing.assert_allclose(camera[:, 2], r["gb.depth"][covered][:, 0], rtol=1e-5)
    ndc = world @ w2n
    ndc = ndc[:, :2] / ndc[:, 3:]
    rows, cols = np.nonzero(covered)
    np.testing.assert_allclose(ndc[:, 0], (cols + 0.5) / 24, atol=2e-5)
    np.testing.assert_allclose(ndc[:, 1], (rows + 0.5) / 16, atol=2e-5)
    fov_x = 2 * np.arctan(np.tan(np.radians(cam.fov_y_deg) / 2) * 24 / 16)
    assert image.attributes["screenWindowWidth"] == pytest.approx(2 * np.tan(fov_x / 2), rel=1e-6)
    assert image.header["near"] == pytest.approx(cam.near) and image.header["far"] == pytest.approx(cam.far)
    assert "linear view depth" in image.header["depth"] and image.header["camera"] == "scene camera"


def test_every_dump_of_a_run_has_the_camera_even_when_served_from_the_disk_cache(tmp_path):
    Executor(cache_dir=tmp_path / "c").run(_gb_graph())
    r = Executor(cache_dir=tmp_path / "c").run(_gb_graph(), dump_dir=tmp_path / "d", dump_nodes=["gb"])
    assert r.status("gb") == "cached"
    assert "worldToNDC" in read_exr(tmp_path / "d" / "gb.exr").attributes


def test_shadow_map_dump_names_its_channel_and_carries_the_light_camera(tmp_path):
    g = Graph.load(GRAPHS / "deferred.json")
    Executor().run(g, overrides=["scene.width=16", "scene.height=16", "sun_map.resolution=64"],
                   dump_dir=tmp_path, dump_nodes=["sun_map", "gb"])
    sm = read_exr(tmp_path / "sun_map.exr")
    assert list(sm.channels) == ["map.depth.Z"]
    assert sm.header["camera"].startswith("shadow-casting light 0")
    gb = read_exr(tmp_path / "gb.exr")
    assert not np.array_equal(sm.attributes["worldToCamera"], gb.attributes["worldToCamera"])


# -- the multi-layer file --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def deferred_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("ml")
    g = Graph.load(GRAPHS / "deferred.json")
    sets = ["scene.width=32", "scene.height=24", "sun_map.resolution=64"]
    r = Executor().run(g, overrides=sets, dump_file=d / "run.exr", dump_precision="auto",
                       outputs=["gb.depth", "gb.normal", "gb.position", "lit.color", "tm.image", "sun_map.map"])
    f = Executor().run(g, overrides=sets, dump_file=d / "float.exr", dump_precision="float",
                       outputs=["gb.depth", "gb.normal", "gb.object_id"])
    return r, f, d


def test_multi_layer_file_layout(deferred_file):
    r, _, d = deferred_file
    assert r.dumped == [str(d / "run.exr")]
    main, light = read_exr_parts(d / "run.exr")
    assert main.name == "main" and light.name == "sun_map.map" and light.shape == (64, 64)
    assert {"gb.normal.X", "gb.depth.Z", "ao.ao.Y", "lit.color.R", "tm.image.B"} <= set(main.channels)
    assert main.header["nodes"] == "gb,ao,ao_blur,sun,lit,tm" and light.header["nodes"] == "sun_map"
    assert main.header["gb/pass"] == "gbuffer" and json.loads(main.header["gb/ports"])["depth"]["encoding"] == "float"
    assert main.dtypes["gb.normal.X"] == np.float16 and main.dtypes["gb.depth.Z"] == np.float32
    assert "worldToNDC" in main.attributes and light.header["camera"].startswith("shadow-casting light")


def test_multi_layer_file_replays_bit_for_bit_in_float(deferred_file):
    _, f, d = deferred_file
    g = Graph("replay")
    g.add("rec", "exr", path=str(d / "float.exr"), node="gb")
    g.request("rec.depth", "rec.normal", "rec.object_id")
    out = Executor().run(g)
    for port in ("depth", "normal"):
        np.testing.assert_array_equal(out[f"rec.{port}"].view(np.uint32), f[f"gb.{port}"].view(np.uint32))
    assert out["rec.object_id"].dtype == np.int32 and out["rec.object_id"].min() == -1


def test_multi_layer_file_replays_within_half_error(deferred_file):
    # Half is round-to-nearest with 11 significant bits: relative error <= 2**-11 for normal
    # numbers, absolute <= 2**-25 below 2**-14.
    r, _, d = deferred_file
    specs, values, header = read_dump(d / "run.exr", known_resources(), node="lit")
    assert header["pass"] == "phong" and specs["color"] == COLOR
    a, b = values["color"].astype(np.float64), r["lit.color"].astype(np.float64)
    assert np.all(np.abs(a - b) <= np.maximum(np.abs(b) * 2.0**-11, 2.0**-25))
    _, values, _ = read_dump(d / "run.exr", known_resources(), node="tm")
    np.testing.assert_array_equal(values["image"], r["tm.image"])  # sRGB bytes exactly
    _, values, _ = read_dump(d / "run.exr", known_resources(), node="sun_map")
    np.testing.assert_array_equal(values["map"].depth, r["sun_map.map"].depth)


def test_multi_layer_file_needs_a_node_name(deferred_file):
    _, _, d = deferred_file
    with pytest.raises(ExrError, match="holds 7 nodes"):
        read_dump(d / "run.exr", known_resources())
    with pytest.raises(ExrError, match="no node 'nope'.*it holds: gb"):
        read_dump(d / "run.exr", known_resources(), node="nope")


def test_dump_and_dump_file_are_exclusive(tmp_path):
    with pytest.raises(RenderGraphError, match="exclusive"):
        Executor().run(color_graph(), dump_dir=tmp_path, dump_file=tmp_path / "x.exr")
    with pytest.raises(RenderGraphError, match="needs --dump"):
        Executor().run(color_graph(), dump_nodes=["c"])


# -- files from other tools -----------------------------------------------------------------------


def test_top_level_rgba_from_another_tool_is_color_and_alpha(tmp_path):
    import OpenEXR

    path = tmp_path / "other.exr"
    px = {c: np.full((2, 3), v, np.float32) for c, v in zip("RGBA", (0.1, 0.2, 0.3, 0.5))}
    OpenEXR.File({}, px).write(str(path))
    specs, values, _ = read_dump(path)
    assert specs == {"color": COLOR, "alpha": MASK}
    np.testing.assert_array_equal(values["color"][0, 0], np.float32([0.1, 0.2, 0.3]))
    assert values["alpha"].shape == (2, 3, 1)


def test_run_o_exr_of_the_tonemapped_image_writes_its_linear_colour(tmp_path):
    from rendergraph.cli.main import main

    out = tmp_path / "teapot.exr"
    assert main(["run", str(GRAPHS / "phong.json"), "-q", "-o", str(out), "--set", "scene.width=16",
                 "--set", "scene.height=12"]) == 0
    image = read_exr(out)
    assert list(image.channels) == ["R", "G", "B"] and all(d == np.float32 for d in image.dtypes.values())
    lit = Executor().run(Graph.load(GRAPHS / "phong.json"), overrides=["scene.width=16", "scene.height=12"],
                         outputs=["lit.color"])["lit.color"]
    np.testing.assert_array_equal(np.stack([image.channels[c] for c in "RGB"], axis=-1), lit)
    assert image.header["linear_of"] == "output 'tm.image'" and image.header["source"] == "lit.color"
    specs, _, _ = read_dump(out)
    assert specs == {"color": COLOR}


def test_exr_of_an_srgb_buffer_without_its_linear_source_is_refused(tmp_path):
    from rendergraph.cli.output import save_output

    with pytest.raises(RenderGraphError, match="8-bit display sRGB.*--output NODE.PORT"):
        save_output(np.zeros((2, 2, 3), np.uint8), SRGB8, tmp_path / "x.exr", where="output 'tm.image'")
    assert not (tmp_path / "x.exr").exists()

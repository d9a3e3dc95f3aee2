"""Notebook display: buffer pictures, BufferView, RunResult's table and repr, Graph's SVG, the
layered layout, and Executor.run(scene=<Scene>)."""

from __future__ import annotations

import io
import os
import stat
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image
from scenes import wall_scene
from toypasses import chain_graph

from rendergraph import BufferSpec, Executor, Graph
from rendergraph.compile import compile_graph
from rendergraph.drawing import (
    DrawEdge,
    DrawNode,
    Drawing,
    _layout,
    graph_drawing,
    layered_svg,
    plan_drawing,
    render_svg,
)
from rendergraph.executor import SceneArgumentError
from rendergraph.imageio import encode_srgb8
from rendergraph.notebook import BufferView, draw, run_html, view
from rendergraph.preview import display_image, fit, id_colors, thumbnail

SVG_NS = "{http://www.w3.org/2000/svg}"


def spec(semantic, channels=1, dtype="float32", space="none"):
    return BufferSpec(dtype, channels, semantic, space)


# -- pictures of buffers ------------------------------------------------------------------------


def test_srgb_bytes_show_as_stored():
    a = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    np.testing.assert_array_equal(display_image(a, spec("srgb", 3, "uint8")), a)


def test_linear_colour_is_srgb_encoded_with_exposure():
    a = np.array([[[0.0, 0.5, 1.0], [2.0, 0.25, 0.0]]], np.float32)
    np.testing.assert_array_equal(display_image(a, spec("color", 3)), encode_srgb8(a))
    np.testing.assert_array_equal(display_image(a, spec("color", 3), exposure=1.0), encode_srgb8(a, 1.0))


def test_normals_map_xyz_to_rgb():
    # n * 0.5 + 0.5: +1 -> 255, 0 -> 128 (rounded half up), -1 -> 0; an empty (zero) normal is grey.
    n = np.array([[[0, 0, 1], [-1, 0, 0], [0, 0, 0]]], np.float32)
    np.testing.assert_array_equal(display_image(n, spec("normal", 3, space="view")),
                                  [[[128, 128, 255], [0, 128, 128], [128, 128, 128]]])


def test_tangents_show_their_xyz_like_normals():
    t = np.array([[[1, 0, 0, -1]]], np.float32)
    np.testing.assert_array_equal(display_image(t, spec("tangent", 4, space="view")), [[[255, 128, 128]]])


@pytest.mark.parametrize("semantic", ["ao", "visibility", "mask", "lines"])
def test_unit_range_meanings_are_not_stretched(semantic):
    # Defined on [0, 1]: 1 is white even when the whole buffer is 1, 0.5 is mid grey.
    np.testing.assert_array_equal(display_image(np.ones((2, 2, 1), np.float32), spec(semantic)), np.full((2, 2), 255))
    np.testing.assert_array_equal(display_image(np.full((1, 1, 1), 0.5, np.float32), spec(semantic)), [[128]])


def test_depth_is_normalised_and_empty_is_white():
    d = np.array([[[1.0], [3.0], [np.inf]]], np.float32)
    np.testing.assert_array_equal(display_image(d, BufferSpec("float32", 1, "depth", "view", allow_inf=True)),
                                  [[0, 255, 255]])
    d = np.array([[[1.0], [2.0], [3.0]]], np.float32)
    np.testing.assert_array_equal(display_image(d, spec("depth", space="view")), [[0, 128, 255]])


def test_ids_get_distinct_colours_and_empty_is_black():
    ids = np.array([[[-1], [0], [1], [2], [1]]], np.int32)
    img = display_image(ids, spec("id", 1, "int32"))
    assert img.shape == (1, 5, 3)
    assert img[0, 0].tolist() == [0, 0, 0]
    colours = {tuple(c) for c in img[0, 1:4]}
    assert len(colours) == 3  # neighbouring ids, unrelated colours
    assert img[0, 2].tolist() == img[0, 4].tolist()  # the same id, the same colour
    assert img[0, 1:].min() >= 64  # none near black, so none is mistaken for empty
    # uint32 ids have no "empty" value: the largest is a colour like any other.
    assert id_colors(np.array([[0xFFFFFFFF]], np.uint32)).min() >= 64


def test_channel_layouts_grey_rg_rgb():
    assert display_image(np.zeros((2, 3, 1), np.float32), spec("scalar")).shape == (2, 3)
    two = display_image(np.stack([np.zeros((2, 2)), np.ones((2, 2))], -1).astype(np.float32), spec("uv", 2))
    assert two.shape == (2, 2, 3) and two[..., 2].max() == 0
    five = display_image(np.random.default_rng(0).random((2, 2, 5)).astype(np.float32), spec("scalar", 5))
    assert five.shape == (2, 2, 3)


def test_without_a_spec_the_dtype_decides():
    assert display_image(np.full((1, 1, 3), 7, np.uint8)).tolist() == [[[7, 7, 7]]]
    assert display_image(np.array([[-1, 3]], np.int32)).shape == (1, 2, 3)  # ids
    assert display_image(np.array([[0.0, 10.0]])).tolist() == [[0, 255]]  # normalised


def test_pictures_never_warn_on_non_finite_values():
    bad = np.array([[[np.nan, np.inf, -np.inf]]], np.float32)
    with np.errstate(all="raise"):
        for s in (spec("normal", 3, space="view"), spec("color", 3), spec("scalar", 3), spec("ao", 3),
                  spec("id", 3)):
            img = display_image(bad, s)
            assert img.dtype == np.uint8


def test_thumbnail_strides_to_the_longest_side():
    a = np.zeros((10, 1000, 1), np.float32)
    assert thumbnail(a, spec("scalar"), max_side=128).shape == (2, 125)  # every 8th pixel
    assert thumbnail(np.zeros((1, 1, 1), np.float32), spec("scalar")).shape == (1, 1)
    img = np.zeros((400, 200, 3), np.uint8)
    assert fit(img, 100).shape == (100, 50, 3)
    assert fit(img, 1000) is img


# -- BufferView ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def toy_result():
    g = Graph("toys")
    src = g.add("src", "toy_source", width=8, height=6)
    col = g.add("col", "toy_color", {"src": src.out})
    g.add("unused", "toy_add", {"a": src.out})
    g.request(col.normal, col.depth)
    return Executor(measure_memory=True).run(g)


def test_view_is_the_array_itself_read_only(toy_result):
    v = toy_result.view("col.normal")
    arr = toy_result["col.normal"]
    assert type(arr) is np.ndarray  # result[...] is still a plain ndarray
    assert np.asarray(v) is arr and v.array is arr
    assert not np.asarray(v).flags.writeable
    assert isinstance(v[0, 0], np.ndarray) and type(v[..., 2]) is np.ndarray
    assert v.shape == (6, 8, 3) and v.dtype == np.float32 and len(v) == 6
    wide = np.asarray(v, dtype=np.float64)
    assert wide.dtype == np.float64 and not np.shares_memory(wide, arr)
    copied = np.array(v)
    assert copied.flags.writeable and not np.shares_memory(copied, arr)
    assert float(np.mean(v)) == pytest.approx(1 / 3)  # numpy functions take it as the array


def test_view_shows_as_png_and_html(toy_result):
    v = toy_result.view("col.normal")
    png = Image.open(io.BytesIO(v._repr_png_()))
    assert png.format == "PNG" and png.size == (8, 6)
    np.testing.assert_array_equal(np.asarray(png), display_image(v.array, v.spec))
    html = v._repr_html_()
    assert "data:image/png;base64," in html and "col.normal" in html and "float32x3 normal/view" in html
    assert repr(v) == "BufferView('col.normal', float32x3 normal/view, 8x6)"
    names = [s.name for s in v.stats()]
    assert names == ["normal.X", "normal.Y", "normal.Z"]
    assert [s.max for s in v.stats()] == [0.0, 0.0, 1.0]


def test_big_views_are_shrunk_for_display():
    v = view(np.zeros((3000, 1500, 1), np.float32), "scalar", "big")
    assert Image.open(io.BytesIO(v._repr_png_())).size == (512, 1024)
    assert "shown at 512x1024" in v._repr_html_()


def test_view_of_any_array_by_meaning():
    v = view(np.array([[[0.0, 0.0, 1.0]]]), "normal")
    assert v.image().tolist() == [[[128, 128, 255]]]
    assert "float64x3 normal/none" in repr(v)  # the caption gives the array's own dtype
    with pytest.raises(ValueError, match="H, W"):
        BufferView(np.zeros(3))


def test_view_errors_name_the_outputs(toy_result):
    with pytest.raises(KeyError, match="col.normal"):
        toy_result.view("col.nope")
    assert set(toy_result.views()) == {"col.normal", "col.depth"}


def test_view_of_a_resource_is_refused():
    g = Graph("s")
    g.add("scene", "scene", path="builtin:teapot")
    g.request("scene.scene")
    r = Executor().run(g)
    with pytest.raises(TypeError, match="resource scene"):
        r.view("scene.scene")


# -- RunResult ----------------------------------------------------------------------------------


def test_run_result_repr_is_one_short_line(toy_result):
    text = repr(toy_result)
    assert "\n" not in text and len(text) < 200
    assert text.startswith("RunResult('toys': 2 ran, 1 pruned in ")
    assert "col.normal (6x8x3 float32)" in text


def test_run_result_html_table(toy_result):
    html = toy_result._repr_html_()
    assert html == run_html(toy_result)
    body = html.split("<tbody>")[1].split("</tbody>")[0]
    assert body.count("<tr>") == 3  # src, col, unused
    assert "not needed for the requested outputs" in body  # the pruned node says why
    for status in ("ran", "pruned"):
        assert f">{status}</span>" in body
    # one thumbnail per output the run produced: src.out, col.normal, col.depth (col.half was
    # not demanded, so not computed)
    assert body.count("<img ") == 3
    assert "peak memory" in html and " B<" in body or " KB<" in body
    assert "<svg" in html.split("</tbody>")[1]  # the run's graph folds out below the table


def test_previews_follow_what_the_run_had_in_hand():
    g = chain_graph(2, width=5, height=4)
    ex = Executor()
    first = ex.run(g)
    assert all(set(n.previews) == {"out"} for n in first.nodes)
    assert first.nodes[0].previews["out"].shape == (4, 5)
    again = ex.run(g)
    # the last node is served from the cache; what it read is in the cache too, not loaded
    assert [n.status for n in again.nodes] == ["cached", "cached", "cached"]
    assert [bool(n.previews) for n in again.nodes] == [False, False, True]
    assert run_html(again).count("in the cache, not loaded") == 2
    assert "previews" not in str(again.report())  # not part of the JSON report


# -- Graph pictures -----------------------------------------------------------------------------


def _svg(text):
    return ET.fromstring(text)


def test_graph_svg_built_in_when_graphviz_is_absent(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    g = chain_graph(2)
    g.add("extra", "toy_add", {"a": "src.out"})
    root = _svg(g._repr_svg_())
    nodes = root.findall(f".//{SVG_NS}g[@class='rg-node']")
    assert [n.get("data-node") for n in nodes] == ["src", "add1", "add2", "extra"]
    assert {n.get("data-node"): n.get("data-status") for n in nodes}["extra"] == "pruned"
    texts = [t.text for t in root.iter(f"{SVG_NS}text")]
    assert {"a", "b", "out"} <= set(texts)  # port labels
    wires = root.findall(f".//{SVG_NS}path[@class='rg-wire']")
    assert len(wires) == 5  # src->add1 (a, b), add1->add2 (a), src->add2 (b), src->extra (a)


def test_graph_svg_uses_graphviz_when_present(tmp_path, monkeypatch):
    fake = tmp_path / "dot"
    fake.write_text('#!/bin/sh\ncat > "$0.in"\necho \'<?xml version="1.0"?>\'\n'
                    'echo \'<svg xmlns="http://www.w3.org/2000/svg"><g id="graphviz"/></svg>\'\n')
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    svg = chain_graph(1)._repr_svg_()
    assert svg.startswith("<svg") and 'id="graphviz"' in svg  # the prolog is dropped
    assert (tmp_path / "dot.in").read_text().startswith('digraph "chain"')
    fake.write_text("#!/bin/sh\nexit 3\n")  # a failing Graphviz falls back to the built-in layout
    assert 'class="rg-node"' in chain_graph(1)._repr_svg_()


def test_run_drawing_colours_status_and_notes_time(toy_result, monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    root = _svg(str(draw(toy_result)))
    status = {n.get("data-node"): n.get("data-status") for n in root.findall(f".//{SVG_NS}g[@class='rg-node']")}
    assert status == {"src": "ran", "col": "ran", "unused": "pruned"}
    notes = [t.text for t in root.iter(f"{SVG_NS}text") if t.text and t.text.startswith("ran ")]
    assert len(notes) == 2
    assert draw(Graph.load(_graph_file("phong.json")), engine="builtin").text.startswith("<svg")
    with pytest.raises(TypeError):
        draw(3)


def _graph_file(name):
    return os.path.join(os.path.dirname(__file__), "..", "graphs", name)


def test_run_drawing_in_dot_carries_status():
    g = chain_graph(1)
    r = Executor().run(g)
    from rendergraph.drawing import drawing_to_dot

    dot = drawing_to_dot(plan_drawing(r.plan, r.nodes))
    assert '"add1" [label="add1\\n(toy_add)\\nran ' in dot and 'fillcolor="#e3f4e3"' in dot


# -- the layered layout -------------------------------------------------------------------------


def _drawing(edges, nodes=None):
    ids = nodes or list(dict.fromkeys([u for u, _ in edges] + [v for _, v in edges]))
    return Drawing("t", {n: DrawNode(n, "p") for n in ids},
                   [DrawEdge(u, "out", v, f"in_{u}") for u, v in edges])


def test_layers_are_longest_paths_and_long_wires_get_slots():
    lay = _layout(_drawing([("a", "b"), ("b", "c"), ("a", "c")]))
    assert {k: b.layer for k, b in lay.boxes.items() if isinstance(k, str)} == {"a": 0, "b": 1, "c": 2}
    slots = [k for k in lay.boxes if not isinstance(k, str)]
    assert slots == [("~", "a", "c", 1)]  # the a -> c wire passes layer 1 in a slot of its own


def test_barycentric_order_removes_avoidable_crossings():
    # Written order puts c above d, but a -> d and b -> c cross unless the second layer flips.
    d = _drawing([("a", "d"), ("b", "c")], nodes=["a", "b", "c", "d"])
    lay = _layout(d)
    assert lay.columns[1] == ["d", "c"]
    ys = {k: lay.boxes[k].y for k in "abcd"}
    assert ys["a"] < ys["b"] and ys["d"] < ys["c"]


@pytest.mark.parametrize("name", sorted(n for n in os.listdir(os.path.join(os.path.dirname(__file__), "..", "graphs"))
                                         if n.endswith(".json")))
def test_shipped_graphs_lay_out_without_overlaps(name):
    lay = _layout(graph_drawing(Graph.load(_graph_file(name))))
    for col in lay.columns:
        boxes = sorted((lay.boxes[k] for k in col), key=lambda b: b.y)
        for upper, lower in zip(boxes, boxes[1:]):
            assert upper.y + upper.height <= lower.y + 1e-6, (upper.key, lower.key)
    for b in lay.boxes.values():
        assert b.x >= 0 and b.y >= 0 and b.x + b.width <= lay.width and b.y + b.height <= lay.height
    ET.fromstring(layered_svg(graph_drawing(Graph.load(_graph_file(name)))))  # well-formed


def test_a_cycle_is_still_drawn():
    d = _drawing([("a", "b"), ("b", "a")])
    root = _svg(layered_svg(d))
    wires = root.findall(f".//{SVG_NS}path[@class='rg-wire']")
    assert len(wires) == 2 and sum(w.get("stroke") == "#c64545" for w in wires) == 1


def test_text_is_escaped():
    d = Drawing("<&>", {"n": DrawNode("n", "<b>x</b>", outputs=["o"])}, [])
    root = _svg(render_svg(d, engine="builtin"))
    assert any(t.text == "<b>x</b>" for t in root.iter(f"{SVG_NS}tspan"))
    with pytest.raises(ValueError, match="engine"):
        render_svg(d, engine="nope")


def test_plan_drawing_types_and_pruned_reasons():
    g = chain_graph(2)
    plan = compile_graph(g, outputs=["add1.out"])
    d = plan_drawing(plan)
    assert d.nodes["add2"].status == "pruned" and "not needed" in d.nodes["add2"].tooltip
    assert {e.type for e in d.edges} == {"float32x1 scalar/none"}
    assert d.nodes["add1"].requested == {"out"}


# -- Executor.run(scene=<Scene>) ----------------------------------------------------------------


def _gbuffer_graph():
    g = Graph("gb", scene="builtin:teapot")
    g.add("scene", "scene")
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.request("gb.mask")
    return g


def test_run_takes_a_loaded_scene_keyed_by_content(tmp_path):
    from rendergraph.scene import load_scene

    scene = wall_scene(8, 6)
    ex = Executor()
    r = ex.run(_gbuffer_graph(), scene=scene)
    assert r.status("gb") == "ran" and r["gb.mask"].min() == 1.0
    assert r.nodes[0].key == ex.keys(_gbuffer_graph(), scene=scene)["scene"]
    # An equal scene object (not the same one) hits the cache: the key is the content.
    again = ex.run(_gbuffer_graph(), scene=wall_scene(8, 6))
    assert again.status("gb") == "cached"
    # A changed scene runs again.
    moved = ex.run(_gbuffer_graph(), scene=scene.with_camera(fov_y_deg=30.0))
    assert moved.status("gb") == "ran"
    # A loaded scene and its path give the same key.
    teapot = load_scene("builtin:teapot")
    assert ex.keys(_gbuffer_graph(), scene=teapot)["scene"] == ex.keys(_gbuffer_graph())["scene"]
    with pytest.raises(SceneArgumentError, match="scene= takes a path") as info:
        ex.run(_gbuffer_graph(), scene=42)
    assert isinstance(info.value, TypeError)


def test_scene_node_resolution_still_applies_to_a_loaded_scene():
    g = _gbuffer_graph()
    g.set_param("scene", "width", 4)
    g.set_param("scene", "height", 2)
    r = Executor().run(g, scene=wall_scene(8, 6))
    assert r["gb.mask"].shape == (2, 4, 1)


def test_run_accepts_a_path_like_scene():
    from pathlib import Path

    g = _gbuffer_graph()
    g.set_param("scene", "width", 6)
    g.set_param("scene", "height", 4)
    r = Executor().run(g, scene=Path(__file__).parent.parent / "scenes" / "teapot.json")
    assert r["gb.mask"].shape == (4, 6, 1) and r["gb.mask"].max() == 1.0


# -- tweak: sliders that re-run ---------------------------------------------------------------


def test_tweak_sliders_rerun_only_what_changed(capsys):
    ipw = pytest.importorskip("ipywidgets")
    from rendergraph.notebook import tweak

    g = chain_graph(2, width=4, height=3)
    ex = Executor()
    t = tweak(g, "add2.k", "src.value", output="add2.out", executor=ex, ranges={"src.value": (-5.0, 5.0)})
    assert t.result is not None and t.result.ran() == ["src", "add1", "add2"]
    k = t.widgets["add2.k"]
    assert isinstance(k, ipw.FloatSlider) and (k.min, k.max, k.value) == (-100.0, 100.0, 1.0)
    assert not k.continuous_update  # one run per release, not per drag step
    k.value = 2.0
    assert t.result.ran() == ["add2"]  # src and add1 came from the cache
    assert g.nodes["add2"].params["k"] == 2.0 and "ran add2 in" in t.status.value
    # add1 = src + src; add2 = add1 + k * src = 4 * src
    np.testing.assert_array_equal(t.result["add2.out"], 4 * np.arange(12, dtype=np.float32).reshape(3, 4, 1))
    t.widgets["src.value"].value = 1.0
    assert t.result.ran() == ["src", "add1", "add2"]
    assert "application/vnd.jupyter.widget-view+json" in t._repr_mimebundle_()


def test_tweak_widgets_follow_the_parameter_types():
    ipw = pytest.importorskip("ipywidgets")
    from rendergraph.notebook import tweak

    g = Graph("s", scene="builtin:teapot")
    g.add("scene", "scene")
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.request("gb.mask")
    t = tweak(g, "gb.cull", "gb.two_sided", "scene.width", run=False)
    assert t.result is None
    assert isinstance(t.widgets["gb.cull"], ipw.Dropdown) and t.widgets["gb.cull"].options == ("none", "back", "front")
    assert isinstance(t.widgets["gb.two_sided"], ipw.Checkbox)
    w = t.widgets["scene.width"]
    assert isinstance(w, ipw.IntSlider) and (w.min, w.max) == (0, 16384)
    with pytest.raises(KeyError, match="no parameter 'nope'"):
        tweak(g, "gb.nope", run=False)
    with pytest.raises(KeyError, match="no node 'x'"):
        tweak(g, "x.y", run=False)


def test_tweak_shows_a_bad_value_instead_of_raising():
    pytest.importorskip("ipywidgets")
    from rendergraph.notebook import tweak

    g = chain_graph(1, width=2, height=2)
    t = tweak(g, "src.width", ranges={"src.width": (0, 8)})
    t.widgets["src.width"].value = 0  # below the declared range (1, 4096)
    assert t.error is not None and "width" in t.error and "#b00020" in t.status.value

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
    r = Executor().run(color_graph(), dump_dir=tmp_path)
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
    with pytest.raises(ExrError, match=r"nope\.exr: node 'rec' \(exr\): no such EXR file"):
        Executor().run(g)

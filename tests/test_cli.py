"""The command line: run, passes, validate, show, inspect, schema."""

from __future__ import annotations

import json

import numpy as np
import pytest
from toypasses import chain_graph

from rendergraph.cli.main import main


@pytest.fixture
def graph_file(tmp_path):
    path = tmp_path / "chain.json"
    chain_graph(2, width=4, height=3).save(path)
    return path


def test_run_report_dump_cache(graph_file, tmp_path, capsys):
    report = tmp_path / "r.json"
    args = ["run", str(graph_file), "--report", str(report), "--dump", str(tmp_path / "d"),
            "--dump-nodes", "add1", "--cache", str(tmp_path / "c"), "--set", "add2.k=2"]
    assert main(args) == 0
    rep = json.loads(report.read_text())
    assert rep["graph"] == str(graph_file)
    assert [n["status"] for n in rep["nodes"]] == ["ran", "ran", "ran"]
    assert rep["nodes"][0]["outputs"]["out"] == {"shape": [3, 4, 1], "dtype": "float32"}
    assert rep["nodes"][0]["peak_bytes"] > 0
    assert [p.name for p in (tmp_path / "d").iterdir()] == ["add1.exr"]
    # Second process-equivalent run: everything comes from the disk cache.
    assert main(args) == 0
    assert {n["status"] for n in json.loads(report.read_text())["nodes"]} == {"cached"}
    err = capsys.readouterr().err
    assert "3 cached" in err


def test_run_writes_png_and_exr(graph_file, tmp_path):
    assert main(["run", str(graph_file), "-q", "-o", str(tmp_path / "o.png")]) == 0
    from rendergraph.imageio import read_png

    png = read_png(tmp_path / "o.png")
    assert png.shape == (3, 4, 1) and png.dtype == np.uint8  # a scalar buffer previews as grey
    assert main(["run", str(graph_file), "-q", "-o", str(tmp_path / "o.exr"), "--output", "add1.out"]) == 0


def test_passes_lists_and_describes(capsys):
    assert main(["passes"]) == 0
    out = capsys.readouterr().out
    assert "toy_add: a + k * b" in out
    assert "in   b: float32x1 any/any (optional, default: 0)" in out
    assert main(["passes", "toy_add"]) == 0
    out = capsys.readouterr().out
    assert "k: float = 1.0  [-100.0, 100.0]" in out and "weight of b" in out
    assert main(["passes", "toy_ad"]) == 2
    assert "did you mean 'toy_add'" in capsys.readouterr().err


def test_show_greys_pruned_nodes(graph_file, tmp_path, capsys):
    assert main(["show", str(graph_file), "--output", "add1.out"]) == 0
    dot = capsys.readouterr().out
    assert dot.startswith("digraph")
    assert '"add2" [label="add2\\n(toy_add)", fillcolor="#eeeeee"' in dot
    assert 'label="out -> a\\nfloat32x1 scalar/none"' in dot
    assert main(["show", str(graph_file), "-o", str(tmp_path / "g.dot")]) == 0
    assert (tmp_path / "g.dot").read_text().startswith("digraph")


def test_inspect_prints_stats_and_preview(graph_file, tmp_path, capsys):
    assert main(["run", str(graph_file), "-q", "--dump", str(tmp_path / "d")]) == 0
    exr = tmp_path / "d" / "add2.exr"
    assert main(["inspect", str(exr), "--png", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    assert "out.Y" in out and "float32" in out
    assert (tmp_path / "p.png").exists()
    assert main(["inspect", str(exr), "--png", str(tmp_path / "p.png"), "--channel", "nope"]) == 2


def test_missing_graph_file_exits_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.json")]) == 2
    assert "graph file not found" in capsys.readouterr().err


def test_schema_prints_json(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "pass_toy_add" in schema["$defs"]


def test_show_svg_with_graphviz(graph_file, tmp_path):
    import shutil

    if shutil.which("dot") is None:
        pytest.skip("Graphviz `dot` is not installed (apt-get install graphviz)")
    assert main(["show", str(graph_file), "-o", str(tmp_path / "g.svg")]) == 0
    assert (tmp_path / "g.svg").read_text().lstrip().startswith("<?xml")
    assert (tmp_path / "g.dot").exists()


def test_bake_normals(tmp_path):
    out = tmp_path / "n.png"
    assert main(["bake-normals", "builtin:teapot", "-o", str(out), "--resolution", "32"]) == 0
    from rendergraph.imageio import read_png

    img = read_png(out)
    assert img.shape == (32, 32, 3) and img.std() > 5
    assert main(["bake-normals", str(tmp_path / "missing.obj"), "-o", str(out)]) == 2

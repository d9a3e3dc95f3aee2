"""`rendergraph compare` and `rendergraph sweep` on toy graphs with known answers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.cli.main import main
from rendergraph.cli.sweep import parse_vary, sweep


def graphs(tmp_path):
    g = Graph("test")
    g.add("src", "toy_source", width=4, height=3)
    g.add("add", "toy_add", {"a": "src.out", "b": "src.out"}, k=0.0)
    g.request("add.out")
    ref = Graph("ref")
    ref.add("src", "toy_source", width=4, height=3)
    ref.add("add", "toy_add", {"a": "src.out", "b": "src.out"}, k=1.0)
    ref.request("add.out")
    g.save(tmp_path / "g.json")
    ref.save(tmp_path / "ref.json")
    return g, ref


def test_parse_vary():
    assert parse_vary("ao.samples=4,8,16") == ("ao", "samples", [4, 8, 16])
    assert parse_vary("b.mode=box,none") == ("b", "mode", ["box", "none"])


def test_sweep_errors_follow_the_parameter(tmp_path):
    g, ref = graphs(tmp_path)
    res = sweep(g, ["add.k=0,0.5,1"], ref, "add.out", repeat=2)
    ramp = np.arange(12.0)
    assert [r["add.k"] for r in res.rows] == [0, 0.5, 1]
    # test - ref = (k - 1) * ramp: RMSE is |k - 1| * rms(ramp), bias (k - 1) * mean(ramp)
    for row in res.rows:
        assert row["rmse"] == pytest.approx(abs(row["add.k"] - 1) * np.sqrt((ramp ** 2).mean()))
        assert row["mean_bias"] == pytest.approx((row["add.k"] - 1) * ramp.mean())
        assert row["timed_nodes"] == "add" and row["ms"] >= 0
    assert "| add.k | ms |" in res.to_markdown()


def test_sweep_cli_writes_tables(tmp_path, capsys):
    graphs(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(tmp_path / "g.json"), "--vary", "add.k=0,1", "--reference", str(tmp_path / "ref.json"),
                 "--compare", "add.out", "--repeat", "1", "-o", str(out)]) == 0
    assert (out / "sweep.csv").read_text().startswith("add.k,ms,n,rmse")
    assert (out / "sweep.md").exists()


def test_compare_cli(tmp_path, capsys):
    g, ref = graphs(tmp_path)
    Executor().run(g, dump_dir=tmp_path / "a")
    Executor().run(ref, dump_dir=tmp_path / "b")
    assert main(["compare", str(tmp_path / "a" / "add.exr"), str(tmp_path / "b" / "add.exr"), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[0]["buffer"] == "out" and rows[0]["mean_bias"] == pytest.approx(-5.5)
    assert main(["compare", str(tmp_path / "a" / "add.exr"), str(tmp_path / "b" / "src.exr")]) == 0
    assert "rmse=0 " in capsys.readouterr().out
    assert main(["compare", str(tmp_path / "a" / "add.exr"), str(tmp_path / "b" / "add.exr"),
                 "--channel", "nope"]) == 2

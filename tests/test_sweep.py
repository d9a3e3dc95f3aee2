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


class CountingExecutor(Executor):
    def __init__(self):
        super().__init__()
        self.runs = 0

    def run(self, *args, **kwargs):
        self.runs += 1
        return super().run(*args, **kwargs)


def test_sweep_says_each_setting_as_it_finishes(tmp_path):
    # Progress per setting as it goes: each line is logged before the next setting's first run.
    g, ref = graphs(tmp_path)
    ex = CountingExecutor()
    logged = []
    sweep(g, ["add.k=0,1"], ref, "add.out", repeat=2, executor=ex, log=lambda m: logged.append((ex.runs, m)))
    assert [runs for runs, _ in logged] == [1, 4, 7]  # reference; then 1 + 2 timed runs per setting
    assert logged[0][1].startswith("reference ") and logged[0][1].endswith(" s")
    assert logged[1][1].startswith("add.k=0: ") and "rmse 6.494" in logged[1][1] and logged[1][1].endswith("(1/2)")
    assert logged[2][1].startswith("add.k=1: ") and "rmse 0," in logged[2][1] and logged[2][1].endswith("(2/2)")


def test_sweep_draws_the_setting_and_the_node_on_a_terminal(tmp_path):
    from test_progress import Clock, FakeTerminal

    from rendergraph.progress import CLEAR, StatusLine

    g, ref = graphs(tmp_path)
    term = FakeTerminal()
    with StatusLine(term, clock=Clock(), tick=None, min_interval=0.0, width=200) as line:
        sweep(g, ["add.k=0,1"], ref, "add.out", repeat=1, status=line)
    frames = term.frames()
    assert "sweep: reference | [1/2] src (toy_source) ..." in frames
    assert "sweep 1/2 add.k=0 | [2/2] add (toy_add) ..." in frames
    assert "sweep 2/2 add.k=1 | [2/2] add (toy_add) ..." in frames
    assert any(f.startswith("add.k=0: ") and f.endswith("(1/2)\n") for f in frames)  # kept above the line
    assert term.getvalue().endswith(CLEAR)


def test_sweep_cli_prints_settings_to_stderr_and_nothing_with_q(tmp_path, capsys):
    graphs(tmp_path)
    argv = ["sweep", str(tmp_path / "g.json"), "--vary", "add.k=0,1", "--reference", str(tmp_path / "ref.json"),
            "--compare", "add.out", "--repeat", "1", "-o", str(tmp_path / "out")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "\x1b[K" not in err  # not a terminal: no status line
    assert [line.split(":")[0] for line in err.splitlines()][:3] == ["reference " + str(tmp_path / "ref.json"),
                                                                     "add.k=0", "add.k=1"]
    assert main([*argv, "-q"]) == 0
    assert "add.k" not in capsys.readouterr().err

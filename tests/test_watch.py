"""Watch mode: the polling loop on a fake file system and a fake clock (every case exact and
instant), then ``rendergraph run --watch`` for real on a scene with a mesh file, bounded in
time."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

import rendergraph.cli.watch as watch_module
from rendergraph.cli.main import main
from rendergraph.cli.watch import changed_files, snapshot, watch
from rendergraph.errors import SceneError

ROOT = Path(__file__).parent.parent


class FakeFiles:
    """A file system of stamps, a clock, and a ``sleep`` that plays a script: ``script[k]``
    runs at the k-th poll (edits, or raising KeyboardInterrupt)."""

    def __init__(self, files: dict[str, int], script: dict[int, object]):
        self.version = {os.path.abspath(p): v for p, v in files.items()}
        self.script = script
        self.t = 0.0
        self.polls = 0

    def stat(self, path):
        if path not in self.version:
            raise FileNotFoundError(path)
        return SimpleNamespace(st_mtime_ns=self.version[path], st_size=10)

    def clock(self):
        return self.t

    def sleep(self, seconds):
        self.t += seconds
        self.polls += 1
        action = self.script.get(self.polls)
        if action is not None:
            action()
        if self.polls > 100:
            raise AssertionError("the loop ran away")

    def edit(self, *paths):
        def do():
            for p in paths:
                self.version[os.path.abspath(p)] = self.version.get(os.path.abspath(p), 0) + 1
        return do

    def delete(self, path):
        return lambda: self.version.pop(os.path.abspath(path))


def stop():
    raise KeyboardInterrupt


def run_loop(fs: FakeFiles, run_once, **kw):
    said, errors = [], []
    status = watch(run_once, on_error=errors.append, say=said.append, interval=1.0, stat=fs.stat, clock=fs.clock,
                   sleep=fs.sleep, **kw)
    return status, said, errors


def test_an_edit_runs_again_once_and_ctrl_c_exits_0():
    fs = FakeFiles({"g.json": 1, "scene.json": 1}, {})
    fs.script = {3: fs.edit("scene.json"), 8: stop}
    runs = []

    def once(files):
        runs.append(fs.polls)
        files.add("scene.json")
        return ["g.json"]

    status, said, errors = run_loop(fs, once)
    assert status == 0 and errors == []
    # Edited at poll 3; seen at poll 3, unchanged at poll 4: one run then.
    assert runs == [0, 4]
    assert said[1] == "changed: scene.json; running again" and said[-1] == "stopped watching"
    assert said[0] == said[2] == "watching 2 file(s) for changes; Ctrl-C to stop"


def test_a_file_written_repeatedly_runs_once_after_it_settles():
    fs = FakeFiles({"mesh.obj": 1}, {})
    fs.script = {k: fs.edit("mesh.obj") for k in range(2, 9)} | {15: stop}
    runs = []
    status, _, _ = run_loop(fs, lambda files: (runs.append(fs.polls), files.add("mesh.obj")))
    assert status == 0 and runs == [0, 9]  # edits at polls 2..8; stable at 9


def test_settle_waits_longer_than_one_poll_when_asked():
    fs = FakeFiles({"a": 1}, {})
    fs.script = {2: fs.edit("a"), 12: stop}
    runs = []
    run_loop(fs, lambda files: (runs.append(fs.polls), files.add("a")), settle=3.0)
    assert runs == [0, 5]  # changed at 2 (t = 2), unchanged until t >= 5


def test_an_edit_during_a_run_is_not_missed():
    fs = FakeFiles({"a": 1}, {})
    fs.script = {10: stop}
    runs = []

    def once(files):
        runs.append(fs.polls)
        files.add("a")
        if len(runs) == 1:
            fs.edit("a")()  # saved again while the first run was reading it

    run_loop(fs, once)
    assert runs == [0, 2]


def test_errors_are_shown_and_the_loop_keeps_watching_what_the_error_names():
    # The first run fails on a broken scene file that no successful run has read yet: the
    # error names it, so it is watched, and fixing it starts the next run.
    fs = FakeFiles({"g.json": 1, "scene.json": 1, "other": 1}, {})
    fs.script = {2: fs.edit("other"), 4: fs.edit("scene.json"), 8: stop}
    runs = []

    def once(files):
        runs.append(fs.polls)
        files.add("g.json")
        if len(runs) == 1:
            raise SceneError("unknown key 'positon'", file=os.path.abspath("scene.json"))
        files.add("scene.json")

    status, said, errors = run_loop(fs, once)
    assert status == 0 and runs == [0, 5]  # "other" is not watched: its edit at poll 2 runs nothing
    assert [type(e) for e in errors] == [SceneError]
    assert said[0] == "watching 2 file(s) for changes; Ctrl-C to stop"


def test_the_files_of_a_run_that_failed_half_way_are_watched_with_the_last_runs():
    fs = FakeFiles({"g.json": 1, "mesh.obj": 1, "tex.png": 1}, {})
    fs.script = {2: fs.edit("tex.png"), 5: fs.edit("mesh.obj"), 8: fs.edit("tex.png"), 12: stop}
    runs = []

    def once(files):
        runs.append(fs.polls)
        files.update(["g.json", "mesh.obj"])
        if len(runs) == 1:
            files.add("tex.png")  # the first run reads the texture too
        if len(runs) == 2:
            raise RuntimeError("a pass failed after the scene loaded")  # no exception names a file

    status, _, errors = run_loop(fs, once)
    # tex.png edited (run 2 fails); mesh.obj edited (run 3 succeeds, without the texture);
    # tex.png is no longer read, so its last edit runs nothing.
    assert runs == [0, 3, 6] and len(errors) == 1


def test_deleting_and_restoring_a_file_each_count_as_changes():
    fs = FakeFiles({"a": 1}, {})
    fs.script = {2: fs.delete("a"), 5: fs.edit("a"), 9: stop}
    runs = []
    run_loop(fs, lambda files: (runs.append(fs.polls), files.add("a")))
    assert runs == [0, 3, 6]


def test_ctrl_c_during_a_run_exits_0():
    fs = FakeFiles({"a": 1}, {})
    fs.script = {2: fs.edit("a")}
    calls = []

    def once(files):
        calls.append(1)
        files.add("a")
        if len(calls) == 2:
            raise KeyboardInterrupt

    status, said, _ = run_loop(fs, once)
    assert status == 0 and said[-1] == "stopped watching"


def test_snapshots_and_changes_on_real_files(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("x")
    before = snapshot([str(a), str(b)])
    assert before[str(b)] is None and before[str(a)][1] == 1
    a.write_text("xy")
    b.write_text("new")
    assert changed_files(before, snapshot([str(a), str(b)])) == [str(a), str(b)]


# -- the command line, for real ------------------------------------------------------------


CUBE = """v -1 0 -1
v 1 0 -1
v 1 0 1
v -1 0 1
v 0 1.5 0
f 1 2 5
f 2 3 5
f 3 4 5
f 4 1 5
"""


def test_run_watch_reruns_what_an_edit_changed_and_keeps_the_report_current(tmp_path, monkeypatch, capsys):
    """A scene file with an OBJ mesh; --watch runs, then the test edits: the graph file
    (touched, same content: everything comes from the cache), the mesh (the scene and
    everything downstream run), the scene file broken (the error is shown, watching goes
    on), and mended (it runs again).  The test drives the loop from its sleep, with a real
    clock and files and a 20 ms poll, and gives up after 120 s."""
    (tmp_path / "pyramid.obj").write_text(CUBE)
    scene = {"format": "rendergraph.scene", "version": 1,
             "camera": {"position": [3, 3, 5], "target": [0, 0.5, 0], "fov_y": 40, "near": 0.5, "far": 30,
                        "resolution": [32, 24]},
             "lights": [{"type": "directional", "direction": [0.5, -1, -0.2]}],
             "objects": [{"name": "p", "mesh": "pyramid.obj"}]}
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps(scene))
    graph = tmp_path / "phong.json"
    shutil.copy(ROOT / "graphs" / "phong.json", graph)
    report = tmp_path / "run.json"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(watch_module, "INTERVAL", 0.02)

    reports: list[dict] = []
    errors: list[str] = []
    deadline = time.monotonic() + 120
    state = {"mtime": None, "acted": 0}

    def step(seconds):
        time.sleep(seconds)
        if time.monotonic() > deadline:
            raise KeyboardInterrupt
        err = capsys.readouterr().err
        errors.extend(line for line in err.splitlines() if line.startswith("rendergraph: error:"))
        mtime = report.stat().st_mtime_ns if report.exists() else None
        if mtime != state["mtime"]:
            state["mtime"] = mtime
            reports.append(json.loads(report.read_text()))
        phase = len(reports) + len(errors)  # runs seen so far: each wrote the report or an error
        if phase == state["acted"]:
            return  # waiting for the run that the last edit started
        state["acted"] = phase
        if phase == 1:
            later = time.time_ns() + 10_000_000
            os.utime(graph, ns=(later, later))  # touched: same content
        elif phase == 2:
            (tmp_path / "pyramid.obj").write_text(CUBE.replace("v 0 1.5 0", "v 0 2.5 0"))
        elif phase == 3:
            scene_file.write_text(json.dumps(scene)[:-5])  # cut short
        elif phase == 4:
            scene_file.write_text(json.dumps(scene))
        elif phase == 5:
            raise KeyboardInterrupt

    monkeypatch.setattr(watch_module, "_sleep", step)
    assert main(["run", str(graph), "--scene", "scene.json", "--watch", "--report", str(report), "-o", "x.png"]) == 0
    assert len(reports) == 4 and len(errors) == 1, (reports, errors)
    status = [{n["node"]: n["status"] for n in r["nodes"]} for r in reports]
    assert set(status[0].values()) == {"ran"}
    assert set(status[1].values()) == {"cached"}  # the same executor: nothing changed, nothing ran
    assert status[2]["scene"] == "ran" and status[2]["gb"] == "ran"
    assert set(status[3].values()) == {"cached"}  # mended back to the content the cache holds
    scene_node = next(n for n in reports[0]["nodes"] if n["node"] == "scene")
    assert [Path(f).name for f in scene_node["files"]] == ["scene.json", "pyramid.obj"]
    assert "scene.json" in errors[0]
    assert (tmp_path / "x.png").exists()


def test_run_watch_rewrites_an_html_report_each_run(tmp_path, monkeypatch):
    graph = tmp_path / "phong.json"
    shutil.copy(ROOT / "graphs" / "phong.json", graph)
    report = tmp_path / "run.html"
    monkeypatch.setattr(watch_module, "INTERVAL", 0.02)
    seen: list[int] = []
    deadline = time.monotonic() + 120

    def step(seconds):
        time.sleep(seconds)
        mtime = report.stat().st_mtime_ns if report.exists() else None
        if time.monotonic() > deadline or len(seen) == 2:
            raise KeyboardInterrupt
        if mtime is not None and mtime not in seen:
            seen.append(mtime)
            if len(seen) == 1:
                later = time.time_ns() + 10_000_000
                os.utime(graph, ns=(later, later))

    monkeypatch.setattr(watch_module, "_sleep", step)
    assert main(["run", str(graph), "--set", "scene.width=32", "--set", "scene.height=32", "--watch", "-q",
                 "--report", str(report)]) == 0
    assert len(seen) == 2 and report.read_text().lstrip().lower().startswith("<!doctype html")


def test_sources_list_the_files_they_read_for_the_watch(tmp_path):
    # The scene node lists the scene file and its meshes; an exr source its dump.
    from toypasses import chain_graph

    from rendergraph import Executor, Graph

    (tmp_path / "pyramid.obj").write_text(CUBE)
    (tmp_path / "scene.json").write_text(json.dumps({"format": "rendergraph.scene", "version": 1,
                                                     "objects": [{"name": "p", "mesh": "pyramid.obj"}]}))
    g = Graph()
    g.add("scene", "scene", path=str(tmp_path / "scene.json"), width=8, height=8)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.request("gb.mask")
    result = Executor().run(g)
    assert [Path(f).name for f in result.files_read()] == ["scene.json", "pyramid.obj"]
    Executor().run(chain_graph(1), dump_dir=tmp_path / "d")
    replay = Graph()
    replay.add("rec", "exr", path=str(tmp_path / "d" / "src.exr"))
    replay.request("rec.out")
    again = Executor().run(replay)
    assert again.files_read() == [str(tmp_path / "d" / "src.exr")]
    assert next(n for n in again.report()["nodes"] if n["node"] == "rec")["files"] == again.files_read()

"""``JOBS.json`` (``rendergraph.jobfile``) and ``rendergraph batch``: expansion, strict parsing
with messages that name the job and the key, and a batch whose bad job fails alone."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph.cli.main import main
from rendergraph.jobfile import JobFileError, load_jobs, parse_jobs

TINY = {"scene.width": 24, "scene.height": 20}


def jobs_file(tmp_path: Path, data) -> Path:
    p = tmp_path / "jobs.json"
    p.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return p


def test_a_grid_and_a_scene_list_expand_in_order_with_placeholders(tmp_path):
    p = jobs_file(tmp_path, {
        "format": "rendergraph.batch", "version": 1,
        "defaults": {"graph": "builtin:ssao", "set": TINY},
        "jobs": [
            {"name": "plain", "out": "out/plain.png"},
            {"vary": {"ao.samples": [4, 16], "ao.radius": [0.3, 0.6]}, "outputs": ["ao_blur.ao"],
             "out": {"ao_blur.ao": "out/ao_{ao.samples}_{ao.radius}.exr"}},
            {"graph": "builtin:toon", "scene": ["builtin:teapot", "scenes/none.json"], "name": "toon {scene} #{index}"},
        ]})
    jobs = load_jobs(p)
    assert [fj.job.label for fj in jobs] == [
        "plain", "ssao ao.samples=4 ao.radius=0.3", "ssao ao.samples=4 ao.radius=0.6",
        "ssao ao.samples=16 ao.radius=0.3", "ssao ao.samples=16 ao.radius=0.6", "toon teapot #5", "toon none #6"]
    assert jobs[0].out == {"ao_blur.ao": tmp_path / "out" / "plain.png"}  # the graph's first output
    assert jobs[2].out == {"ao_blur.ao": tmp_path / "out" / "ao_4_0.6.exr"}
    # The defaults' settings first, the varied ones after: the job's own win.
    assert jobs[2].job.overrides == ("scene.width=24", "scene.height=20", "ao.samples=4", "ao.radius=0.6")
    assert jobs[2].job.outputs == ("ao_blur.ao",)
    # Scene paths are the file's folder's; builtins stay as they are.
    assert jobs[5].job.scene == "builtin:teapot" and jobs[6].job.scene == str(tmp_path / "scenes/none.json")
    assert jobs[1].job.graph is jobs[4].job.graph  # one graph loaded once for its jobs


@pytest.mark.parametrize("data, message", [
    ({"jobs": [{"graph": "builtin:ssao"}]}, "missing 'version'; add \"version\": 1"),
    ({"version": 2, "jobs": [{"graph": "builtin:ssao"}]}, "jobs file version 2 is not supported"),
    ({"version": True, "jobs": [{"graph": "builtin:ssao"}]}, "jobs file version True is not supported"),
    ({"format": "rendergraph.graph", "version": 1, "jobs": []}, "'format' is 'rendergraph.graph'"),
    ({"version": 1, "jobs": []}, "'jobs' must be a non-empty list"),
    ({"version": 1, "job": []}, "unknown key 'job' in the jobs file; did you mean 'jobs'?"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "sett": {}}]}, "unknown key 'sett' in jobs[0]; did you mean 'set'?"),
    ({"version": 1, "jobs": [{"out": "a.png"}]}, "jobs[0] names no graph"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "set": ["ao.samples=4"]}]},
     "jobs[0]: 'set' must be an object of \"node.param\": value, got a list"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "set": {"samples": 4}}]},
     "jobs[0]: 'set': 'samples' is not \"node.param\""),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "vary": {"ao.samples": 4}}]},
     "jobs[0]: 'vary' of 'ao.samples' must be a non-empty list of values, got a number"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "out": "a.jpg"}]}, "cannot write 'ao_blur.ao' as .jpg"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "out": "{nam}.png"}]},
     "jobs[0]: 'out': no placeholder {nam} for this job; did you mean {name}?"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "name": "a"}, {"graph": "builtin:gtao", "name": "a"}]},
     "two jobs are named 'a' (jobs 0 and 1 once expanded)"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "vary": {"ao.samples": [4, 8]}, "out": "same.png"}]},
     "both write"),
    ({"version": 1, "jobs": [{"graph": "builtin:ssao", "outputs": "ao.ao"}]},
     "jobs[0]: 'outputs' must be a non-empty list of \"node.port\" strings"),
    ('{"version": 1, "version": 1, "jobs": []}', "key 'version' appears twice in one JSON object"),
    ('{"version": 1, "jobs": [{"graph": "builtin:ssao", "set": {"ao.radius": NaN}}]}', "NaN is not a JSON number"),
])
def test_malformed_jobs_files_stop_before_anything_runs(tmp_path, data, message):
    with pytest.raises(JobFileError) as info:
        load_jobs(jobs_file(tmp_path, data))
    assert message in str(info.value) and str(tmp_path / "jobs.json") in str(info.value)


def test_a_missing_jobs_file_is_a_file_not_found_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such jobs file"):
        load_jobs(tmp_path / "nope.json")


def test_a_graph_that_cannot_be_loaded_fails_its_jobs_only():
    jobs = parse_jobs(json.dumps({"version": 1, "jobs": [{"graph": "missing.json"}, {"graph": "builtin:ssao"}]}))
    assert jobs[0].error is not None and "missing.json" in str(jobs[0].error) and jobs[1].error is None


def test_batch_cli_writes_each_jobs_files_and_lists_every_failure(tmp_path, capsys):
    p = jobs_file(tmp_path, {"version": 1, "defaults": {"graph": "builtin:deferred", "set": TINY}, "jobs": [
        {"name": "teapot", "out": "out/{name}.png"},
        {"name": "linear", "out": "out/{name}.exr"},
        {"name": "bad", "set": {"ao.steps": -3}, "out": "out/bad.png"},
        {"name": "no graph", "graph": "nowhere.json", "out": "out/x.png"},
        {"name": "ao", "graph": "builtin:gtao", "outputs": ["ao_blur.ao"], "out": "out/ao.png"},
    ]})
    assert main(["batch", str(p)]) == 2
    err = capsys.readouterr().err
    assert Image.open(tmp_path / "out" / "teapot.png").size == (24, 20)
    assert (tmp_path / "out" / "linear.exr").is_file() and (tmp_path / "out" / "ao.png").is_file()
    assert not (tmp_path / "out" / "bad.png").exists()
    assert "teapot (1/5): 8 ran in " in err and "-> " + str(tmp_path / "out" / "teapot.png") in err
    assert f"{p}: 3 of 5 jobs done, 2 failed in " in err
    assert "rendergraph: error: 2 of 5 jobs failed (the others finished):\n  bad: " in err
    assert "parameter 'steps'" in err and "\n  no graph: " in err and "nowhere.json" in err
    # Again: every job's outputs come from the cache of the first run, when it has one.
    cache = tmp_path / "cache"
    p.write_text(p.read_text().replace('"name": "bad", "set": {"ao.steps": -3}', '"name": "bad"')
                 .replace('"graph": "nowhere.json", ', ""))
    assert main(["batch", str(p), "--cache", str(cache), "-q"]) == 0
    first = np.asarray(Image.open(tmp_path / "out" / "teapot.png"))
    assert main(["batch", str(p), "--cache", str(cache)]) == 0
    err = capsys.readouterr().err
    assert err.count(" cached in ") == 5 and " ran" not in err.replace(" ran in", "")
    assert np.array_equal(np.asarray(Image.open(tmp_path / "out" / "teapot.png")), first)


def test_batch_cli_on_two_workers(tmp_path, capsys):
    pytest.importorskip("distributed")
    p = jobs_file(tmp_path, {"version": 1, "defaults": {"graph": "builtin:gtao", "set": TINY,
                                                        "outputs": ["ao_blur.ao"]},
                             "jobs": [{"vary": {"ao.steps": [2, 4, 8]}, "out": "out/ao_{ao.steps}.png"}]})
    assert main(["batch", str(p), "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert "rendergraph: running on 2 workers on a local cluster (1 numba thread each)" in err
    if importlib.util.find_spec("bokeh") is not None:  # the dashboard is up: the first line links it
        assert re.search(r"\(1 numba thread each\); dashboard http://127\.0\.0\.1:\d+/status\n", err), err
    else:  # the scheduler serves no dashboard without bokeh: no link to a page that is not there
        assert "dashboard" not in err
    assert sorted(q.name for q in (tmp_path / "out").iterdir()) == ["ao_2.png", "ao_4.png", "ao_8.png"]
    assert err.count(" on tcp://127.0.0.1:") == 3


def test_render_frames_on_two_workers_equal_in_process(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.chdir(tmp_path)
    assert main(["render", "builtin:teapot", "--frames", "3", "--size", "24x20", "-o", "here.gif", "-q"]) == 0
    assert main(["render", "builtin:teapot", "--frames", "3", "--size", "24x20", "-o", "there.gif",
                 "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert err.count(" on tcp://127.0.0.1:") == 3 and "wrote there.gif (3 frames)" in err
    for i in range(3):
        assert np.array_equal(np.asarray(Image.open(f"here_{i:03d}.png")), np.asarray(Image.open(f"there_{i:03d}.png")))


def test_render_workers_need_frames(tmp_path, capsys):
    assert main(["render", "builtin:teapot", "--workers", "2", "-o", str(tmp_path / "a.png")]) == 2
    assert "--workers runs the frames of a turntable on worker processes, and there is one frame" in \
        capsys.readouterr().err

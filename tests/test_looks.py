"""The shipped graphs as package data: ``builtin:NAME``, ``rendergraph looks``, and an install
outside the checkout that has them (and the files the textured look reads)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import rendergraph.looks as looks_module
from rendergraph import Executor, Graph
from rendergraph.cli.main import main
from rendergraph.errors import GraphError
from rendergraph.looks import LOOKS_DIR, LookNotFound, look_path, looks
from rendergraph.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent


def test_graphs_in_the_checkout_are_the_package_data():
    # One copy of each file: graphs/ is a link to the package's folder, so the README's
    # graphs/phong.json and builtin:phong are the same file.
    assert (ROOT / "graphs").resolve() == LOOKS_DIR
    assert LOOKS_DIR == ROOT / "rendergraph" / "looks"
    assert {p.name for p in (ROOT / "graphs").glob("*.json")} == {p.name for p in LOOKS_DIR.glob("*.json")}


def test_every_look_has_a_description_and_loads_by_name():
    names = [look.name for look in looks()]
    assert {"deferred", "phong", "toon", "halftone", "line_art", "wireframe", "textured", "gtao"} <= set(names)
    for look in looks():
        assert look.description and look.summary and "\n" not in look.summary
        g = Graph.load(f"builtin:{look.name}")
        assert Path(g.source) == look.path and g.description == look.description


def test_summary_is_the_first_sentence_not_cut_at_an_abbreviation():
    deferred = next(look for look in looks() if look.name == "deferred")
    assert deferred.summary.startswith("The seed report's headline look (Fig. 4.2): Blinn-Phong")


def test_unknown_look_names_the_nearest():
    with pytest.raises(LookNotFound, match=r"no shipped graph named 'defered'; did you mean 'builtin:deferred'\?"):
        Graph.load("builtin:defered")
    with pytest.raises(GraphError):
        look_path("builtin:../pyproject")  # names are file stems, never paths
    assert isinstance(LookNotFound("x"), FileNotFoundError)


def test_looks_command_lists_names_and_summaries(capsys):
    assert main(["looks"]) == 0
    out = capsys.readouterr().out
    for look in looks():
        assert f"{look.name} " in out and look.summary in out


def test_run_builtin_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "builtin:phong", "-o", "p.png", "--set", "scene.width=32", "--set", "scene.height=24",
                 "-q"]) == 0
    assert Image.open(tmp_path / "p.png").size == (32, 24)


def test_textured_look_reads_its_scene_from_the_package(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    g = Graph.load("builtin:textured")
    assert g.scene == "scenes/textured.json"  # relative to the graph file, inside the package
    r = Executor().run(g, overrides=["scene.width=48", "scene.height=36"])
    assert r["tm.image"].shape == (36, 48, 3)
    scene = load_scene(LOOKS_DIR / g.scene)
    assert any(m.has_textures for m in scene.materials)
    assert all(Path(f).resolve().is_relative_to(LOOKS_DIR) for f, _ in scene.source_files)


# -- an install outside the checkout --------------------------------------------------------------


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """rendergraph built from this checkout and installed into a private folder (offline, no
    dependencies: the test's own environment provides them), as ``pip install .`` would."""
    build = tmp_path_factory.mktemp("build")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, build / name)
    shutil.copytree(ROOT / "rendergraph", build / "rendergraph", ignore=shutil.ignore_patterns("__pycache__"))
    site = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-build-isolation", "--no-deps",
                           "--no-index", "--target", str(site), str(build)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"could not install rendergraph:\n{proc.stdout}\n{proc.stderr}")
    return site


def _installed_python(site: Path, cwd: Path, code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(site))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=cwd)


def test_install_has_every_look_and_the_textured_scene(installed, tmp_path):
    data = installed / "rendergraph" / "looks"
    assert sorted(p.name for p in data.glob("*.json")) == sorted(p.name for p in LOOKS_DIR.glob("*.json"))
    for rel in ("scenes/textured.json", "scenes/textured/textured.gltf", "scenes/textured/textured.bin",
                "scenes/textured/brick_basecolor.png", "scenes/textured/tiles_normal.png"):
        assert (data / rel).is_file(), rel
    # From a folder that is not the checkout, the installed copy (not this one) loads them all,
    # and the textured look's scene -- a glTF with textures -- loads from the install.
    code = ("import json, rendergraph\n"
            "from rendergraph import Graph\n"
            "from rendergraph.looks import looks\n"
            "from rendergraph.scene import load_scene\n"
            "g = Graph.load('builtin:textured')\n"
            "s = load_scene(str(__import__('pathlib').Path(g.source).parent / g.scene))\n"
            "print(json.dumps({'package': rendergraph.__file__, 'looks': [l.name for l in looks()],\n"
            "                  'files': [p for p, _ in s.source_files], 'textured': any(m.has_textures for m in "
            "s.materials)}))\n")
    proc = _installed_python(installed, tmp_path, code)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert Path(got["package"]).is_relative_to(installed)
    assert set(got["looks"]) == {look.name for look in looks()}
    assert got["textured"] and all(Path(f).is_relative_to(installed) for f in got["files"])
    listed = subprocess.run([sys.executable, "-m", "rendergraph", "looks"], capture_output=True, text=True,
                            cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(installed)))
    assert listed.returncode == 0 and "deferred" in listed.stdout


def _box_models(folder: Path) -> None:
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 1.5, 0.8))
    (folder / "MODEL.glb").write_bytes(box.export(file_type="glb"))
    (folder / "MODEL.obj").write_text(box.export(file_type="obj"))


def test_the_issue_commands_against_the_installed_looks(installed, tmp_path, monkeypatch):
    # The three commands of issue 13's "done when", in this process (the kernels are compiled
    # already) but reading every look from the install, from a folder outside the checkout.
    monkeypatch.setattr(looks_module, "LOOKS_DIR", installed / "rendergraph" / "looks")
    monkeypatch.chdir(tmp_path)
    assert look_path("builtin:toon").is_relative_to(installed)
    _box_models(tmp_path)
    assert main(["render", "MODEL.glb", "-o", "x.png", "-q"]) == 0
    assert Image.open("x.png").size == (512, 512)
    assert main(["render", "MODEL.obj", "--look", "toon", "--frames", "8", "--orbit", "360", "-q"]) == 0
    assert sorted(p.name for p in tmp_path.glob("MODEL_*.png")) == [f"MODEL_{i:03d}.png" for i in range(8)]
    with Image.open("MODEL.gif") as gif:
        assert gif.n_frames == 8
    assert main(["run", "builtin:deferred", "-o", "y.png", "-q"]) == 0
    assert np.asarray(Image.open("y.png")).std() > 5


@pytest.mark.skipif(not os.environ.get("RENDERGRAPH_INSTALLED_CLI"),
                    reason="compiles every kernel afresh in the installed copy (about a minute on two cores); "
                           "set RENDERGRAPH_INSTALLED_CLI=1 to run it")
def test_the_issue_commands_in_a_fresh_process_of_the_install(installed, tmp_path):
    _box_models(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(installed), NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    for args in (["render", "MODEL.glb", "-o", "x.png"],
                 ["render", "MODEL.obj", "--look", "toon", "--frames", "8", "--orbit", "360"],
                 ["run", "builtin:deferred", "-o", "y.png"]):
        proc = subprocess.run([sys.executable, "-m", "rendergraph", *args], capture_output=True, text=True,
                              cwd=tmp_path, env=env)
        assert proc.returncode == 0, proc.stderr
    with Image.open(tmp_path / "MODEL.gif") as gif:
        assert gif.n_frames == 8
    assert (tmp_path / "x.png").is_file() and (tmp_path / "y.png").is_file()

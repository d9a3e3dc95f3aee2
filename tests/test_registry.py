"""Pass declarations are checked at class creation; the registry and entry-point plugins."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from rendergraph import BufferSpec, Input, Output, Pass, get_pass, param, register_pass
from rendergraph.errors import PassDefinitionError, RegistryError, UnknownPassError
from rendergraph.registry import BUILTIN_PASSES, all_passes, unregister_pass

S = BufferSpec("float32", 1, "scalar")
ANY = BufferSpec("float32", 1, "any", "any")


def test_run_must_take_the_declared_inputs():
    with pytest.raises(PassDefinitionError, match="lacks argument.*for input.*src"):
        class A(Pass):
            src = Input(ANY)
            out = Output(S)

            def run(self):
                return {}


def test_outputs_must_be_concrete():
    with pytest.raises(PassDefinitionError, match="open spec"):
        class B(Pass):
            out = Output(ANY)

            def run(self):
                return {}


def test_params_must_be_frozen_with_valid_defaults():
    with pytest.raises(PassDefinitionError, match="frozen"):
        class C(Pass):
            out = Output(S)

            @dataclass
            class Params:
                k: int = 1

            def run(self):
                return {}

    with pytest.raises(PassDefinitionError, match="default of parameter 'k' is invalid: must be <= 5"):
        class D(Pass):
            out = Output(S)

            @dataclass(frozen=True)
            class Params:
                k: int = param(9, range=(0, 5))

            def run(self):
                return {}

    with pytest.raises(PassDefinitionError, match="unsupported type"):
        class E(Pass):
            out = Output(S)

            @dataclass(frozen=True)
            class Params:
                k: object = None

            def run(self):
                return {}


def test_sources_must_key_on_what_they_read():
    with pytest.raises(PassDefinitionError, match="cache_token"):
        class G(Pass):
            is_source = True
            out = Output(S)

            def run(self):
                return {}


def test_no_outputs_is_an_error():
    with pytest.raises(PassDefinitionError, match="declares no outputs"):
        class F(Pass):
            def run(self):
                return {}


def test_duplicate_name_names_both_classes():
    @register_pass("toy_dup")
    class First(Pass):
        out = Output(S)

        def run(self):
            return {}

    try:
        with pytest.raises(RegistryError, match=r"taken by .*First; .*Second cannot"):
            @register_pass("toy_dup")
            class Second(Pass):
                out = Output(S)

                def run(self):
                    return {}
    finally:
        unregister_pass("toy_dup")


def test_unknown_name_suggests():
    with pytest.raises(UnknownPassError, match="did you mean 'gbuffer'"):
        get_pass("gbufer")


def test_builtins_load_lazily_and_completely():
    passes = all_passes()
    assert set(BUILTIN_PASSES) <= set(passes)
    for name, cls in passes.items():
        assert cls.name == name


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory):
    """Build and install tests/plugin_example into a private directory (offline)."""
    target = tmp_path_factory.mktemp("site")
    src = Path(__file__).parent / "plugin_example"
    build = tmp_path_factory.mktemp("build")
    import shutil

    shutil.copytree(src, build / "pkg")  # keep build artefacts out of the source tree
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-build-isolation", "--no-deps",
                           "--no-index", "--target", str(target), str(build / "pkg")], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"could not install the example plugin:\n{proc.stdout}\n{proc.stderr}")
    return target


def _cli(site, *args):
    env = dict(os.environ, PYTHONPATH=str(site) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "rendergraph", *args], capture_output=True, text=True, env=env)


def test_entry_point_plugin_is_discovered(plugin_site):
    out = _cli(plugin_site, "passes")
    assert out.returncode == 0, out.stderr
    assert "sepia: Sepia toning" in out.stdout
    detail = _cli(plugin_site, "passes", "sepia")
    assert "amount: float = 1.0  [0.0, 1.0]" in detail.stdout


def test_entry_point_plugin_runs_in_a_graph(plugin_site, tmp_path):
    graph = {"format": "rendergraph.graph", "version": 1,
             "nodes": [{"id": "e", "pass": "exr", "params": {"path": "c.exr"}},
                       {"id": "s", "pass": "sepia", "inputs": {"color": "e.color"}, "params": {"amount": 0.5}}],
             "outputs": ["s.out"]}
    import numpy as np

    from rendergraph.exr import write_exr

    write_exr(tmp_path / "c.exr", {c: np.full((2, 3), 0.5, np.float32) for c in ("R", "G", "B")})
    (tmp_path / "g.json").write_text(json.dumps(graph))
    out = _cli(plugin_site, "run", str(tmp_path / "g.json"), "-o", str(tmp_path / "o.exr"), "-q")
    assert out.returncode == 0, out.stderr
    from rendergraph.exr import read_exr

    im = read_exr(tmp_path / "o.exr")
    expected_r = 0.5 * 0.5 + 0.5 * 0.5 * (0.393 + 0.769 + 0.189)
    assert abs(float(im.channels["R"][0, 0]) - expected_r) < 1e-6

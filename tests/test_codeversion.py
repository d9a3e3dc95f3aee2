"""Code versions follow imports: editing a helper changes the keys of the passes that use it, only."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import rendergraph
from rendergraph import codeversion
from rendergraph.registry import get_pass

ROOT = Path(__file__).resolve().parent.parent


def test_closure_follows_imports_transitively():
    closure = codeversion.module_closure("rendergraph.passes.phong")
    # phong's adapter -> its math -> the shared light packing it calls.
    assert {"rendergraph.passes.phong", "rendergraph.render.phong", "rendergraph.render.lighting"} <= set(closure)
    assert "rendergraph.render.ssao" not in closure
    assert "rendergraph.executor" not in closure  # a pass never imports the executor


def test_closure_reaches_helpers_of_helpers():
    # blur imports nothing from ssao directly any more than it needs; gbuffer reaches the
    # rasterizer's kernels through render.raster.
    closure = codeversion.module_closure("rendergraph.passes.gbuffer")
    assert "rendergraph.render.raster.kernels" in closure
    assert "rendergraph.render.transforms" in closure


def test_version_is_stable_and_distinct():
    phong, ssao = get_pass("phong"), get_pass("ssao")
    assert phong.code_version() == phong.code_version()
    assert phong.code_version() != ssao.code_version()
    assert len(phong.code_version()) == 16


def test_a_pass_defined_outside_any_file_gets_a_class_body_version(tmp_path):
    """``__main__`` of a REPL or notebook, or exec'd code, is in sys.modules with no spec."""
    import types

    from rendergraph import Executor, Graph

    for name, source_file in (("no_file_module", None), ("script_module", tmp_path / "script.py")):
        module = types.ModuleType(name)
        if source_file is not None:
            source_file.write_text("# a script run as __main__\n")
            module.__file__ = str(source_file)
        sys.modules[name] = module
        try:
            code = textwrap.dedent("""
                import numpy as np
                from rendergraph import BufferSpec, Output, Pass

                class Loose(Pass):
                    out = Output(BufferSpec("float32", 1, "scalar"))

                    def run(self):
                        return {"out": np.zeros((1, 1, 1), np.float32)}
            """)
            exec(compile(code, "<cell>", "exec"), module.__dict__)
            cls = module.Loose
            assert cls.__module__ == name
            version = cls.code_version()
            assert len(version) == 16
            if source_file is not None:  # a script's version follows its file
                assert version == codeversion.module_version(name)
            from rendergraph.registry import register_pass, unregister_pass

            register_pass("loose_pass")(cls)
            g = Graph()
            g.add("n", "loose_pass")
            g.request("n.out")
            assert Executor().run(g)["n.out"].shape == (1, 1, 1)
        finally:
            unregister_pass("loose_pass")
            del sys.modules[name]
            codeversion.clear()


def test_source_modules_is_refused():
    import dataclasses

    import pytest

    from rendergraph import Output, Pass
    from rendergraph.buffers import AO
    from rendergraph.errors import PassDefinitionError

    with pytest.raises(PassDefinitionError, match="source_modules is no longer read"):
        class Stale(Pass):  # noqa: F841 - the definition itself must fail
            source_modules = ("rendergraph.render.lighting",)
            ao = Output(AO)

            @dataclasses.dataclass(frozen=True)
            class Params:
                pass

            def run(self):
                return {}


_KEYS_SCRIPT = textwrap.dedent("""
    import json, sys
    from rendergraph import Executor, Graph
    g = Graph.load(sys.argv[1])
    print(json.dumps(Executor().keys(g)))
""")


def _keys(pkg_parent: Path, graph: Path) -> dict[str, str]:
    out = subprocess.run([sys.executable, "-c", _KEYS_SCRIPT, str(graph)], check=True, capture_output=True, text=True,
                         env={"PYTHONPATH": str(pkg_parent), "PATH": "/usr/bin:/bin", "NUMBA_CACHE_DIR": str(pkg_parent / "nb")},
                         cwd=pkg_parent)
    return json.loads(out.stdout)


def test_editing_a_helper_changes_only_its_users_keys(tmp_path):
    """Rule: a pass's key covers every module it imports, transitively, and nothing else.

    In a copy of the package, append a comment to render/lighting.py (the light packing that
    phong calls through render/phong.py): phong's key and its consumer's (tonemap) change;
    the G-buffer, SSAO, blur and shadow nodes keep theirs.
    """
    src = Path(rendergraph.__file__).resolve().parent
    shutil.copytree(src, tmp_path / "rendergraph", ignore=shutil.ignore_patterns("__pycache__"))
    graph = ROOT / "graphs" / "deferred.json"
    before = _keys(tmp_path, graph)
    helper = tmp_path / "rendergraph" / "render" / "lighting.py"
    helper.write_text(helper.read_text() + "\n# an edit to a helper\n")
    after = _keys(tmp_path, graph)
    changed = {n for n in before if before[n] != after[n]}
    assert changed == {"lit", "tm"}, changed

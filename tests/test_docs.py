"""Code in the docs runs.

* docs/writing-a-pass.md and docs/testing.md: every ```python block, in order, in one
  namespace; then every ``test_*`` function those blocks define is called.
* docs/graph-format.md: every ```python block, in order, in a temporary directory (the
  Python API section builds and runs a graph, then a custom run observer on it).
* docs/testing.md also shows a user's project: a ```python block whose first line is a
  comment naming a file (``# tests/test_x.py``) is written there, and its ```sh blocks are
  run line by line in that project (``rendergraph ...`` through the CLI, ``pytest ...``
  through pytester), so the dump-and-golden walk-through is true end to end.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

from rendergraph.registry import unregister_pass

ROOT = Path(__file__).parent.parent
DOCS = ROOT / "docs"
FILE_BLOCK = re.compile(r"# (\S+\.py)\n")


def blocks(doc: str) -> list[tuple[str, str]]:
    """``(language, code)`` of every fenced block of ``docs/<doc>``, in order."""
    return re.findall(r"```(\w+)\n(.*?)```", (DOCS / doc).read_text(), flags=re.S)


def run_python_blocks(doc: str, codes: list[str]) -> None:
    module = types.ModuleType(f"docs_{Path(doc).stem.replace('-', '_')}")  # dataclasses look it up
    sys.modules[module.__name__] = module
    namespace = module.__dict__
    try:
        for code in codes:
            exec(compile(code, f"docs/{doc}", "exec"), namespace)  # noqa: S102 - our own docs
        tests = [f for name, f in namespace.items() if name.startswith("test_") and callable(f)]
        for test in tests:
            test()
    finally:
        del sys.modules[module.__name__]


def test_writing_a_pass_examples_run():
    codes = [code for lang, code in blocks("writing-a-pass.md") if lang == "python"]
    assert len(codes) >= 5
    try:
        run_python_blocks("writing-a-pass.md", codes)
    finally:
        unregister_pass("docs_fog")
        unregister_pass("docs_sky")


def test_testing_examples_run():
    codes = [code for lang, code in blocks("testing.md") if lang == "python" and not FILE_BLOCK.match(code)]
    assert len(codes) >= 2
    try:
        run_python_blocks("testing.md", codes)
    finally:
        unregister_pass("docs_rim")


def test_testing_walkthrough_runs_in_a_users_project(pytester, monkeypatch):
    """docs/testing.md's dump-then-golden steps, in a fresh project that has only graphs/deferred.json."""
    (pytester.path / "graphs").mkdir()
    shutil.copy(ROOT / "graphs" / "deferred.json", pytester.path / "graphs")
    monkeypatch.chdir(pytester.path)
    found = blocks("testing.md")
    start = next(i for i, (lang, code) in enumerate(found) if "--dump" in code and lang == "sh")
    steps = found[start:]
    files = [code for lang, code in steps if lang == "python" and FILE_BLOCK.match(code)]
    assert files, "the walk-through has no test file"
    pytest_runs = 0
    for lang, code in steps:
        if lang == "python" and FILE_BLOCK.match(code):
            path = pytester.path / FILE_BLOCK.match(code).group(1)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(code)
        elif lang == "sh":
            for line in code.replace("\\\n", " ").splitlines():
                argv = shlex.split(line, comments=True)
                if not argv:
                    continue
                # Both in subprocesses: the pytester fixture restores sys.modules when the test
                # ends, and numba modules first imported in between would be imported a second
                # time by later tests (numba then fails with "cannot augment Function(eq)").
                if argv[0] == "rendergraph":
                    done = subprocess.run([sys.executable, "-m", "rendergraph", *argv[1:], "-q"], cwd=pytester.path,
                                          capture_output=True, text=True)
                    assert done.returncode == 0, f"{line}\n{done.stderr}"
                elif argv[0] == "pytest":
                    result = pytester.runpytest_subprocess(*argv[1:])
                    assert result.ret == 0, f"{line}\n{result.stdout.str()}"
                    result.assert_outcomes(passed=1)
                    pytest_runs += 1
                else:
                    pytest.fail(f"docs/testing.md: the walk-through runs {argv[0]!r}, which this test cannot")
    assert pytest_runs == 2
    reference = pytester.path / "tests" / "golden" / "deferred_ao.ao.exr"
    assert reference.exists() and reference.stat().st_size < 4096
    assert (pytester.path / "tests" / "data" / "deferred" / "gb.exr").exists()


def test_graph_format_examples_run(tmp_path, monkeypatch):
    codes = [code for lang, code in blocks("graph-format.md") if lang == "python"]
    assert len(codes) >= 2 and any("RunObserver" in code for code in codes)
    monkeypatch.chdir(tmp_path)  # the first block saves my_graph.json
    namespace: dict = {"__name__": "docs_graph_format"}
    for code in codes:
        exec(compile(code, "docs/graph-format.md", "exec"), namespace)  # noqa: S102 - our own docs
    assert (tmp_path / "my_graph.json").is_file()
    assert set(namespace["timings"].seconds) == {"scene", "gb", "lit", "tm"}

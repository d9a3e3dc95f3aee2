"""Code in the docs runs.

* **Every fenced ``python`` block** of ``README.md`` and of every page in ``docs/`` runs, in
  order, in one namespace per page, in a scratch directory that has the repository's
  ``graphs/`` and ``scenes/``; then every ``test_*`` function the page defines is called, and
  the passes it registered are unregistered.  Exceptions:

  - a block marked as a **fragment** -- the line ``<!-- fragment -->`` just before its opening
    fence -- is not run (a signature, a shape to fill in: docs/testing.md says when to use it);
  - a block whose first line is a comment naming a file (``# tests/test_x.py``) is that file of
    a user's project: docs/testing.md's walk-through below writes it there and runs pytest on it;
  - docs/cache-and-dumps.md's blocks read what its ``sh`` commands write: tests/test_docs_dumps.py
    runs both, in order.

  docs/writing-a-pass.md, docs/testing.md and docs/graph-format.md have tests of their own below,
  which check what their code builds as well.
* docs/testing.md also shows a user's project: its ``sh`` blocks are run line by line in that
  project (``rendergraph ...`` through the CLI, ``pytest ...`` through pytester), so the
  dump-and-golden walk-through is true end to end.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest
from docblocks import FRAGMENT, Block, fenced_blocks

from rendergraph.registry import _registry, unregister_pass

ROOT = Path(__file__).parent.parent
DOCS = ROOT / "docs"
FILE_BLOCK = re.compile(r"# (\S+\.py)\n")
#: Pages whose Python blocks another test runs, with what it needs besides.
DEDICATED = {"cache-and-dumps.md": "tests/test_docs_dumps.py: its blocks read the files its sh commands write"}


def blocks(doc: str) -> list[tuple[str, str]]:
    """``(language, code)`` of every fenced block of ``docs/<doc>`` that is not a fragment."""
    return [(b.lang, b.code) for b in fenced_blocks((DOCS / doc).read_text()) if not b.fragment]


def runnable(path: Path) -> list[Block]:
    """The Python blocks of a page that the docs tests run: not fragments, not files."""
    return [b for b in fenced_blocks(path.read_text())
            if b.lang == "python" and not b.fragment and not FILE_BLOCK.match(b.code)]


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def run_page(path: Path, workdir: Path, monkeypatch: pytest.MonkeyPatch) -> dict:
    """Run a page's runnable blocks as the module docstring says; returns the namespace."""
    for name in ("graphs", "scenes"):
        if not (workdir / name).exists():
            os.symlink(ROOT / name, workdir / name)
    monkeypatch.chdir(workdir)
    module = types.ModuleType(f"docs_{path.stem.replace('-', '_').lower()}")  # dataclasses look it up
    sys.modules[module.__name__] = module
    namespace = module.__dict__
    passes_before = set(_registry)
    where = path.relative_to(ROOT)
    try:
        for block in runnable(path):
            # Line numbers in a traceback are the page's own.
            code = "\n" * block.line + block.code
            exec(compile(code, str(where), "exec"), namespace)  # noqa: S102 - our own docs
        for name, f in list(namespace.items()):
            if name.startswith("test_") and callable(f):
                f()
    finally:
        del sys.modules[module.__name__]
        for name in set(_registry) - passes_before:  # the page's own, not built-ins it loaded
            if _registry[name].__module__ == module.__name__:
                unregister_pass(name)
    return namespace


OWN_TESTS = {"writing-a-pass.md", "testing.md", "graph-format.md"}
GENERIC = [p for p in pages() if runnable(p) and p.name not in OWN_TESTS | set(DEDICATED)]


@pytest.mark.parametrize("page", GENERIC, ids=[str(p.relative_to(ROOT)) for p in GENERIC])
def test_every_python_block_of_the_page_runs(page, tmp_path, monkeypatch):
    run_page(page, tmp_path, monkeypatch)


def test_every_page_with_python_is_run_by_some_test():
    with_code = {p.name for p in pages() if runnable(p)}
    assert {"README.md", "rasterizer.md", "scenes.md"} <= {p.name for p in GENERIC}
    assert OWN_TESTS | set(DEDICATED) <= with_code  # the special cases still have code to run
    assert with_code == {p.name for p in GENERIC} | OWN_TESTS | set(DEDICATED)


def test_fragments_and_fences_are_read_as_written():
    text = ("Intro.\n\n```python\nx = 1\n```\n\n" + FRAGMENT + "\n\n```python\ndef f(a, b): ...\n```\n"
            "```sh\nrendergraph passes\n```\n")
    assert fenced_blocks(text) == [Block("python", "x = 1\n", 3, False), Block("python", "def f(a, b): ...\n", 9, True),
                                   Block("sh", "rendergraph passes\n", 12, False)]


def test_writing_a_pass_examples_run(tmp_path, monkeypatch):
    assert len(runnable(DOCS / "writing-a-pass.md")) >= 5
    namespace = run_page(DOCS / "writing-a-pass.md", tmp_path, monkeypatch)
    assert "docs_fog" not in _registry and "docs_sky" not in _registry  # registered by the page, then removed
    assert any(name.startswith("test_") for name in namespace)


def test_testing_examples_run(tmp_path, monkeypatch):
    assert len(runnable(DOCS / "testing.md")) >= 2
    namespace = run_page(DOCS / "testing.md", tmp_path, monkeypatch)
    assert sum(name.startswith("test_") for name in namespace) >= 3 and "docs_rim" not in _registry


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
    codes = runnable(DOCS / "graph-format.md")
    assert len(codes) >= 2 and any("RunObserver" in b.code for b in codes)
    namespace = run_page(DOCS / "graph-format.md", tmp_path, monkeypatch)  # the first block saves my_graph.json
    assert (tmp_path / "my_graph.json").is_file()
    assert set(namespace["timings"].seconds) == {"scene", "gb", "lit", "tm"}


def _readme_commands() -> list[list[str]]:
    """The ``rendergraph ...`` lines of README.md's ``sh`` blocks, as argument lists; a
    ``python -c "...export('x.glb')"`` line (making a model) as ``["<python>", "x.glb"]``."""
    out = []
    for block in fenced_blocks((ROOT / "README.md").read_text()):
        if block.lang != "sh" or block.fragment:
            continue
        for line in block.code.replace("\\\n", " ").splitlines():
            words = shlex.split(line.split("&&")[-1], comments=True)
            if words and words[0] == "rendergraph":
                out.append(words[1:])
            elif words[:2] == ["python", "-c"]:
                out += [["<python>", name] for name in re.findall(r"\.export\('([^']+)'\)", words[2])]
    return out


def test_the_readmes_commands_read_only_files_the_repository_has_or_an_earlier_command_writes():
    """Each README command parses, and every file it reads is in the repository or written by
    a command above it (``compare a.exr b.exr`` named files nobody had)."""
    from rendergraph import Graph, compile_graph
    from rendergraph.cli.main import _build_parser
    from rendergraph.looks import look_path

    parser = _build_parser()
    written: set[Path] = set()
    commands = _readme_commands()
    assert len(commands) >= 10

    def need(path: str, what: str, argv: list[str]) -> None:
        if path.startswith("builtin:"):
            look_path(path)  # a shipped graph: installed with the package
            return
        p = Path(path)
        assert (ROOT / p).exists() or p in written, f"rendergraph {' '.join(argv)}: {what} {path} exists nowhere"

    for argv in commands:
        if argv[0] == "<python>":
            written.add(Path(argv[1]))
            continue
        args = parser.parse_args(argv)
        if args.command in ("run", "validate", "show", "sweep"):
            need(args.graph, "graph", argv)
        if args.command == "render":
            need(args.model, "model", argv)
            stem = Path(args.model).stem
            written.add(Path(args.out or f"{stem}{'.gif' if args.frames > 1 else '.png'}"))
        if args.command == "run":
            if args.scene and not args.scene.startswith("builtin:"):
                need(args.scene, "scene", argv)
            graph = args.graph if args.graph.startswith("builtin:") else ROOT / args.graph
            plan = compile_graph(Graph.load(graph), outputs=args.output or None)
            nodes = args.dump_nodes.split(",") if args.dump_nodes else [n.id for n in plan.order]
            if args.dump:
                written |= {Path(args.dump) / f"{n}.exr" for n in nodes}
            written |= {Path(p) for p in (args.out, args.dump_file, args.report) if p}
        elif args.command == "sweep":
            need(args.reference, "reference graph", argv)
            written |= {Path(args.out) / name for name in ("sweep.csv", "sweep.md", "sweep.png")}
        elif args.command == "inspect":
            need(args.file, "EXR", argv)
            if args.png:
                written.add(Path(args.png))
        elif args.command == "compare":
            need(args.test, "EXR", argv)
            need(args.reference, "EXR", argv)
            if args.mask:
                need(args.mask.rpartition(":")[0], "mask EXR", argv)
        elif args.command == "show" and args.out:
            written.add(Path(args.out))

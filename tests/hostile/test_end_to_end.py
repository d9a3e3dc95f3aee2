"""A few hostile inputs through the real ``rendergraph`` command in a fresh process.

The corpus runs in-process for speed; these check what only a real process shows: the exit
status the shell sees, nothing on stderr but the one line, Python's own recursion limit.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from .corpus import TINY_GRAPH, all_cases

CASES = {c.id: c for c in all_cases()}


def rendergraph(*args: object, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rendergraph", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("case_id", ["stl-random-bytes", "obj-utf16-bom", "graph-nested-100000",
                                     "gltf-texture-index-minus-1", "obj-some-degenerate", "exposure-nan"])
def test_in_a_fresh_process(case_id: str, tmp_path: Path) -> None:
    case = CASES[case_id]
    path = case.write(tmp_path)
    (tmp_path / "tiny.json").write_text(json.dumps(TINY_GRAPH))
    if case.kind == "graph":
        proc = rendergraph("run", path, "-o", "out.png", *case.args, cwd=tmp_path)
    else:
        proc = rendergraph("run", "tiny.json", "--scene", path.name, "-o", "out.png", *case.args, cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert "Traceback" not in proc.stderr, proc.stderr
    if case.outcome == "error":
        assert proc.returncode == 2, proc.stderr
        errors = [line for line in lines if ": error: " in line]
        assert len(errors) == 1 and case.named in errors[0], proc.stderr
        if case.kind != "graph" or not case.args:
            assert lines == errors, f"more than the one line on stderr: {proc.stderr}"
    else:
        assert proc.returncode == 0, proc.stderr
        assert sum(line.startswith("rendergraph: warning: ") for line in lines) == (case.outcome == "repaired")


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    path = CASES["stl-random-bytes"].write(tmp_path)
    (tmp_path / "tiny.json").write_text(json.dumps(TINY_GRAPH))
    proc = rendergraph("--debug", "run", "tiny.json", "--scene", path.name, "-o", "out.png", cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr and "rendergraph: error:" in proc.stderr

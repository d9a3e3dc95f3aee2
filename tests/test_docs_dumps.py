"""The worked examples of docs/cache-and-dumps.md run: every ```sh line that calls
``rendergraph`` and every ```python block (but fragments, tests/docblocks.py), in order, in one
scratch directory."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

from docblocks import fenced_blocks

from rendergraph.cli.main import main

ROOT = Path(__file__).parent.parent
DOC = ROOT / "docs" / "cache-and-dumps.md"


def test_cache_and_dumps_examples_run(tmp_path, capsys, monkeypatch):
    blocks = [(b.lang, b.code) for b in fenced_blocks(DOC.read_text()) if b.lang in ("sh", "python") and not b.fragment]
    assert sum(kind == "sh" for kind, _ in blocks) >= 3 and sum(kind == "python" for kind, _ in blocks) >= 2
    monkeypatch.chdir(tmp_path)
    os.symlink(ROOT / "graphs", tmp_path / "graphs")
    namespace: dict = {}
    for kind, body in blocks:
        if kind == "python":
            exec(compile(body, str(DOC), "exec"), namespace)  # noqa: S102 - our own docs
            continue
        for line in body.splitlines():
            words = shlex.split(line, comments=True)
            if words and words[0] == "rendergraph":
                assert main(words[1:]) == 0, line
    out = capsys.readouterr().out
    # What the prose says the commands print.
    assert "part 'main' (128x128)" in out and "part 'sun_map.map' (320x320)" in out
    assert "cryptomatte: CryptoObject (2 names: teapot, ground)" in out
    depth = next(line for line in out.splitlines() if line.startswith("depth "))
    assert "rmse=0 " in depth and "max=0" in depth
    normal = next(line for line in out.splitlines() if line.startswith("normal "))
    assert float(normal.split("max=")[1].split()[0]) < 1e-3
    assert (tmp_path / "teapot_matte.png").exists()

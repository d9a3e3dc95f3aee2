"""Code in the docs runs: every ```python block of docs/writing-a-pass.md and of
docs/graph-format.md, in order."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

from rendergraph.registry import unregister_pass

DOCS = Path(__file__).parent.parent / "docs"


def test_writing_a_pass_examples_run():
    text = (DOCS / "writing-a-pass.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 4
    module = types.ModuleType("docs_example")  # dataclasses look their module up in sys.modules
    sys.modules["docs_example"] = module
    namespace = module.__dict__
    try:
        for block in blocks:
            exec(compile(block, "docs/writing-a-pass.md", "exec"), namespace)  # noqa: S102 - our own docs
    finally:
        unregister_pass("docs_fog")
        del sys.modules["docs_example"]


def test_graph_format_examples_run(tmp_path, monkeypatch):
    # The Python API section: building and running a graph, then a custom observer on it.
    text = (DOCS / "graph-format.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2 and any("RunObserver" in b for b in blocks)
    monkeypatch.chdir(tmp_path)  # the first block saves my_graph.json
    namespace: dict = {"__name__": "docs_graph_format"}
    for block in blocks:
        exec(compile(block, "docs/graph-format.md", "exec"), namespace)  # noqa: S102 - our own docs
    assert (tmp_path / "my_graph.json").is_file()
    assert set(namespace["timings"].seconds) == {"scene", "gb", "lit", "tm"}

"""Code in the docs runs: every ```python block of docs/writing-a-pass.md, in order."""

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

"""Fenced blocks of Markdown pages, for the tests that run the docs' code (test_docs,
test_docs_dumps): a block marked ``<!-- fragment -->`` on the line before its fence is shown,
not run."""

from __future__ import annotations

import re
from dataclasses import dataclass

#: The line that marks the next fenced block as a fragment, not to be run.
FRAGMENT = "<!-- fragment -->"
FENCE = re.compile(r"^```(\w*)[^\n]*$")


@dataclass(frozen=True)
class Block:
    """A fenced block of a Markdown page."""

    lang: str
    code: str
    line: int  # of the opening fence, 1-based
    fragment: bool  # marked <!-- fragment -->: shown, not run


def fenced_blocks(text: str) -> list[Block]:
    """Every fenced block of ``text``, in order."""
    out: list[Block] = []
    lines = text.splitlines(keepends=True)
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i].rstrip("\n"))
        if not m:
            i += 1
            continue
        before = next((lines[k].strip() for k in range(i - 1, -1, -1) if lines[k].strip()), "")
        end = next((k for k in range(i + 1, len(lines)) if lines[k].startswith("```")), None)
        assert end is not None, f"line {i + 1}: a fence that is never closed"
        out.append(Block(m.group(1), "".join(lines[i + 1:end]), i + 1, before == FRAGMENT))
        i = end + 1
    return out

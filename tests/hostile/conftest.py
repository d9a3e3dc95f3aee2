"""Running the CLI in-process and checking an outcome against its class (see ``corpus.py``)."""

from __future__ import annotations

import contextlib
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph.cli.main import main

from .corpus import ERROR, RENDERED, REPAIRED, TINY_GRAPH, Case

#: A line the CLI (or argparse, for a bad option) prints for a user error.
ERROR_LINE = re.compile(r"^rendergraph(?: [\w-]+)?: error: ")


@dataclass
class Outcome:
    """What one CLI invocation did."""

    rc: int
    stdout: str
    stderr: str

    @property
    def error_lines(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if ERROR_LINE.match(line)]

    @property
    def warning_lines(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if line.startswith("rendergraph: warning: ")]


def run_cli(*args: str) -> Outcome:
    """``rendergraph ARGS`` in this process (argparse's exit becomes the return code)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:  # argparse refusing an option
            rc = exc.code if isinstance(exc.code, int) else 2
    return Outcome(rc, out.getvalue(), err.getvalue())


def check_outcome(case: Case, outcome: Outcome, image: Path) -> None:
    """Assert ``outcome`` is the case's class (module docstring of ``corpus.py``)."""
    where = f"case {case.id}: stderr was:\n{outcome.stderr}"
    assert "Traceback" not in outcome.stderr and "internal error" not in outcome.stderr, where
    if case.outcome == ERROR:
        assert outcome.rc == 2, where
        errors = outcome.error_lines
        assert len(errors) == 1, where
        assert case.named in errors[0], f"the message does not name {case.named!r}: {where}"
        assert re.search(case.expect, errors[0]), f"{case.expect!r} not found: {where}"
        assert not image.exists(), f"an image was written although the run failed: {where}"
        return
    assert outcome.rc == 0, where
    warnings = outcome.warning_lines
    if case.outcome == RENDERED:
        assert warnings == [], where
    else:
        assert case.outcome == REPAIRED
        assert len(warnings) == 1, f"expected exactly one warning: {where}"
        assert case.named in warnings[0], f"the warning does not name {case.named!r}: {where}"
        assert re.search(case.expect, warnings[0]), f"{case.expect!r} not found: {where}"
    pixels = np.asarray(Image.open(image).convert("RGB")).reshape(-1, 3)
    assert len(np.unique(pixels, axis=0)) > 1, f"the image is one flat colour (nothing drawn): {where}"


@pytest.fixture
def tiny_graph(tmp_path: Path) -> Path:
    """The 8x8 graph the scene and mesh cases render through."""
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(TINY_GRAPH))
    return path

"""Warnings and a progress line sharing one terminal: the warnings print above the line."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def warnings_above(args: argparse.Namespace, line: Any) -> Iterator[None]:
    """While ``line`` (a progress :class:`~rendergraph.progress.StatusLine`, or ``None``) is on
    the terminal, print the command's warnings (``args.warnings``, the
    :class:`~rendergraph.warn.WarningPrinter` that ``main`` installs) above it rather than into it."""
    printer = getattr(args, "warnings", None)
    if printer is None or line is None:
        yield
        return
    with printer.printing_to(line.messages):
        yield

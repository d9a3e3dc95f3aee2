"""Warnings rendergraph issues, and how the command line shows them.

Every warning class of the project derives from :class:`RenderGraphWarning` (mesh repairs,
texture fallbacks, missing materials, plugins that fail to load, ...), so a caller can filter
them all with one ``warnings.filterwarnings(..., category=RenderGraphWarning)``.

Python prints a warning with the source line that issued it, which for a user is noise from
inside the library.  :class:`WarningPrinter` (installed by the CLI for the length of one command)
prints each of ours as one line, ``rendergraph: warning: <message>``, shows a given message
once however often it is issued, and prints nothing with ``-q``.  Warnings of other libraries
keep Python's format.

The module is ``warn`` rather than ``warnings`` so that it can never shadow the standard
library's module.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Iterator
from types import TracebackType
from typing import Any, TextIO

__all__ = ["RenderGraphWarning", "WarningPrinter", "is_ours"]


class RenderGraphWarning(UserWarning):
    """Base of every warning rendergraph issues: something was repaired or skipped, and said so."""


def is_ours(category: type[Warning]) -> bool:
    """Whether ``category`` is a rendergraph warning (a :class:`RenderGraphWarning`, or any
    warning class defined inside the ``rendergraph`` package)."""
    return issubclass(category, RenderGraphWarning) or category.__module__.partition(".")[0] == "rendergraph"


def one_line(message: Any) -> str:
    """A warning's text on one line (newlines and runs of spaces folded)."""
    return " ".join(str(message).split())


class WarningPrinter:
    """Show rendergraph warnings as single deduplicated lines while the ``with`` block runs.

    Args:
        stream: where to print (default: ``sys.stderr`` at the time of printing).
        quiet: print none of ours (``-q``); other libraries' warnings still show.
        categories: extra warning classes to treat as ours (e.g. one defined before it could
            derive from :class:`RenderGraphWarning`).

    Attributes:
        shown: the messages printed (or, when quiet, suppressed), in order; a message already
            here is not printed again.
    """

    def __init__(self, stream: TextIO | None = None, *, quiet: bool = False,
                 categories: tuple[type[Warning], ...] = ()) -> None:
        self.stream = stream
        self.quiet = quiet
        self.categories = categories
        self.shown: list[str] = []
        self._seen: set[str] = set()
        self._catch: warnings.catch_warnings | None = None
        self._previous: Any = None

    def __enter__(self) -> WarningPrinter:
        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        # "always": Python's default filter would hide a repeat for the rest of the process (its
        # per-module registry), so a second command in one process would miss its warnings.
        # Deduplication is done here instead, per command.
        for category in (RenderGraphWarning, *self.categories):
            warnings.filterwarnings("always", category=category)
        self._previous = warnings.showwarning
        warnings.showwarning = self._show
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        assert self._catch is not None
        self._catch.__exit__(exc_type, exc, tb)  # restores showwarning and the filters

    @contextlib.contextmanager
    def printing_to(self, stream: TextIO | None) -> Iterator[None]:
        """Print to ``stream`` while the block runs (a progress line's ``messages``, so warnings
        appear above the line rather than inside it); ``None`` leaves the stream as it is."""
        if stream is None:
            yield
            return
        previous, self.stream = self.stream, stream
        try:
            yield
        finally:
            self.stream = previous

    def forget(self) -> None:
        """Forget what was shown, so it shows again (each run of ``--watch`` says its own)."""
        self._seen.clear()

    def seen(self, message: Any) -> bool:
        """Whether this message was already shown (for callers that also report it themselves)."""
        return one_line(message) in self._seen

    def note(self, message: Any) -> None:
        """Show ``message`` as a warning line unless it was shown already (or we are quiet)."""
        text = one_line(message)
        if text in self._seen:
            return
        self._seen.add(text)
        self.shown.append(text)
        if not self.quiet:
            stream = self.stream if self.stream is not None else sys.stderr
            print(f"rendergraph: warning: {text}", file=stream)

    def _show(self, message: Warning | str, category: type[Warning], filename: str, lineno: int,
              file: TextIO | None = None, line: str | None = None) -> None:
        if is_ours(category) or issubclass(category, self.categories):
            self.note(message)
        else:
            self._previous(message, category, filename, lineno, file, line)

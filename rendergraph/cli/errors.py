"""How the command line shows an error: one paragraph, no traceback (``--debug`` adds it)."""

from __future__ import annotations

import sys
import traceback
from typing import TextIO

from ..errors import RenderGraphError
from ..estimate import FIX
from ..fileerrors import os_error_message

#: Errors that are the user's to fix (a bad file, a path that cannot be written, a frame too
#: large for memory): exit status 2.  A closed pipe (``BrokenPipeError``) is caught before.
USER_ERRORS = (RenderGraphError, OSError, MemoryError)


def report_error(exc: BaseException, *, debug: bool = False, stream: TextIO | None = None) -> int:
    """Print ``exc`` as ``rendergraph: error: <message>`` (a user error) or as an internal
    error asking for a report (anything else), with the traceback first when ``debug``.

    Returns:
        The exit status: 2 for a user error, 1 for a bug.
    """
    out = stream if stream is not None else sys.stderr
    if debug:
        traceback.print_exception(exc, file=out)
    if isinstance(exc, RenderGraphError):
        print(f"rendergraph: error: {exc}", file=out)
        return 2
    if isinstance(exc, OSError):  # a file, or stdout itself (> /dev/full): the path and the cause in words
        print(f"rendergraph: error: {os_error_message(exc)}", file=out)
        return 2
    if isinstance(exc, MemoryError):  # past the up-front estimate (a pass that needed more than it said)
        print(f"rendergraph: error: out of memory; {FIX}", file=out)
        return 2
    print(f"rendergraph: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback; "
          "please report it)", file=out)
    return 1

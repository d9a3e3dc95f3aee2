"""How the command line shows an error: one paragraph, no traceback (``--debug`` adds it)."""

from __future__ import annotations

import sys
import traceback
from typing import TextIO

from ..errors import RenderGraphError

#: Errors that are the user's to fix (a bad file, a missing path): exit status 2.
USER_ERRORS = (RenderGraphError, FileNotFoundError, PermissionError, IsADirectoryError)


def report_error(exc: BaseException, *, debug: bool = False, stream: TextIO | None = None) -> int:
    """Print ``exc`` as ``rendergraph: error: <message>`` (a user error) or as an internal
    error asking for a report (anything else), with the traceback first when ``debug``.

    Returns:
        The exit status: 2 for a user error, 1 for a bug.
    """
    out = stream if stream is not None else sys.stderr
    if debug:
        traceback.print_exception(exc, file=out)
    if isinstance(exc, USER_ERRORS):
        print(f"rendergraph: error: {exc}", file=out)
        return 2
    print(f"rendergraph: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback; "
          "please report it)", file=out)
    return 1

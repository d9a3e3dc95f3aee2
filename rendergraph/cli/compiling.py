"""One terminal line while numba compiles rendergraph's kernels (the first run after installing).

A kernel compiles the first time it runs with a new argument type and is then cached on disk
(``cache=True``: ``__pycache__`` beside the package, or ``$NUMBA_CACHE_DIR``), so only the
first run of each graph pays for it -- seconds, against milliseconds afterwards.  Without a
word the command would just look stuck; :func:`compile_notice` says so, once.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from numba.core import event

MESSAGE = "rendergraph: compiling numba kernels (first run only; they are cached for the next runs) ..."


class _Notice(event.Listener):
    """A numba event listener that writes :data:`MESSAGE` when a rendergraph kernel starts compiling."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.said = False
        self._lock = threading.Lock()

    def on_end(self, ev: Any) -> None:
        pass

    def on_start(self, ev: Any) -> None:
        if self.said:
            return
        func = getattr(ev.data.get("dispatcher"), "py_func", None)
        if not getattr(func, "__module__", "").startswith("rendergraph."):
            return
        with self._lock:
            if self.said:
                return
            self.said = True
        print(MESSAGE, file=self.stream, flush=True)


@contextmanager
def compile_notice(stream: Any) -> Iterator[_Notice | None]:
    """While the block runs, the first compilation of a rendergraph kernel prints one line.

    Args:
        stream: where to write it (a terminal, or a progress line's ``messages``); ``None``
            says nothing.

    Yields the listener (its ``said`` tells whether anything compiled), or ``None``.
    """
    if stream is None:
        yield None
        return
    notice = _Notice(stream)
    event.register("numba:compile", notice)
    try:
        yield notice
    finally:
        event.unregister("numba:compile", notice)

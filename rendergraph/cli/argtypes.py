"""argparse types shared by the commands: a bad option value is one line naming it."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def count(what: str, high: int) -> Callable[[str], int]:
    """A whole number of ``what`` in ``[1, high]`` (``--frames``, ``--workers``, ``--numba-threads``)."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not 1 <= n <= high:
            raise argparse.ArgumentTypeError(f"{n} {what} is outside [1, {high}]")
        return n

    return parse

"""Strict JSON parsing for graph and scene files, with errors that point at the place.

Two things plain ``json.loads`` gets wrong for hand-written files: a syntax error must say
line and column in the project's error style, and a key given twice in one object must be
an error (``json`` silently keeps the last one, so a typo'd duplicate would hide a setting).
"""

from __future__ import annotations

import json
from typing import Any

from .errors import RenderGraphError


class _DuplicateKey(Exception):
    pass


def _reject_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def parse_json(text: str, *, source: str | None, error: type[RenderGraphError]) -> Any:
    """Parse ``text``; raise ``error`` (naming ``source``) on bad syntax or a duplicate key.

    Syntax errors carry ``line`` and ``column`` attributes as well as saying them.
    """
    try:
        return json.loads(text, object_pairs_hook=_reject_duplicate_keys)
    except json.JSONDecodeError as exc:
        raise error(
            f"line {exc.lineno}, column {exc.colno}: invalid JSON: {exc.msg}", file=source,
            hint="fix the syntax there (a missing comma or quote, or a trailing comma, is the usual cause)",
            line=exc.lineno, column=exc.colno,
        ) from None
    except _DuplicateKey as exc:
        raise error(f"key '{exc.args[0]}' appears twice in one JSON object", file=source,
                    hint="keep one of them") from None

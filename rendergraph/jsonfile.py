"""Strict JSON parsing for graph, scene and glTF files, with errors that point at the place.

What plain ``json.loads`` gets wrong for files a user hands us:

* a syntax error must say line and column in the project's error style;
* a key given twice in one object must be an error (``json`` silently keeps the last one, so a
  typo'd duplicate would hide a setting);
* ``NaN``, ``Infinity`` and ``-Infinity`` are not JSON (RFC 8259 has no such literals) but
  ``json`` accepts them, and a literal such as ``1e999`` silently becomes ``inf``: every number
  must be a finite double;
* a document nested 100,000 levels deep makes ``json`` (and every recursive walk after it)
  raise ``RecursionError``: nesting is bounded by :data:`MAX_DEPTH`, checked before parsing.

Each refusal names the file, line and column.
"""

from __future__ import annotations

import json
import math
import re
import sys
from typing import Any

import numpy as np

from .errors import RenderGraphError

__all__ = ["MAX_DEPTH", "JsonValueError", "parse_json", "parse_json_value"]

#: Deepest nesting of arrays and objects accepted.  Real documents nest a handful of levels (a
#: glTF about 6, a scene's transform matrix 4).  The bound is about what the project does with a
#: document after parsing it: ``json``'s C parser and encoder take one frame of Python's
#: recursion limit (1000 by default) per level, ``copy.deepcopy`` (``Graph.copy``) two, and the
#: caller's own stack (CLI, executor, pytest) already holds one or two hundred.  At 256 levels the
#: worst of these walks stays near 700 frames, inside the limit with room to spare.
MAX_DEPTH = 256

# A JSON string, escapes included (the "unrolled loop" form: no backtracking per character).
_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
# Strings (skipped), the three non-finite literals, and number literals, for locating a refusal.
_TOKEN = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"|(-?(?:NaN|Infinity))|(-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)')
# A double's largest finite magnitude has 309 digits; an integer literal longer than that overflows.
_MAX_INT_DIGITS = 309
# Only a literal with a 3-digit exponent or 200+ digits in a row can overflow a double (with an
# exponent below 100, it takes more than 209 digits); without one in the text, numbers need no
# per-literal check, which would cost a Python call per number.
_MAY_OVERFLOW = re.compile(r"[eE][-+]?\d{3}|\d{200}")


class _DuplicateKey(Exception):
    pass


class _NonFinite(Exception):
    """A literal that is not a finite double: ``NaN``, ``Infinity``, ``1e999``, a 400-digit integer."""


class JsonValueError(RenderGraphError, ValueError):
    """A JSON value is not finite, or nests too deeply (raised by :func:`parse_json_value`)."""


def _reject_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def _constant(name: str) -> float:
    raise _NonFinite(name)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _NonFinite(text)
    return value


def _int(text: str) -> int:
    # int() itself refuses more than 4300 digits with a ValueError; anything past 309 digits is
    # beyond a double anyway, so it is refused here first, as an overflow.
    if len(text.lstrip("-")) > _MAX_INT_DIGITS or abs(value := int(text)) > sys.float_info.max:
        raise _NonFinite(text)
    return value


def _line_col(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _too_deep(text: str, limit: int) -> int | None:
    """The offset of the first ``[`` or ``{`` nested deeper than ``limit`` (outside strings), or ``None``."""
    if text.count("[") + text.count("{") <= limit:
        return None  # not enough brackets to be that deep
    if _max_depth(_STRING.sub('""', text)) <= limit:  # strings emptied: their brackets do not count
        return None
    # Too deep: blank the strings at their own length instead, so offsets match ``text``.
    depth = _depths(_STRING.sub(lambda m: '"' + " " * (len(m.group()) - 2) + '"', text))
    return int(np.flatnonzero(depth > limit)[0])


def _depths(text: str) -> np.ndarray:
    """The nesting depth after each character of ``text`` (strings already emptied)."""
    codes = np.frombuffer(text.encode("latin-1", "replace"), dtype=np.uint8)  # one byte per character
    step = (codes == ord("[")).astype(np.int32) + (codes == ord("{"))
    step -= (codes == ord("]")).astype(np.int32) + (codes == ord("}"))
    return np.cumsum(step)


def _max_depth(text: str) -> int:
    depth = _depths(text)
    return int(depth.max()) if depth.size else 0


def _find_non_finite(text: str) -> tuple[int, str] | None:
    """Where the first non-finite literal is (offset and text), scanning outside strings."""
    for m in _TOKEN.finditer(text):
        if m.group(1):
            return m.start(1), m.group(1)
        if m.group(2):
            try:
                (_float if any(c in m.group(2) for c in ".eE") else _int)(m.group(2))
            except _NonFinite:
                return m.start(2), m.group(2)
    return None


def _non_finite_message(literal: str) -> str:
    if literal.lstrip("-") in ("NaN", "Infinity"):
        return f"{literal} is not a JSON number: every number must be finite"
    shown = literal if len(literal) <= 24 else literal[:12] + "..." + literal[-8:]
    return f"the number {shown} overflows a double (largest magnitude {sys.float_info.max:.6g})"


def _parse(text: str) -> Any:
    if _MAY_OVERFLOW.search(text) is None:
        return json.loads(text, object_pairs_hook=_reject_duplicate_keys, parse_constant=_constant)
    return json.loads(text, object_pairs_hook=_reject_duplicate_keys, parse_constant=_constant,
                      parse_float=_float, parse_int=_int)


def parse_json(text: str, *, source: str | None, error: type[RenderGraphError]) -> Any:
    """Parse ``text``; raise ``error`` (naming ``source``) on anything the module docstring lists.

    Syntax errors, non-finite numbers and too-deep nesting carry ``line`` and ``column``
    attributes as well as saying them.
    """
    deep = _too_deep(text, MAX_DEPTH)
    if deep is not None:
        line, column = _line_col(text, deep)
        raise error(f"line {line}, column {column}: JSON nested deeper than {MAX_DEPTH} levels", file=source,
                    hint="real graph, scene and glTF files nest a few levels; this file is damaged or generated "
                         "wrongly", line=line, column=column)
    try:
        return _parse(text)
    except json.JSONDecodeError as exc:
        raise error(
            f"line {exc.lineno}, column {exc.colno}: invalid JSON: {exc.msg}", file=source,
            hint="fix the syntax there (a missing comma or quote, or a trailing comma, is the usual cause)",
            line=exc.lineno, column=exc.colno,
        ) from None
    except _DuplicateKey as exc:
        raise error(f"key '{exc.args[0]}' appears twice in one JSON object", file=source,
                    hint="keep one of them") from None
    except _NonFinite as exc:
        found = _find_non_finite(text)
        offset, literal = found if found is not None else (0, exc.args[0])
        line, column = _line_col(text, offset)
        raise error(f"line {line}, column {column}: {_non_finite_message(literal)}", file=source,
                    hint="write a finite number there", line=line, column=column) from None


def parse_json_value(text: str, *, what: str) -> tuple[bool, Any]:
    """Parse a value given on the command line (``--set``, ``--vary``).

    Returns ``(True, value)`` when ``text`` is JSON, ``(False, None)`` when it is not (the
    caller then takes it as a plain string).

    Raises:
        JsonValueError: ``text`` is a non-finite number (``NaN``, ``Infinity``, ``1e999``) or
            nests deeper than :data:`MAX_DEPTH`; ``what`` names it in the message.
    """
    if _too_deep(text, MAX_DEPTH) is not None:
        raise JsonValueError(f"{what}: the value nests deeper than {MAX_DEPTH} levels",
                             hint="parameters are numbers, strings or short lists")
    try:
        return True, _parse(text)
    except (json.JSONDecodeError, _DuplicateKey):
        return False, None
    except _NonFinite as exc:
        found = _find_non_finite(text)
        raise JsonValueError(f"{what}: {_non_finite_message(found[1] if found else exc.args[0])}",
                             hint="give a finite number") from None

"""Hypothesis strategies that damage documents the way editors, exporters and disks do.

A mutation works on the parsed JSON (replace a value, delete one, insert a key, swap two,
change a value's type) or on the bytes (flip, truncate, insert, repeat a run).  Values are
drawn to be hostile but cheap to process: integers stay small (a mutated ``segments`` of
10**9 is refused in microseconds, but a legal 4096 would tessellate for seconds) except for a
few chosen extremes, floats include NaN, infinities and 1e308.
"""

from __future__ import annotations

import json
from typing import Any

from hypothesis import strategies as st

#: Keys a mutation may insert: the formats' own (so it reaches deeper checks) and junk.
KNOWN_KEYS = ["params", "inputs", "outputs", "nodes", "id", "pass", "scene", "version", "format", "camera",
              "lights", "materials", "objects", "transform", "scale", "translate", "rotate", "matrix", "mesh",
              "primitive", "material", "resolution", "near", "far", "fov_y", "position", "target", "width",
              "height", "exposure", "segments", "rings", "size", "gltf", "missing_textures", "diffuse", "type"]

_EXTREME_INTS = [-1, 0, 1, 2**31, 2**63, -(2**63) - 1, 10**30, 10**400]
_STRINGS = ["builtin:teapot", "builtin:nope", "scene.scene", "gb.normal", "tm.image", "", ".", "..", "a.b", "x.obj",
            "sphere", "plane", "phong", "rendergraph.graph", "rendergraph.scene", "NaN", "\u00e9", "\x00"]

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-8, 64), st.sampled_from(_EXTREME_INTS),
    st.floats(allow_nan=True, allow_infinity=True, width=64), st.sampled_from([1e308, -1e308, 5e-324, 1e-40]),
    st.text(max_size=6), st.sampled_from(_STRINGS),
)
json_values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.sampled_from(KNOWN_KEYS) | st.text(max_size=4), inner, max_size=3),
                           max_leaves=6)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append(prefix + (i,))
            out.extend(_paths(v, prefix + (i,)))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def _retype(value: Any) -> Any:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    if isinstance(value, str):
        return [value]
    if isinstance(value, list):
        return {str(i): v for i, v in enumerate(value)}
    if isinstance(value, dict):
        return list(value.values())
    return 0 if value is None else None


@st.composite
def mutated_json(draw: st.DrawFn, base: dict[str, Any], max_mutations: int = 3, keep: tuple[str, ...] = ()) -> Any:
    """``base`` (deep-copied) after 1..``max_mutations`` structural mutations; top-level keys in
    ``keep`` are left alone."""
    doc: Any = json.loads(json.dumps(base))
    for _ in range(draw(st.integers(1, max_mutations))):
        paths = [p for p in _paths(doc) if not (isinstance(doc, dict) and p[0] in keep)]
        op = draw(st.sampled_from(["replace", "delete", "insert", "swap", "retype"]))
        if not paths or not isinstance(doc, (dict, list)):
            doc = draw(json_values)
            continue
        path = draw(st.sampled_from(paths))
        parent, key = _get(doc, path[:-1]), path[-1]
        if op == "replace":
            parent[key] = draw(json_values)
        elif op == "delete":
            del parent[key]
        elif op == "insert":
            target = _get(doc, path)
            if isinstance(target, dict):
                target[draw(st.sampled_from(KNOWN_KEYS) | st.text(max_size=4))] = draw(json_values)
            elif isinstance(target, list):
                target.insert(draw(st.integers(0, len(target))), draw(json_values))
            else:
                parent[key] = [target, draw(json_values)]
        elif op == "swap":
            other = draw(st.sampled_from(paths))
            if other[:len(path)] != path and path[:len(other)] != other:  # neither inside the other
                a, b = _get(doc, path), _get(doc, other)
                parent[key] = b
                _get(doc, other[:-1])[other[-1]] = a
        else:
            parent[key] = _retype(parent[key])
    return doc


@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes, max_edits: int = 3) -> bytes:
    """``data`` after 1..``max_edits`` byte-level edits (flip, truncate, insert, repeat)."""
    buf = bytearray(data)
    for _ in range(draw(st.integers(1, max_edits))):
        op = draw(st.sampled_from(["flip", "flip", "truncate", "insert", "repeat", "zero"]))
        n = len(buf)
        at = draw(st.integers(0, max(n - 1, 0)))
        if op == "flip" and n:
            buf[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "truncate":
            del buf[at:]
        elif op == "insert":
            buf[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif op == "repeat" and n:
            run = buf[at:at + draw(st.integers(1, 16))]
            buf[at:at] = run * draw(st.integers(1, 4))
        elif op == "zero" and n:
            end = at + draw(st.integers(1, 8))
            buf[at:end] = bytes(len(buf[at:end]))
    return bytes(buf)


def dumps(doc: Any) -> bytes:
    """JSON text of a mutated document; NaN and infinities as the literals a careless writer emits."""
    return json.dumps(doc, allow_nan=True).encode("utf-8", "surrogatepass")

"""JSON Schema of graph files, generated from the registry (shipped as docs/graph.schema.json).

Regenerate with ``rendergraph schema -o docs/graph.schema.json``; a test checks the shipped
file is current.
"""

from __future__ import annotations

import types
import typing
from typing import Any

from .graph import FORMAT, VERSION
from .passdef import ParamInfo, Pass
from .registry import BUILTIN_PASSES, all_passes, get_pass

_PORT_REF = {"type": "string", "pattern": r"^[A-Za-z0-9_-]+\.[A-Za-z0-9_]+$"}


def _type_schema(t: Any) -> dict[str, Any]:
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        return {"anyOf": [_type_schema(a) for a in typing.get_args(t)]}
    if origin is tuple:
        args = typing.get_args(t)
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": "array", "items": _type_schema(args[0])}
        return {"type": "array", "prefixItems": [_type_schema(a) for a in args], "minItems": len(args),
                "maxItems": len(args)}
    return {int: {"type": "integer"}, float: {"type": "number"}, bool: {"type": "boolean"},
            str: {"type": "string"}, type(None): {"type": "null"}}[t]


def _param_schema(info: ParamInfo) -> dict[str, Any]:
    s = _type_schema(info.type)
    if info.choices is not None:
        s = {**s, "enum": list(info.choices)}
    if info.range is not None:
        lo, hi = info.range
        # On the number itself, or on the numeric branches of a union (``int | str``).
        for branch in s.get("anyOf", [s]):
            if branch.get("type") not in ("integer", "number"):
                continue
            if lo is not None:
                branch["exclusiveMinimum" if info.open_range else "minimum"] = lo
            if hi is not None:
                branch["exclusiveMaximum" if info.open_range else "maximum"] = hi
    s["default"] = list(info.default) if isinstance(info.default, tuple) else info.default
    if info.doc:
        s["description"] = info.doc
    return s


def _node_schema(cls: type[Pass]) -> dict[str, Any]:
    required_inputs = [n for n, i in cls.inputs.items() if not i.optional]
    inputs: dict[str, Any] = {"type": "object", "additionalProperties": False,
                              "properties": {n: {**_PORT_REF, "description": i.spec.describe()}
                                             for n, i in cls.inputs.items()}}
    if required_inputs:
        inputs["required"] = required_inputs
    node: dict[str, Any] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "id": {"type": "string", "pattern": r"^[A-Za-z0-9_-]+$"},
            "pass": {"const": cls.name},
            "doc": {"type": "string"},
            "params": {"type": "object", "additionalProperties": False,
                       "properties": {n: _param_schema(i) for n, i in cls.param_info.items()}},
            "inputs": inputs,
        },
        "required": ["id", "pass"] + (["inputs"] if required_inputs else []),
    }
    doc = (cls.__doc__ or "").strip().splitlines()
    if doc:
        node["description"] = doc[0]
    return node


def builtin_passes() -> dict[str, type[Pass]]:
    """The built-in passes only (what docs/graph.schema.json describes)."""
    return {name: get_pass(name) for name in sorted(BUILTIN_PASSES)}


def graph_schema(passes: dict[str, type[Pass]] | None = None) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) for graph files naming ``passes`` (default: all registered,
    plugins included)."""
    passes = passes if passes is not None else all_passes()
    defs = {f"pass_{name}": _node_schema(cls) for name, cls in passes.items()}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://rendergraph.invalid/graph.schema.json",
        "title": "rendergraph graph file",
        "type": "object",
        "additionalProperties": False,
        "required": ["version", "nodes"],
        "properties": {
            "format": {"const": FORMAT},
            "version": {"const": VERSION},
            "name": {"type": "string"},
            "description": {"type": "string"},
            "scene": {"type": "string", "description": "scene file or builtin:NAME"},
            "nodes": {"type": "array", "items": {
                "type": "object", "required": ["id", "pass"],
                "properties": {"pass": {"enum": sorted(passes)}},
                "allOf": [{"if": {"properties": {"pass": {"const": name}}}, "then": {"$ref": f"#/$defs/pass_{name}"}}
                          for name in passes],
            }},
            "outputs": {"type": "array", "items": _PORT_REF, "minItems": 1},
        },
        "$defs": defs,
    }

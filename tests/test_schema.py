"""The JSON Schema shipped in docs/ is current, and every shipped graph satisfies it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rendergraph.schema import builtin_passes, graph_schema

ROOT = Path(__file__).parent.parent
jsonschema = pytest.importorskip("jsonschema")


def test_shipped_schema_is_current():
    shipped = json.loads((ROOT / "docs" / "graph.schema.json").read_text())
    assert shipped == graph_schema(builtin_passes()), (
        "docs/graph.schema.json is stale: regenerate it with `rendergraph schema --builtin -o docs/graph.schema.json`")


@pytest.mark.parametrize("path", sorted((ROOT / "graphs").glob("*.json")), ids=lambda p: p.name)
def test_shipped_graphs_satisfy_schema(path):
    schema = json.loads((ROOT / "docs" / "graph.schema.json").read_text())
    jsonschema.validate(json.loads(path.read_text()), schema)


def test_schema_rejects_what_validation_rejects():
    schema = graph_schema(builtin_passes())
    validator = jsonschema.Draft202012Validator(schema)
    bad = {"version": 1, "nodes": [{"id": "c", "pass": "constant", "params": {"width": 0}}], "outputs": ["c.value"]}
    assert list(validator.iter_errors(bad))
    bad = {"version": 1, "nodes": [{"id": "c", "pass": "constant", "params": {"widht": 3}}], "outputs": ["c.value"]}
    assert list(validator.iter_errors(bad))
    good = {"version": 1, "nodes": [{"id": "c", "pass": "constant", "params": {"width": 3}}], "outputs": ["c.value"]}
    assert not list(validator.iter_errors(good))


def test_passes_doc_is_current():
    from rendergraph.describe import passes_markdown

    shipped = (ROOT / "docs" / "passes.md").read_text()
    assert shipped == passes_markdown(builtin_passes()), (
        "docs/passes.md is stale: regenerate it with `rendergraph passes --markdown > docs/passes.md`")

"""The Python graph API, the JSON format round trip, and the networkx view."""

from __future__ import annotations

import json

import networkx as nx
import pytest

from rendergraph import Graph, PortRef
from rendergraph.errors import GraphError


def build():
    g = Graph("demo", scene="builtin:teapot", description="two adds")
    src = g.add("src", "toy_source", width=4, height=3, value=1.5)
    a = g.add("a", "toy_add", {"a": src.out, "b": "src.out"}, k=2.0)
    g.add("b", "toy_add", {"a": a["out"]})
    g.request("b.out", a.out)
    return g


def test_attribute_and_string_wiring_are_the_same():
    g = build()
    assert g.nodes["a"].inputs == {"a": PortRef("src", "out"), "b": PortRef("src", "out")}
    assert g.nodes["b"].inputs == {"a": PortRef("a", "out")}
    assert g.outputs == [PortRef("b", "out"), PortRef("a", "out")]


def test_json_round_trip_is_identical(tmp_path):
    g = build()
    path = tmp_path / "g.json"
    g.save(path)
    back = Graph.load(path)
    assert back == g
    assert back.to_json() == json.loads(path.read_text())
    back.save(tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text() == path.read_text()


def test_networkx_view():
    dag = build().to_networkx()
    assert isinstance(dag, nx.DiGraph)
    assert set(dag.edges) == {("src", "a"), ("a", "b")}
    assert dag.edges["src", "a"]["ports"] == [("out", "a"), ("out", "b")]
    assert nx.is_directed_acyclic_graph(dag)


def test_unknown_output_attribute_suggests():
    g = Graph()
    src = g.add("src", "toy_source")
    with pytest.raises(AttributeError, match="did you mean 'out'"):
        _ = src.outt


def test_duplicate_and_invalid_ids():
    g = Graph()
    g.add("x", "toy_source")
    with pytest.raises(GraphError, match="duplicate node id 'x'"):
        g.add("x", "toy_source")
    with pytest.raises(GraphError, match="no dots"):
        g.add("a.b", "toy_source")


def test_params_that_clash_with_add_arguments():
    g = Graph()
    g.add("x", "toy_source", params={"doc": 1})
    assert g.nodes["x"].params == {"doc": 1}

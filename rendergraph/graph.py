"""Graphs of passes: the Python API, the JSON file format, and the networkx view.

JSON format (version 1)::

    {
      "format": "rendergraph.graph",
      "version": 1,
      "name": "phong",
      "description": "deferred Phong on the built-in teapot",
      "scene": "builtin:teapot",
      "nodes": [
        {"id": "scene", "pass": "scene"},
        {"id": "gb", "pass": "gbuffer", "inputs": {"scene": "scene.scene"}},
        {"id": "lit", "pass": "phong", "params": {"model": "blinn"},
         "inputs": {"scene": "scene.scene", "normal": "gb.normal", "position": "gb.position",
                    "albedo": "gb.albedo", "specular": "gb.specular", "shininess": "gb.shininess",
                    "mask": "gb.mask"}}
      ],
      "outputs": ["lit.color"]
    }

``nodes`` is a list (so duplicate ids are caught, and order -- which breaks ties in the
schedule -- is explicit).  Inputs are wired as ``"port": "node.port"``.

The same graph in Python::

    g = Graph(name="phong", scene="builtin:teapot")
    scene = g.add("scene", "scene")
    gb = g.add("gb", "gbuffer", {"scene": scene.scene})
    lit = g.add("lit", "phong", {"scene": scene.scene, "normal": gb.normal, ...}, model="blinn")
    g.request(lit.color)
    g.save("graphs/phong.json")
"""

from __future__ import annotations

import copy
import difflib
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx

from .atomic import atomic_write
from .drawing import graph_drawing, render_svg
from .errors import GraphError, GraphSyntaxError
from .jsonfile import parse_json
from .looks import is_builtin, look_path
from .registry import get_pass
from .textfile import decode_text

FORMAT = "rendergraph.graph"
VERSION = 1
_TOP_KEYS = ("format", "version", "name", "description", "scene", "nodes", "outputs")
_NODE_KEYS = ("id", "pass", "params", "inputs", "doc")


@dataclass(frozen=True)
class PortRef:
    """A reference to one output port of one node: ``"node.port"``."""

    node: str
    port: str

    def __str__(self) -> str:
        return f"{self.node}.{self.port}"

    @classmethod
    def parse(cls, text: Any, *, file: str | None = None, node: str | None = None, port: str | None = None,
              what: str = "input") -> PortRef:
        if isinstance(text, PortRef):
            return text
        if not isinstance(text, str) or text.count(".") != 1 or not all(text.split(".")):
            raise GraphError(
                f"{what} '{port}' is wired to {text!r}, which is not of the form \"node.port\"" if port else
                f"{what} {text!r} is not of the form \"node.port\"",
                file=file, node=node, port=port, hint='write it as "node_id.output_name", e.g. "gb.normal"',
            )
        n, p = text.split(".")
        return cls(n, p)


@dataclass
class NodeSpec:
    """One node as written: id, pass name, raw parameter values, input wiring."""

    id: str
    pass_name: str
    params: dict[str, Any] = field(default_factory=dict)
    inputs: dict[str, PortRef] = field(default_factory=dict)
    doc: str = ""

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"id": self.id, "pass": self.pass_name}
        if self.doc:
            d["doc"] = self.doc
        if self.params:
            d["params"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.params.items()}
        if self.inputs:
            d["inputs"] = {k: str(v) for k, v in self.inputs.items()}
        return d


class NodeRef:
    """Handle returned by :meth:`Graph.add`; attribute access gives its output ports.

    ``gb.normal`` is ``PortRef("gb", "normal")``.  When the pass is registered, an unknown
    attribute raises ``AttributeError`` with the pass's outputs listed.
    """

    def __init__(self, graph: Graph, node_id: str) -> None:
        self._graph = graph
        self._id = node_id

    @property
    def id(self) -> str:
        return self._id

    def __getattr__(self, port: str) -> PortRef:
        if port.startswith("_"):
            raise AttributeError(port)
        spec = self._graph.nodes[self._id]
        try:
            cls = get_pass(spec.pass_name)
        except GraphError:
            return PortRef(self._id, port)
        if not getattr(cls, "dynamic_outputs", False) and port not in cls.outputs:
            close = difflib.get_close_matches(port, list(cls.outputs), n=1)
            raise AttributeError(
                f"node '{self._id}' ({spec.pass_name}) has no output '{port}'"
                + (f"; did you mean '{close[0]}'?" if close else f"; outputs: {', '.join(cls.outputs)}")
            )
        return PortRef(self._id, port)

    def __getitem__(self, port: str) -> PortRef:
        return self.__getattr__(port)

    def __repr__(self) -> str:
        return f"NodeRef({self._id!r})"


class Graph:
    """A render graph: nodes, their wiring and the requested outputs.

    Args:
        name: a short name (used in reports).
        scene: the scene the graph renders (path or ``builtin:NAME``); a ``scene`` node with
            no ``path`` parameter uses it, and ``--scene`` overrides it.
        description: free text.
        source: the file the graph was loaded from (used in messages), or ``None``.
    """

    def __init__(self, name: str = "", *, scene: str | None = None, description: str = "",
                 source: str | None = None) -> None:
        self.name = name
        self.scene = scene
        self.description = description
        self.source = source
        self.nodes: dict[str, NodeSpec] = {}
        self.outputs: list[PortRef] = []

    # -- building ------------------------------------------------------------------------------

    def add(self, node_id: str, pass_name: str, inputs: Mapping[str, PortRef | str] | None = None,
            *, params: Mapping[str, Any] | None = None, doc: str = "", **kw_params: Any) -> NodeRef:
        """Add a node and return a handle whose attributes are its output ports.

        Args:
            node_id: unique id (letters, digits, ``_`` and ``-``; no dots).
            pass_name: a registered pass name.
            inputs: ``{input_port: PortRef or "node.port"}``.
            params: parameter values (validated with the rest of the graph); for names that
                clash with this method's own arguments.
            **kw_params: more parameter values, the usual way to give them.
        """
        _check_id(node_id, self.source)
        if node_id in self.nodes:
            raise GraphError(f"duplicate node id '{node_id}'", file=self.source, node=node_id,
                             hint="give every node a unique id")
        wired = {port: PortRef.parse(ref, file=self.source, node=node_id, port=port)
                 for port, ref in (inputs or {}).items()}
        self.nodes[node_id] = NodeSpec(node_id, pass_name, {**(params or {}), **kw_params}, wired, doc)
        return NodeRef(self, node_id)

    def node(self, node_id: str) -> NodeRef:
        """A handle to an existing node."""
        if node_id not in self.nodes:
            raise KeyError(node_id)
        return NodeRef(self, node_id)

    def connect(self, node_id: str, port: str, ref: PortRef | str) -> None:
        """Wire (or re-wire) ``node_id``'s input ``port`` to ``ref``."""
        self.nodes[node_id].inputs[port] = PortRef.parse(ref, file=self.source, node=node_id, port=port)

    def set_param(self, node_id: str, name: str, value: Any) -> None:
        """Set one parameter (validated when the graph is compiled)."""
        if node_id not in self.nodes:
            close = difflib.get_close_matches(node_id, list(self.nodes), n=1)
            raise GraphError(f"no node '{node_id}' to set parameter '{name}' on", file=self.source,
                             hint=f"did you mean '{close[0]}'?" if close else f"the nodes are: {', '.join(self.nodes)}")
        self.nodes[node_id].params[name] = value

    def request(self, *refs: PortRef | str) -> None:
        """Add requested outputs (``PortRef`` or ``"node.port"``)."""
        for ref in refs:
            r = PortRef.parse(ref, file=self.source, what="requested output")
            if r not in self.outputs:
                self.outputs.append(r)

    def copy(self) -> Graph:
        return copy.deepcopy(self)

    # -- views ---------------------------------------------------------------------------------

    def to_networkx(self) -> nx.DiGraph:
        """The DAG: one vertex per node (attribute ``spec``), one edge per producer->consumer.

        Each edge carries ``ports``: a list of ``(output_port, input_port)`` pairs.  Edges to
        nodes that do not exist are not added (validation reports them).
        """
        g = nx.DiGraph()
        for index, spec in enumerate(self.nodes.values()):
            g.add_node(spec.id, spec=spec, index=index)
        for spec in self.nodes.values():
            for in_port, ref in spec.inputs.items():
                if ref.node in self.nodes:
                    if g.has_edge(ref.node, spec.id):
                        g.edges[ref.node, spec.id]["ports"].append((ref.port, in_port))
                    else:
                        g.add_edge(ref.node, spec.id, ports=[(ref.port, in_port)])
        return g

    # -- JSON ----------------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if self.name:
            d["name"] = self.name
        if self.description:
            d["description"] = self.description
        if self.scene is not None:
            d["scene"] = self.scene
        d["nodes"] = [n.to_json() for n in self.nodes.values()]
        d["outputs"] = [str(r) for r in self.outputs]
        return d

    def save(self, path: str | Path) -> None:
        """Write the graph as JSON (atomically)."""
        with atomic_write(path, "w") as fh:
            json.dump(self.to_json(), fh, indent=2)
            fh.write("\n")

    @classmethod
    def from_json(cls, data: Any, *, source: str | None = None) -> Graph:
        """Build a graph from parsed JSON, checking its structure (not yet its passes)."""
        return _graph_from_json(data, source)

    @classmethod
    def load(cls, path: str | Path) -> Graph:
        """Read a graph file, or a shipped one by name: ``"builtin:deferred"`` (:mod:`rendergraph.looks`).

        Raises:
            GraphSyntaxError: not JSON (message gives line and column).
            GraphError: structure problems (unknown keys, wrong types, duplicate ids).
            FileNotFoundError: (as :class:`GraphError`) no such file, or no shipped graph of that name.
        """
        if is_builtin(path):
            path = look_path(str(path))
        p = Path(path)
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            raise GraphFileNotFound("graph file not found", file=str(path),
                                    hint="check the path; the shipped graphs are builtin:NAME "
                                         "(`rendergraph looks` lists them)") from None
        except OSError as exc:
            raise GraphError(f"cannot read graph file: {exc.strerror or exc}", file=str(path)) from None
        return cls.loads(decode_text(data, "graph", str(path), GraphSyntaxError, suffix="json"), source=str(path))

    @classmethod
    def loads(cls, text: str, *, source: str | None = None) -> Graph:
        data = parse_json(text, source=source, error=GraphSyntaxError)
        return _graph_from_json(data, source)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Graph) and self.to_json() == other.to_json()

    def __repr__(self) -> str:
        return f"Graph({self.name!r}, nodes={list(self.nodes)}, outputs={[str(o) for o in self.outputs]})"

    def _repr_svg_(self) -> str:
        """The picture a notebook shows: the graph as written (boxes with their wired ports,
        nodes the outputs do not need greyed), by Graphviz when ``dot`` is installed, else
        by the built-in layered layout (:mod:`rendergraph.drawing`)."""
        return render_svg(graph_drawing(self))


class GraphFileNotFound(GraphError, FileNotFoundError):
    """The graph file does not exist."""


def _check_id(node_id: Any, source: str | None) -> None:
    if not isinstance(node_id, str) or not node_id or "." in node_id or not node_id.replace("_", "a").replace(
            "-", "a").isalnum():
        raise GraphError(f"node id {node_id!r} is not valid", file=source,
                         hint="use letters, digits, '_' and '-' only (no dots: dots separate node and port)")


def _unknown_keys(found: Iterable[str], allowed: tuple[str, ...], where: str, source: str | None,
                  node: str | None = None) -> None:
    for key in found:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            raise GraphError(f"unknown key '{key}' in {where}", file=source, node=node,
                             hint=f"did you mean '{close[0]}'?" if close else f"allowed keys: {', '.join(allowed)}")


def _graph_from_json(data: Any, source: str | None) -> Graph:
    if not isinstance(data, dict):
        raise GraphError(f"a graph file must hold a JSON object, got {type(data).__name__}", file=source)
    _unknown_keys(data, _TOP_KEYS, "the graph", source)
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise GraphError(f"'format' is {fmt!r}, not {FORMAT!r}", file=source,
                         hint="is this a scene file? graphs start with \"format\": \"rendergraph.graph\"")
    version = data.get("version")
    if version is None:
        raise GraphError("missing 'version'", file=source, hint=f'add "version": {VERSION}')
    if version != VERSION:
        raise GraphError(f"graph format version {version!r} is not supported (this rendergraph reads version "
                         f"{VERSION})", file=source, hint="upgrade rendergraph or convert the file")
    for key in ("name", "description", "scene"):
        if key in data and not isinstance(data[key], str):
            raise GraphError(f"'{key}' must be a string, got {type(data[key]).__name__}", file=source)
    g = Graph(data.get("name", ""), scene=data.get("scene"), description=data.get("description", ""),
              source=source)
    nodes = data.get("nodes")
    if not isinstance(nodes, list):
        raise GraphError("'nodes' must be a list of node objects" if "nodes" in data else "missing 'nodes'",
                         file=source, hint='write "nodes": [{"id": ..., "pass": ...}, ...]')
    for i, nd in enumerate(nodes):
        if not isinstance(nd, dict):
            raise GraphError(f"nodes[{i}] must be an object, got {type(nd).__name__}", file=source)
        node_id = nd.get("id")
        if node_id is None:
            raise GraphError(f"nodes[{i}] has no 'id'", file=source, hint='add "id": "some_name"')
        _check_id(node_id, source)
        _unknown_keys(nd, _NODE_KEYS, f"nodes[{i}]", source, node=node_id)
        if "pass" not in nd or not isinstance(nd["pass"], str):
            raise GraphError("has no 'pass' (or it is not a string)", file=source, node=node_id,
                             hint='add "pass": "<name>"; `rendergraph passes` lists them')
        params = nd.get("params", {})
        inputs = nd.get("inputs", {})
        if not isinstance(params, dict):
            raise GraphError(f"'params' must be an object, got {type(params).__name__}", file=source, node=node_id)
        if not isinstance(inputs, dict):
            raise GraphError(f"'inputs' must be an object mapping port to \"node.port\", got "
                             f"{type(inputs).__name__}", file=source, node=node_id)
        if node_id in g.nodes:
            first = list(g.nodes).index(node_id)
            raise GraphError(f"duplicate node id '{node_id}' (nodes[{first}] and nodes[{i}])", file=source,
                             node=node_id, hint="give every node a unique id")
        g.add(node_id, nd["pass"], inputs, params=params, doc=str(nd.get("doc", "")))
    outputs = data.get("outputs", [])
    if not isinstance(outputs, list):
        raise GraphError("'outputs' must be a list of \"node.port\" strings", file=source)
    for ref in outputs:
        g.request(ref)
    return g

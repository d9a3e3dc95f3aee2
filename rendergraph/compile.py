"""From a :class:`~rendergraph.graph.Graph` to a validated, pruned, scheduled :class:`Plan`.

Everything that can be checked without running a pass is checked here, before anything
runs: pass names, parameters (name, type, range), wiring (nodes and ports exist, required
inputs connected, buffer types agree), cycles and requested outputs.  Each problem raises
one :class:`~rendergraph.errors.RenderGraphError` whose message names the file, node and
port and says how to fix it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import networkx as nx

from .buffers import TypeSpec
from .context import RunContext
from .errors import (
    BufferTypeError,
    ConnectionError_,
    CycleError,
    GraphError,
    ParameterError,
    RenderGraphError,
)
from .graph import Graph, PortRef
from .jsonfile import JsonValueError, parse_json_value
from .passdef import Output, Pass
from .registry import get_pass


@dataclass
class PlannedNode:
    """A node ready to run.

    Attributes:
        id: node id.
        pass_cls: the pass class.
        params: the validated ``Params`` instance.
        canonical_params: every parameter (defaults included) as JSON-able values; enters
            the cache key.
        inputs: ``{input_port: PortRef}`` for connected inputs.
        output_specs: ``{output_port: spec}`` (resolved for dynamic-output passes).
        demanded: outputs needed downstream or requested.
    """

    id: str
    pass_cls: type[Pass]
    params: Any
    canonical_params: dict[str, Any]
    inputs: dict[str, PortRef]
    output_specs: dict[str, TypeSpec]
    demanded: frozenset[str] = frozenset()


@dataclass
class Plan:
    """A validated graph cut down to what the requested outputs need, in run order.

    Attributes:
        graph: the source graph (after overrides).
        order: nodes to run, in deterministic topological order.
        pruned: ``{node_id: reason}`` for nodes that will not run.
        requested: the requested outputs.
        last_use: ``{PortRef: node_id}`` the last consumer of each buffer in ``order``.
        dag: the full ``networkx.DiGraph`` (pruned nodes included, attribute ``pruned``).
    """

    graph: Graph
    order: list[PlannedNode]
    pruned: dict[str, str]
    requested: list[PortRef]
    last_use: dict[PortRef, str] = field(default_factory=dict)
    dag: nx.DiGraph = field(default_factory=nx.DiGraph)

    def node(self, node_id: str) -> PlannedNode:
        for n in self.order:
            if n.id == node_id:
                return n
        raise KeyError(node_id)


def parse_override(text: str) -> tuple[str, str, Any]:
    """``"node.param=value"`` -> ``(node, param, value)``; the value is parsed as JSON when it
    can be (numbers, booleans, lists), else taken as a string."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise GraphError(f"--set {text!r} is not of the form NODE.PARAM=VALUE", hint="e.g. --set ao.samples=32")
    target, raw = text.split("=", 1)
    node, name = target.split(".", 1)
    # The graph files' strict reader: NaN, Infinity, 1e999 and absurd nesting are refused here,
    # naming the --set, rather than reaching the parameter check or the cache key.
    try:
        is_json, value = parse_json_value(raw, what=f"--set {text if len(text) <= 60 else text[:50] + '...'}")
    except JsonValueError as exc:
        raise GraphError(str(exc)) from None
    return node, name, value if is_json else raw


def apply_overrides(graph: Graph, overrides: Iterable[str | tuple[str, str, Any]]) -> Graph:
    """A copy of ``graph`` with parameter overrides applied (validated later with the rest)."""
    g = graph.copy()
    for item in overrides:
        node, name, value = parse_override(item) if isinstance(item, str) else item
        g.set_param(node, name, value)
    return g


def validate_params(cls: type[Pass], raw: Mapping[str, Any], *, file: str | None, node: str) -> tuple[Any, dict]:
    """Check raw parameter values against ``cls``'s declaration; return ``(Params, canonical)``."""
    infos = cls.param_info
    values: dict[str, Any] = {}
    for name, value in raw.items():
        info = infos.get(name)
        if info is None:
            close = difflib.get_close_matches(name, list(infos), n=1)
            hint = (f"did you mean '{close[0]}'?" if close else
                    (f"its parameters are: {', '.join(infos)}" if infos else "this pass takes no parameters"))
            raise ParameterError(f"unknown parameter '{name}'", file=file, node=node, param=name, hint=hint,
                                 pass_name=cls.name)
        coerced, why = info.check(value)
        if why:
            rng = info.describe_range()
            raise ParameterError(
                f"parameter '{name}' ({info.type_name}{', ' + rng if rng else ''}) {why}", file=file, node=node,
                param=name, pass_name=cls.name,
                hint=f"the default is {info.default!r}" + (f" ({info.doc})" if info.doc else ""),
            )
        values[name] = coerced
    canonical = {}
    for name, info in infos.items():
        v = values.get(name, info.default)
        v, _ = info.check(v)
        canonical[name] = list(v) if isinstance(v, tuple) else v
    try:
        params = cls.Params(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in canonical.items()})
    except RenderGraphError as exc:  # a Params.__post_init__ cross-check (e.g. lengths that must agree)
        raise ParameterError(str(exc), file=file, node=node, param=exc.param, pass_name=cls.name) from None
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"invalid parameters: {exc}", file=file, node=node, pass_name=cls.name) from None
    return params, canonical


def compile_graph(graph: Graph, *, outputs: Sequence[PortRef | str] | None = None,
                  context: RunContext | None = None) -> Plan:
    """Validate ``graph``, prune it to ``outputs`` (default: the graph's own) and schedule it.

    Raises:
        RenderGraphError: the first problem found, with file/node/port named.
    """
    file = graph.source
    context = context or RunContext(graph_file=file, graph_scene=graph.scene)
    classes: dict[str, type[Pass]] = {}
    planned: dict[str, PlannedNode] = {}

    for spec in graph.nodes.values():
        try:
            cls = get_pass(spec.pass_name)
        except RenderGraphError as exc:
            raise type(exc)(f"{exc}", file=file, node=spec.id, **{"unknown": spec.pass_name}) from None
        classes[spec.id] = cls
        params, canonical = validate_params(cls, spec.params, file=file, node=spec.id)
        try:
            out_ports: dict[str, Output] = cls.resolve_outputs(params, context)
        except RenderGraphError as exc:
            if exc.node is None:
                raise type(exc)(str(exc), node=spec.id, pass_name=cls.name) from None
            raise
        planned[spec.id] = PlannedNode(spec.id, cls, params, canonical, dict(spec.inputs),
                                       {k: o.spec for k, o in out_ports.items()})

    # Wiring: every connected input points at an existing output of a matching type.
    for spec in graph.nodes.values():
        cls = classes[spec.id]
        for port, ref in spec.inputs.items():
            where = dict(file=file, node=spec.id, port=port, pass_name=cls.name)
            if port not in cls.inputs:
                close = difflib.get_close_matches(port, list(cls.inputs), n=1)
                raise ConnectionError_(
                    f"has no input '{port}'", **where,
                    hint=f"did you mean '{close[0]}'?" if close else
                    (f"its inputs are: {', '.join(cls.inputs)}" if cls.inputs else "this pass takes no inputs"),
                )
            if ref.node not in graph.nodes:
                close = difflib.get_close_matches(ref.node, list(graph.nodes), n=1)
                raise ConnectionError_(
                    f"input '{port}' is wired to '{ref}', but there is no node '{ref.node}'", **where,
                    hint=f"did you mean '{close[0]}.{ref.port}'?" if close else f"the nodes are: {', '.join(graph.nodes)}",
                )
            producer = planned[ref.node]
            if ref.port not in producer.output_specs:
                close = difflib.get_close_matches(ref.port, list(producer.output_specs), n=1)
                raise ConnectionError_(
                    f"input '{port}' is wired to '{ref}', but node '{ref.node}' ({producer.pass_cls.name}) has no "
                    f"output '{ref.port}'", **where,
                    hint=f"did you mean '{ref.node}.{close[0]}'?" if close else
                    f"its outputs are: {', '.join(producer.output_specs)}",
                )
            got = producer.output_specs[ref.port]
            want = cls.inputs[port].spec
            if not got.satisfies(want):
                raise BufferTypeError(
                    f"input '{port}' expects {want.describe()}, got {got.describe()} from '{ref}'", **where,
                    hint="wire a matching output, or insert a pass that converts it explicitly",
                    expected=want, got=got,
                )
        for port, inp in cls.inputs.items():
            if not inp.optional and port not in spec.inputs:
                candidates = [f"{n}.{p}" for n, pn in planned.items() if n != spec.id
                              for p, s in pn.output_specs.items() if s.satisfies(inp.spec)]
                hint = (f"wire it, e.g. \"{port}\": \"{candidates[0]}\"" if candidates else
                        f"wire it to an output of type {inp.spec.describe()}")
                raise ConnectionError_(f"required input '{port}' ({inp.spec.describe()}) is not connected",
                                       file=file, node=spec.id, port=port, pass_name=cls.name, hint=hint)

    dag = graph.to_networkx()
    cycle = None
    if not nx.is_directed_acyclic_graph(dag):  # cheap check first; find_cycle only on failure
        cycle = nx.find_cycle(dag)
    if cycle:
        path = [u for u, _ in cycle] + [cycle[0][0]]
        raise CycleError(f"the graph has a cycle: {' -> '.join(path)}", file=file, node=path[0],
                         hint="a pass cannot depend on its own output; remove one of these connections", cycle=path)

    requested = [PortRef.parse(r, file=file, what="requested output") for r in (outputs or graph.outputs)]
    if not requested:
        raise GraphError("no outputs requested", file=file,
                         hint='list what to compute in "outputs": ["node.port", ...] or pass --output NODE.PORT')
    for ref in requested:
        if ref.node not in planned:
            close = difflib.get_close_matches(ref.node, list(planned), n=1)
            raise GraphError(f"requested output '{ref}' names no node '{ref.node}'", file=file,
                             hint=f"did you mean '{close[0]}.{ref.port}'?" if close else f"the nodes are: {', '.join(planned)}")
        if ref.port not in planned[ref.node].output_specs:
            close = difflib.get_close_matches(ref.port, list(planned[ref.node].output_specs), n=1)
            raise GraphError(f"requested output '{ref}': node '{ref.node}' has no output '{ref.port}'", file=file,
                             node=ref.node, port=ref.port,
                             hint=f"did you mean '{ref.node}.{close[0]}'?" if close else
                             f"its outputs are: {', '.join(planned[ref.node].output_specs)}")

    # Pruning: keep what the requested outputs depend on.
    needed: set[str] = set()
    stack = [ref.node for ref in requested]
    while stack:  # one reverse walk from every requested node
        n = stack.pop()
        if n not in needed:
            needed.add(n)
            stack.extend(dag.predecessors(n))
    want = ", ".join(str(r) for r in requested)
    pruned = {n: f"not needed for the requested outputs ({want})" for n in graph.nodes if n not in needed}
    for n in dag.nodes:
        dag.nodes[n]["pruned"] = n in pruned

    # Deterministic order: topological, ties broken by declaration order.
    sub = nx.DiGraph(dag.subgraph(needed))  # a copy: sorting a subgraph *view* is several times slower
    index = {n: i for i, n in enumerate(graph.nodes)}
    order_ids = list(nx.lexicographical_topological_sort(sub, key=lambda n: index[n]))

    demanded: dict[str, set[str]] = {n: set() for n in order_ids}
    for ref in requested:
        demanded[ref.node].add(ref.port)
    last_use: dict[PortRef, str] = {}
    for n in order_ids:
        for ref in planned[n].inputs.values():
            demanded[ref.node].add(ref.port)
            last_use[ref] = n  # later consumers overwrite earlier ones: order_ids is run order
    order = []
    for n in order_ids:
        node = planned[n]
        node.demanded = frozenset(demanded[n])
        order.append(node)
    return Plan(graph=graph, order=order, pruned=pruned, requested=requested, last_use=last_use, dag=dag)

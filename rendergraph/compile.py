"""From a :class:`~rendergraph.graph.Graph` to a validated, pruned, scheduled :class:`Plan`.

Everything that can be checked without running a pass is checked here, before anything
runs: pass names, parameters (name, type, range), wiring (nodes and ports exist, required
inputs connected, buffer types agree), cycles and requested outputs.  Each problem is one
:class:`~rendergraph.errors.RenderGraphError` whose message names the file, node and port
and says how to fix it; :func:`compile_graph` collects every problem it can find and raises
the one, or a :class:`~rendergraph.errors.GraphValidationError` listing all of them.
"""

from __future__ import annotations

import difflib
import warnings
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
    raise_problems,
)
from .graph import Graph, PortRef
from .jsonfile import JsonValueError, parse_json_value
from .passdef import Output, Pass
from .registry import get_pass
from .warn import RenderGraphWarning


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
        warnings: what the passes found doubtful about the plan (:class:`PlanWarning`).
    """

    graph: Graph
    order: list[PlannedNode]
    pruned: dict[str, str]
    requested: list[PortRef]
    last_use: dict[PortRef, str] = field(default_factory=dict)
    dag: nx.DiGraph = field(default_factory=nx.DiGraph)
    warnings: list[str] = field(default_factory=list)

    def node(self, node_id: str) -> PlannedNode:
        for n in self.order:
            if n.id == node_id:
                return n
        raise KeyError(node_id)

    def consumers(self) -> dict[str, list[str]]:
        """``{node_id: [ids of the scheduled nodes that read one of its outputs]}``."""
        out: dict[str, list[str]] = {n.id: [] for n in self.order}
        for n in self.order:
            for ref in n.inputs.values():
                if n.id not in out.setdefault(ref.node, []):
                    out[ref.node].append(n.id)
        return out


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
    """Check raw parameter values against ``cls``'s declaration; return ``(Params, canonical)``.

    Raises:
        ParameterError: the one problem; :class:`~rendergraph.errors.GraphValidationError`
            when several parameters are wrong.
    """
    params, canonical, problems = _check_params(cls, raw, file=file, node=node)
    raise_problems(problems, file=file)
    return params, canonical


def _check_params(cls: type[Pass], raw: Mapping[str, Any], *, file: str | None, node: str
                  ) -> tuple[Any, dict[str, Any], list[RenderGraphError]]:
    """``(Params, canonical, [])``, or ``(None, {}, problems)`` with one problem per bad
    parameter (each is checked on its own, so all of them are reported at once)."""
    infos = cls.param_info
    values: dict[str, Any] = {}
    problems: list[RenderGraphError] = []
    for name, value in raw.items():
        info = infos.get(name)
        if info is None:
            close = difflib.get_close_matches(name, list(infos), n=1)
            hint = (f"did you mean '{close[0]}'?" if close else
                    (f"its parameters are: {', '.join(infos)}" if infos else "this pass takes no parameters"))
            problems.append(ParameterError(f"unknown parameter '{name}'", file=file, node=node, param=name, hint=hint,
                                           pass_name=cls.name))
            continue
        coerced, why = info.check(value)
        if why:
            rng = info.describe_range()
            problems.append(ParameterError(
                f"parameter '{name}' ({info.type_name}{', ' + rng if rng else ''}) {why}", file=file, node=node,
                param=name, pass_name=cls.name,
                hint=f"the default is {info.default!r}" + (f" ({info.doc})" if info.doc else ""),
            ))
            continue
        values[name] = coerced
    if problems:
        return None, {}, problems  # the cross-field checks below would only repeat them
    canonical = {}
    for name, info in infos.items():
        v = values.get(name, info.default)
        v, _ = info.check(v)
        canonical[name] = list(v) if isinstance(v, tuple) else v
    try:
        params = cls.Params(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in canonical.items()})
    except ParameterError as exc:  # a Params.__post_init__ cross-check (e.g. lengths that must agree)
        return None, {}, [exc.with_context(file=file, node=node, pass_name=cls.name)]
    except RenderGraphError as exc:
        return None, {}, [ParameterError(exc.message, file=exc.file or file, node=exc.node or node, param=exc.param,
                                         hint=exc.hint, **{"pass_name": cls.name, **exc.extra})]
    except (TypeError, ValueError) as exc:
        return None, {}, [ParameterError(f"invalid parameters: {exc}", file=file, node=node, pass_name=cls.name)]
    return params, canonical, []


def compile_graph(graph: Graph, *, outputs: Sequence[PortRef | str] | None = None,
                  context: RunContext | None = None) -> Plan:
    """Validate ``graph``, prune it to ``outputs`` (default: the graph's own) and schedule it.

    The phases: resolve each node's pass, parameters and output ports; check the wiring;
    check for cycles; check the requested outputs; then prune and schedule.  The checks
    collect every problem they can see (a node whose pass is unknown is left out of the
    checks that need its ports; cycles are not looked for while an input names a node that
    does not exist, since fixing it rewires the graph) and report them together.

    Raises:
        RenderGraphError: the problem, when there is one (its own class: ``ParameterError``,
            ``BufferTypeError``, ...); :class:`~rendergraph.errors.GraphValidationError`,
            whose ``problems`` lists them, when there are several.
    """
    file = graph.source
    context = context or RunContext(graph_file=file, graph_scene=graph.scene)
    problems: list[RenderGraphError] = []
    nodes = _resolve_nodes(graph, context, problems)
    dangling = _check_wiring(graph, nodes, problems)
    dag = graph.to_networkx()
    if not dangling:
        _check_cycles(dag, file, problems)
    requested = _check_requested(graph, outputs, nodes, problems)
    raise_problems(problems, file=file)
    planned = {nid: n.planned for nid, n in nodes.items() if n.planned is not None}
    needed, pruned = _prune(graph, dag, requested)
    plan = _schedule(graph, dag, planned, needed, pruned, requested)
    _warn_about_plan(plan)
    return plan


class PlanWarning(RenderGraphWarning):
    """The graph is valid and will run, but probably not as meant (a pass's
    :meth:`~rendergraph.passdef.Pass.plan_warnings`: supersampled buffers nothing resolves)."""


def _warn_about_plan(plan: Plan) -> None:
    """Phase 7: ask each scheduled node's pass what looks wrong about how the plan uses it;
    keep the messages in ``plan.warnings`` and issue each as a :class:`PlanWarning`."""
    for n in plan.order:
        for message in n.pass_cls.plan_warnings(n, plan):
            text = " ".join(filter(None, [f"{plan.graph.source}:" if plan.graph.source else "",
                                          f"node '{n.id}' ({n.pass_cls.name}): {message}"]))
            plan.warnings.append(text)
            warnings.warn(text, PlanWarning, stacklevel=3)


@dataclass(slots=True)
class _Resolved:
    """What phase 1 learned of one node; ``None`` where a problem stopped it."""

    cls: type[Pass] | None = None
    output_specs: dict[str, TypeSpec] | None = None  # known even when the params are bad, unless dynamic
    planned: PlannedNode | None = None


def _resolve_nodes(graph: Graph, context: RunContext, problems: list[RenderGraphError]) -> dict[str, _Resolved]:
    """Phase 1: each node's pass class, validated parameters and output ports."""
    file = graph.source
    nodes: dict[str, _Resolved] = {}
    for spec in graph.nodes.values():
        try:
            cls = get_pass(spec.pass_name)
        except RenderGraphError as exc:
            problems.append(exc.with_context(file=file, node=spec.id))
            nodes[spec.id] = _Resolved()
            continue
        params, canonical, bad = _check_params(cls, spec.params, file=file, node=spec.id)
        if bad:
            problems.extend(bad)
            # Consumers' wiring can still be checked against ports that do not depend on params.
            nodes[spec.id] = _Resolved(cls, None if cls.dynamic_outputs else
                                       {k: o.spec for k, o in cls.outputs.items()})
            continue
        try:
            out_ports: dict[str, Output] = cls.resolve_outputs(params, context)
        except RenderGraphError as exc:
            problems.append(exc.with_context(node=spec.id, pass_name=cls.name))
            nodes[spec.id] = _Resolved(cls)
            continue
        specs = {k: o.spec for k, o in out_ports.items()}
        nodes[spec.id] = _Resolved(cls, specs, PlannedNode(spec.id, cls, params, canonical, dict(spec.inputs), specs))
    return nodes


def _check_wiring(graph: Graph, nodes: dict[str, _Resolved], problems: list[RenderGraphError]) -> bool:
    """Phase 2: every connected input points at an existing output of a matching type, and
    every required input is connected.  Returns whether some input names a missing node."""
    file = graph.source
    dangling = False
    for spec in graph.nodes.values():
        cls = nodes[spec.id].cls
        if cls is None:
            continue  # unknown pass: its ports are unknown
        suggested: list[str] = []  # inputs a misspelt port probably meant
        for port, ref in spec.inputs.items():
            where = dict(file=file, node=spec.id, port=port, pass_name=cls.name)
            if port not in cls.inputs:
                close = difflib.get_close_matches(port, list(cls.inputs), n=1)
                suggested += close
                problems.append(ConnectionError_(
                    f"has no input '{port}'", **where,
                    hint=f"did you mean '{close[0]}'?" if close else
                    (f"its inputs are: {', '.join(cls.inputs)}" if cls.inputs else "this pass takes no inputs"),
                ))
                continue
            if ref.node not in graph.nodes:
                dangling = True
                close = difflib.get_close_matches(ref.node, list(graph.nodes), n=1)
                problems.append(ConnectionError_(
                    f"input '{port}' is wired to '{ref}', but there is no node '{ref.node}'", **where,
                    hint=f"did you mean '{close[0]}.{ref.port}'?" if close else f"the nodes are: {', '.join(graph.nodes)}",
                ))
                continue
            producer = nodes[ref.node]
            if producer.output_specs is None:
                continue  # the producer's own problem is reported; its ports are unknown
            if ref.port not in producer.output_specs:
                close = difflib.get_close_matches(ref.port, list(producer.output_specs), n=1)
                problems.append(ConnectionError_(
                    f"input '{port}' is wired to '{ref}', but node '{ref.node}' ({producer.cls.name}) "
                    f"has no output '{ref.port}'", **where,
                    hint=f"did you mean '{ref.node}.{close[0]}'?" if close else
                    f"its outputs are: {', '.join(producer.output_specs)}",
                ))
                continue
            got = producer.output_specs[ref.port]
            want = cls.inputs[port].spec
            if not got.satisfies(want):
                problems.append(BufferTypeError(
                    f"input '{port}' expects {want.describe()}, got {got.describe()} from '{ref}'", **where,
                    hint="wire a matching output, or insert a pass that converts it explicitly",
                    expected=want, got=got,
                ))
        for port, inp in cls.inputs.items():
            if not inp.optional and port not in spec.inputs and port not in suggested:
                candidates = [f"{n}.{p}" for n, other in nodes.items() if n != spec.id and other.output_specs
                              for p, s in other.output_specs.items() if s.satisfies(inp.spec)]
                hint = (f"wire it, e.g. \"{port}\": \"{candidates[0]}\"" if candidates else
                        f"wire it to an output of type {inp.spec.describe()}")
                problems.append(ConnectionError_(f"required input '{port}' ({inp.spec.describe()}) is not connected",
                                                 file=file, node=spec.id, port=port, pass_name=cls.name, hint=hint))
    return dangling


def _check_cycles(dag: nx.DiGraph, file: str | None, problems: list[RenderGraphError]) -> None:
    """Phase 3: no node depends on its own output (one cycle is reported, as its path)."""
    if nx.is_directed_acyclic_graph(dag):  # cheap check first; find_cycle only on failure
        return
    cycle = nx.find_cycle(dag)
    path = [u for u, _ in cycle] + [cycle[0][0]]
    problems.append(CycleError(f"the graph has a cycle: {' -> '.join(path)}", file=file, node=path[0],
                               hint="a pass cannot depend on its own output; remove one of these connections",
                               cycle=path))


def _check_requested(graph: Graph, outputs: Sequence[PortRef | str] | None, nodes: dict[str, _Resolved],
                     problems: list[RenderGraphError]) -> list[PortRef]:
    """Phase 4: at least one requested output, each an existing node's existing port."""
    file = graph.source
    requested: list[PortRef] = []
    unreadable = False
    for r in outputs or graph.outputs:
        try:
            requested.append(PortRef.parse(r, file=file, what="requested output"))
        except RenderGraphError as exc:
            problems.append(exc)
            unreadable = True
    if not requested and not unreadable:
        problems.append(GraphError("no outputs requested", file=file,
                                   hint='list what to compute in "outputs": ["node.port", ...] or pass --output NODE.PORT'))
    for ref in requested:
        if ref.node not in nodes:
            close = difflib.get_close_matches(ref.node, list(nodes), n=1)
            problems.append(GraphError(
                f"requested output '{ref}' names no node '{ref.node}'", file=file,
                hint=f"did you mean '{close[0]}.{ref.port}'?" if close else f"the nodes are: {', '.join(nodes)}"))
            continue
        specs = nodes[ref.node].output_specs
        if specs is not None and ref.port not in specs:
            close = difflib.get_close_matches(ref.port, list(specs), n=1)
            problems.append(GraphError(
                f"requested output '{ref}': node '{ref.node}' has no output '{ref.port}'", file=file,
                node=ref.node, port=ref.port,
                hint=f"did you mean '{ref.node}.{close[0]}'?" if close else f"its outputs are: {', '.join(specs)}"))
    return requested


def _prune(graph: Graph, dag: nx.DiGraph, requested: list[PortRef]) -> tuple[set[str], dict[str, str]]:
    """Phase 5: keep what the requested outputs depend on; ``(needed, {pruned: reason})``."""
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
    return needed, pruned


def _schedule(graph: Graph, dag: nx.DiGraph, planned: dict[str, PlannedNode], needed: set[str],
              pruned: dict[str, str], requested: list[PortRef]) -> Plan:
    """Phase 6: a deterministic topological order (ties broken by declaration order), what
    each node must produce, and the last consumer of every buffer."""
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

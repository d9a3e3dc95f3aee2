"""Running a :class:`~rendergraph.compile.Plan`: keys, cache look-ups, passes, dumps, report.

The executor works in two sweeps over the scheduled nodes:

1. **Forward, keys only.**  Each node's content key is computed from its pass, code
   version, canonical parameters, its inputs' keys and (for sources) a file-content token.
   No pass runs.
2. **Backward, what must run.**  Starting from the requested outputs (and the nodes to
   dump), a node whose needed outputs are all cached is served from the cache and its own
   inputs are not needed; otherwise it runs and everything it reads is needed.

Then the nodes run in order.  A buffer leaves the working set as soon as its last consumer
has run, unless it was requested (the memory cache may keep its own reference).  Every
output is checked against its declared spec -- shape, dtype, and no NaN/Inf (``+inf`` only
where the spec allows it) -- before anyone downstream sees it.
"""

from __future__ import annotations

import json
import sys
import time
import tracemalloc
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .cache import DiskCache, MemoryCache, node_key, output_key
from .compile import Plan, PlannedNode, apply_overrides, compile_graph
from .context import RunContext
from .dump import make_dump
from .errors import PassExecutionError, RenderGraphError
from .graph import Graph, PortRef

ProgressFn = Callable[[int, int, str, str, str, float], None]


@dataclass
class NodeReport:
    """One node's entry in the run report."""

    node: str
    pass_name: str
    status: str  # "ran" | "cached" | "skipped" | "pruned"
    seconds: float = 0.0
    peak_bytes: int = 0
    outputs: dict[str, dict[str, Any]] = field(default_factory=dict)
    key: str = ""
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"node": self.node, "pass": self.pass_name, "status": self.status,
                             "seconds": round(self.seconds, 6), "peak_bytes": self.peak_bytes,
                             "outputs": self.outputs}
        if self.key:
            d["key"] = self.key
        if self.reason:
            d["reason"] = self.reason
        return d


@dataclass
class RunResult:
    """What :meth:`Executor.run` returns.

    Attributes:
        outputs: ``{"node.port": value}`` for every requested output.
        nodes: one :class:`NodeReport` per graph node, in schedule order then pruned ones.
        plan: the compiled plan.
        seconds: wall time of the whole run (compile included).
        cache_events: corrupt cache entries that were discarded.
        dumped: EXR files written.
    """

    outputs: dict[str, Any]
    nodes: list[NodeReport]
    plan: Plan
    seconds: float
    cache_events: list[str] = field(default_factory=list)
    dumped: list[str] = field(default_factory=list)

    def __getitem__(self, ref: str | PortRef) -> Any:
        return self.outputs[str(ref)]

    def status(self, node: str) -> str:
        return next(n.status for n in self.nodes if n.node == node)

    def ran(self) -> list[str]:
        return [n.node for n in self.nodes if n.status == "ran"]

    def report(self) -> dict[str, Any]:
        """The JSON run report (``--report FILE.json``)."""
        counts: dict[str, int] = {}
        for n in self.nodes:
            counts[n.status] = counts.get(n.status, 0) + 1
        return {
            "graph": self.plan.graph.source,
            "name": self.plan.graph.name,
            "requested": [str(r) for r in self.plan.requested],
            "totals": {"seconds": round(self.seconds, 6),
                       "pass_seconds": round(sum(n.seconds for n in self.nodes), 6),
                       "peak_bytes": max((n.peak_bytes for n in self.nodes), default=0),
                       "nodes": len(self.nodes), **counts},
            "cache_events": self.cache_events,
            "dumped": self.dumped,
            "nodes": [n.to_json() for n in self.nodes],
        }


class Executor:
    """Runs graphs, keeping an in-memory cache (and optionally a disk cache) between runs.

    Args:
        cache_dir: directory of the on-disk cache, or ``None`` for memory only.
        memory_cache_bytes: budget of the in-process cache; 0 disables it.
        measure_memory: trace Python-side allocations per node (``tracemalloc``) for the
            report's ``peak_bytes``.  Arrays allocated inside numba kernels are not seen.

    Re-running the same graph with one parameter changed recomputes only that node and its
    descendants::

        ex = Executor()
        ex.run(g)
        g.set_param("ao", "samples", 32)
        ex.run(g)          # only "ao" and what reads it run
    """

    def __init__(self, *, cache_dir: str | Path | None = None, memory_cache_bytes: int = 2 << 30,
                 measure_memory: bool = False) -> None:
        self.memory = MemoryCache(memory_cache_bytes)
        self.disk = DiskCache(cache_dir) if cache_dir is not None else None
        self.measure_memory = measure_memory
        self._plan_cache: tuple[str, Plan] | None = None

    def run(
        self,
        graph: Graph,
        *,
        outputs: Sequence[PortRef | str] | None = None,
        overrides: Iterable[str | tuple[str, str, Any]] = (),
        scene: str | None = None,
        dump_dir: str | Path | None = None,
        dump_nodes: Iterable[str] | None = None,
        dump_file: str | Path | None = None,
        dump_precision: str = "auto",
        progress: ProgressFn | None = None,
        force: Iterable[str] = (),
    ) -> RunResult:
        """Validate, prune, schedule and run ``graph``.

        Args:
            outputs: outputs to compute (default: the graph's ``outputs``).
            overrides: parameter overrides, ``"node.param=value"`` or tuples.
            scene: scene override (``--scene``).
            dump_dir: write each executed node's outputs to ``dump_dir/<node>.exr``.
            dump_nodes: restrict dumping to these node ids.
            dump_file: write every dumped node into this one multi-layer EXR instead.
            dump_precision: ``"auto"``, ``"half"`` or ``"float"`` (see :mod:`rendergraph.dump`).
            progress: called after each node with ``(i, n, node, pass, status, seconds)``.
            force: node ids to run even when their outputs are cached (for timing them).
        """
        force = set(force)
        t0 = time.perf_counter()
        if overrides:
            graph = apply_overrides(graph, overrides)
        context = RunContext(graph_file=graph.source, graph_scene=graph.scene, scene_override=scene)
        plan = self._compile(graph, outputs, context)
        dumper = make_dump(dump_dir=dump_dir, dump_file=dump_file, nodes=dump_nodes, precision=dump_precision)

        instances = {n.id: n.pass_cls(n.params, node_id=n.id, demanded=n.demanded, context=context)
                     for n in plan.order}

        # 1. Forward: keys.
        node_keys, out_keys, token_seconds = self._plan_keys(plan, instances)

        # 2. Backward: which outputs are needed, which nodes must run.
        needed: set[PortRef] = set(plan.requested)
        if dumper is not None:
            needed |= dumper.start(plan, graph)
        cached_values: dict[PortRef, Any] = {}
        must_run: set[str] = set()
        for n in reversed(plan.order):
            want = [p for p in n.demanded if PortRef(n.id, p) in needed]
            if not want:
                continue
            hits = {}
            for port in want:
                ref = PortRef(n.id, port)
                v = self._lookup(out_keys[ref], n.output_specs[port], f"node '{n.id}' output '{port}'")
                if v is None:
                    break
                hits[ref] = v
            if len(hits) == len(want) and n.id not in force:
                cached_values.update(hits)
            else:
                must_run.add(n.id)
                needed |= set(n.inputs.values())

        # 3. Run.
        values: dict[PortRef, Any] = {}
        reports: list[NodeReport] = []
        dumped: list[str] = []
        tracing_here = False
        if self.measure_memory and not tracemalloc.is_tracing():
            tracemalloc.start()
            tracing_here = True
        try:
            for i, n in enumerate(plan.order):
                rep = NodeReport(n.id, n.pass_cls.name, "skipped", key=node_keys[n.id],
                                 seconds=token_seconds[n.id])
                if n.id in must_run:
                    inputs = {port: values[ref] for port, ref in n.inputs.items()}
                    result, run_seconds, rep.peak_bytes = self._run_node(n, instances[n.id], inputs)
                    rep.seconds += run_seconds
                    rep.status = "ran"
                    for port, value in result.items():
                        ref = PortRef(n.id, port)
                        self._store(out_keys[ref], value, n.output_specs[port])
                        if ref in needed:
                            values[ref] = value
                else:
                    mine = {ref: v for ref, v in cached_values.items() if ref.node == n.id}
                    if mine:
                        rep.status = "cached"
                        values.update(mine)
                    elif all(self._has(out_keys[PortRef(n.id, p)]) for p in n.demanded):
                        rep.status = "cached"  # in the cache, and not even loaded: no consumer runs
                    else:
                        rep.reason = "outputs not needed: every consumer was served from the cache"
                rep.outputs = {ref.port: _describe_value(v) for ref, v in values.items() if ref.node == n.id}
                if dumper is not None:
                    dumper.node_done(n, {r.port: v for r, v in values.items() if r.node == n.id},
                                     key=node_keys[n.id])
                # Release buffers whose last consumer has now run.
                for ref in n.inputs.values():
                    if plan.last_use.get(ref) == n.id and ref not in plan.requested:
                        values.pop(ref, None)
                for ref in [r for r in values if r.node == n.id and r not in plan.requested
                            and r not in plan.last_use]:
                    values.pop(ref)  # produced but only needed for a dump
                reports.append(rep)
                if progress is not None:
                    progress(i + 1, len(plan.order), n.id, n.pass_cls.name, rep.status, rep.seconds)
            if dumper is not None:
                dumped = dumper.close()
        finally:
            if tracing_here:
                tracemalloc.stop()

        for nid, reason in plan.pruned.items():
            reports.append(NodeReport(nid, graph.nodes[nid].pass_name, "pruned", reason=reason))
        outs = {str(ref): values[ref] for ref in plan.requested}
        return RunResult(outputs=outs, nodes=reports, plan=plan, seconds=time.perf_counter() - t0,
                         cache_events=list(self.disk.events) if self.disk else [], dumped=dumped)

    def keys(self, graph: Graph, *, outputs: Sequence[PortRef | str] | None = None,
             overrides: Iterable[str | tuple[str, str, Any]] = (), scene: str | None = None) -> dict[str, str]:
        """The content key of every node :meth:`run` would schedule, computed without running
        any pass (sources do read their files, to key them)."""
        if overrides:
            graph = apply_overrides(graph, overrides)
        context = RunContext(graph_file=graph.source, graph_scene=graph.scene, scene_override=scene)
        plan = self._compile(graph, outputs, context)
        instances = {n.id: n.pass_cls(n.params, node_id=n.id, demanded=n.demanded, context=context)
                     for n in plan.order}
        return self._plan_keys(plan, instances)[0]

    # -- pieces ------------------------------------------------------------------------------

    def _plan_keys(self, plan: Plan, instances: dict[str, Any]
                   ) -> tuple[dict[str, str], dict[PortRef, str], dict[str, float]]:
        """Forward over the schedule: each node's key from its pass, code version, canonical
        parameters, its inputs' keys and (for sources) a file-content token.  Returns
        ``(node_keys, output_keys, token_seconds)``."""
        out_keys: dict[PortRef, str] = {}
        node_keys: dict[str, str] = {}
        token_seconds: dict[str, float] = {}
        for n in plan.order:
            inst = instances[n.id]
            t_token = time.perf_counter()
            token = self._token(n, inst)
            # A source reads its files to key them (and keeps what it read for run()): that
            # time is the node's, so the report counts it.
            token_seconds[n.id] = time.perf_counter() - t_token
            in_keys = {port: out_keys[ref] for port, ref in sorted(n.inputs.items())}
            k = node_key(n.pass_cls.name, n.pass_cls.code_version(), n.canonical_params, in_keys, token)
            node_keys[n.id] = k
            for port in n.output_specs:
                out_keys[PortRef(n.id, port)] = output_key(k, port)
        return node_keys, out_keys, token_seconds

    def _compile(self, graph: Graph, outputs: Sequence[PortRef | str] | None, context: RunContext) -> Plan:
        """Compile, reusing the last plan when graph, outputs and context are unchanged.

        Plans of graphs with dynamic-output passes (whose ports depend on a file) are not
        reused, since the file may have changed.
        """
        fingerprint = json.dumps([graph.to_json(), graph.source, [str(o) for o in outputs or ()],
                                  context.graph_file, context.graph_scene, context.scene_override],
                                 sort_keys=True, default=str)
        if self._plan_cache is not None and self._plan_cache[0] == fingerprint:
            return self._plan_cache[1]
        plan = compile_graph(graph, outputs=outputs, context=context)
        if not any(n.pass_cls.dynamic_outputs for n in plan.order):
            self._plan_cache = (fingerprint, plan)
        return plan

    @staticmethod
    def _token(n: PlannedNode, inst: Any) -> str | None:
        try:
            return inst.cache_token()
        except RenderGraphError as exc:
            if exc.node is None:
                raise type(exc)(str(exc), node=n.id, pass_name=n.pass_cls.name) from exc
            raise

    def _lookup(self, key: str, spec: Any, where: str) -> Any | None:
        v = self.memory.get(key)
        if v is None and self.disk is not None:
            v = self.disk.get(key, spec, where=where)
            if v is not None:
                _freeze(v)
                self.memory.put(key, v)
        return v

    def _has(self, key: str) -> bool:
        return key in self.memory or (self.disk is not None and key in self.disk)

    def _store(self, key: str, value: Any, spec: Any) -> None:
        self.memory.put(key, value)
        if self.disk is not None:
            self.disk.put(key, value, spec)

    def _run_node(self, n: PlannedNode, inst: Any, inputs: dict[str, Any]) -> tuple[dict[str, Any], float, int]:
        for port, inp in n.pass_cls.inputs.items():
            inputs.setdefault(port, None)
        if self.measure_memory and tracemalloc.is_tracing():
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
        t = time.perf_counter()
        try:
            result = inst.run(**inputs)
        except RenderGraphError as exc:
            if exc.node is None:
                raise type(exc)(str(exc), node=n.id, pass_name=n.pass_cls.name) from exc
            raise
        except Exception as exc:
            raise PassExecutionError(f"the pass raised {type(exc).__name__}: {exc}", node=n.id,
                                     pass_name=n.pass_cls.name,
                                     hint="run with --debug for the traceback") from exc
        seconds = time.perf_counter() - t
        peak = 0
        if self.measure_memory and tracemalloc.is_tracing():
            peak = max(0, tracemalloc.get_traced_memory()[1] - base)
        if not isinstance(result, dict):
            raise PassExecutionError(f"run() returned {type(result).__name__}, expected a dict of outputs",
                                     node=n.id, pass_name=n.pass_cls.name)
        missing = [p for p in n.demanded if p not in result]
        if missing:
            raise PassExecutionError(f"run() did not return demanded output(s) {', '.join(missing)}", node=n.id,
                                     pass_name=n.pass_cls.name)
        checked = {}
        for port, value in result.items():
            if port not in n.output_specs:
                raise PassExecutionError(f"run() returned undeclared output '{port}'", node=n.id, port=port,
                                         pass_name=n.pass_cls.name)
            spec = n.output_specs[port]
            why = spec.check_array(value)
            if why:
                raise PassExecutionError(f"output '{port}' is not a valid {spec.describe()}: {why}", node=n.id,
                                         port=port, pass_name=n.pass_cls.name)
            _freeze(value)
            checked[port] = value
        return checked, seconds, peak


def _freeze(value: Any) -> None:
    # Buffers are shared by every consumer and the caches: nobody may edit one in place.
    if isinstance(value, np.ndarray):
        value.flags.writeable = False


def _describe_value(v: Any) -> dict[str, Any]:
    if isinstance(v, np.ndarray):
        return {"shape": list(v.shape), "dtype": str(v.dtype)}
    return {"shape": None, "dtype": type(v).__name__}


def run(graph: Graph | str | Path, **kwargs: Any) -> RunResult:
    """Load (if a path) and run a graph with a fresh :class:`Executor`; see :meth:`Executor.run`."""
    cache_dir = kwargs.pop("cache_dir", None)
    g = graph if isinstance(graph, Graph) else Graph.load(graph)
    return Executor(cache_dir=cache_dir).run(g, **kwargs)


def terminal_progress(stream: Any = None) -> ProgressFn | None:
    """A progress printer for interactive terminals, or ``None`` when output is not a terminal."""
    stream = stream or sys.stderr
    if not getattr(stream, "isatty", lambda: False)():
        return None

    def show(i: int, n: int, node: str, pass_name: str, status: str, seconds: float) -> None:
        end = "\n" if i == n else ""
        stream.write(f"\r\x1b[K[{i}/{n}] {node} ({pass_name}) {status} {seconds * 1e3:.1f} ms{end}")
        stream.flush()

    return show


def write_report(result: RunResult, path: str | Path) -> None:
    """Write the JSON run report atomically."""
    from .atomic import atomic_write

    with atomic_write(path, "w") as fh:
        json.dump(result.report(), fh, indent=2)
        fh.write("\n")


__all__ = ["Executor", "NodeReport", "RunResult", "run", "terminal_progress", "write_report"]

"""Running a :class:`~rendergraph.compile.Plan`: keys, cache look-ups, passes, observers.

:meth:`Executor.run` is a short sequence of phases:

1. **Compile** (:func:`~rendergraph.compile.compile_graph`): validate, prune, schedule.
2. **Plan keys** (forward, no pass runs): each node's content key from its pass, code
   version, canonical parameters, its inputs' keys and (for sources) a file-content token.
3. **Look up** (backward): starting from the requested outputs (and what observers ask
   for: the nodes to dump and their scenes), a node whose needed outputs are all cached is served from the cache and its own inputs are
   not needed; otherwise it must run and everything it reads is needed.
4. **Run**, in order: each node that must run gets its inputs and runs; every output is
   checked against its declared spec -- shape, dtype, and no NaN/Inf (``+inf`` only where
   the spec allows it) -- before anyone downstream sees it, then stored in the caches.
5. **Release**, after each node: a buffer leaves the working set as soon as its last
   consumer has run, unless it was requested (the memory cache may keep its own reference).

Everything else watches the run as a :class:`~rendergraph.observers.RunObserver`: EXR dumps
(:class:`~rendergraph.observers.DumpObserver`), progress
(:class:`~rendergraph.observers.TerminalProgress`, or any ``progress`` callback), per-node
memory peaks (:class:`~rendergraph.observers.MemoryObserver`) and the run report
(:class:`~rendergraph.observers.ReportObserver`).  An observer overrides any of
``on_start(plan)``, ``on_node_start(node)``, ``on_node_end(node, report, values)``,
``on_end(result)`` and ``on_abort(error)``; for example, one that records how long each node
took from its start event to its end event::

    class Timings(RunObserver):
        def __init__(self):
            self.seconds = {}

        def on_node_start(self, node):
            self._t = time.perf_counter()

        def on_node_end(self, node, report, values):
            self.seconds[node.id] = time.perf_counter() - self._t

    timings = Timings()
    Executor().run(graph, observers=[timings])

The output cache and the process memo (:data:`rendergraph.memo.MEMO`: loaded scenes,
textures, BVHs) share one :class:`~rendergraph.budget.MemoryBudget` of
``memory_cache_bytes``, and the memo's hits and misses of each run are in its report.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .budget import MemoryBudget
from .cache import DiskCache, MemoryCache, node_key, output_key
from .compile import Plan, PlannedNode, apply_overrides, compile_graph
from .context import RunContext
from .dump import make_dump
from .errors import PassExecutionError, RenderGraphError
from .graph import Graph, PortRef
from .memo import MEMO
from .observers import (
    DumpObserver,
    MemoryObserver,
    ProgressFn,
    ProgressObserver,
    ReportObserver,
    RunObserver,
    terminal_progress,
)
from .runreport import NodeReport, RunResult, write_report


@dataclass
class _Keys:
    """What the plan-keys phase computed."""

    node: dict[str, str]  # node id -> node key
    out: dict[PortRef, str]  # output -> output key
    token_seconds: dict[str, float]  # node id -> time spent keying its files


@dataclass
class _Lookup:
    """What the look-up phase decided."""

    needed: set[PortRef]  # outputs someone will read (requested, dumped, or input of a node that runs)
    cached: dict[str, dict[PortRef, Any]]  # node id -> its needed outputs that the caches serve
    must_run: set[str]  # node ids


class Executor:
    """Runs graphs, keeping an in-memory cache (and optionally a disk cache) between runs.

    Args:
        cache_dir: directory of the on-disk cache, or ``None`` for memory only.
        memory_cache_bytes: the memory budget between runs, shared by the cache of node
            outputs and the process memo (loaded scenes, textures, BVHs; see
            :mod:`rendergraph.budget`); the least recently used entry of either goes first.
            0 disables the output cache, and leaves the memo on the bound it had.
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
        self.budget = MemoryBudget(memory_cache_bytes)
        self.memory = MemoryCache(budget=self.budget)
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
        progress: ProgressFn | RunObserver | None = None,
        force: Iterable[str] = (),
        observers: Iterable[RunObserver] = (),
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
            progress: a :class:`~rendergraph.observers.RunObserver` (such as
                :func:`terminal_progress`), or a callback called after each node with
                ``(i, n, node, pass, status, seconds)``.
            force: node ids to run even when their outputs are cached (for timing them).
            observers: more :class:`~rendergraph.observers.RunObserver` s; they wrap the
                built-in ones (start events reach them first, end events last; see
                :mod:`rendergraph.observers`).
        """
        t0 = time.perf_counter()
        plan, instances = self._prepare(graph, outputs, overrides, scene)
        dumper = make_dump(dump_dir=dump_dir, dump_file=dump_file, nodes=dump_nodes, precision=dump_precision)
        report = ReportObserver()
        dumps = DumpObserver(dumper) if dumper is not None else None
        watchers = [*observers]
        if progress is not None:
            watchers.append(progress if isinstance(progress, RunObserver) else ProgressObserver(progress))
        watchers += [o for o in (dumps, report) if o is not None]
        if self.measure_memory:
            watchers.append(MemoryObserver())  # innermost: it brackets the node alone
        ending = watchers[::-1]

        self._share_budget()
        try:
            for o in watchers:
                o.on_start(plan)
            wanted = {ref for o in watchers for ref in o.needs()}
            keys = self._plan_keys(plan, instances)
            lookup = self._look_up(plan, keys, wanted, set(force))
            values = self._run_nodes(plan, instances, keys, lookup, _hooks(watchers, "on_node_start"),
                                     _hooks(ending, "on_node_end"))
        except BaseException as exc:
            for o in ending:
                o.on_abort(exc)
            raise
        result = RunResult(outputs={str(ref): values[ref] for ref in plan.requested}, nodes=report.node_reports(),
                           plan=plan, seconds=time.perf_counter() - t0,
                           cache_events=list(self.disk.events) if self.disk else [], memo=report.memo_stats())
        for i, o in enumerate(ending):
            try:
                o.on_end(result)  # the dump observer writes a multi-layer file here and fills in dumped
            except BaseException as exc:
                for rest in ending[i + 1:]:
                    rest.on_abort(exc)
                raise
        return result

    # -- phases ------------------------------------------------------------------------------

    def _prepare(self, graph: Graph, outputs: Sequence[PortRef | str] | None,
                 overrides: Iterable[str | tuple[str, str, Any]], scene: str | None
                 ) -> tuple[Plan, dict[str, Any]]:
        """Compile (applying overrides) and instantiate each scheduled node's pass."""
        if overrides:
            graph = apply_overrides(graph, overrides)
        context = RunContext(graph_file=graph.source, graph_scene=graph.scene, scene_override=scene)
        plan = self._compile(graph, outputs, context)
        instances = {n.id: n.pass_cls(n.params, node_id=n.id, demanded=n.demanded, context=context)
                     for n in plan.order}
        return plan, instances

    def _share_budget(self) -> None:
        """Put the process memo on this executor's budget.  An executor that keeps nothing
        (``memory_cache_bytes=0``: cold-run timings, ``rendergraph.testing.run_node``) leaves
        the memo where it is, so it does not discard every loaded scene."""
        if self.budget.max_bytes > 0:
            MEMO.set_budget(self.budget)

    def _plan_keys(self, plan: Plan, instances: dict[str, Any]) -> _Keys:
        """Forward over the schedule: each node's key from its pass, code version, canonical
        parameters, its inputs' keys and (for sources) a file-content token."""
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
        return _Keys(node_keys, out_keys, token_seconds)

    def _look_up(self, plan: Plan, keys: _Keys, wanted: set[PortRef], force: set[str]) -> _Lookup:
        """Backward over the schedule: which outputs are needed (the requested ones and
        ``wanted``, those observers asked for), which the caches serve, and which nodes must
        run."""
        needed: set[PortRef] = set(plan.requested) | wanted
        cached: dict[str, dict[PortRef, Any]] = {}
        must_run: set[str] = set()
        for n in reversed(plan.order):
            want = [p for p in n.demanded if PortRef(n.id, p) in needed]
            if not want:
                continue
            hits = {}
            if n.id not in force:
                for port in want:
                    ref = PortRef(n.id, port)
                    v = self._lookup(keys.out[ref], n.output_specs[port], f"node '{n.id}' output '{port}'")
                    if v is None:
                        break
                    hits[ref] = v
            if len(hits) == len(want):
                cached[n.id] = hits
            else:
                must_run.add(n.id)
                needed |= set(n.inputs.values())
        return _Lookup(needed, cached, must_run)

    def _run_nodes(self, plan: Plan, instances: dict[str, Any], keys: _Keys, lookup: _Lookup,
                   node_started: list[Callable[..., None]], node_ended: list[Callable[..., None]]
                   ) -> dict[PortRef, Any]:
        """In schedule order: run (or serve) each node, tell the observers, store its outputs,
        release what its last consumer has used.  Returns the requested outputs."""
        values: dict[PortRef, Any] = {}
        requested = set(plan.requested)
        for n in plan.order:
            report = NodeReport(n.id, n.pass_cls.name, "skipped", key=keys.node[n.id],
                                seconds=keys.token_seconds[n.id])
            for hook in node_started:
                hook(n)
            produced: list[tuple[PortRef, Any]] = []
            if n.id in lookup.must_run:
                result, seconds = self._run_node(n, instances[n.id], values)
                report.seconds += seconds
                report.status = "ran"
                produced = [(PortRef(n.id, port), v) for port, v in result.items()]
                held = {ref: v for ref, v in produced if ref in lookup.needed}
            else:
                held = lookup.cached.get(n.id, {})
                if held or all(self._has(keys.out[PortRef(n.id, p)]) for p in n.demanded):
                    report.status = "cached"  # served; or in the cache and not even loaded: no consumer runs
                else:
                    report.reason = "outputs not needed: every consumer was served from the cache"
            mine = {ref.port: v for ref, v in held.items()}
            for hook in node_ended:
                hook(n, report, mine)
            for ref, value in produced:
                self._store(keys.out[ref], value, n.output_specs[ref.port])
            values.update(held)
            self._release(plan, n, values, held, requested)
        return values

    @staticmethod
    def _release(plan: Plan, n: PlannedNode, values: dict[PortRef, Any], held: dict[PortRef, Any],
                 requested: set[PortRef]) -> None:
        """Drop buffers whose last consumer was ``n``, and those of ``n``'s outputs (``held``)
        that only a dump wanted; requested outputs stay."""
        for ref in n.inputs.values():
            if plan.last_use.get(ref) == n.id and ref not in requested:
                values.pop(ref, None)
        for ref in held:
            if ref not in requested and ref not in plan.last_use:
                values.pop(ref)

    def keys(self, graph: Graph, *, outputs: Sequence[PortRef | str] | None = None,
             overrides: Iterable[str | tuple[str, str, Any]] = (), scene: str | None = None) -> dict[str, str]:
        """The content key of every node :meth:`run` would schedule, computed without running
        any pass (sources do read their files, to key them)."""
        plan, instances = self._prepare(graph, outputs, overrides, scene)
        self._share_budget()
        return self._plan_keys(plan, instances).node

    # -- pieces ------------------------------------------------------------------------------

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
                raise exc.with_context(node=n.id, pass_name=n.pass_cls.name) from exc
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

    @staticmethod
    def _run_node(n: PlannedNode, inst: Any, values: dict[PortRef, Any]) -> tuple[dict[str, Any], float]:
        """Run one node on its inputs from ``values``; check what it returns against its
        declaration.  Returns ``(outputs, seconds)``."""
        inputs = {port: values[ref] for port, ref in n.inputs.items()}
        for port in n.pass_cls.inputs:
            inputs.setdefault(port, None)
        t = time.perf_counter()
        try:
            result = inst.run(**inputs)
        except RenderGraphError as exc:
            if exc.node is None:
                raise exc.with_context(node=n.id, pass_name=n.pass_cls.name) from exc
            raise
        except Exception as exc:
            raise PassExecutionError(f"the pass raised {type(exc).__name__}: {exc}", node=n.id,
                                     pass_name=n.pass_cls.name,
                                     hint="run with --debug for the traceback") from exc
        seconds = time.perf_counter() - t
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
        return checked, seconds


def _hooks(observers: list[RunObserver], event: str) -> list[Callable[..., None]]:
    """The bound ``event`` methods of the observers that override it (a no-op default costs a
    call per node otherwise)."""
    default = getattr(RunObserver, event)
    return [getattr(o, event) for o in observers if getattr(type(o), event, default) is not default]


def _freeze(value: Any) -> None:
    # Buffers are shared by every consumer and the caches: nobody may edit one in place.
    if isinstance(value, np.ndarray):
        value.flags.writeable = False


def run(graph: Graph | str | Path, **kwargs: Any) -> RunResult:
    """Load (if a path) and run a graph with a fresh :class:`Executor`; see :meth:`Executor.run`."""
    cache_dir = kwargs.pop("cache_dir", None)
    g = graph if isinstance(graph, Graph) else Graph.load(graph)
    return Executor(cache_dir=cache_dir).run(g, **kwargs)


__all__ = ["Executor", "NodeReport", "RunObserver", "RunResult", "run", "terminal_progress", "write_report"]

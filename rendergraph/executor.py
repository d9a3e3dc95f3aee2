"""Running a :class:`~rendergraph.compile.Plan`: keys, cache look-ups, passes, observers.

:meth:`Executor.run` is a short sequence of phases:

1. **Compile** (:func:`~rendergraph.compile.compile_graph`): validate, prune, schedule.
2. **Plan keys** (forward, no pass runs): each node's content key from its pass, code
   version, canonical parameters, its inputs' keys and (for sources) a file-content token.
   A scene input that declares the parts it reads is keyed by those parts alone
   (:mod:`rendergraph.scene.parts`).  Nodes the scene's data rules out (a shadow map of a
   light that casts no shadows: :meth:`Pass.prune_reason <rendergraph.passdef.Pass.prune_reason>`)
   are pruned here, with what only they needed; observers learn the resulting plan in
   ``on_plan``.
3. **Look up** (backward): starting from the requested outputs (and what observers ask
   for: the nodes to dump and their scenes), a node whose needed outputs are all cached is served from the cache and its own inputs are
   not needed; otherwise it must run and everything it reads is needed.
4. **Run**, in order: each node that must run gets its inputs (a scene as the view its
   declared parts allow) and runs; every output is
   checked against its declared spec -- shape, dtype, and no NaN/Inf (``+inf`` only where
   the spec allows it) -- before anyone downstream sees it, then stored in the caches.
5. **Release**, after each node: a buffer leaves the working set as soon as its last
   consumer has run, unless it was requested (the memory cache may keep its own reference).

Everything else watches the run as a :class:`~rendergraph.observers.RunObserver`: EXR dumps
(:class:`~rendergraph.observers.DumpObserver`), progress
(:class:`~rendergraph.observers.TerminalProgress`, or any ``progress`` callback), per-node
memory peaks (:class:`~rendergraph.observers.MemoryObserver`) and the run report
(:class:`~rendergraph.observers.ReportObserver`).  An observer overrides any of
``on_start(plan)``, ``on_node_start(node)``, ``on_node_progress(node, fraction)`` (what a
long pass reports with :meth:`Pass.report_progress <rendergraph.passdef.Pass.report_progress>`),
``on_node_end(node, report, values)``, ``on_end(result)`` and ``on_abort(error)``; for example, one that records how long each node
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
import os
import time
from collections.abc import Callable, Iterable, Sequence
import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .budget import MemoryBudget
from .buffers import SCENE
from .cache import DiskCache, MemoryCache, node_key, output_key
from .compile import Plan, PlannedNode, apply_overrides, compile_graph
from .context import RunContext
from .dump import make_dump
from .estimate import MemoryEstimate, check_memory, estimate_plan, exceeds
from .tiling import TilingRecord, assemble, find_region, tiles_for
from .buffers import BufferSpec, ResourceSpec
from .errors import GraphError, PassDefinitionError, PassExecutionError, RenderGraphError
from .graph import Graph, PortRef
from .heap import release_freed_memory, reuse_freed_memory
from .passdef import Pass
from .memo import MEMO
from .registry import registered_pass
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


class SceneArgumentError(RenderGraphError, TypeError):
    """``Executor.run(scene=...)`` got something that is neither a path nor a loaded scene."""


@dataclass
class _Keys:
    """What the plan-keys phase computed."""

    node: dict[str, str]  # node id -> node key
    out: dict[PortRef, str]  # output -> output key
    token_seconds: dict[str, float]  # node id -> time spent keying its files
    reads: dict[str, dict[str, frozenset[str]]] = field(default_factory=dict)  # node -> port -> parts read
    covered: dict[str, list[str]] = field(default_factory=dict)  # node -> parts its key covers
    pruned: dict[str, str] = field(default_factory=dict)  # node -> why the data prunes it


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
        reuse_memory: keep freed frame buffers in the C heap for the next pass and frame
            (:func:`rendergraph.heap.reuse_freed_memory`, once per process; glibc only).
        memory_limit: bytes a run may use; a run whose up-front estimate exceeds it is refused
            before anything runs (:class:`~rendergraph.estimate.MemoryEstimateError`).  ``None``
            (the default): the ``RENDERGRAPH_MEMORY_LIMIT`` environment variable, else the
            memory available (:func:`rendergraph.estimate.available_memory`); 0: no check.
            A run that exceeds it is rendered in screen tiles instead when its graph allows
            (:mod:`rendergraph.tiling`), each tile as large as fits; only a run that cannot be
            tiled, or whose smallest tiles do not fit, is refused.
        tile_size: render every run whose graph allows it in tiles of this many display
            pixels square, whatever the estimate (for tests and measurements); ``None``: tile
            only when the estimate exceeds ``memory_limit``.

    Re-running the same graph with one parameter changed recomputes only that node and its
    descendants::

        ex = Executor()
        ex.run(g)
        g.set_param("ao", "samples", 32)
        ex.run(g)          # only "ao" and what reads it run
    """

    def __init__(self, *, cache_dir: str | Path | None = None, memory_cache_bytes: int = 2 << 30,
                 measure_memory: bool = False, reuse_memory: bool = True,
                 memory_limit: int | None = None, tile_size: int | None = None) -> None:
        if reuse_memory:
            reuse_freed_memory()
        self.budget = MemoryBudget(memory_cache_bytes)
        self.memory = MemoryCache(budget=self.budget)
        self.disk = DiskCache(cache_dir) if cache_dir is not None else None
        self.measure_memory = measure_memory
        self.memory_limit = memory_limit
        self.tile_size = tile_size
        self._tiles = True  # False in the executor that renders one tile: tiles are not tiled again
        # In the executor that renders the tiles: the last value of each non-buffer output
        # (a shadow map), by where it is and its key, so tiles that key it alike share one.
        self._kept: dict[str, tuple[str, Any]] | None = None
        self._plan_cache: tuple[str, Plan] | None = None

    def run(
        self,
        graph: Graph,
        *,
        outputs: Sequence[PortRef | str] | None = None,
        overrides: Iterable[str | tuple[str, str, Any]] = (),
        scene: str | os.PathLike[str] | Any | None = None,
        dump_dir: str | Path | None = None,
        dump_nodes: Iterable[str] | None = None,
        dump_file: str | Path | None = None,
        dump_precision: str = "auto",
        progress: ProgressFn | RunObserver | None = None,
        force: Iterable[str] = (),
        observers: Iterable[RunObserver] = (),
        store: str = "all",
    ) -> RunResult:
        """Validate, prune, schedule and run ``graph``.

        Args:
            outputs: outputs to compute (default: the graph's ``outputs``).
            overrides: parameter overrides, ``"node.param=value"`` or tuples.
            scene: scene override (``--scene``): a path or ``builtin:NAME``, or a loaded
                ``rendergraph.scene.Scene`` (keyed by its ``content_key()``, like a file).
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
            store: what goes to the disk cache: ``"all"`` (every output a node computes) or
                ``"requested"`` (the requested outputs only; the memory cache still keeps
                all).  A batch's worker stores only what its job asked for -- what jobs share
                is asked for by a warm task (:mod:`rendergraph.batch`) -- so a 512x512 frame
                writes its image (0.8 MB) rather than every intermediate buffer (26 MB).
        """
        if store not in ("all", "requested"):
            raise ValueError(f"store must be 'all' or 'requested', got {store!r}")
        t0 = time.perf_counter()
        overrides = list(overrides)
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
        if self.disk is not None:
            self.disk.begin_run()
        try:
            for o in watchers:
                o.on_start(plan)
            wanted = {ref for o in watchers for ref in o.needs()}
            keys = self._plan_keys(plan, instances)
            plan = self._prune_by_data(plan, keys, instances)
            # Before anything runs: tile a frame that does not fit, refuse one that cannot be tiled.
            tiling = self._plan_tiling(graph, plan, instances, wanted, overrides, scene)
            for o in watchers:
                o.on_plan(plan)
            lookup = self._look_up(plan, keys, wanted, set(force))
            tiled = None
            if tiling.tiled:
                tiled = _TiledRun(tiling, self._tile_runner(graph, tiling, overrides, scene))
            values = self._run_nodes(plan, instances, keys, lookup, _hooks(watchers, "on_node_start"),
                                     _hooks(ending, "on_node_end"), _hooks(watchers, "on_node_progress"), tiled,
                                     to_disk=None if store == "all" else set(plan.requested))
        except BaseException as exc:
            for o in ending:
                o.on_abort(exc)
            raise
        result = RunResult(outputs={str(ref): values[ref] for ref in plan.requested}, nodes=report.node_reports(),
                           plan=plan, seconds=time.perf_counter() - t0,
                           cache_events=list(self.disk.events) if self.disk else [], memo=report.memo_stats(),
                           tiling=tiling)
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
                 overrides: Iterable[str | tuple[str, str, Any]], scene: str | os.PathLike[str] | Any | None
                 ) -> tuple[Plan, dict[str, Any]]:
        """Compile (applying overrides) and instantiate each scheduled node's pass."""
        scene = _scene_override(scene)
        if overrides:
            graph = apply_overrides(graph, overrides)
        context = RunContext(graph_file=graph.source, graph_scene=graph.scene, scene_override=scene,
                             disk_cache=self.disk)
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
        parameters, its inputs' keys and (for sources) a file-content token.

        An input of a parted resource (the scene) whose pass declares the parts it reads is
        keyed by those parts alone: by the keys the value itself gives them when its producer
        is a source that already holds it (:meth:`Pass.early_output`), else -- conservatively
        -- by the producer's output key for every part.  Along the way each node may be
        pruned by the data (:meth:`Pass.prune_reason`, or an input it needs pruned); a pruned
        producer's consumers are keyed as if that input were not connected.
        """
        keys = _Keys({}, {}, {})
        early: dict[PortRef, Any] = {}  # outputs of parted resources that sources already hold
        origin: dict[str, tuple[str, str]] = {}  # pruned node -> (node, reason) of the prune that started it
        for n in plan.order:
            inst = instances[n.id]
            reads = self._reads(n, inst)
            reason = self._prune_reason(n, inst, reads, early, keys.pruned, origin)
            if reason is not None:
                keys.pruned[n.id] = reason
                continue
            t_token = time.perf_counter()
            token = self._token(n, inst)
            # A source reads its files to key them (and keeps what it read for run()): that
            # time is the node's, so the report counts it.
            keys.token_seconds[n.id] = time.perf_counter() - t_token
            in_keys: dict[str, str] = {}
            covered: set[str] = set()
            for port, ref in sorted(n.inputs.items()):
                if ref.node in keys.pruned:
                    continue  # as if unconnected: run() receives None
                spec = n.pass_cls.inputs[port].spec
                parted = isinstance(spec, ResourceSpec) and bool(spec.parts)
                parts = reads.get(port)
                if parts is None:
                    in_keys[port] = keys.out[ref]
                    if parted:
                        covered.update(spec.parts)
                    continue
                value = early.get(ref)
                per_part = [[p, value.part_key(p) if value is not None else keys.out[ref]] for p in sorted(parts)]
                in_keys[port] = hashlib.sha256(json.dumps(per_part).encode()).hexdigest()
                covered |= parts
            k = node_key(n.pass_cls.name, n.pass_cls.code_version(), n.canonical_params, in_keys, token)
            keys.node[n.id] = k
            keys.reads[n.id] = reads
            if covered:
                keys.covered[n.id] = sorted(covered)
            for port, spec in n.output_specs.items():
                ref = PortRef(n.id, port)
                keys.out[ref] = output_key(k, port)
                if n.pass_cls.is_source and isinstance(spec, ResourceSpec) and spec.parts:
                    value = inst.early_output(port)
                    if value is not None and hasattr(value, "part_key"):
                        early[ref] = value
        return keys

    @staticmethod
    def _reads(n: PlannedNode, inst: Any) -> dict[str, frozenset[str]]:
        """``{port: parts}`` of the node's inputs that declare the parts they read (checked)."""
        out: dict[str, frozenset[str]] = {}
        for port, inp in n.pass_cls.inputs.items():
            spec = inp.spec
            if port not in n.inputs or not (isinstance(spec, ResourceSpec) and spec.parts):
                continue
            parts = inst.parts_read(port)
            if parts is None:
                continue
            for part in parts:
                why = spec.check_part(part)
                if why:
                    raise PassDefinitionError(f"parts_read('{port}') returned {sorted(parts)}: {why}", node=n.id,
                                              port=port, pass_name=n.pass_cls.name,
                                              hint="return names of the resource's parts (or None for all of it)")
            out[port] = frozenset(parts)
        return out

    @staticmethod
    def _prune_reason(n: PlannedNode, inst: Any, reads: dict[str, frozenset[str]], early: dict[PortRef, Any],
                      pruned: dict[str, str], origin: dict[str, tuple[str, str]]) -> str | None:
        """Why the data prunes ``n``: an input it needs comes from a pruned node (a required or
        essential one, or every one it has), or its own :meth:`Pass.prune_reason` says so."""
        gone = [port for port, ref in n.inputs.items() if ref.node in pruned]
        if gone:
            required = [p for p in gone if not n.pass_cls.inputs[p].optional or n.pass_cls.inputs[p].essential]
            if required or len(gone) == len(n.inputs):
                port = (required or gone)[0]
                src = n.inputs[port].node
                origin[n.id] = origin[src]
                what = "its input" if required else "every input it has is gone, e.g."
                first, why = origin[src]
                after = why if first == src else f"after '{first}': {why}"
                return f"{what} '{port}' comes from '{src}', which is pruned ({after})"
        if type(inst).prune_reason is Pass.prune_reason:
            return None
        known = {}
        for port, ref in n.inputs.items():
            if ref in early and ref.node not in pruned:
                value = early[ref]
                known[port] = value if port not in reads else \
                    value.part_view(reads[port], f"pass '{n.pass_cls.name}' (node '{n.id}')")
        if not known:
            return None
        try:
            reason = inst.prune_reason(known)
        except RenderGraphError as exc:
            if exc.node is None:
                raise exc.with_context(node=n.id, pass_name=n.pass_cls.name) from exc
            raise
        if reason:
            origin[n.id] = (n.id, str(reason))
            return str(reason)
        return None

    @staticmethod
    def _prune_by_data(plan: Plan, keys: _Keys, instances: dict[str, Any]) -> Plan:
        """The plan less the nodes the data pruned, and less what only they needed; each
        remaining node's inputs, demanded outputs and the buffers' last uses recomputed.

        Raises:
            GraphError: a requested output belongs to a pruned node.
        """
        pruned = dict(keys.pruned)
        if not pruned:
            return plan
        for ref in plan.requested:
            if ref.node in pruned:
                raise GraphError(f"requested output '{ref}' cannot be computed for this scene: node '{ref.node}' "
                                 f"is pruned, {pruned[ref.node]}", file=plan.graph.source, node=ref.node,
                                 port=ref.port, hint="request another output, or change the scene (e.g. give the "
                                                     "light \"casts_shadows\": true)")
        kept = {n.id: n for n in plan.order if n.id not in pruned}
        needed: set[str] = set()
        stack = [ref.node for ref in plan.requested]
        while stack:
            nid = stack.pop()
            if nid in needed:
                continue
            needed.add(nid)
            stack.extend(ref.node for ref in kept[nid].inputs.values() if ref.node in kept)
        for nid in kept:
            if nid not in needed:
                pruned[nid] = "not needed: it fed only nodes that were pruned"
        demanded: dict[str, set[str]] = {nid: set() for nid in needed}
        for ref in plan.requested:
            demanded[ref.node].add(ref.port)
        order: list[PlannedNode] = []
        last_use: dict[PortRef, str] = {}
        for n in plan.order:
            if n.id not in needed:
                continue
            inputs = {port: ref for port, ref in n.inputs.items() if ref.node in needed}
            instances[n.id].pruned_inputs = frozenset(n.inputs) - frozenset(inputs)
            for ref in inputs.values():
                demanded[ref.node].add(ref.port)
                last_use[ref] = n.id
            order.append(dataclasses.replace(n, inputs=inputs))
        for n in order:
            n.demanded = frozenset(demanded[n.id])
            instances[n.id].demanded = n.demanded
        return dataclasses.replace(plan, order=order, pruned={**plan.pruned, **pruned}, last_use=last_use)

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
                   node_started: list[Callable[..., None]], node_ended: list[Callable[..., None]],
                   node_progress: list[Callable[..., None]] = (), tiled: _TiledRun | None = None,
                   to_disk: set[PortRef] | None = None) -> dict[PortRef, Any]:
        """In schedule order: run (or serve) each node, tell the observers (and, while a pass
        runs, what it reports of its progress), store its outputs (on disk: those in
        ``to_disk``, or all), release what its last consumer has used.  Returns the
        requested outputs.

        With ``tiled``, the nodes of its region do not run here: the first resolve that must
        run renders all of them tile by tile and hands out the assembled outputs."""
        values: dict[PortRef, Any] = {}
        requested = set(plan.requested)
        region = tiled.record.region if tiled is not None else None
        for n in plan.order:
            inst = instances[n.id]
            report = NodeReport(n.id, n.pass_cls.name, "skipped", key=keys.node[n.id],
                                seconds=keys.token_seconds[n.id], scene_parts=keys.covered.get(n.id),
                                files=[str(f) for f in inst.files_read()] if n.pass_cls.is_source else [])
            for hook in node_started:
                hook(n)
            produced: list[tuple[PortRef, Any]] = []
            if region is not None and n.id in region.nodes and n.id not in region.resolves:
                # Run inside the tiles, by the resolve below; nothing of it is held at full size.
                if any(r in lookup.must_run for r in region.resolves):
                    report.status = "ran"
                    report.reason = f"per screen tile ({tiled.record.tiles} tiles), inside the resolve"
                else:
                    report.reason = "outputs not needed: the resolve after it was served from the cache"
                for hook in node_ended:
                    hook(n, report, {})
                continue
            if region is not None and n.id in region.resolves and n.id in lookup.must_run:
                if node_progress:
                    inst._progress_sink = _forward_progress(n, node_progress)
                try:
                    result, seconds = tiled.outputs(n, inst)
                finally:
                    inst._progress_sink = None
                report.seconds += seconds
                report.status = "ran"
                report.reason = f"assembled from {tiled.record.tiles} screen tiles of {tiled.record.tile_size} pixels"
                produced = [(PortRef(n.id, port), v) for port, v in result.items()]
                held = {ref: v for ref, v in produced if ref in lookup.needed}
            elif n.id in lookup.must_run:
                if node_progress:
                    inst._progress_sink = _forward_progress(n, node_progress)
                try:
                    result, seconds = self._run_node(n, inst, values, keys.reads.get(n.id))
                finally:
                    inst._progress_sink = None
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
                if to_disk is None or ref in to_disk:
                    self._store(keys.out[ref], value, n.output_specs[ref.port], f"node '{n.id}' output '{ref.port}'")
                else:
                    self.memory.put(keys.out[ref], value, n.output_specs[ref.port])  # not for the disk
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
             overrides: Iterable[str | tuple[str, str, Any]] = (), scene: str | os.PathLike[str] | Any | None = None
             ) -> dict[str, str]:
        """The content key of every node :meth:`run` would schedule, computed without running
        any pass (sources do read their files, to key them); nodes the scene's data prunes
        are left out."""
        plan, instances = self._prepare(graph, outputs, overrides, scene)
        self._share_budget()
        keys = self._plan_keys(plan, instances)
        plan = self._prune_by_data(plan, keys, instances)
        return {n.id: keys.node[n.id] for n in plan.order}

    def estimate(self, graph: Graph, *, outputs: Sequence[PortRef | str] | None = None,
                 overrides: Iterable[str | tuple[str, str, Any]] = (),
                 scene: str | os.PathLike[str] | Any | None = None) -> MemoryEstimate:
        """The up-front estimate of the peak memory :meth:`run` would need (see
        :mod:`rendergraph.estimate`), computed without running any pass."""
        plan, instances = self._prepare(graph, outputs, overrides, scene)
        self._share_budget()
        keys = self._plan_keys(plan, instances)
        plan = self._prune_by_data(plan, keys, instances)
        return estimate_plan(plan, instances, cache_bytes=self.budget.max_bytes)

    def _plan_tiling(self, graph: Graph, plan: Plan, instances: dict[str, Any], wanted: set[PortRef],
                     overrides: list[Any], scene: Any) -> TilingRecord:
        """The pre-run estimate phase: whether to render in tiles (and how large), or to refuse
        before anything runs when the run cannot fit (:class:`MemoryEstimateError`)."""
        estimate = estimate_plan(plan, instances, cache_bytes=self.budget.max_bytes)
        record = TilingRecord(estimate_bytes=estimate.peak_bytes)
        over, budget = exceeds(estimate, limit=self.memory_limit)
        forced = self.tile_size is not None and self._tiles
        if not (over or forced) or not self._tiles:
            record.reason = "the frame fits the memory budget" if self._tiles else "one tile of a tiled run"
            return record
        region = find_region(plan, instances, wanted)
        if isinstance(region, str):
            record.reason = f"not tiled: {region}"
        else:
            child = self._tile_executor()
            outputs = [str(r) for r in region.outputs]
            # What the assembled outputs hold while the tiles render.
            held = sum(int(instances[r.node].output_bytes(r.port, plan.node(r.node).output_specs[r.port],
                                                          (region.frame[0] // region.factor,
                                                           region.frame[1] // region.factor)))
                       for r in region.outputs)
            tile_bytes: dict[tuple, int] = {}

            def fits(window: tuple[int, int, int, int]) -> bool:
                e = child.estimate(graph, outputs=outputs, scene=scene,
                                   overrides=[*overrides, (region.source, region.param, list(window))])
                tile_bytes[window] = e.peak_bytes + held
                return budget is None or e.peak_bytes + held <= budget

            chosen = tiles_for(region.frame, region.factor, region.apron, fits,
                               tile=self.tile_size if forced else None)
            if chosen is not None:
                side, tiles = chosen
                record.tiled, record.tiles, record.tile_size, record.apron = True, len(tiles), side, region.apron
                record.tile_estimate_bytes = tile_bytes.get(max(tiles, key=lambda t: t.window[2] * t.window[3]).window,
                                                            0)
                record.region, record.grid = region, tiles
                record.reason = ("tile_size set" if forced else
                                 f"the whole frame would need about {estimate.peak_bytes / 1e6:.0f} MB")
                return record
            record.reason = "not tiled: even the smallest tiles exceed the memory budget"
        check_memory(estimate, limit=self.memory_limit, file=plan.graph.source, note=record.reason)
        return record

    def _tile_executor(self) -> Executor:
        """The executor that renders one tile: it keeps nothing between tiles (no output cache,
        no disk cache: a tile's buffers are never wanted again) and never tiles again.  It keeps
        the last value of each output that is not a frame buffer: one whose key is the same in
        every tile (a shadow map fitted to the whole view, which reads the ``camera`` part but
        not the ``window``) is rendered once."""
        child = Executor(memory_cache_bytes=0, reuse_memory=False, memory_limit=self.memory_limit)
        child._tiles = False
        child._kept = {}
        return child

    def _tile_runner(self, graph: Graph, record: TilingRecord, overrides: list[Any], scene: Any
                     ) -> Callable[[tuple[int, int, int, int]], dict[PortRef, Any]]:
        region = record.region
        child = self._tile_executor()
        outputs = [str(r) for r in region.outputs]

        def run_tile(window: tuple[int, int, int, int]) -> dict[PortRef, Any]:
            result = child.run(graph, outputs=outputs, scene=scene,
                               overrides=[*overrides, (region.source, region.param, list(window))])
            kept = {r: result.outputs[str(r)] for r in region.outputs}
            del result
            # The tiles were sized to fit the budget one at a time: what this one freed must
            # not stay resident beside the next (rendergraph.heap keeps freed heap otherwise).
            release_freed_memory()
            return kept

        return run_tile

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
            plan = self._plan_cache[1]
            # A pass redefined since (a notebook cell run again) must not run from the old
            # plan, with its old output types: the cached values would match those.
            if all(registered_pass(n.pass_cls.name) is n.pass_cls for n in plan.order):
                return plan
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
        # Both caches are asked for a value of this spec: neither hands a consumer anything
        # else (the disk cache also checks the entry was written for this very key).
        if self._kept is not None:
            hit = self._kept.get(where)
            if hit is not None and hit[0] == key:
                return hit[1]
        v = self.memory.get(key, spec)
        if v is None and self.disk is not None:
            v = self.disk.get(key, spec, where=where)
            if v is not None:
                _freeze(v)
                self.memory.put(key, v, spec)
        return v

    def _has(self, key: str) -> bool:
        return key in self.memory or (self.disk is not None and key in self.disk)

    def _store(self, key: str, value: Any, spec: Any, where: str = "") -> None:
        if self._kept is not None and not isinstance(spec, BufferSpec):
            self._kept[where] = (key, value)  # one per output: a value keyed per tile is replaced
        self.memory.put(key, value, spec)
        if self.disk is not None:
            self.disk.put(key, value, spec, where=where)  # never raises: a cache problem is a warning

    @staticmethod
    def _run_node(n: PlannedNode, inst: Any, values: dict[PortRef, Any],
                  reads: dict[str, frozenset[str]] | None = None) -> tuple[dict[str, Any], float]:
        """Run one node on its inputs from ``values`` (a parted resource as the view its
        declared parts allow: ``reads``); check what it returns against its declaration.
        Returns ``(outputs, seconds)``."""
        inputs = {port: values[ref] for port, ref in n.inputs.items()}
        for port, parts in (reads or {}).items():
            if port in inputs and hasattr(inputs[port], "part_view"):
                inputs[port] = inputs[port].part_view(parts, f"pass '{n.pass_cls.name}' (node '{n.id}')")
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


class _TiledRun:
    """The tiles of one run, rendered when the first resolve of the region is reached."""

    def __init__(self, record: TilingRecord, run_tile: Callable[[tuple[int, int, int, int]], dict[PortRef, Any]]
                 ) -> None:
        self.record = record
        self.run_tile = run_tile
        self.values: dict[PortRef, Any] | None = None
        self.seconds = 0.0

    def outputs(self, n: PlannedNode, inst: Any) -> tuple[dict[str, Any], float]:
        """The assembled outputs of resolve ``n``, checked against its declaration as a run
        of it would be, and the seconds the tiles took (counted once, on the first resolve)."""
        seconds = 0.0
        if self.values is None:
            t = time.perf_counter()
            self.values = assemble(self.record.region, self.record.grid, self.run_tile,
                                   progress=lambda f: inst.report_progress(f, 1.0))
            seconds = time.perf_counter() - t
        out = {}
        for port in n.demanded:
            value = self.values[PortRef(n.id, port)]
            spec = n.output_specs[port]
            why = spec.check_array(value)
            if why:
                raise PassExecutionError(f"assembled tiles of output '{port}' are not a valid {spec.describe()}: "
                                         f"{why}", node=n.id, port=port, pass_name=n.pass_cls.name)
            _freeze(value)
            out[port] = value
        return out, seconds


def _scene_override(scene: Any) -> str | Any | None:
    """``scene=`` as the run context holds it: a path as ``str``, a loaded scene as it is."""
    if scene is None or isinstance(scene, str):
        return scene
    if isinstance(scene, os.PathLike):
        return os.fspath(scene)
    if not isinstance(scene, SCENE.type):
        raise SceneArgumentError(f"scene= takes a path, 'builtin:NAME' or a loaded scene, got {type(scene).__name__}",
                               hint="load one with rendergraph.scene.load_scene(path)")
    return scene


def _hooks(observers: list[RunObserver], event: str) -> list[Callable[..., None]]:
    """The bound ``event`` methods of the observers that override it (a no-op default costs a
    call per node otherwise)."""
    default = getattr(RunObserver, event)
    return [getattr(o, event) for o in observers if getattr(type(o), event, default) is not default]


def _forward_progress(n: PlannedNode, hooks: Sequence[Callable[..., None]]) -> Callable[[float], None]:
    """What :meth:`Pass.report_progress` calls while ``n`` runs: each observer's
    ``on_node_progress(n, fraction)``."""
    def forward(fraction: float) -> None:
        for hook in hooks:
            hook(n, fraction)

    return forward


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

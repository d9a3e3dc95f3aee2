"""Observers of a run: what watches the executor without being part of it.

The executor's phases decide what runs and hand out events; everything else -- EXR dumps,
progress on a terminal, per-node memory peaks, assembling the run report -- is a
:class:`RunObserver`.  Pass your own with ``Executor.run(graph, observers=[...])``.

Events, in order, for one run::

    on_start(plan)                        after compiling, before any key or look-up
    needs()                               outputs the observer wants in ``values`` (default none)
    on_plan(plan)                         after the keys: the plan as it will run, less the
                                          nodes the scene's data pruned (a shadow map of a
                                          light that casts no shadows; reasons in plan.pruned)
    on_node_start(node)                   for each scheduled node, in run order ...
    on_node_progress(node, fraction)      ... while it runs, as often as its pass reports
                                          (Pass.report_progress; never, for most passes) ...
    on_node_end(node, report, values)     ... whether it ran, was cached or was skipped
    on_end(result)                        the finished RunResult
    on_abort(error)                       instead of on_end, when the run raises

``values`` is ``{port: value}`` of the node's outputs the run has in hand (read-only arrays;
empty for a skipped node, or a cached one nobody downstream reads).  ``report`` is the
node's :class:`~rendergraph.runreport.NodeReport`, which observers may annotate.  Do not keep
``values`` beyond the call if memory matters: the executor releases each buffer after its
last consumer.

Observers nest like context managers: start events go to the observers first to last, end
events last to first.  The built-in ones sit innermost (yours come first in the list), so
the memory tracker brackets only the node itself, and your ``on_node_end`` sees the report
complete (``outputs``, ``peak_bytes``) and your ``on_end`` sees ``dumped`` filled in.
"""

from __future__ import annotations

import sys
import tracemalloc
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from .buffers import BufferSpec
from .compile import Plan, PlannedNode
from .dump import Dump
from .graph import PortRef
from .memo import MEMO, ProcessMemo
from .preview import thumbnail
from .progress import Segment, StatusLine, format_seconds, is_terminal
from .runreport import NodeReport, RunResult

__all__ = ["DumpObserver", "MemoryObserver", "ProgressFn", "ProgressObserver", "ReportObserver", "RunObserver",
           "TerminalProgress", "terminal_progress"]

#: The older progress callback: ``(i, n, node, pass, status, seconds)`` after each node.
ProgressFn = Callable[[int, int, str, str, str, float], None]


class RunObserver:
    """Receives a run's events; every method does nothing unless overridden."""

    def on_start(self, plan: Plan) -> None:
        """The run is about to compute keys and look up the caches for ``plan``."""

    def needs(self) -> Iterable[PortRef]:
        """Outputs this observer wants to be handed in ``on_node_end``'s ``values``, asked
        right after :meth:`on_start`.  They are loaded from the cache, or computed, even when
        nothing downstream reads them."""
        return ()

    def on_plan(self, plan: Plan) -> None:
        """The keys are planned: ``plan`` is what will run (the compiled plan when the data
        pruned nothing; otherwise a copy without the pruned nodes, whose reasons are in
        ``plan.pruned``)."""

    def on_node_start(self, node: PlannedNode) -> None:
        """``node`` is next: it will run now, or be served from the cache, or be skipped."""

    def on_node_progress(self, node: PlannedNode, fraction: float) -> None:
        """``node`` is running and has done ``fraction`` (0 to 1) of its work, as its pass
        reported (:meth:`Pass.report_progress <rendergraph.passdef.Pass.report_progress>`).
        Called from inside the pass's ``run``: keep it quick, and do not raise."""

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        """``node`` is done; ``report.status`` says how (``ran``, ``cached``, ``skipped``)."""

    def on_end(self, result: RunResult) -> None:
        """The run finished."""

    def on_abort(self, error: BaseException) -> None:
        """The run is raising ``error`` (``on_end`` will not be called)."""


class ReportObserver(RunObserver):
    """Assembles the run report: each node's report with its outputs described (and a
    thumbnail of each image buffer, for the notebook table), in schedule order, then the
    pruned nodes; and the process memo's hits and misses during the run."""

    def __init__(self, memo: ProcessMemo = MEMO) -> None:
        self.memo = memo
        self.nodes: list[NodeReport] = []
        self._plan: Plan | None = None
        self._before: dict[str, dict[str, int]] = {}

    def on_start(self, plan: Plan) -> None:
        self._plan = plan
        self.nodes = []
        self._before = self.memo.stats()

    def on_plan(self, plan: Plan) -> None:
        self._plan = plan

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        report.outputs = {port: _describe_value(v) for port, v in values.items()}
        report.previews = {port: thumbnail(v, spec) for port, v in values.items()
                           if isinstance(v, np.ndarray) and v.size
                           and isinstance(spec := node.output_specs.get(port), BufferSpec)}
        self.nodes.append(report)

    def node_reports(self) -> list[NodeReport]:
        """The scheduled nodes' reports, then one ``pruned`` report per pruned node."""
        assert self._plan is not None
        graph = self._plan.graph
        return self.nodes + [NodeReport(nid, graph.nodes[nid].pass_name, "pruned", reason=reason)
                             for nid, reason in self._plan.pruned.items()]

    def memo_stats(self) -> dict[str, dict[str, int]]:
        """``{kind: {"hits", "misses", "entries", "bytes"}}``: hits and misses since
        :meth:`on_start`, holdings now; kinds with neither a hit nor a miss are left out."""
        out = {}
        for kind, now in self.memo.stats().items():
            was = self._before.get(kind, {})
            hits = max(0, now["hits"] - was.get("hits", 0))
            misses = max(0, now["misses"] - was.get("misses", 0))
            if hits or misses:
                out[kind] = {"hits": hits, "misses": misses, "entries": now["entries"], "bytes": now["bytes"]}
        return out


class DumpObserver(RunObserver):
    """Drives a :class:`rendergraph.dump.Dump` writer (``--dump DIR`` or ``--dump-file FILE``):
    it names the outputs it needs, sees every node's values, and writes what is left when the
    run ends, filling in ``result.dumped``."""

    def __init__(self, dump: Dump) -> None:
        self.dump = dump
        self._needs: set[PortRef] = set()

    def on_start(self, plan: Plan) -> None:
        self._needs = self.dump.start(plan, plan.graph)

    def needs(self) -> Iterable[PortRef]:
        return self._needs

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        self.dump.node_done(node, values, key=report.key)

    def on_end(self, result: RunResult) -> None:
        result.dumped = list(self.dump.close())


class MemoryObserver(RunObserver):
    """Each node's peak Python-side allocation, into ``report.peak_bytes`` (``tracemalloc``;
    arrays allocated inside numba kernels are not seen).  Traces only during the run,
    unless tracing was already on."""

    def __init__(self) -> None:
        self._started_here = False
        self._base = 0

    def on_start(self, plan: Plan) -> None:
        self._started_here = not tracemalloc.is_tracing()
        if self._started_here:
            tracemalloc.start()

    def on_node_start(self, node: PlannedNode) -> None:
        if tracemalloc.is_tracing():
            tracemalloc.reset_peak()
            self._base = tracemalloc.get_traced_memory()[0]

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        if report.status == "ran" and tracemalloc.is_tracing():
            report.peak_bytes = max(0, tracemalloc.get_traced_memory()[1] - self._base)

    def on_end(self, result: RunResult) -> None:
        self._stop()

    def on_abort(self, error: BaseException) -> None:
        self._stop()

    def _stop(self) -> None:
        if self._started_here:
            tracemalloc.stop()
            self._started_here = False


class ProgressObserver(RunObserver):
    """Adapts a :data:`ProgressFn` callback: called after each node."""

    def __init__(self, callback: ProgressFn) -> None:
        self.callback = callback
        self._i = self._n = 0

    def on_start(self, plan: Plan) -> None:
        self._i, self._n = 0, len(plan.order)

    def on_plan(self, plan: Plan) -> None:
        self._n = len(plan.order)

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        self._i += 1
        self.callback(self._i, self._n, node.id, node.pass_cls.name, report.status, report.seconds)


class TerminalProgress(RunObserver):
    """The node running now on one self-overwriting terminal line
    (:class:`~rendergraph.progress.StatusLine`): ``[2/3] ao (raytraced_ao) 43% 3.1 s | about
    4.0 s left`` -- its place in the schedule, its pass, the fraction done when the pass
    reports one, the time it has taken, and the time left; then how it finished (``ran
    25.1 s``, ``cached``).

    Args:
        stream: the terminal to draw on, when this observer owns its line: it erases the line
            when the run ends, and ends it with a newline when the run fails (the error then
            reads on a line of its own).
        line: instead, a line someone else owns (a sweep's or a frame batch's, whose step
            is drawn before the run's part): the run's part is removed at the end and the
            line is left open.
        **options: for a line of its own, :class:`~rendergraph.progress.StatusLine`'s
            options (``clock``, ``width``, ``tick``, ``min_interval``).
    """

    def __init__(self, stream: Any = None, *, line: StatusLine | None = None, **options: Any) -> None:
        if line is None:
            line = StatusLine(stream if stream is not None else sys.stderr, **options)
            self._owns = True
        else:
            self._owns = False
        self.line = line
        self._i = self._n = 0
        self._segment: Segment | None = None

    @property
    def stream(self) -> Any:
        return self.line.stream

    def on_start(self, plan: Plan) -> None:
        self._i, self._n = 0, len(plan.order)

    def on_plan(self, plan: Plan) -> None:
        self._n = len(plan.order)

    def on_node_start(self, node: PlannedNode) -> None:
        self._i += 1
        if self._segment is not None:  # the previous node's line gives way
            self._segment.done()
        self._segment = self.line.push(self._label(node))

    def on_node_progress(self, node: PlannedNode, fraction: float) -> None:
        if self._segment is not None:
            self._segment.update(fraction=fraction)

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        if self._segment is None:
            return
        took = f" {_duration(report.seconds)}" if report.status == "ran" else ""
        self._segment.show_elapsed = False
        self._segment.fraction = None
        self._segment.update(label=f"{self._label(node)} {report.status}{took}", force=True)

    def on_end(self, result: RunResult) -> None:
        self._finish(failed=False)

    def on_abort(self, error: BaseException) -> None:
        self._finish(failed=True)

    def _label(self, node: PlannedNode) -> str:
        return f"[{self._i}/{self._n}] {node.id} ({node.pass_cls.name})"

    def _finish(self, *, failed: bool) -> None:
        if self._owns:
            self.line.close(failed=failed)
        elif self._segment is not None:
            self._segment.done()
            self.line.draw(force=True)
        self._segment = None


def _duration(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms" if seconds < 1.0 else format_seconds(seconds)


def terminal_progress(stream: Any = None) -> TerminalProgress | None:
    """A progress line for interactive terminals (``stderr`` by default), or ``None`` when the
    stream is not a terminal: piped or redirected output gets no progress.  Pass it as
    ``Executor.run(..., progress=...)``."""
    stream = stream if stream is not None else sys.stderr
    return TerminalProgress(stream) if is_terminal(stream) else None


def _describe_value(v: Any) -> dict[str, Any]:
    if isinstance(v, np.ndarray):
        return {"shape": list(v.shape), "dtype": str(v.dtype)}
    return {"shape": None, "dtype": type(v).__name__}

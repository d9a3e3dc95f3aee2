"""What a run returns: :class:`RunResult`, its per-node :class:`NodeReport`, the JSON report."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .atomic import atomic_write
from .compile import Plan
from .graph import PortRef

__all__ = ["NodeReport", "RunResult", "write_report"]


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
    """What :meth:`Executor.run <rendergraph.executor.Executor.run>` returns.

    Attributes:
        outputs: ``{"node.port": value}`` for every requested output.
        nodes: one :class:`NodeReport` per graph node, in schedule order then pruned ones.
        plan: the compiled plan.
        seconds: wall time of the whole run (compile included).
        cache_events: corrupt cache entries that were discarded.
        dumped: EXR files written.
        memo: the process memo during the run, per kind of entry: ``{"scene": {"hits",
            "misses", "entries", "bytes"}}`` -- hits and misses counted during this run,
            entries and bytes held at its end.  Kinds the run did not touch are left out.
    """

    outputs: dict[str, Any]
    nodes: list[NodeReport]
    plan: Plan
    seconds: float
    cache_events: list[str] = field(default_factory=list)
    dumped: list[str] = field(default_factory=list)
    memo: dict[str, dict[str, int]] = field(default_factory=dict)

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
            "memo": self.memo,
            "nodes": [n.to_json() for n in self.nodes],
        }


def write_report(result: RunResult, path: str | Path) -> None:
    """Write the JSON run report atomically."""
    with atomic_write(path, "w") as fh:
        json.dump(result.report(), fh, indent=2)
        fh.write("\n")

"""What a run returns: :class:`RunResult`, its per-node :class:`NodeReport`, the JSON report."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write
from .buffers import BufferSpec
from .compile import Plan
from .graph import PortRef
from .display import BufferView, run_html, run_repr

__all__ = ["NodeReport", "RunResult", "write_report"]


@dataclass
class NodeReport:
    """One node's entry in the run report.

    ``previews`` holds a small picture (``(h, w[, 3|4])`` uint8, longer side at most 128; see
    :func:`rendergraph.preview.thumbnail`) of each output the run had in hand, for the
    notebook table; it is not part of the JSON report.
    """

    node: str
    pass_name: str
    status: str  # "ran" | "cached" | "skipped" | "pruned" (``reason`` says why)
    seconds: float = 0.0
    peak_bytes: int = 0
    outputs: dict[str, dict[str, Any]] = field(default_factory=dict)
    key: str = ""
    reason: str = ""
    #: The scene parts (of its parted inputs) the node's key covers; ``None`` when it reads no scene.
    scene_parts: list[str] | None = None
    #: Sources: the files the node read (:meth:`Pass.files_read <rendergraph.passdef.Pass.files_read>`).
    files: list[str] = field(default_factory=list)
    previews: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"node": self.node, "pass": self.pass_name, "status": self.status,
                             "seconds": round(self.seconds, 6), "peak_bytes": self.peak_bytes,
                             "outputs": self.outputs}
        if self.key:
            d["key"] = self.key
        if self.scene_parts is not None:
            d["scene_parts"] = list(self.scene_parts)
        if self.files:
            d["files"] = list(self.files)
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
        tiling: whether the run was rendered in screen tiles, how, or why not
            (:class:`~rendergraph.tiling.TilingRecord`).
    """

    outputs: dict[str, Any]
    nodes: list[NodeReport]
    plan: Plan
    seconds: float
    cache_events: list[str] = field(default_factory=list)
    dumped: list[str] = field(default_factory=list)
    memo: dict[str, dict[str, int]] = field(default_factory=dict)
    #: How the run was or was not rendered in screen tiles (:class:`rendergraph.tiling.TilingRecord`).
    tiling: Any = None

    def __getitem__(self, ref: str | PortRef) -> Any:
        return self.outputs[str(ref)]

    def view(self, ref: str | PortRef) -> BufferView:
        """A requested output as a :class:`~rendergraph.notebook.BufferView`: it shows as a
        picture in a notebook, and ``np.asarray(view)`` is ``result[ref]`` itself."""
        name = str(ref)
        if name not in self.outputs:
            raise KeyError(f"{name!r} is not an output of this run; it has: {', '.join(self.outputs)}")
        r = PortRef.parse(name)
        spec = self.plan.node(r.node).output_specs.get(r.port)
        value = self.outputs[name]
        if not isinstance(spec, BufferSpec) or not isinstance(value, np.ndarray):
            raise TypeError(f"output {name!r} is a {spec.describe() if spec is not None else type(value).__name__}, "
                            "not an image buffer")
        return BufferView(value, spec, name)

    def views(self) -> dict[str, BufferView]:
        """``{"node.port": BufferView}`` of every requested output that is an image buffer."""
        return {name: self.view(name) for name, value in self.outputs.items() if isinstance(value, np.ndarray)}

    def __repr__(self) -> str:
        return run_repr(self)

    def _repr_html_(self) -> str:
        return run_html(self)

    def status(self, node: str) -> str:
        return next(n.status for n in self.nodes if n.node == node)

    def ran(self) -> list[str]:
        return [n.node for n in self.nodes if n.status == "ran"]

    def files_read(self) -> list[str]:
        """Every file the run's sources read (scene files, meshes, textures, EXR dumps), each
        once, in schedule order; the graph file is not among them."""
        return list(dict.fromkeys(f for n in self.nodes for f in n.files))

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
            **({"tiling": self.tiling.to_json()} if self.tiling is not None else {}),
            "nodes": [n.to_json() for n in self.nodes],
        }


def write_report(result: RunResult, path: str | Path) -> None:
    """Write the JSON run report atomically."""
    with atomic_write(path, "w") as fh:
        json.dump(result.report(), fh, indent=2)
        fh.write("\n")

"""Parameter sweeps: time each setting of a quality knob and measure its error against a reference.

``rendergraph sweep GRAPH --vary ao.samples=4,8,16 --reference REF --compare blur.out`` runs
the reference graph once, then the graph once per combination of the varied values. Nodes
that do not depend on a varied parameter come from the cache; the nodes that do are timed
(``repeat`` runs each, median, forced past the cache). Each setting's output is compared with
the reference's with :func:`rendergraph.render.metrics.compare_buffers`.

Progress: each finished setting is one line (``ao.samples=16: 31.2 ms, rmse 0.0183 (2/3)``)
as it finishes; on a terminal a status line below them shows the setting and the node
running now, with the time the sweep has left.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..buffers import BufferSpec
from ..compile import parse_override
from ..errors import RenderGraphError
from ..executor import Executor
from ..graph import Graph, PortRef
from ..jsonfile import JsonValueError, parse_json_value
from ..observers import TerminalProgress
from ..progress import StatusLine, Steps, format_seconds
from ..render.metrics import compare_buffers

_KIND = {"ao": "ao", "visibility": "visibility", "depth": "depth", "color": "color"}


def kind_of(spec: Any) -> str:
    """The metrics kind for a buffer spec (``scalar`` when nothing more specific applies)."""
    return _KIND.get(getattr(spec, "semantic", ""), "scalar")


def parse_vary(text: str) -> tuple[str, str, list[Any]]:
    """``"node.param=v1,v2"`` -> ``(node, param, [v1, v2])`` (each value parsed as JSON when it can be)."""
    node, name, raw = parse_override(text if "=" in text else text + "=")
    if not isinstance(raw, str):
        raw = json.dumps(raw)
    values = []
    for part in str(raw).split(","):
        try:
            is_json, value = parse_json_value(part, what=f"--vary {text if len(text) <= 60 else text[:50] + '...'}")
        except JsonValueError as exc:
            raise RenderGraphError(str(exc)) from None
        values.append(value if is_json else part)
    if not values or values == [""]:
        raise RenderGraphError(f"--vary {text!r} lists no values", hint="e.g. --vary ao.samples=4,8,16")
    return node, name, values


@dataclass
class SweepResult:
    """One row per setting: the varied values, the time of the nodes that depend on them, the metrics."""

    varied: list[str]
    rows: list[dict[str, Any]] = field(default_factory=list)

    def columns(self) -> list[str]:
        cols: list[str] = []
        for row in self.rows:
            for k in row:
                if k not in cols:
                    cols.append(k)
        return cols

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.columns())
        w.writeheader()
        for row in self.rows:
            w.writerow(row)
        return buf.getvalue()

    def to_markdown(self) -> str:
        cols = self.columns()
        lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
        for row in self.rows:
            lines.append("| " + " | ".join(_fmt(row.get(c, "")) for c in cols) + " |")
        return "\n".join(lines) + "\n"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def sweep(graph: Graph, vary: Sequence[str], reference: Graph, compare: str, *,
          reference_port: str | None = None, mask: str | None = None, overrides: Sequence[str] = (),
          repeat: int = 3, executor: Executor | None = None, status: StatusLine | None = None,
          log: Callable[[str], None] | None = None) -> SweepResult:
    """Run every combination of ``vary`` and compare ``compare`` with the reference's output.

    Args:
        graph: the graph under test.
        vary: ``"node.param=v1,v2,..."`` items; their cartesian product is swept.
        reference: the reference graph (e.g. with ``raytraced_ao`` in place of ``ssao``).
        compare: ``"node.port"`` of ``graph`` to compare.
        reference_port: ``"node.port"`` of ``reference`` (default: ``compare``).
        mask: optional ``"node.port"`` of ``graph`` whose non-zero pixels are compared (e.g.
            ``gb.mask`` to leave the background out).
        overrides: fixed ``node.param=value`` overrides applied to both graphs.
        repeat: timed runs per setting (median).
        status: a terminal status line to draw the sweep's progress on
            (:func:`rendergraph.progress.status_line`), or ``None``.
        log: called with one line per finished step (the reference, then each setting) --
            e.g. a function printing to stderr; on a terminal ``status`` prints them instead.
    """
    ex = executor or Executor()
    parsed = [parse_vary(v) for v in vary]
    names = [f"{n}.{p}" for n, p, _ in parsed]
    combos = list(itertools.product(*[vals for _, _, vals in parsed]))
    steps = Steps(status, total=len(combos), name="sweep", log=log)

    def observer() -> TerminalProgress | None:
        return TerminalProgress(line=status) if status is not None else None

    ref_port = reference_port or compare
    ref_segment = status.push("sweep: reference", show_elapsed=False) if status is not None else None
    ref_run = ex.run(reference, outputs=[ref_port], overrides=list(overrides), progress=observer())
    if ref_segment is not None:
        ref_segment.done()
    _say(status, log, f"reference {reference.source or reference.name}: {format_seconds(ref_run.seconds)}")
    ref_value = ref_run[ref_port]
    result = SweepResult(varied=names)
    requested = [compare] + ([mask] if mask else [])
    compare_ref = PortRef.parse(compare)
    runs = 1 + max(1, repeat)
    for combo in combos:
        label = " ".join(f"{name}={json.dumps(v)}" for name, v in zip(names, combo))
        steps.start(label)
        sets = list(overrides) + [f"{name}={json.dumps(v)}" for name, v in zip(names, combo)]
        first = ex.run(graph, outputs=requested, overrides=sets, progress=observer())
        steps.advance(1 / runs)
        # The nodes whose output depends on a varied parameter: those are timed, the rest is
        # served from the cache.
        import networkx as nx

        varied_nodes = {n for n, _, _ in parsed}
        dependent = set(varied_nodes)
        for v in varied_nodes:
            dependent |= nx.descendants(first.plan.dag, v)
        dependent &= {n.id for n in first.plan.order}
        times = []
        per_node: dict[str, list[float]] = {}
        for k in range(max(1, repeat)):
            r = ex.run(graph, outputs=requested, overrides=sets, force=dependent, progress=observer())
            steps.advance((2 + k) / runs)
            times.append(sum(n.seconds for n in r.nodes if n.status == "ran"))
            for n in r.nodes:
                if n.status == "ran":
                    per_node.setdefault(n.node, []).append(n.seconds)
        spec = first.plan.node(compare_ref.node).output_specs[compare_ref.port]
        value = first[compare]
        m = first[mask] if mask else None
        if isinstance(spec, BufferSpec) and value.shape != ref_value.shape:
            raise RenderGraphError(f"'{compare}' is {value.shape} but the reference's '{ref_port}' is "
                                   f"{ref_value.shape}", hint="render both at the same resolution")
        metrics = compare_buffers(value, ref_value, kind=kind_of(spec),
                                  mask=None if m is None else np.asarray(m)[..., 0] > 0)
        row: dict[str, Any] = dict(zip(names, combo))
        row["ms"] = round(statistics.median(times) * 1e3, 3)
        row.update({k: v for k, v in metrics.items() if k != "kind"})
        row["timed_nodes"] = "+".join(sorted(per_node))
        result.rows.append(row)
        steps.end(f"{label}: {row['ms']:.4g} ms, rmse {_fmt(row['rmse'])}, max {_fmt(row['max_error'])} "
                  f"({steps.done + 1}/{steps.total})")
    steps.close()
    return result


def _say(status: StatusLine | None, log: Callable[[str], None] | None, message: str) -> None:
    if status is not None:
        status.log(message)
    elif log is not None:
        log(message)


def write_outputs(result: SweepResult, out_dir: str | Path, *, error_key: str = "rmse") -> list[Path]:
    """Write ``sweep.csv``, ``sweep.md`` and (with matplotlib) ``sweep.png`` into ``out_dir``."""
    from ..atomic import atomic_write

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in (("sweep.csv", result.to_csv()), ("sweep.md", result.to_markdown())):
        with atomic_write(out / name, "w") as fh:
            fh.write(text)
        written.append(out / name)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return written
    from ..atomic import atomic_path

    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=100)
    xs = [r["ms"] for r in result.rows]
    ys = [r[error_key] for r in result.rows]
    ax.plot(xs, ys, "o")
    for r, x, y in zip(result.rows, xs, ys):
        ax.annotate(",".join(str(r[v]) for v in result.varied), (x, y), textcoords="offset points", xytext=(4, 3),
                    fontsize=7)
    ax.set_xlabel("ms (nodes that depend on the varied parameters)")
    ax.set_ylabel(error_key)
    ax.set_title(" x ".join(result.varied))
    fig.tight_layout()
    with atomic_path(out / "sweep.png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    written.append(out / "sweep.png")
    return written

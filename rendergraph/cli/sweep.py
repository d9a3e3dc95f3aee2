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
import functools
import io
import itertools
import json
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..batch import Batch, BatchProgress, Job, JobOutcome, raise_for_failures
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
    #: The steps that failed (:class:`~rendergraph.batch.JobOutcome`), when the sweep ran on a
    #: cluster; their rows are missing.
    failures: list[Any] = field(default_factory=list)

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
          log: Callable[[str], None] | None = None, batch: Batch | None = None,
          raise_failures: bool = True) -> SweepResult:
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
        executor: in this process, the executor to run on (default: a new one).
        status: a terminal status line to draw the sweep's progress on
            (:func:`rendergraph.progress.status_line`), or ``None``.
        log: called with one line per finished step (the reference, then each setting) --
            e.g. a function printing to stderr; on a terminal ``status`` prints them instead.
        batch: a :class:`~rendergraph.batch.Batch` on a Dask cluster: the reference and each
            setting are one task each (the shared G-buffer computed once, first), and the
            settings are timed on the workers, with their numba threads (1 each by default),
            several at once.  ``None`` (or an in-process batch): one after another, here.
        raise_failures: raise a :class:`~rendergraph.batch.BatchError` listing the settings
            that failed (after the others finished); ``False``: leave them in
            :attr:`SweepResult.failures` (the CLI writes the rows it has first).
    """
    parsed = [parse_vary(v) for v in vary]
    names = [f"{n}.{p}" for n, p, _ in parsed]
    combos = list(itertools.product(*[vals for _, _, vals in parsed]))
    plan = _Sweep(names=names, combos=combos, varied=tuple(sorted({n for n, _, _ in parsed})),
                  ref_port=reference_port or compare, compare=compare, mask=mask, repeat=max(1, repeat))
    if batch is not None and not batch.in_process:
        result = _sweep_on_cluster(plan, graph, reference, overrides, batch, status, log)
    else:
        result = _sweep_here(plan, graph, reference, overrides, executor or (batch.executor if batch else None)
                             or Executor(), status, log)
    if raise_failures:
        raise_for_failures(result.failures, name="setting")
    return result


@dataclass(frozen=True)
class _Sweep:
    """What every step of a sweep needs to know."""

    names: list[str]
    combos: list[tuple[Any, ...]]
    varied: tuple[str, ...]
    ref_port: str
    compare: str
    mask: str | None
    repeat: int

    @property
    def requested(self) -> tuple[str, ...]:
        return (self.compare,) + ((self.mask,) if self.mask else ())

    def label(self, combo: tuple[Any, ...]) -> str:
        return " ".join(f"{name}={json.dumps(v)}" for name, v in zip(self.names, combo))

    def sets(self, overrides: Sequence[str], combo: tuple[Any, ...]) -> tuple[str, ...]:
        return (*overrides, *(f"{name}={json.dumps(v)}" for name, v in zip(self.names, combo)))


@dataclass
class SettingRun:
    """One setting's runs (:func:`time_setting`): its outputs, and the time of the nodes
    that depend on the varied parameters in each timed run."""

    outputs: dict[str, Any]
    specs: dict[str, Any]
    times: list[float]
    per_node: dict[str, list[float]]


def time_setting(executor: Executor, job: Job, progress: Any = None, *, varied: Sequence[str] = (),
                 repeat: int = 3, advance: Callable[[float], None] | None = None) -> SettingRun:
    """Run one setting once (what does not depend on the varied parameters comes from the
    cache), then ``repeat`` times more with the dependent nodes forced past the cache, timing
    them.  A batch job's work (:class:`~rendergraph.batch.Job`), on a worker or here."""
    import networkx as nx

    first = executor.run(job.graph, outputs=list(job.outputs or ()), overrides=list(job.overrides),
                         progress=progress() if callable(progress) else progress, store=job.store)
    runs = 1 + repeat
    if advance is not None:
        advance(1 / runs)
    dependent = set(varied)
    for v in varied:
        dependent |= nx.descendants(first.plan.dag, v)
    dependent &= {n.id for n in first.plan.order}
    times: list[float] = []
    per_node: dict[str, list[float]] = {}
    for k in range(repeat):
        r = executor.run(job.graph, outputs=list(job.outputs or ()), overrides=list(job.overrides), force=dependent,
                         progress=progress() if callable(progress) else progress, store=job.store)
        if advance is not None:
            advance((2 + k) / runs)
        times.append(sum(n.seconds for n in r.nodes if n.status == "ran"))
        for n in r.nodes:
            if n.status == "ran":
                per_node.setdefault(n.node, []).append(n.seconds)
    specs = {str(ref): first.plan.node(ref.node).output_specs[ref.port] for ref in first.plan.requested}
    return SettingRun(dict(first.outputs), specs, times, per_node)


def _row(plan: _Sweep, combo: tuple[Any, ...], run: SettingRun, ref_value: Any) -> dict[str, Any]:
    """One row of the table: the setting, its median time, its error against the reference."""
    spec = run.specs[str(PortRef.parse(plan.compare))]
    value = run.outputs[str(PortRef.parse(plan.compare))]
    m = run.outputs[str(PortRef.parse(plan.mask))] if plan.mask else None
    if isinstance(spec, BufferSpec) and value.shape != ref_value.shape:
        raise RenderGraphError(f"'{plan.compare}' is {value.shape} but the reference's '{plan.ref_port}' is "
                               f"{ref_value.shape}", hint="render both at the same resolution")
    metrics = compare_buffers(value, ref_value, kind=kind_of(spec),
                              mask=None if m is None else np.asarray(m)[..., 0] > 0)
    row: dict[str, Any] = dict(zip(plan.names, combo))
    row["ms"] = round(statistics.median(run.times) * 1e3, 3)
    row.update({k: v for k, v in metrics.items() if k != "kind"})
    row["timed_nodes"] = "+".join(sorted(run.per_node))
    return row


def _row_line(plan: _Sweep, combo: tuple[Any, ...], row: dict[str, Any], done: int, total: int) -> str:
    return (f"{plan.label(combo)}: {row['ms']:.4g} ms, rmse {_fmt(row['rmse'])}, max {_fmt(row['max_error'])} "
            f"({done}/{total})")


def _sweep_here(plan: _Sweep, graph: Graph, reference: Graph, overrides: Sequence[str], ex: Executor,
                status: StatusLine | None, log: Callable[[str], None] | None) -> SweepResult:
    """The sweep in this process: the reference, then each setting, one after another."""
    steps = Steps(status, total=len(plan.combos), name="sweep", log=log)

    def observer() -> TerminalProgress | None:
        return TerminalProgress(line=status) if status is not None else None

    ref_segment = status.push("sweep: reference", show_elapsed=False) if status is not None else None
    ref_run = ex.run(reference, outputs=[plan.ref_port], overrides=list(overrides), progress=observer())
    if ref_segment is not None:
        ref_segment.done()
    _say(status, log, f"reference {reference.source or reference.name}: {format_seconds(ref_run.seconds)}")
    ref_value = ref_run[plan.ref_port]
    result = SweepResult(varied=plan.names)
    for combo in plan.combos:
        label = plan.label(combo)
        steps.start(label)
        job = Job(graph, overrides=plan.sets(overrides, combo), outputs=plan.requested, label=label)
        run = time_setting(ex, job, observer, varied=plan.varied, repeat=plan.repeat, advance=steps.advance)
        row = _row(plan, combo, run, ref_value)
        result.rows.append(row)
        steps.end(_row_line(plan, combo, row, steps.done + 1, steps.total))
    steps.close()
    return result


def _sweep_on_cluster(plan: _Sweep, graph: Graph, reference: Graph, overrides: Sequence[str], batch: Batch,
                      status: StatusLine | None, log: Callable[[str], None] | None) -> SweepResult:
    """The sweep as one batch: the reference and every setting are tasks, run at once on the
    cluster's workers; the client computes each row's error as the outputs arrive (a
    setting that finishes before the reference waits for it)."""
    work = functools.partial(time_setting, varied=plan.varied, repeat=plan.repeat)
    jobs = [Job(reference, overrides=tuple(overrides), outputs=(plan.ref_port,),
                label=f"reference {reference.source or reference.name}")]
    jobs += [Job(graph, overrides=plan.sets(overrides, combo), outputs=plan.requested, label=plan.label(combo),
                 work=work) for combo in plan.combos]
    progress = BatchProgress(status, total=len(jobs), name="sweep", log=log)
    rows: dict[int, dict[str, Any]] = {}
    waiting: list[JobOutcome] = []
    ref: dict[str, Any] = {}
    failures: list[JobOutcome] = []

    def tabulate(outcome: JobOutcome) -> str:
        k = outcome.index - 1
        try:
            rows[k] = _row(plan, plan.combos[k], outcome.value, ref["value"])
        except RenderGraphError as exc:
            outcome.error, outcome.error_type = str(exc), type(exc).__name__
            return f"{outcome.label}: failed: {exc}"
        return _row_line(plan, plan.combos[k], rows[k], len(rows), len(plan.combos)) + f" on {outcome.worker}"

    def on_done(outcome: JobOutcome) -> str | None:
        if not outcome.ok:
            return f"{outcome.label}: failed: {outcome.error}"
        if outcome.index == 0:
            ref["value"] = outcome.value.outputs[plan.ref_port]
            said = f"{outcome.label}: {format_seconds(outcome.value.seconds)} on {outcome.worker}"
            for early in waiting:  # settings that finished first
                progress.say(tabulate(early))
            waiting.clear()
            return said
        if "value" not in ref:
            waiting.append(outcome)
            return None
        return tabulate(outcome)

    try:
        outcomes = batch.run(jobs, progress=progress, on_done=on_done)
    finally:
        progress.close()
    result = SweepResult(varied=plan.names, rows=[rows[k] for k in sorted(rows)])
    if not outcomes[0].ok:  # without the reference no setting has an error to report
        failures = [outcomes[0]] + [o for o in outcomes[1:] if not o.ok]
        result.rows = []
    else:
        failures = [o for o in outcomes[1:] if not o.ok]
    result.failures = failures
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

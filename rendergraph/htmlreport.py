"""The HTML run report (``rendergraph run ... --report run.html``): one self-contained page.

Everything is inside the file -- CSS in a ``<style>``, the graph as inline SVG, every
thumbnail as a ``data:`` URI, no script -- so it opens from disk, offline, mailed or archived.
It shows

* the run's graph, each node coloured by how it finished (ran, cached, skipped, pruned) with
  its time; a box links to its node's outputs;
* the nodes: pass, status and why (pruned, skipped), time, peak memory, content key;
* a thumbnail of every output (the same pictures as in a notebook:
  :func:`rendergraph.preview.display_image`) with its type, shape and per-channel
  statistics (min, max, mean over the finite values; NaN, +inf and -inf counts);
* the warnings emitted during the run, the scene (camera, lights, objects, materials, the
  files it was read from), cache events, dumps and the process memo's use.

:class:`HtmlReport` is a :class:`~rendergraph.observers.RunObserver`: pass it to the run,
then write it::

    report = HtmlReport()
    result = Executor(measure_memory=True).run(graph, observers=[report])
    report.write("run.html")

It asks for every output of every scheduled node (``needs()``), so a node whose outputs are
in the cache is loaded and shown (``cached``) where a run without the report would leave it
``skipped``.
"""

from __future__ import annotations

import datetime as _dt
import html
import os
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write
from .buffers import SCENE, BufferSpec
from .compile import Plan, PlannedNode
from .drawing import layered_svg, plan_drawing
from .graph import PortRef
from .display import format_bytes, format_seconds, status_chip
from .observers import RunObserver
from .preview import fit, png_data_uri, thumbnail
from .runreport import NodeReport, RunResult
from .stats import ChannelStats, buffer_stats

__all__ = ["HtmlReport", "OutputSummary", "WarningRecord", "write_html_report"]

#: Longer side of a report thumbnail, in pixels.
THUMBNAIL_SIDE = 256


@dataclass
class OutputSummary:
    """What the report shows of one output.

    Attributes:
        node, port: whose output.
        spec: its type (``describe()`` text).
        shape, dtype: of the array (``None`` / type name for a resource).
        image: the thumbnail (uint8), or ``None`` for a resource.
        stats: one :class:`~rendergraph.stats.ChannelStats` per channel.
        text: a one-line summary of a resource (its ``repr``).
    """

    node: str
    port: str
    spec: str
    shape: tuple[int, ...] | None
    dtype: str
    image: np.ndarray | None = None
    nearest: bool = False
    stats: list[ChannelStats] = field(default_factory=list)
    text: str = ""


@dataclass(frozen=True)
class WarningRecord:
    """One warning emitted during the run."""

    category: str
    message: str
    where: str


class HtmlReport(RunObserver):
    """Collects, during a run, what the HTML report shows; :meth:`write` writes it.

    Args:
        thumbnail_side: longer side of each output's thumbnail, in pixels.
    """

    def __init__(self, *, thumbnail_side: int = THUMBNAIL_SIDE) -> None:
        self.thumbnail_side = thumbnail_side
        self.plan: Plan | None = None
        self.result: RunResult | None = None
        self.outputs: dict[str, list[OutputSummary]] = {}
        self.scenes: dict[str, Any] = {}  # content key -> scene
        self.warnings: list[WarningRecord] = []
        self._catch: warnings.catch_warnings | None = None
        self._show: Any = None

    # -- observer events ----------------------------------------------------------------------

    def on_start(self, plan: Plan) -> None:
        self.plan, self.result = plan, None
        self.outputs, self.scenes, self.warnings = {}, {}, []
        self._record_warnings()

    def needs(self) -> Iterable[PortRef]:
        assert self.plan is not None
        return [PortRef(n.id, port) for n in self.plan.order for port in n.demanded]

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        self.outputs[node.id] = [self._summary(node, port, value) for port, value in values.items()]

    def on_end(self, result: RunResult) -> None:
        self.result = result
        self._stop_recording()

    def on_abort(self, error: BaseException) -> None:
        self._stop_recording()

    # -- warnings -----------------------------------------------------------------------------

    def _record_warnings(self) -> None:
        """Note every warning shown during the run and pass it on to the usual display.
        Entering ``catch_warnings`` also resets the "shown once already" registries, so a
        warning of an earlier run in the same process is recorded again."""
        self._stop_recording()
        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        shown = warnings.showwarning

        def show(message: Any, category: type[Warning], filename: str, lineno: int, file: Any = None,
                 line: str | None = None) -> None:
            self.warnings.append(WarningRecord(category.__name__, str(message), f"{filename}:{lineno}"))
            shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show

    def _stop_recording(self) -> None:
        if self._catch is not None:
            self._catch.__exit__(None, None, None)
            self._catch = None

    # -- outputs ------------------------------------------------------------------------------

    def _summary(self, node: PlannedNode, port: str, value: Any) -> OutputSummary:
        spec = node.output_specs.get(port)
        text = spec.describe() if spec is not None else ""
        if isinstance(value, np.ndarray) and isinstance(spec, BufferSpec) and value.ndim == 3 and value.size:
            nearest = spec.semantic == "id"
            # A stride down to twice the size, then averaging: sharp, and cheap on big buffers.
            image = fit(thumbnail(value, spec, max_side=2 * self.thumbnail_side), self.thumbnail_side,
                        nearest=nearest)
            return OutputSummary(node.id, port, text, tuple(value.shape), str(value.dtype), image, nearest,
                                 buffer_stats(value, spec.channel_names(port)))
        if spec is not None and spec.kind == "resource" and spec.name == SCENE.name:
            self.scenes.setdefault(value.content_key(), value)
        return OutputSummary(node.id, port, text, None, type(value).__name__, text=repr(value))

    # -- the page -----------------------------------------------------------------------------

    def html(self) -> str:
        """The page, once the run has ended."""
        if self.result is None:
            raise RuntimeError("the run has not finished: pass the HtmlReport to Executor.run(observers=[...]) first")
        return render_page(self.result, self.outputs, self.warnings, list(self.scenes.values()))

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write the page atomically; returns its path."""
        p = Path(path)
        text = self.html()
        with atomic_write(p, "wb") as fh:
            fh.write(text.encode("utf-8"))
        return p


def write_html_report(result: RunResult, path: str | os.PathLike[str], report: HtmlReport | None = None) -> Path:
    """Write ``result``'s HTML report.  With the :class:`HtmlReport` that watched the run it has
    every output's thumbnail and statistics, the warnings and the scene; without one, only what
    the result itself holds (the notebook's small thumbnails, no statistics)."""
    if report is None:
        report = HtmlReport()
        report.result = result
        specs = {n.id: n.output_specs for n in result.plan.order}
        report.outputs = {
            n.node: [OutputSummary(n.node, port, specs[n.node][port].describe(),
                                   tuple(n.outputs.get(port, {}).get("shape") or ()) or None,
                                   str(n.outputs.get(port, {}).get("dtype", "")), image=img)
                     for port, img in n.previews.items()]
            for n in result.nodes}
    elif report.result is not result:
        raise ValueError("this HtmlReport watched another run")
    return report.write(path)


# -- rendering -------------------------------------------------------------------------------------

_CSS = """
body{font:14px/1.45 -apple-system,"Segoe UI",Helvetica,Arial,sans-serif;color:#1e2430;margin:0;background:#f7f8fa}
main{max-width:1400px;margin:0 auto;padding:18px 24px 40px}
h1{font-size:22px;margin:0 0 2px}h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #dde1e7;padding-bottom:4px}
h3{font-size:15px;margin:18px 0 6px}
.sub{color:#5c6573}.muted{color:#7b8391}.mono{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:12px}
.panel{background:#fff;border:1px solid #dde1e7;border-radius:8px;padding:12px;overflow-x:auto}
table{border-collapse:collapse}th,td{padding:4px 10px;text-align:left;vertical-align:top;border-bottom:1px solid #eceef2}
th{border-bottom:2px solid #c9ced6;font-weight:600}td.num,th.num{text-align:right;font-variant-numeric:tabular-nums}
#outputs{display:flex;flex-wrap:wrap;gap:0 22px;align-items:flex-start}#outputs section{max-width:100%}
.cards{display:flex;flex-wrap:wrap;gap:12px}
.card{background:#fff;border:1px solid #dde1e7;border-radius:8px;padding:10px;width:300px;overflow-x:auto}
.card img{display:block;max-width:100%;margin:0 auto 6px;border:1px solid #e3e6ea;background:#fafafa}
.card .name{font-weight:600}.card table{font-size:11px;margin-top:4px;width:100%}.card td,.card th{padding:1px 6px}
.req{font-size:11px;background:#1f3566;color:#fff;border-radius:3px;padding:0 4px;margin-left:4px}
ul.warn li{margin:4px 0}
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _num(value: float | None, dtype: str) -> str:
    if value is None:
        return "–"
    if dtype.startswith(("int", "uint")):
        return str(int(value))
    return f"{value:.5g}"


def _stats_table(stats: list[ChannelStats], dtype: str) -> str:
    if not stats:
        return ""
    rows = "".join(f"<tr><td class=mono>{_e(s.name)}</td><td class=num>{_num(s.min, dtype)}</td>"
                   f"<td class=num>{_num(s.max, dtype)}</td><td class=num>{_num(s.mean, '')}</td>"
                   f"<td class=num>{s.nan}</td><td class=num>{s.posinf + s.neginf}</td></tr>" for s in stats)
    return ("<table><thead><tr><th>channel</th><th class=num>min</th><th class=num>max</th><th class=num>mean</th>"
            f"<th class=num>NaN</th><th class=num>inf</th></tr></thead><tbody>{rows}</tbody></table>")


def _card(o: OutputSummary, requested: bool) -> str:
    ref = f"{o.node}.{o.port}"
    req = '<span class="req">requested</span>' if requested else ""
    if o.image is None:
        return (f'<div class="card" data-output="{_e(ref)}"><div class="name mono">{_e(ref)}{req}</div>'
                f'<div class="muted">{_e(o.spec)}</div><div class="mono">{_e(o.text)}</div></div>')
    h, w = o.image.shape[:2]
    shape = "x".join(map(str, o.shape)) if o.shape else f"{w}x{h} (thumbnail)"
    rendering = ' style="image-rendering:pixelated"' if o.nearest or max(h, w) < 128 else ""
    scale = max(1, 128 // max(h, w))
    return (f'<div class="card" data-output="{_e(ref)}">'
            f'<img class="thumb" src="{png_data_uri(o.image)}" alt="{_e(ref)}" width="{w * scale}" '
            f'height="{h * scale}"{rendering}/>'
            f'<div class="name mono">{_e(ref)}{req}</div><div class="muted">{_e(o.spec)}, {_e(shape)} {_e(o.dtype)}'
            f"</div>{_stats_table(o.stats, o.dtype)}</div>")


def _scene_html(scene: Any) -> str:
    """A scene's camera, lights, objects, materials and files, from its public attributes."""
    cam = scene.camera.describe()
    w, h = cam["resolution"]
    rows = [f"<p class=mono>{_e(repr(scene))}</p>",
            "<table><tbody>",
            f"<tr><th>camera</th><td class=mono>position {_vec(cam['position'])}, target {_vec(cam['target'])}, "
            f"up {_vec(cam['up'])}, fov_y {cam['fov_y']:g}°, near {cam['near']:g}, far {cam['far']:g}, "
            f"{w}x{h}</td></tr>"]
    for light in scene.lights:
        d = light.describe()
        where = (f", direction {_vec(d['direction'])}" if "direction" in d else "") + (
            f", position {_vec(d['position'])}" if "position" in d else "")
        rows.append(f"<tr><th>light</th><td class=mono>{_e(d.get('name') or '')} {_e(d['type'])}, colour "
                    f"{_vec(d['color'])} x {d['intensity']:g}{where}"
                    f"{', casts shadows' if d.get('casts_shadows') else ''}</td></tr>")
    if not scene.lights:
        rows.append("<tr><th>lights</th><td>none</td></tr>")
    for obj in scene.objects:
        d = obj.describe()
        mat = scene.materials[obj.material_index].name if scene.materials else ""
        rows.append(f"<tr><th>object</th><td class=mono>{_e(d['name'])}: {d['shape'][0]} vertices, "
                    f"{d['shape'][1]} triangles{', uv' if d['uv'] else ''}, material {_e(mat)}</td></tr>")
    for m in scene.materials:
        d = m.describe()
        tex = ", ".join(f"{k} {v}" for k in ("diffuse_texture", "normal_texture") if (v := d.get(k)))
        rows.append(f"<tr><th>material</th><td class=mono>{_e(d['name'])}: diffuse {_vec(d['diffuse'])}, "
                    f"specular {_vec(d['specular'])}, shininess {d['shininess']:g}{_e(', ' + tex) if tex else ''}"
                    "</td></tr>")
    for path, digest in scene.source_files:
        rows.append(f"<tr><th>file</th><td class=mono>{_e(path)} <span class=muted>sha256 {_e(digest[:12])}</span>"
                    "</td></tr>")
    rows.append("</tbody></table>")
    return "\n".join(rows)


def _vec(v: Iterable[float]) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def render_page(result: RunResult, outputs: Mapping[str, list[OutputSummary]], warned: list[WarningRecord],
                scenes: list[Any]) -> str:
    """The report page's HTML text."""
    plan = result.plan
    g = plan.graph
    title = g.name or (Path(g.source).stem if g.source else "graph")
    counts: dict[str, int] = {}
    for n in result.nodes:
        counts[n.status] = counts.get(n.status, 0) + 1
    summary = ", ".join(f"{v} {k}" for k, v in counts.items())
    try:
        version = metadata.version("rendergraph")
    except metadata.PackageNotFoundError:
        version = "unknown"
    when = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M:%S %Z")
    requested = {str(r) for r in plan.requested}
    svg = layered_svg(plan_drawing(plan, result.nodes), links={n.node: f"#node-{n.node}" for n in result.nodes})

    node_rows = []
    for n in result.nodes:
        node_rows.append(
            f'<tr id="row-{_e(n.node)}"><td class=mono><a href="#node-{_e(n.node)}">{_e(n.node)}</a></td>'
            f"<td>{_e(n.pass_name)}</td><td>{status_chip(n.status)}</td><td>{_e(n.reason)}</td>"
            f"<td class=num>{format_seconds(n.seconds) if n.status != 'pruned' else ''}</td>"
            f"<td class=num>{format_bytes(n.peak_bytes) if n.peak_bytes else ''}</td>"
            f"<td class=mono>{_e(n.key[:12])}</td></tr>")

    output_sections = []
    for n in result.nodes:
        items = outputs.get(n.node, [])
        if items:
            cards = "".join(_card(o, f"{o.node}.{o.port}" in requested) for o in items)
            body = f'<div class="cards">{cards}</div>'
        else:
            why = {"pruned": "pruned: " + n.reason, "skipped": "not loaded: " + (n.reason or "nothing read it")}
            body = f'<p class="muted">{_e(why.get(n.status, "no outputs in hand"))}</p>'
        output_sections.append(f'<section id="node-{_e(n.node)}"><h3><span class=mono>{_e(n.node)}</span> '
                               f'<span class="muted">({_e(n.pass_name)})</span> {status_chip(n.status)}</h3>'
                               f"{body}</section>")

    if warned:
        items = "".join(f"<li><b>{_e(w.category)}</b>: {_e(w.message)} <span class='muted mono'>{_e(w.where)}</span></li>"
                        for w in warned)
        warn_html = f'<ul class="warn">{items}</ul>'
    else:
        warn_html = '<p class="muted">No warnings.</p>'
    scene_html = "".join(f'<div class="panel">{_scene_html(s)}</div>' for s in scenes) or (
        '<p class="muted">No scene was loaded in this run (served from the cache, or the graph has none).</p>')
    extra = []
    if result.cache_events:
        extra.append("<h3>Cache events</h3><ul>" + "".join(f"<li>{_e(m)}</li>" for m in result.cache_events) + "</ul>")
    if result.dumped:
        extra.append("<h3>Dumped</h3><ul>" + "".join(f"<li class=mono>{_e(p)}</li>" for p in result.dumped) + "</ul>")
    if result.memo:
        rows = "".join(f"<tr><td>{_e(k)}</td><td class=num>{v['hits']}</td><td class=num>{v['misses']}</td>"
                       f"<td class=num>{v['entries']}</td><td class=num>{format_bytes(v['bytes'])}</td></tr>"
                       for k, v in result.memo.items())
        extra.append("<h3>Process memo</h3><table><thead><tr><th>kind</th><th class=num>hits</th>"
                     "<th class=num>misses</th><th class=num>entries</th><th class=num>held</th></tr></thead>"
                     f"<tbody>{rows}</tbody></table>")

    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"/>',
        '<meta name="viewport" content="width=device-width, initial-scale=1"/>',
        '<link rel="icon" href="data:,"/>',
        f"<title>{_e(title)}: rendergraph run report</title>",
        f"<style>{_CSS}</style></head><body><main>",
        f"<h1>{_e(title)}</h1>",
        f'<div class="sub">{_e(g.source or "graph built in Python")} · {_e(summary)} in '
        f"{format_seconds(result.seconds)} (passes {format_seconds(sum(n.seconds for n in result.nodes))}) · "
        f"requested {_e(', '.join(sorted(requested)))} · rendergraph {_e(version)} · {_e(when)}</div>",
        f'<h2>Graph</h2><div class="panel" id="graph">{svg}</div>',
        '<h2>Nodes</h2><div class="panel"><table id="nodes"><thead><tr><th>node</th><th>pass</th><th>status</th>'
        "<th>reason</th><th class=num>time</th><th class=num>peak memory</th><th>key</th></tr></thead><tbody>",
        *node_rows, "</tbody></table></div>",
        f'<h2>Outputs</h2><div id="outputs">{"".join(output_sections)}</div>',
        f'<h2>Warnings</h2><div id="warnings">{warn_html}</div>',
        f'<h2>Scene</h2><div id="scene">{scene_html}</div>',
        *(['<h2>Cache, dumps and memo</h2>', *extra] if extra else []),
        "</main></body></html>", ""])

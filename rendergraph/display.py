"""How graphs, runs and buffers display themselves in a notebook (Jupyter, VS Code, anything
that reads the IPython display protocol); the user-facing module is :mod:`rendergraph.notebook`.

* A :class:`~rendergraph.graph.Graph` shows as its picture (``_repr_svg_``: Graphviz when
  ``dot`` is installed, else the built-in layered layout of :mod:`rendergraph.drawing`).
* A :class:`~rendergraph.runreport.RunResult` shows as a table (``_repr_html_``): each node's
  pass, how it finished (ran, cached, skipped, pruned and why), its time, its peak memory and
  a thumbnail of each output it produced; the run's graph, coloured by status, folds out
  below.  Its plain ``repr`` is one line.
* ``result.view("gb.normal")`` is a :class:`BufferView`: the output as a picture (normals as
  RGB, depth normalised, ids as distinct colours: :func:`rendergraph.preview.display_image`)
  that keeps the array -- ``np.asarray(v)`` is the very array ``result["gb.normal"]`` holds,
  read-only.  :func:`view` wraps any array the same way; :func:`draw` pictures a graph, a plan
  or a run.

Why a view and not an ``np.ndarray`` subclass with ``_repr_png_``: the executor's outputs are
shared, frozen arrays -- the caches, every consumer and ``result[...]`` hold the same object.
A subclass would have to be made for every output (or change what passes receive), and it
would leak into everything computed from it: ``result["gb.depth"][..., 0]`` or ``a * 2`` would
still claim to be a depth buffer with the old spec and draw itself as one, and ``type(a) is
np.ndarray`` checks, numba's typing and pickles would see a new class.  A view keeps
``result[...]`` exactly what it was (a plain read-only ``ndarray``) and makes the picture an
explicit, separate object.
"""

from __future__ import annotations

import html
from typing import TYPE_CHECKING, Any

import numpy as np

from .buffers import DTYPES, BufferSpec
from .drawing import STATUS_COLOURS, format_seconds, graph_drawing, layered_svg, plan_drawing, render_svg
from .preview import display_image, fit, png_bytes, png_data_uri
from .stats import ChannelStats, buffer_stats

if TYPE_CHECKING:
    from .compile import Plan
    from .graph import Graph
    from .runreport import NodeReport, RunResult

__all__ = ["SVG", "BufferView", "draw", "format_bytes", "format_seconds", "run_html", "run_repr", "view"]

#: Longest side of the picture a :class:`BufferView` shows inline (larger buffers are shrunk).
INLINE_MAX_SIDE = 1024


class BufferView:
    """A buffer with its type, shown as a picture; the array stays available.

    Args:
        array: ``(H, W, C)`` or ``(H, W)`` array (kept as is: not copied, flags untouched).
        spec: its :class:`~rendergraph.buffers.BufferSpec`; picks the remap.  Without one,
            uint8 shows as stored, integers as ids, floats normalised.
        name: a label, e.g. ``"gb.normal"``.

    ``np.asarray(view)`` (or ``view.array``) is the array itself; indexing a view indexes the
    array and returns plain numpy.  In a notebook the view shows as the picture with a caption
    (name, type, size, range); :meth:`image` is that picture as uint8.
    """

    def __init__(self, array: np.ndarray, spec: BufferSpec | None = None, name: str = "") -> None:
        if not isinstance(array, np.ndarray):
            raise TypeError(f"BufferView needs a numpy array, got {type(array).__name__}")
        if array.ndim not in (2, 3):
            raise ValueError(f"BufferView needs an (H, W, C) or (H, W) array, got shape {array.shape}")
        self.array = array
        self.spec = spec
        self.name = name

    # -- the array ----------------------------------------------------------------------------

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        if dtype is None or np.dtype(dtype) == self.array.dtype:
            return self.array.copy() if copy else self.array
        if copy is False:
            raise ValueError(f"converting {self.array.dtype} to {np.dtype(dtype)} needs a copy")
        return self.array.astype(dtype)

    def __getitem__(self, index: Any) -> Any:
        return self.array[index]

    def __len__(self) -> int:
        return len(self.array)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.array.shape

    @property
    def dtype(self) -> np.dtype:
        return self.array.dtype

    # -- the picture --------------------------------------------------------------------------

    def image(self, *, max_side: int | None = None, exposure: float = 0.0) -> np.ndarray:
        """The picture: ``(H, W)`` grey or ``(H, W, 3|4)`` uint8 (see
        :func:`rendergraph.preview.display_image`), shrunk to ``max_side`` if given."""
        img = display_image(self.array, self.spec, exposure=exposure)
        if max_side is not None:
            img = fit(img, max_side, nearest=self._is_id)
        return img

    def stats(self) -> list[ChannelStats]:
        """Per channel: min, max, mean over the finite values, and the NaN / inf counts."""
        names = self.spec.channel_names(self.name.rpartition(".")[2] or "c") if self._concrete else []
        return buffer_stats(self.array, names)

    @property
    def _is_id(self) -> bool:
        return (self.spec.semantic == "id") if self.spec is not None else self.array.dtype.kind in "iu"

    @property
    def _concrete(self) -> bool:
        return self.spec is not None and self.spec.channels is not None and (
            self.array.ndim == 3 and self.array.shape[2] == self.spec.channels)

    def describe(self) -> str:
        """``float32x3 normal/view, 512x512``: the type and size."""
        h, w = self.array.shape[:2]
        c = self.array.shape[2] if self.array.ndim == 3 else 1
        if self.spec is None:
            kind = f"{self.array.dtype}x{c} array"
        elif self.spec.dtype != str(self.array.dtype) or self.spec.channels != c:
            kind = f"{self.array.dtype}x{c} {self.spec.semantic}/{self.spec.space}"
        else:
            kind = self.spec.describe()
        return f"{kind}, {w}x{h}"

    def _repr_png_(self) -> bytes:
        return png_bytes(self.image(max_side=INLINE_MAX_SIDE))

    def _repr_html_(self) -> str:
        img = self.image(max_side=INLINE_MAX_SIDE)
        h, w = self.array.shape[:2]
        shown = "" if img.shape[:2] == (h, w) else f" (shown at {img.shape[1]}x{img.shape[0]})"
        ranges = "; ".join(f"{s.name} {_range(s)}" for s in self.stats())
        caption = html.escape(f"{self.name + ': ' if self.name else ''}{self.describe()}{shown}")
        return (f'<figure style="margin:0.3em 0"><img src="{png_data_uri(img)}" alt="{html.escape(self.name)}" '
                f'style="image-rendering:{"pixelated" if self._is_id or max(h, w) < 128 else "auto"};'
                f'max-width:100%;min-width:{min(w, 128)}px"/>'
                f'<figcaption style="font:12px sans-serif;color:#444">{caption}<br/>'
                f'<span style="color:#777">{html.escape(ranges)}</span></figcaption></figure>')

    def __repr__(self) -> str:
        return f"BufferView({self.name!r}, {self.describe()})"


def view(array: np.ndarray, spec: BufferSpec | str | None = None, name: str = "") -> BufferView:
    """Wrap any array so it shows as a picture: ``view(a, "normal")`` or ``view(a, spec)``.
    A string names the meaning (``"normal"``, ``"depth"``, ``"id"``...)."""
    if isinstance(spec, str):  # the meaning alone; the caption gives the array's own dtype
        a = np.asarray(array)
        spec = BufferSpec(str(a.dtype) if str(a.dtype) in DTYPES else "float32", a.shape[2] if a.ndim == 3 else 1,
                          spec)
    return BufferView(array, spec, name)


class SVG:
    """SVG text that shows itself in a notebook (``_repr_svg_``); ``str()`` is the text."""

    def __init__(self, text: str) -> None:
        self.text = text

    def _repr_svg_(self) -> str:
        return self.text

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return f"SVG({len(self.text)} characters)"


def draw(what: Graph | Plan | RunResult, *, engine: str = "auto") -> SVG:
    """A picture of a graph (as written), a compiled plan (with types) or a run (each node
    coloured by how it finished, with its time).  ``engine``: ``"auto"`` (Graphviz when
    ``dot`` is installed), ``"graphviz"`` or ``"builtin"``."""
    if hasattr(what, "plan") and hasattr(what, "nodes"):
        drawing = plan_drawing(what.plan, what.nodes)
    elif hasattr(what, "dag") and hasattr(what, "order"):
        drawing = plan_drawing(what)
    elif hasattr(what, "to_networkx"):
        drawing = graph_drawing(what)
    else:
        raise TypeError(f"draw() takes a Graph, Plan or RunResult, got {type(what).__name__}")
    return SVG(render_svg(drawing, engine=engine))


# -- run results --------------------------------------------------------------------------------


def format_bytes(n: int) -> str:
    """``1.5 MB`` (powers of 1024, as ``tracemalloc`` counts)."""
    value = float(n)
    for unit in ("B", "KB", "MB", "GB"):
        if value < 1024 or unit == "GB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError


def _counts(nodes: list[NodeReport]) -> str:
    counts: dict[str, int] = {}
    for n in nodes:
        counts[n.status] = counts.get(n.status, 0) + 1
    return ", ".join(f"{v} {k}" for k, v in counts.items())


def _value_text(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"{'x'.join(map(str, value.shape))} {value.dtype}"
    return type(value).__name__


def run_repr(result: RunResult) -> str:
    """One line: graph, node counts, time, the requested outputs."""
    g = result.plan.graph
    outs = ", ".join(f"{k} ({_value_text(v)})" for k, v in result.outputs.items())
    return f"RunResult({g.name or g.source or 'graph'!r}: {_counts(result.nodes)} in " \
           f"{format_seconds(result.seconds)}; outputs {outs})"


def status_chip(status: str) -> str:
    """An inline-styled label in the status's colours (the same as in the drawings)."""
    fill, stroke, ink = STATUS_COLOURS.get(status, STATUS_COLOURS[""])
    dash = "dashed" if status == "pruned" else "solid"
    return (f'<span style="background:{fill};border:1px {dash} {stroke};color:{ink};border-radius:4px;'
            f'padding:0 5px;white-space:nowrap">{html.escape(status)}</span>')


def thumbnail_html(image: np.ndarray, label: str, tooltip: str, *, height: int = 64, nearest: bool = False) -> str:
    """A captioned thumbnail, its PNG inline as a ``data:`` URI."""
    rendering = "pixelated" if nearest or max(image.shape[:2]) < height else "auto"
    return (f'<figure style="display:inline-block;margin:2px 6px 2px 0;text-align:center;vertical-align:top" '
            f'title="{html.escape(tooltip)}"><img src="{png_data_uri(image)}" alt="{html.escape(label)}" '
            f'style="height:{height}px;image-rendering:{rendering};border:1px solid #ddd"/>'
            f'<figcaption style="font-size:11px;color:#555">{html.escape(label)}</figcaption></figure>')


def node_outputs_html(result: RunResult, report: NodeReport, *, height: int = 64) -> str:
    """The thumbnails of one node's outputs (from the run's previews), or what they were."""
    node = _planned(result.plan, report.node)
    cells = []
    for port, preview in report.previews.items():
        spec = node.output_specs.get(port) if node is not None else None
        kind = spec.describe() if spec is not None else ""
        shape = report.outputs.get(port, {}).get("shape") or []
        tip = f"{report.node}.{port}: {kind}" + (f", {'x'.join(map(str, shape))}" if shape else "")
        nearest = isinstance(spec, BufferSpec) and spec.semantic == "id"
        cells.append(thumbnail_html(preview, port, tip, height=height, nearest=nearest))
    for port, desc in report.outputs.items():
        if port not in report.previews:
            cells.append(f'<span style="font-size:11px;color:#555;margin-right:6px">{html.escape(port)}: '
                         f'{html.escape(str(desc.get("dtype", "")))}</span>')
    if not cells and report.status == "cached":
        cells.append('<span style="font-size:11px;color:#777">in the cache, not loaded (nothing downstream ran)</span>')
    return "".join(cells)


def _planned(plan: Plan, node_id: str) -> Any:
    try:
        return plan.node(node_id)
    except KeyError:
        return None


def run_html(result: RunResult, *, graph: bool = True) -> str:
    """The notebook table of a run (``RunResult._repr_html_``): one row per node with its pass,
    status (and why, for pruned or skipped nodes), time, peak memory and output thumbnails;
    then the run's graph, folded."""
    g = result.plan.graph
    cell = 'style="padding:3px 8px;border-bottom:1px solid #e5e5e5;text-align:left;vertical-align:top"'
    nowrap = cell[:-1] + ';white-space:nowrap"'
    head = 'style="padding:3px 8px;border-bottom:2px solid #bbb;text-align:left;font-size:13px"'
    rows = []
    measured = any(n.peak_bytes for n in result.nodes)
    for n in result.nodes:
        reason = (f'<br/><span style="font-size:11px;color:#777">{html.escape(n.reason)}</span>'
                  if n.reason else "")
        time = format_seconds(n.seconds) if n.status != "pruned" else ""
        memory = format_bytes(n.peak_bytes) if n.peak_bytes else ""
        rows.append(f"<tr><td {cell}><b>{html.escape(n.node)}</b></td><td {cell}>{html.escape(n.pass_name)}</td>"
                    f"<td {cell}>{status_chip(n.status)}{reason}</td><td {nowrap}>{time}</td>"
                    f"<td {nowrap}>{memory}</td><td {cell}>{node_outputs_html(result, n)}</td></tr>")
    mem_head = "peak memory" if measured else (
        '<span title="measured with Executor(measure_memory=True)">peak memory</span>')
    title = html.escape(g.name or g.source or "graph")
    source = f' <span style="color:#777">{html.escape(g.source)}</span>' if g.source and g.name else ""
    parts = [f'<div style="font:13px sans-serif">',
             f"<div><b>{title}</b>{source}: {html.escape(_counts(result.nodes))} in "
             f"{format_seconds(result.seconds)}</div>",
             f'<table style="border-collapse:collapse;margin:4px 0">'
             f"<thead><tr><th {head}>node</th><th {head}>pass</th><th {head}>status</th><th {head}>time</th>"
             f"<th {head}>{mem_head}</th><th {head}>outputs</th></tr></thead><tbody>",
             *rows, "</tbody></table>"]
    if graph:
        parts.append(f"<details><summary>graph</summary>{layered_svg(plan_drawing(result.plan, result.nodes))}"
                     "</details>")
    parts.append("</div>")
    return "\n".join(parts)


def _range(s: ChannelStats) -> str:
    if s.min is None:
        return "no finite value"
    text = f"[{s.min:.4g}, {s.max:.4g}]"
    extra = [f"{k} {v}" for k, v in (("NaN", s.nan), ("+inf", s.posinf), ("-inf", s.neginf)) if v]
    return text + (f" ({', '.join(extra)})" if extra else "")


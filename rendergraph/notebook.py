"""rendergraph in a notebook: what displays itself, and the helpers to display more.

Nothing needs importing for the basics: a :class:`~rendergraph.graph.Graph` shows as its
picture, a :class:`~rendergraph.runreport.RunResult` as a table of its nodes with a thumbnail
of each output, and ``result.view("gb.normal")`` as the buffer's picture (the pieces are in
:mod:`rendergraph.display`).  This module adds

* :func:`view` -- any array as a picture, by meaning: ``view(a, "normal")``;
* :func:`draw` -- a picture of a graph, a compiled plan or a run;
* :func:`tweak` -- sliders (with ``ipywidgets``) that set parameters and re-run the graph,
  where only the changed node and what depends on it run.

``docs/notebook.ipynb`` walks through them (and is executed by the tests).
"""

from __future__ import annotations

import html
from collections.abc import Mapping
from typing import Any

from .display import SVG, BufferView, draw, format_bytes, format_seconds, run_html, run_repr, view
from .executor import Executor
from .graph import Graph
from .passdef import ParamInfo
from .registry import get_pass
from .runreport import RunResult

__all__ = ["SVG", "BufferView", "Tweak", "draw", "format_bytes", "format_seconds", "run_html", "run_repr", "tweak",
           "view"]


class Tweak:
    """Widgets for some parameters of a graph; each change re-runs it (made by :func:`tweak`).

    Attributes:
        widgets: ``{"node.param": widget}``.
        result: the last run's :class:`~rendergraph.runreport.RunResult` (``None`` before one).
        error: the message of the last run's error, or ``None``.
        status: an ``ipywidgets.HTML`` saying what the last run did.
        output: the ``ipywidgets.Output`` the picture is drawn in.
        box: everything as one ``VBox``; a notebook displays the Tweak as it.
    """

    def __init__(self, graph: Graph, executor: Executor, output: str | None, widgets: dict[str, Any],
                 ipw: Any) -> None:
        self.graph = graph
        self.executor = executor
        self.output_ref = output
        self.widgets = widgets
        self.result: RunResult | None = None
        self.error: str | None = None
        self.status = ipw.HTML()
        self.output = ipw.Output()
        self.box = ipw.VBox([*widgets.values(), self.status, self.output])
        for ref, w in widgets.items():
            w.observe(lambda change, ref=ref: self._changed(ref, change["new"]), names="value")

    def _changed(self, ref: str, value: Any) -> None:
        node, _, name = ref.partition(".")
        self.graph.set_param(node, name, value)
        self.run()

    def run(self) -> RunResult | None:
        """Run the graph as the widgets set it, and show the result (or the error)."""
        from IPython.display import display  # IPython comes with ipywidgets

        try:
            result = self.executor.run(self.graph, outputs=[self.output_ref] if self.output_ref else None)
        except Exception as exc:  # noqa: BLE001 - a bad value shows its message beside the sliders
            self.error = str(exc)
            self.status.value = f'<span style="color:#b00020">{html.escape(self.error)}</span>'
            return None
        self.result, self.error = result, None
        ran = result.ran()
        self.status.value = html.escape(f"ran {', '.join(ran) if ran else 'nothing (all cached)'} in "
                                        f"{format_seconds(result.seconds)}")
        with self.output:
            self.output.clear_output(wait=True)
            display(result.view(self.output_ref) if self.output_ref else result)
        return result

    def _repr_mimebundle_(self, **kwargs: Any) -> Any:
        return self.box._repr_mimebundle_(**kwargs)


def tweak(graph: Graph, *params: str, output: str | None = None, executor: Executor | None = None,
          ranges: Mapping[str, tuple[float, float]] | None = None, run: bool = True) -> Tweak:
    """Widgets for parameters of ``graph`` (needs ``ipywidgets``): changing one sets the
    parameter and runs the graph again through one executor, so only the changed node and
    what depends on it run.  ``tweak(g, "ao.radius", "ao.samples", output="tm.image")``.

    Args:
        params: ``"node.param"`` names.  A bool gets a checkbox, a parameter with choices a
            drop-down, an int or float a slider over its declared range (an open upper end
            reaches four times the current value, at least 1 past the lower end), a string a
            text box.
        output: the output to show as a picture; default: the run's table.
        executor: the :class:`~rendergraph.executor.Executor` to run with (default: a new one).
        ranges: ``{"node.param": (lo, hi)}``: slider ranges instead of the declared ones.
        run: run once now, so the picture is there before any change.

    Sliders report on release, not while dragging, so each position runs once.
    """
    try:
        import ipywidgets as ipw
    except ImportError:
        raise ImportError("rendergraph.notebook.tweak needs ipywidgets: pip install ipywidgets") from None
    widgets = {ref: _widget(ipw, graph, ref, (ranges or {}).get(ref)) for ref in params}
    t = Tweak(graph, executor or Executor(), output, widgets, ipw)
    if run:
        t.run()
    return t


def _widget(ipw: Any, graph: Graph, ref: str, span: tuple[float, float] | None) -> Any:
    node_id, _, name = ref.partition(".")
    if node_id not in graph.nodes:
        raise KeyError(f"tweak: no node '{node_id}' in the graph; its nodes are {', '.join(graph.nodes)}")
    node = graph.nodes[node_id]
    infos: dict[str, ParamInfo] = get_pass(node.pass_name).param_info
    if name not in infos:
        raise KeyError(f"tweak: pass '{node.pass_name}' (node '{node_id}') has no parameter '{name}'; "
                       f"its parameters are {', '.join(infos)}")
    info = infos[name]
    value = node.params.get(name, info.default)
    common = {"description": ref, "value": value, "style": {"description_width": "initial"},
              "layout": {"width": "420px"}}
    if info.choices is not None:
        return ipw.Dropdown(options=list(info.choices), **common)
    if info.type is bool:
        return ipw.Checkbox(**common)
    if info.type in (int, float):
        lo, hi = span or _span(info, value)
        cls = ipw.IntSlider if info.type is int else ipw.FloatSlider
        extra = {} if info.type is int else {"step": (hi - lo) / 200, "readout_format": ".4g"}
        return cls(min=lo, max=hi, continuous_update=False, **extra, **common)
    if info.type is str:
        return ipw.Text(continuous_update=False, **common)
    raise TypeError(f"tweak: parameter '{ref}' is a {info.type_name}; set it with graph.set_param instead")


def _span(info: ParamInfo, value: Any) -> tuple[float, float]:
    lo, hi = info.range if info.range is not None else (None, None)
    lo = lo if lo is not None else min(0, value)
    hi = hi if hi is not None else max(4 * value, lo + 1)
    return (int(lo), int(hi)) if info.type is int else (float(lo), float(hi))

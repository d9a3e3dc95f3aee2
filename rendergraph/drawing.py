"""Pictures of graphs: one drawing of the boxes and wires, drawn by Graphviz or by a built-in
layered layout.

A :class:`Drawing` is what a picture shows -- each node's id, pass, ports, status and note,
each wire from an output port to an input port -- built from a
:class:`~rendergraph.graph.Graph` as written (:func:`graph_drawing`), or from a compiled
:class:`~rendergraph.compile.Plan`, optionally with a run's per-node reports
(:func:`plan_drawing`).  It is drawn as

* Graphviz DOT (:func:`drawing_to_dot`; ``rendergraph show`` writes it), turned into SVG by
  Graphviz's ``dot`` when it is installed (:func:`graphviz_svg`);
* SVG by a built-in layered layout (:func:`layered_svg`), with no dependency: each node a
  box listing its input ports on the left and its output ports on the right, one arrow per
  wire from port to port.  Layers are longest paths from the sources; the order within a
  layer comes from barycentric sweeps (each node moved to the mean position of its
  neighbours in the previous layer, down then up, keeping the order with the fewest
  crossings); a wire spanning several layers passes through a slot reserved for it in each
  layer it crosses, so no arrow runs through a box.

:func:`render_svg` picks Graphviz when ``dot`` is on ``PATH`` and the built-in layout
otherwise.  Everything here reads its inputs' public attributes only; it imports no other
rendergraph module, so graphs, plans and run results can all draw themselves with it.
"""

from __future__ import annotations

import html
import shutil
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .compile import Plan
    from .graph import Graph
    from .runreport import NodeReport

__all__ = ["DrawEdge", "DrawNode", "Drawing", "drawing_to_dot", "format_seconds", "graph_drawing", "graphviz_svg",
           "layered_svg", "plan_drawing", "render_svg"]

#: ``status -> (fill, stroke, text)`` of a node's box.  ``""``: a graph that has not run.
STATUS_COLOURS: dict[str, tuple[str, str, str]] = {
    "": ("#eef3fb", "#6d87b3", "#1d2b45"),
    "ran": ("#e3f4e3", "#3f8f4f", "#1f4d29"),
    "cached": ("#e4ecfb", "#4b73b8", "#1f3566"),
    "skipped": ("#f6f1e1", "#a88f45", "#5c4a14"),
    "pruned": ("#f1f1f1", "#b4b4b4", "#8a8a8a"),
}
STATUS_WORDS = {"ran": "ran", "cached": "served from the cache", "skipped": "not loaded (nothing read it)",
                "pruned": "pruned"}


@dataclass
class DrawNode:
    """One box.

    Attributes:
        id: the node id (the box's title).
        pass_name: its pass (shown beside the title).
        inputs: input ports with a wire, top to bottom.
        outputs: output ports with a wire or requested, top to bottom.
        requested: the outputs the graph asks for (drawn bold, with a marker).
        status: ``""`` (not run), ``"ran"``, ``"cached"``, ``"skipped"`` or ``"pruned"``.
        note: a short line under the title (``"ran 368 ms"``).
        tooltip: the full text for hovering (reasons, keys).
    """

    id: str
    pass_name: str
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    requested: set[str] = field(default_factory=set)
    status: str = ""
    note: str = ""
    tooltip: str = ""


@dataclass
class DrawEdge:
    """One wire: ``src.src_port -> dst.dst_port``; ``type`` is the buffer type, if known."""

    src: str
    src_port: str
    dst: str
    dst_port: str
    type: str = ""
    dashed: bool = False


@dataclass
class Drawing:
    """What a picture of a graph shows: its boxes (in the graph's order) and wires."""

    name: str
    nodes: dict[str, DrawNode]
    edges: list[DrawEdge]


# -- building drawings --------------------------------------------------------------------------


def graph_drawing(graph: Graph) -> Drawing:
    """The drawing of a graph as written: no types (nothing is compiled), nodes the requested
    outputs do not depend on marked pruned.  Wires to nodes that do not exist are left out
    (compiling the graph reports them)."""
    nodes = {nid: DrawNode(nid, spec.pass_name) for nid, spec in graph.nodes.items()}
    edges = []
    for nid, spec in graph.nodes.items():
        for in_port, ref in spec.inputs.items():
            if ref.node in nodes:
                edges.append(DrawEdge(ref.node, ref.port, nid, in_port))
    requested = [r for r in graph.outputs if r.node in nodes]
    for r in requested:
        nodes[r.node].requested.add(r.port)
    if requested:
        preds: dict[str, set[str]] = {nid: set() for nid in nodes}
        for e in edges:
            preds[e.dst].add(e.src)
        needed: set[str] = set()
        todo = [r.node for r in requested]
        while todo:
            n = todo.pop()
            if n not in needed:
                needed.add(n)
                todo.extend(preds[n])
        want = ", ".join(str(r) for r in requested)
        for nid, node in nodes.items():
            if nid not in needed:
                node.status = "pruned"
                node.tooltip = f"not needed for the requested outputs ({want})"
    _fill_ports(nodes, edges)
    for e in edges:
        e.dashed = nodes[e.dst].status == "pruned"
    return Drawing(graph.name, nodes, edges)


def plan_drawing(plan: Plan, reports: Iterable[NodeReport] | None = None) -> Drawing:
    """The drawing of a compiled plan: wires carry their buffer types, pruned nodes say why.
    With a run's ``reports`` (``RunResult.nodes``) each box is coloured by how its node
    finished and notes its time."""
    specs: dict[tuple[str, str], str] = {}
    for n in plan.order:
        for port, s in n.output_specs.items():
            specs[(n.id, port)] = s.describe()
    nodes: dict[str, DrawNode] = {}
    for nid, data in plan.dag.nodes(data=True):
        node = DrawNode(nid, data["spec"].pass_name)
        if data.get("pruned"):
            node.status = "pruned"
            node.tooltip = plan.pruned.get(nid, "pruned")
        nodes[nid] = node
    for r in plan.requested:
        if r.node in nodes:
            nodes[r.node].requested.add(r.port)
    edges = []
    for u, v, data in plan.dag.edges(data=True):
        for out_port, in_port in data["ports"]:
            edges.append(DrawEdge(u, out_port, v, in_port, specs.get((u, out_port), ""),
                                  dashed=bool(plan.dag.nodes[v].get("pruned"))))
    for rep in reports or ():
        node = nodes.get(rep.node)
        if node is None:
            continue
        node.status = rep.status
        node.note = _note(rep.status, rep.seconds, rep.reason)
        words = STATUS_WORDS.get(rep.status, rep.status)
        node.tooltip = "; ".join(x for x in (f"{rep.node} ({rep.pass_name}): {words}", rep.reason,
                                             f"{format_seconds(rep.seconds)}" if rep.status != "pruned" else "") if x)
    _fill_ports(nodes, edges)
    return Drawing(plan.graph.name, nodes, edges)


def _fill_ports(nodes: dict[str, DrawNode], edges: list[DrawEdge]) -> None:
    for e in edges:
        src, dst = nodes[e.src], nodes[e.dst]
        if e.src_port not in src.outputs:
            src.outputs.append(e.src_port)
        if e.dst_port not in dst.inputs:
            dst.inputs.append(e.dst_port)
    for node in nodes.values():
        for port in sorted(node.requested):
            if port not in node.outputs:
                node.outputs.append(port)


def format_seconds(seconds: float) -> str:
    """``4.2 ms``, ``368 ms``, ``1.23 s``: how pictures and tables give a node's time."""
    if seconds >= 1:
        return f"{seconds:.2f} s"
    ms = seconds * 1e3
    return f"{ms:.0f} ms" if ms >= 10 else f"{ms:.1f} ms"


def _note(status: str, seconds: float, reason: str) -> str:
    if status == "pruned":
        return "pruned"
    if status == "skipped":
        return "skipped"
    return f"{status} {format_seconds(seconds)}"


# -- Graphviz -----------------------------------------------------------------------------------


def _q(text: str) -> str:
    """A DOT quoted string; a newline becomes DOT's line break, the two characters ``\\n``."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def drawing_to_dot(drawing: Drawing) -> str:
    """DOT text: one box per node (pruned ones grey and dashed, requested ones bold, run ones
    coloured by status with their note), edges labelled ``out -> in`` and the buffer type."""
    lines = [f"digraph {_q(drawing.name or 'rendergraph')} {{", "  rankdir=LR;",
             '  node [shape=box, style="rounded,filled", fillcolor="#eef3fb", fontname="Helvetica"];',
             '  edge [fontname="Helvetica", fontsize=10];']
    for nid, node in drawing.nodes.items():
        label = f"{nid}\n({node.pass_name})" + (f"\n{node.note}" if node.note else "")
        attrs = [f"label={_q(label)}"]
        if node.status == "pruned":
            attrs += ['fillcolor="#eeeeee"', 'fontcolor="#999999"', 'color="#bbbbbb"', 'style="rounded,filled,dashed"',
                      f"tooltip={_q(node.tooltip or 'pruned')}"]
        else:
            if node.status:
                fill, stroke, _ = STATUS_COLOURS.get(node.status, STATUS_COLOURS[""])
                attrs += [f"fillcolor={_q(fill)}", f"color={_q(stroke)}"]
                if node.tooltip:
                    attrs.append(f"tooltip={_q(node.tooltip)}")
            if node.requested:
                attrs.append("penwidth=2")
        lines.append(f"  {_q(nid)} [{', '.join(attrs)}];")
    for e in drawing.edges:
        label = f"{e.src_port} -> {e.dst_port}" + (f"\n{e.type}" if e.type else "")
        style = ', color="#bbbbbb", fontcolor="#999999", style=dashed' if e.dashed else ""
        lines.append(f"  {_q(e.src)} -> {_q(e.dst)} [label={_q(label)}{style}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def graphviz_svg(dot_text: str, *, timeout: float = 20.0) -> str | None:
    """SVG from Graphviz's ``dot``, without its XML prolog and DOCTYPE (so it can be put inside
    an HTML page); ``None`` when ``dot`` is not installed or fails."""
    exe = shutil.which("dot")
    if exe is None:
        return None
    try:
        done = subprocess.run([exe, "-Tsvg"], input=dot_text.encode(), capture_output=True, timeout=timeout,
                              check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if done.returncode != 0:
        return None
    text = done.stdout.decode("utf-8", errors="replace")
    start = text.find("<svg")
    return text[start:] if start >= 0 else None


def render_svg(drawing: Drawing, *, engine: str = "auto") -> str:
    """The drawing as SVG text: ``engine`` ``"graphviz"`` (falls back to the built-in layout
    when ``dot`` is missing or fails), ``"builtin"``, or ``"auto"`` (Graphviz when present)."""
    if engine not in ("auto", "graphviz", "builtin"):
        raise ValueError(f"unknown drawing engine {engine!r}; use 'auto', 'graphviz' or 'builtin'")
    if engine != "builtin":
        svg = graphviz_svg(drawing_to_dot(drawing))
        if svg is not None:
            return svg
    return layered_svg(drawing)


# -- the built-in layered layout ------------------------------------------------------------------

FONT = "Helvetica, Arial, sans-serif"
ROW = 17          # height of one port row
HEAD = 21         # title line
NOTE = 15         # note line
PAD = 9           # inner padding of a box
COL_GAP = 72      # between layers: room for the wires
NODE_GAP = 18     # between boxes of one layer
LANE = 7          # vertical room of one wire passing through a layer
MARGIN = 14
MIN_WIDTH = 96
ORDER_SWEEPS = 12
PLACE_SWEEPS = 8

# Rough advance widths of Helvetica at 1px, enough to size boxes without a font engine.
_NARROW = set("fijlrtI.,;:'!|() ")
_WIDE = set("mwMW@%")


def _text_width(text: str, size: float) -> float:
    units = sum(0.30 if ch in _NARROW else 0.86 if ch in _WIDE else 0.70 if ch.isupper() else 0.56
                for ch in text)
    return units * size


@dataclass
class _Box:
    """A node's box, or (``node is None``) the slot a long wire takes in a layer it crosses."""

    key: Any
    layer: int
    width: float
    height: float
    node: DrawNode | None = None
    lanes: int = 0
    y: float = 0.0
    x: float = 0.0


@dataclass
class _Wire:
    edge: DrawEdge
    path: list[Any]  # box keys from source to target
    lane: dict[Any, int] = field(default_factory=dict)  # dummy key -> lane index
    back: bool = False  # closes a cycle: drawn, but ignored by the layout


def _box_size(node: DrawNode) -> tuple[float, float]:
    title = _text_width(node.id, 13) + 6 + _text_width(node.pass_name, 11)
    ins = max((_text_width(p, 11) for p in node.inputs), default=0.0)
    outs = max((_text_width(p, 11) + (8 if p in node.requested else 0) for p in node.outputs), default=0.0)
    width = max(MIN_WIDTH, title + 2 * PAD, _text_width(node.note, 11) + 2 * PAD, ins + outs + 3 * PAD + 12)
    rows = max(len(node.inputs), len(node.outputs), 1)
    return width, HEAD + (NOTE if node.note else 0) + rows * ROW + PAD


def _port_offset(node: DrawNode, port: str, side: str) -> float:
    """y of a port's row, from the top of its box."""
    ports = node.inputs if side == "in" else node.outputs
    i = ports.index(port) if port in ports else 0
    return HEAD + (NOTE if node.note else 0) + i * ROW + ROW / 2 + 2


def _back_edges(order: Sequence[str], succ: Mapping[str, list[str]]) -> set[tuple[str, str]]:
    """Edges that close a cycle, found by depth-first search in the graph's order (a valid
    graph has none; an invalid one is still drawn)."""
    state: dict[str, int] = {}
    back: set[tuple[str, str]] = set()
    for root in order:
        if root in state:
            continue
        state[root] = 1
        stack = [(root, iter(succ[root]))]
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                back.add((node, nxt))
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(succ[nxt])))
    return back


def _layers(ids: Sequence[str], pairs: Sequence[tuple[str, str]]) -> dict[str, int]:
    """Longest-path layering: a source is in layer 0, every other node one past its deepest
    predecessor."""
    preds: dict[str, list[str]] = {n: [] for n in ids}
    indeg = dict.fromkeys(ids, 0)
    succ: dict[str, list[str]] = {n: [] for n in ids}
    for u, v in pairs:
        preds[v].append(u)
        succ[u].append(v)
        indeg[v] += 1
    layer: dict[str, int] = {}
    ready = [n for n in ids if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        layer[n] = max((layer[p] + 1 for p in preds[n]), default=0)
        for s in succ[n]:
            indeg[s] -= 1
            if indeg[s] == 0:
                ready.append(s)
    return layer


def _crossings(columns: list[list[Any]], segments: list[tuple[Any, Any, int]], layer_of: dict[Any, int]) -> int:
    pos = {k: i for col in columns for i, k in enumerate(col)}
    by_layer: dict[int, list[tuple[int, int, int]]] = {}
    for a, b, w in segments:
        by_layer.setdefault(layer_of[a], []).append((pos[a], pos[b], w))
    total = 0
    for segs in by_layer.values():
        for i in range(len(segs)):
            a1, b1, w1 = segs[i]
            for a2, b2, w2 in segs[i + 1:]:
                if (a1 - a2) * (b1 - b2) < 0:
                    total += w1 * w2
    return total


def _order(columns: list[list[Any]], segments: list[tuple[Any, Any, int]], layer_of: dict[Any, int]) -> list[list[Any]]:
    """Barycentric ordering: alternate downward and upward sweeps, each moving a box to the
    weighted mean position of its neighbours in the layer just placed; keep the best order."""
    up: dict[Any, list[tuple[Any, int]]] = {}
    down: dict[Any, list[tuple[Any, int]]] = {}
    for a, b, w in segments:
        down.setdefault(a, []).append((b, w))
        up.setdefault(b, []).append((a, w))
    best = [list(c) for c in columns]
    best_cost = _crossings(best, segments, layer_of)
    cols = [list(c) for c in columns]
    for sweep in range(ORDER_SWEEPS):
        if best_cost == 0:
            break
        downward = sweep % 2 == 0
        rng = range(1, len(cols)) if downward else range(len(cols) - 2, -1, -1)
        for li in rng:
            ref = {k: i for i, k in enumerate(cols[li - 1 if downward else li + 1])}
            links = up if downward else down
            keyed = []
            for i, k in enumerate(cols[li]):
                nb = [(ref[o], w) for o, w in links.get(k, ()) if o in ref]
                bary = sum(p * w for p, w in nb) / sum(w for _, w in nb) if nb else float(i)
                keyed.append((bary, i, k))
            cols[li] = [k for _, _, k in sorted(keyed, key=lambda t: (t[0], t[1]))]
        cost = _crossings(cols, segments, layer_of)
        if cost < best_cost:
            best, best_cost = [list(c) for c in cols], cost
    return best


@dataclass
class _Layout:
    boxes: dict[Any, _Box]
    columns: list[list[Any]]
    wires: list[_Wire]
    col_x: list[float]
    col_w: list[float]
    width: float
    height: float


def _layout(drawing: Drawing) -> _Layout:
    ids = list(drawing.nodes)
    pair_edges: dict[tuple[str, str], list[DrawEdge]] = {}
    for e in drawing.edges:
        pair_edges.setdefault((e.src, e.dst), []).append(e)
    succ: dict[str, list[str]] = {n: [] for n in ids}
    for u, v in pair_edges:
        succ[u].append(v)
    back = _back_edges(ids, succ)
    forward = [p for p in pair_edges if p not in back and p[0] != p[1]]
    layer = _layers(ids, forward)
    for n in ids:  # nodes on a cycle the search could not order
        layer.setdefault(n, 0)

    boxes: dict[Any, _Box] = {}
    for n in ids:
        w, h = _box_size(drawing.nodes[n])
        boxes[n] = _Box(n, layer[n], w, h, drawing.nodes[n])
    wires: list[_Wire] = []
    segments: list[tuple[Any, Any, int]] = []
    for (u, v), edges in pair_edges.items():
        if (u, v) not in forward:
            wires += [_Wire(e, [u, v], back=True) for e in edges]
            continue
        chain: list[Any] = [u]
        for li in range(layer[u] + 1, layer[v]):
            key = ("~", u, v, li)
            boxes[key] = _Box(key, li, 0.0, len(edges) * LANE, lanes=len(edges))
            chain.append(key)
        chain.append(v)
        for a, b in zip(chain, chain[1:]):
            segments.append((a, b, len(edges)))
        for i, e in enumerate(edges):
            wires.append(_Wire(e, chain, {k: i for k in chain[1:-1]}))

    n_layers = max((b.layer for b in boxes.values()), default=0) + 1
    columns: list[list[Any]] = [[] for _ in range(n_layers)]
    for key, b in boxes.items():  # graph order first, each wire's slots after its source
        columns[b.layer].append(key)
    layer_of = {k: b.layer for k, b in boxes.items()}
    columns = _order(columns, segments, layer_of)

    col_w = [max((boxes[k].width for k in col), default=0.0) for col in columns]
    col_w = [w if w > 0 else 24.0 for w in col_w]
    col_x = []
    x = MARGIN
    for w in col_w:
        col_x.append(x)
        x += w + COL_GAP
    for li, col in enumerate(columns):
        for k in col:
            b = boxes[k]
            b.x = col_x[li] + (col_w[li] - b.width) / 2
    _place(boxes, columns, wires)
    width = (col_x[-1] + col_w[-1] + MARGIN) if col_x else 2 * MARGIN
    height = max((b.y + b.height for b in boxes.values()), default=0.0) + MARGIN
    return _Layout(boxes, columns, wires, col_x, col_w, width, max(height, 2 * MARGIN))


def _anchor(box: _Box, wire: _Wire, side: str) -> float:
    """y offset, from the box's top, where ``wire`` meets ``box`` (``side``: ``in``/``out``)."""
    if box.node is None:
        return wire.lane.get(box.key, 0) * LANE + LANE / 2
    port = wire.edge.dst_port if side == "in" else wire.edge.src_port
    return _port_offset(box.node, port, side)


def _place(boxes: dict[Any, _Box], columns: list[list[Any]], wires: list[_Wire]) -> None:
    """Vertical positions: stacked in order, then swept so that each box sits at the mean
    height its wires to the layer just placed would like, never overlapping the box above."""
    for col in columns:
        y = MARGIN
        for k in col:
            boxes[k].y = y
            y += boxes[k].height + NODE_GAP
    # For each box, the wires to its neighbours: (neighbour key, own side, neighbour side, wire).
    links: dict[Any, list[tuple[Any, str, str, _Wire]]] = {}
    for wire in wires:
        if wire.back:
            continue
        for a, b in zip(wire.path, wire.path[1:]):
            links.setdefault(a, []).append((b, "out", "in", wire))
            links.setdefault(b, []).append((a, "in", "out", wire))
    for sweep in range(PLACE_SWEEPS):
        downward = sweep % 2 == 0
        rng = range(1, len(columns)) if downward else range(len(columns) - 2, -1, -1)
        for li in rng:
            ref_layer = li - 1 if downward else li + 1
            desired = []
            for k in columns[li]:
                b = boxes[k]
                wants = [boxes[o].y + _anchor(boxes[o], w, other) - _anchor(b, w, mine)
                         for o, mine, other, w in links.get(k, ()) if boxes[o].layer == ref_layer]
                desired.append(sum(wants) / len(wants) if wants else b.y)
            _settle([boxes[k] for k in columns[li]], desired)
    top = min((b.y for b in boxes.values()), default=MARGIN)
    for b in boxes.values():
        b.y += MARGIN - top


def _settle(col: list[_Box], desired: list[float]) -> None:
    """Put each box of a column as near its desired top as the order and gaps allow: a pass
    down pushes boxes below their upper neighbour, a pass up pulls them back above the lower
    one wherever they were pushed further than they wanted."""
    ys = list(desired)
    for i in range(1, len(col)):
        ys[i] = max(ys[i], ys[i - 1] + col[i - 1].height + NODE_GAP)
    for i in range(len(col) - 2, -1, -1):
        limit = ys[i + 1] - col[i].height - NODE_GAP
        if ys[i] > limit:
            ys[i] = limit
    for i in range(1, len(col)):  # the pull up may not undo the minimum gaps
        ys[i] = max(ys[i], ys[i - 1] + col[i - 1].height + NODE_GAP)
    for b, y in zip(col, ys):
        b.y = y


def _wire_path(lay: _Layout, wire: _Wire) -> str:
    boxes = lay.boxes
    src, dst = boxes[wire.path[0]], boxes[wire.path[-1]]
    points: list[tuple[float, float]] = [(src.x + src.width, src.y + _anchor(src, wire, "out"))]
    for k in wire.path[1:-1]:
        b = boxes[k]
        y = b.y + _anchor(b, wire, "in")
        li = b.layer
        points += [(lay.col_x[li], y), (lay.col_x[li] + lay.col_w[li], y)]
    points.append((dst.x - 5, dst.y + _anchor(dst, wire, "in")))
    if wire.back:  # a cycle: loop out to the right and back in from the left, above both boxes
        (x0, y0), (x1, y1) = points[0], points[-1]
        top = min(src.y, dst.y) - 12
        return f"M{x0:.1f},{y0:.1f} C{x0 + 60:.1f},{top:.1f} {x1 - 60:.1f},{top:.1f} {x1:.1f},{y1:.1f}"
    d = [f"M{points[0][0]:.1f},{points[0][1]:.1f}"]
    for i, ((x0, y0), (x1, y1)) in enumerate(zip(points, points[1:])):
        if i % 2 == 1:  # straight through the slot a layer keeps for the wire
            d.append(f"L{x1:.1f},{y1:.1f}")
        else:
            mid = (x1 - x0) / 2
            d.append(f"C{x0 + mid:.1f},{y0:.1f} {x1 - mid:.1f},{y1:.1f} {x1:.1f},{y1:.1f}")
    return " ".join(d)


def _e(text: str) -> str:
    return html.escape(text, quote=True)


def layered_svg(drawing: Drawing, *, legend: bool | None = None, links: Mapping[str, str] | None = None) -> str:
    """The drawing as a standalone ``<svg>`` element, laid out here (no Graphviz).

    Args:
        legend: draw a key of the statuses present (default: when any node has one).
        links: ``{node id: href}`` to make boxes links (the HTML report links each box to its
            node's outputs).

    Everything is styled with presentation attributes, not CSS, so an SVG put inside a page
    (a notebook, the run report) cannot restyle the page, nor the page it.
    """
    lay = _layout(drawing)
    statuses = [s for s in STATUS_COLOURS if s and any(n.status == s for n in drawing.nodes.values())]
    show_legend = bool(statuses) if legend is None else legend
    legend_h = 26 if show_legend and statuses else 0
    width, height = max(lay.width, 200.0), lay.height + legend_h
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0f}" height="{height:.0f}" '
           f'viewBox="0 0 {width:.0f} {height:.0f}" font-family="{FONT}" role="img" '
           f'aria-label="{_e("graph " + (drawing.name or ""))}">',
           "<defs>",
           '<marker id="rg-arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" markerHeight="7" '
           'orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#6b7689"/></marker>',
           '<marker id="rg-arrow-dim" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" markerHeight="7" '
           'orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#bbbbbb"/></marker>',
           "</defs>",
           f'<rect x="0" y="0" width="{width:.0f}" height="{height:.0f}" fill="#ffffff"/>']
    for wire in lay.wires:
        e = wire.edge
        dim = e.dashed or wire.back
        colour = "#c64545" if wire.back else "#bbbbbb" if e.dashed else "#6b7689"
        dash = ' stroke-dasharray="5,4"' if dim else ""
        tip = f"{e.src}.{e.src_port} \u2192 {e.dst}.{e.dst_port}" + (f": {e.type}" if e.type else "") + (
            " (closes a cycle)" if wire.back else "")
        out.append(f'<path class="rg-wire" d="{_wire_path(lay, wire)}" fill="none" stroke="{colour}" '
                   f'stroke-width="1.4"{dash} marker-end="url(#{"rg-arrow-dim" if dim else "rg-arrow"})">'
                   f"<title>{_e(tip)}</title></path>")
    for key in drawing.nodes:
        out.append(_box_svg(lay.boxes[key], (links or {}).get(key)))
    if show_legend and statuses:
        x, y = MARGIN, lay.height + 4
        for s in statuses:
            fill, stroke, _ = STATUS_COLOURS[s]
            dash = ' stroke-dasharray="4,3"' if s == "pruned" else ""
            out.append(f'<rect x="{x}" y="{y}" width="14" height="14" rx="3" fill="{fill}" stroke="{stroke}"{dash}/>')
            out.append(f'<text x="{x + 19}" y="{y + 11}" font-size="11" fill="#444">{_e(s)}</text>')
            x += 28 + _text_width(s, 11) + 14
    out.append("</svg>")
    return "\n".join(out)


def _box_svg(b: _Box, href: str | None) -> str:
    node = b.node
    assert node is not None
    fill, stroke, ink = STATUS_COLOURS.get(node.status, STATUS_COLOURS[""])
    dash = ' stroke-dasharray="5,4"' if node.status == "pruned" else ""
    width = 2.4 if node.requested else 1.3
    x, y = b.x, b.y
    tip = node.tooltip or f"{node.id} ({node.pass_name})"
    parts = [f'<g class="rg-node" data-node="{_e(node.id)}" data-status="{_e(node.status)}">',
             f"<title>{_e(tip)}</title>",
             f'<rect x="{x:.1f}" y="{y:.1f}" width="{b.width:.1f}" height="{b.height:.1f}" rx="6" fill="{fill}" '
             f'stroke="{stroke}" stroke-width="{width}"{dash}/>',
             f'<text x="{x + PAD:.1f}" y="{y + 15:.1f}" font-size="13" fill="{ink}"><tspan font-weight="bold">'
             f'{_e(node.id)}</tspan><tspan dx="6" font-size="11" fill="#6a6a6a">{_e(node.pass_name)}</tspan></text>']
    top = y + HEAD
    if node.note:
        parts.append(f'<text x="{x + PAD:.1f}" y="{top + 10:.1f}" font-size="11" fill="{stroke}">{_e(node.note)}</text>')
        top += NOTE
    parts.append(f'<line x1="{x:.1f}" y1="{top - 3:.1f}" x2="{x + b.width:.1f}" y2="{top - 3:.1f}" '
                 f'stroke="{stroke}" stroke-opacity="0.35"/>')
    for port in node.inputs:
        py = y + _port_offset(node, port, "in")
        parts.append(f'<circle cx="{x:.1f}" cy="{py:.1f}" r="3" fill="#ffffff" stroke="{stroke}"/>')
        parts.append(f'<text x="{x + PAD:.1f}" y="{py + 4:.1f}" font-size="11" fill="#333">{_e(port)}</text>')
    for port in node.outputs:
        py = y + _port_offset(node, port, "out")
        req = port in node.requested
        weight = ' font-weight="bold"' if req else ""
        dx = 14 if req else 0
        parts.append(f'<circle cx="{x + b.width:.1f}" cy="{py:.1f}" r="3" fill="{stroke if req else "#ffffff"}" '
                     f'stroke="{stroke}"/>')
        parts.append(f'<text x="{x + b.width - PAD - dx:.1f}" y="{py + 4:.1f}" font-size="11" fill="#333" '
                     f'text-anchor="end"{weight}>{_e(port)}</text>')
        if req:  # the requested output: a filled marker inside the box
            parts.append(f'<path d="M{x + b.width - PAD - 9:.1f},{py - 4:.1f} l7,4 l-7,4 z" fill="{stroke}">'
                         "<title>requested output</title></path>")
    parts.append("</g>")
    body = "\n".join(parts)
    return f'<a href="{_e(href)}">{body}</a>' if href else body


"""Graphviz pictures of graphs (``rendergraph show``)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from .atomic import atomic_path, atomic_write
from .compile import Plan


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def plan_to_dot(plan: Plan) -> str:
    """DOT text: one box per node (pruned ones grey and dashed), edges labelled with buffer types."""
    lines = [f"digraph {_q(plan.graph.name or 'rendergraph')} {{", "  rankdir=LR;",
             '  node [shape=box, style="rounded,filled", fillcolor="#eef3fb", fontname="Helvetica"];',
             '  edge [fontname="Helvetica", fontsize=10];']
    requested = {r.node for r in plan.requested}
    for nid, data in plan.dag.nodes(data=True):
        spec = data["spec"]
        label = f"{nid}\\n({spec.pass_name})"
        attrs = [f"label={_q(label)}".replace("\\\\n", "\\n")]
        if data.get("pruned"):
            attrs += ['fillcolor="#eeeeee"', 'fontcolor="#999999"', 'color="#bbbbbb"', 'style="rounded,filled,dashed"',
                      f"tooltip={_q(plan.pruned.get(nid, 'pruned'))}"]
        elif nid in requested:
            attrs.append("penwidth=2")
        lines.append(f"  {_q(nid)} [{', '.join(attrs)}];")
    specs = {}
    for n in plan.order:
        for port, s in n.output_specs.items():
            specs[(n.id, port)] = s.describe()
    for u, v, data in plan.dag.edges(data=True):
        for out_port, in_port in data["ports"]:
            typ = specs.get((u, out_port), "")
            label = f"{out_port} -> {in_port}" + (f"\\n{typ}" if typ else "")
            style = ', color="#bbbbbb", fontcolor="#999999", style=dashed' if plan.dag.nodes[v].get("pruned") else ""
            lines.append(f"  {_q(u)} -> {_q(v)} [label={_q(label)}{style}];".replace("\\\\n", "\\n"))
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_picture(dot_text: str, path: str | Path) -> list[Path]:
    """Write ``path`` (.dot, .svg or .png).  SVG/PNG need Graphviz's ``dot`` on PATH; the DOT
    source is always written beside them.  Returns the files written."""
    p = Path(path)
    dot_path = p if p.suffix == ".dot" else p.with_suffix(".dot")
    with atomic_write(dot_path, "w") as fh:
        fh.write(dot_text)
    written = [dot_path]
    if p.suffix in (".svg", ".png"):
        exe = shutil.which("dot")
        if exe is None:
            raise FileNotFoundError(
                f"Graphviz 'dot' is not installed, so {p} could not be made; {dot_path} was written instead "
                "(install graphviz, e.g. apt-get install graphviz)")
        with atomic_path(p) as tmp:
            subprocess.run([exe, f"-T{p.suffix[1:]}", str(dot_path), "-o", str(tmp)], check=True)
        written.append(p)
    return written

"""Graphviz pictures of graphs (``rendergraph show``); the drawing itself is :mod:`rendergraph.drawing`."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from .atomic import atomic_path, atomic_write
from .compile import Plan
from .drawing import drawing_to_dot, plan_drawing


def plan_to_dot(plan: Plan) -> str:
    """DOT text: one box per node (pruned ones grey and dashed), edges labelled with buffer types
    (:func:`rendergraph.drawing.drawing_to_dot` of the plan's drawing)."""
    return drawing_to_dot(plan_drawing(plan))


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

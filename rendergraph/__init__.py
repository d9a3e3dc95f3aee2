"""rendergraph: a CPU render graph with typed, pluggable passes.

The pieces a user touches most::

    from rendergraph import Graph, Executor
    g = Graph.load("graphs/phong.json")
    result = Executor().run(g)
    color = result["lit.color"]          # (H, W, 3) float32 linear HDR

and to write a pass: :class:`Pass`, :class:`Input`, :class:`Output`, :func:`param`,
:func:`register_pass`, :class:`BufferSpec`.
"""

from __future__ import annotations

from .buffers import BufferSpec, ResourceSpec
from .compile import Plan, compile_graph
from .errors import RenderGraphError
from .executor import Executor, RunResult, run
from .graph import Graph, PortRef
from .passdef import Input, Output, Pass, param
from .registry import available_names, get_pass, register_pass

__version__ = "0.1.0"

__all__ = [
    "BufferSpec",
    "Executor",
    "Graph",
    "Input",
    "Output",
    "Pass",
    "Plan",
    "PortRef",
    "RenderGraphError",
    "ResourceSpec",
    "RunResult",
    "available_names",
    "compile_graph",
    "get_pass",
    "param",
    "register_pass",
    "run",
]

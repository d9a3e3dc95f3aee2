"""The render math: pure functions on arrays, one topic per module.

Each module holds a method's float64 numpy reference and its numba kernels side by side
(``ssao.py``: ``ssao_reference`` and ``ssao``), so it can be called and tested with no graph
around it.  Nothing here imports a pass, a scene loader or the executor; scene types appear
only in annotations.  The passes in :mod:`rendergraph.passes` adapt these functions to the
graph.  See ``docs/architecture.md``.
"""

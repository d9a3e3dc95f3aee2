"""Render math: pure functions on arrays, one topic per module, each with a float64 numpy reference and
its numba kernels side by side; passes in ``rendergraph/passes/`` are thin adapters over them."""

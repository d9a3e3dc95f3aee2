"""The one line a terminal shows while numba compiles rendergraph's kernels (cli/compiling.py)."""

from __future__ import annotations

import io

import numpy as np
from numba import njit

from rendergraph.cli.compiling import MESSAGE, compile_notice


def _fresh_kernel(module: str):
    def kernel(a):
        return a[0] * 2.0

    kernel.__module__ = module  # numba reports the module of the function it compiles
    return njit(kernel)


def test_one_line_when_a_rendergraph_kernel_compiles():
    out = io.StringIO()
    with compile_notice(out) as notice:
        _fresh_kernel("rendergraph.render.example")(np.ones(2))
        _fresh_kernel("rendergraph.render.example2")(np.ones(2))
    assert notice.said and out.getvalue() == MESSAGE + "\n"


def test_silent_for_other_kernels_cached_ones_and_no_terminal():
    out = io.StringIO()
    k = _fresh_kernel("rendergraph.render.example3")
    k(np.ones(2))  # compiled before the block
    with compile_notice(out) as notice:
        _fresh_kernel("someone_else")(np.ones(2))
        k(np.ones(3))  # same types: no compilation
    assert not notice.said and out.getvalue() == ""
    with compile_notice(None) as notice:
        _fresh_kernel("rendergraph.render.example4")(np.ones(2))
    assert notice is None
    with compile_notice(out):
        pass
    _fresh_kernel("rendergraph.render.example5")(np.ones(2))  # after the block: not listening
    assert out.getvalue() == ""

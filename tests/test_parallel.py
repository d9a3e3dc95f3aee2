"""rendergraph.render.parallel: blocks cover every item once, any thread count, errors surface."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from rendergraph.render.parallel import BLOCKS_PER_THREAD, block_ranges, for_blocks


@njit(nogil=True)
def _mark(a, b, out, value):
    for i in range(a, b):
        out[i] += value + i


@pytest.mark.parametrize("n", [0, 1, 7, 8, 1000, 4099])
@pytest.mark.parametrize("block", [1, 16, 5000])
def test_blocks_cover_each_item_once(n, block):
    for t in (1, 2, 3):
        ranges = block_ranges(n, block, t)
        covered = np.zeros(n, int)
        for a, b in ranges:
            assert 0 <= a < b <= n
            covered[a:b] += 1
        assert (covered == 1).all()
        if n >= block * BLOCKS_PER_THREAD * t:
            assert len(ranges) >= BLOCKS_PER_THREAD * t - 1  # enough blocks to keep every thread busy


@pytest.mark.parametrize("threads", [1, 2, 4])
def test_result_does_not_depend_on_threads(threads):
    out = np.zeros(10_000)
    for_blocks(_mark, len(out), out, 0.5, block=64, threads_=threads)
    np.testing.assert_array_equal(out, np.arange(10_000) + 0.5)


def test_an_error_in_a_block_propagates():
    def kernel(a, b, out):
        if a <= 5000 < b:
            raise ValueError("block with item 5000")
        out[a:b] = 1

    out = np.zeros(10_000)
    with pytest.raises(ValueError, match="item 5000"):
        for_blocks(kernel, len(out), out, block=100, threads_=2)
    assert out.sum() >= 10_000 - 2 * 10_000 // (BLOCKS_PER_THREAD * 2)  # the other blocks still ran

"""rendergraph.heap: freed frame buffers are reused without new page faults (glibc)."""

from __future__ import annotations

import platform
import resource

import numpy as np
import pytest

from rendergraph.heap import release_freed_memory, reuse_freed_memory


def test_is_idempotent_and_says_whether_it_applies():
    first = reuse_freed_memory()
    assert reuse_freed_memory() is first
    assert first == (platform.system() == "Linux" and platform.libc_ver()[0] == "glibc")


@pytest.mark.skipif(not reuse_freed_memory(), reason="glibc only")
def test_a_freed_frame_buffer_is_reused_without_page_faults():
    # Rule: a 12 MiB buffer (a 1024x1024 float32x3 channel) freed and allocated again is
    # served from the kept heap: touching it costs (almost) no minor page faults, where a
    # fresh mapping costs one per 4 KiB page (3072).
    np.ones((1024, 1024, 3), np.float32)  # allocated, touched, freed
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(3):
        np.ones((1024, 1024, 3), np.float32)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before < 300


def _resident_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize()


@pytest.mark.skipif(not reuse_freed_memory(), reason="glibc only")
def test_released_memory_leaves_the_process():
    # Rule: 160 MiB of touched, freed frame buffers (each under the mmap threshold, all under
    # the trim threshold, so kept in the heap) stay resident until release_freed_memory hands them back -- what a tiled run
    # does after each tile so the next one fits the budget the tiles were sized for.
    release_freed_memory()  # what earlier tests freed would otherwise serve these buffers
    before = _resident_bytes()
    buffers = [np.ones((1024, 1024, 2), np.float32) for _ in range(20)]  # 8 MiB each
    del buffers
    kept = _resident_bytes()
    assert kept - before > 100 << 20  # what reuse_freed_memory keeps
    assert release_freed_memory() is True
    assert kept - _resident_bytes() > 100 << 20


def test_release_is_harmless_to_live_arrays():
    a = np.arange(1 << 20, dtype=np.float64)
    release_freed_memory()
    assert a[-1] == (1 << 20) - 1 and a.sum() == (1 << 20) * ((1 << 20) - 1) / 2

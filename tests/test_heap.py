"""rendergraph.heap: freed frame buffers are reused without new page faults (glibc)."""

from __future__ import annotations

import platform
import resource

import numpy as np
import pytest

from rendergraph.heap import reuse_freed_memory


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

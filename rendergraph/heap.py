"""Keeping freed frame buffers in the C heap, so the next frame's buffers cost no page faults.

A frame allocates the same few buffers again and again: at 512x512 a G-buffer channel is
3 MiB, at 1024x1024 12 MiB.  glibc's ``malloc`` hands blocks that large to ``mmap`` and gives
them back to the kernel on ``free``, so every frame (and every pass) touches fresh pages, and
on this project's machine (a VM) those page faults cost more than the work: the G-buffer of
the teapot at 512x512 took twice as long with them (``benchmarks/peers.py`` reports the
faults per frame).  :func:`reuse_freed_memory` raises glibc's two thresholds instead: blocks
up to :data:`MMAP_THRESHOLD` come from the heap, and up to :data:`TRIM_THRESHOLD` of freed
heap stays mapped for the next allocation -- a frame arena, kept by ``malloc`` itself, shared
by every pass and every frame.  Peak memory is unchanged; a process may hold up to
``TRIM_THRESHOLD`` more between frames.

The :class:`~rendergraph.executor.Executor` calls it once (``reuse_memory=True``, the
default); code that calls the render functions directly can call it itself.  Elsewhere than
on glibc (macOS, musl, Windows) it does nothing.

:func:`release_freed_memory` is the other direction, for when the memory bound matters more
than the page faults: it hands the freed heap back to the kernel (``malloc_trim``).  The
executor calls it after every screen tile of a tiled run, which exists only because the frame
does not fit: without it a process keeps up to ``TRIM_THRESHOLD`` of one tile's freed buffers
resident beside the next tile's, above the budget the tiles were sized for.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform
import threading

#: Blocks up to this size come from the heap (glibc's largest allowed value on 64-bit).
MMAP_THRESHOLD = 32 << 20
#: Freed memory at the top of the heap up to this size is kept for reuse.
TRIM_THRESHOLD = 256 << 20

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameter numbers
_lock = threading.Lock()
_state: bool | None = None


def reuse_freed_memory() -> bool:
    """Make glibc keep freed frame-sized blocks for reuse (once per process).

    Returns:
        Whether the thresholds are set (``False`` where the C library is not glibc or
        refuses them).
    """
    global _state
    with _lock:
        if _state is None:
            _state = _apply()
        return _state


def release_freed_memory() -> bool:
    """Return the freed part of the C heap to the kernel (glibc's ``malloc_trim(0)``).

    Returns:
        Whether it was called (``False`` where the C library is not glibc).
    """
    libc = _glibc()
    if libc is None:
        return False
    libc.malloc_trim.argtypes = [ctypes.c_size_t]
    libc.malloc_trim.restype = ctypes.c_int
    libc.malloc_trim(0)
    return True


def _glibc() -> ctypes.CDLL | None:
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None


def _apply() -> bool:
    libc = _glibc()
    if libc is None:
        return False
    try:
        mallopt = libc.mallopt
    except AttributeError:
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    # mallopt returns 1 on success; setting either threshold also switches off glibc's
    # dynamic adjustment of both, which would otherwise undo them.
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))

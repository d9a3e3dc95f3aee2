"""Data-parallel kernels without numba's parfors: serial ``nogil`` kernels over blocks, on threads.

A kernel here is ``@njit(cache=True, nogil=True)`` and takes the half-open range of items
``[start, stop)`` it works on as its first two arguments (rows of an image, faces of a mesh);
:func:`for_blocks` cuts ``[0, n)`` into blocks and hands them to ``threads()`` threads -- the
caller and a shared pool -- each taking the next block as soon as it is free.  Blocks write
disjoint items, so the result does not depend on the number of threads or on who ran which
block.

**Why not ``parallel=True``.**  numba compiles a ``prange`` loop through its parfor pipeline,
which costs about twice the compile time of the same loop as a plain function (measured: the
rasterizer's three kernels 7.5 s against 3.0 s) -- and compiling is what a first render after
installing spends its time on.  The run time is the same: a kernel's block is one call that
releases the GIL, and handing out blocks as threads free up keeps both cores busy on a machine
where other jobs take one of them for a while (as numba's TBB work stealing does).

``threads()`` is numba's setting (``NUMBA_NUM_THREADS``, ``numba.set_num_threads``, which is
per calling thread), so one knob governs both kinds of kernel.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numba

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
#: Blocks per thread: enough that a thread that is descheduled for a while holds back little
#: of the work, few enough that dispatching them (a few microseconds each) stays negligible.
BLOCKS_PER_THREAD = 4


def threads() -> int:
    """Threads a data-parallel kernel uses: numba's setting for the calling thread."""
    return max(1, int(numba.get_num_threads()))


def _executor(n: int) -> ThreadPoolExecutor:
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < n:
            old = _pool
            _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="rendergraph-kernel")
            _pool_size = n
            if old is not None:
                old.shutdown(wait=False)
        return _pool


def block_ranges(n: int, block: int, n_threads: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` covering ``[0, n)``: about ``BLOCKS_PER_THREAD`` per thread, each
    at least ``block`` items (the last may be shorter)."""
    if n <= 0:
        return []
    size = max(int(block), -(-n // (BLOCKS_PER_THREAD * n_threads)), 1)
    return [(s, min(n, s + size)) for s in range(0, n, size)]


def for_blocks(kernel: Callable[..., Any], n: int, *args: Any, block: int = 1, threads_: int | None = None) -> None:
    """Run ``kernel(start, stop, *args)`` over blocks covering ``[0, n)`` on up to ``threads()`` threads.

    Args:
        kernel: a ``nogil`` numba kernel (or any callable) whose first two arguments are
            the range of items it handles; it returns nothing (it writes into ``args``).
        n: number of items.
        block: smallest block, in items: below ``2 * block`` items everything runs on the
            calling thread, in one call.
        threads_: thread count (default :func:`threads`).

    The calling thread runs blocks too; exceptions raised in any block propagate (the first
    one, after every thread has stopped).
    """
    t = threads() if threads_ is None else max(1, int(threads_))
    ranges = block_ranges(n, block, t)
    if t == 1 or len(ranges) <= 1:
        for a, b in ranges:
            kernel(a, b, *args)
        return
    todo = iter(ranges)
    lock = threading.Lock()

    def work() -> None:
        while True:
            with lock:
                r = next(todo, None)
            if r is None:
                return
            kernel(r[0], r[1], *args)

    helpers = min(t, len(ranges)) - 1
    pool = _executor(helpers)
    futures = [pool.submit(work) for _ in range(helpers)]
    error: BaseException | None = None
    try:
        work()
    except BaseException as exc:  # let the helpers finish first: they write into the same buffers
        error = exc
    for f in futures:
        exc = f.exception()
        if exc is not None and error is None:
            error = exc
    if error is not None:
        raise error

"""Work that the batch tests send to other processes (Dask workers, spawned writers): it must
be importable there, so it lives in a module of its own rather than in a test file."""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

import numpy as np

from rendergraph import Executor, Graph
from rendergraph.batch import run_job
from rendergraph.observers import RunObserver

TINY = ("scene.width=24", "scene.height=20")


class _StallAt(RunObserver):
    """Stops the run when ``node`` starts -- the nodes before it have run and been stored --
    after saying this process's id in ``marker`` (written whole, then renamed), and waits
    there to be killed (for at most ``seconds``: a test that never kills it fails)."""

    def __init__(self, node: str, marker: str, seconds: float = 120.0) -> None:
        self.node, self.marker, self.seconds = node, marker, seconds

    def on_node_start(self, node) -> None:  # noqa: ANN001 - a PlannedNode
        if node.id == self.node:
            tmp = f"{self.marker}.tmp"
            Path(tmp).write_text(str(os.getpid()))
            os.replace(tmp, self.marker)
            time.sleep(self.seconds)


def stalling_run(executor: Executor, job, progress=None, *, marker: str, victim: str, node: str = "ao"):  # noqa: ANN001
    """``run_job``, except that the first time the job labelled ``victim`` runs anywhere, its
    run stops at ``node`` and waits for the test to kill its worker (``marker`` holds the
    worker's process id once it waits)."""
    if job.label == victim and not os.path.exists(marker):
        executor.run(job.graph, outputs=list(job.outputs or ()) or None, overrides=list(job.overrides),
                     scene=job.scene, observers=[_StallAt(node, marker)])
    return run_job(executor, job, progress)


def numba_threads_seen(executor: Executor, job, progress=None):  # noqa: ANN001, ANN201
    """A job's work that only says how many threads numba kernels would use in this task."""
    import numba

    return numba.get_num_threads(), int(numba.config.NUMBA_NUM_THREADS)


def write_repeatedly(cache_dir: str, rounds: int, seed: int) -> list[tuple[float, bytes]]:
    """One of several writers: run the tiny look ``rounds`` times, each through a fresh
    executor on the shared ``cache_dir`` (so every round reads what the others stored, or
    stores it itself), in a different order of orbit angles per writer; return each round's
    ``(angle, image bytes)``, failing on any warning (a cache entry that was not whole)."""
    g = Graph.load("builtin:deferred")
    angles = np.random.default_rng(seed).permutation([0.0, 90.0, 180.0])
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for r in range(rounds):
            angle = float(angles[r % len(angles)])
            res = Executor(cache_dir=cache_dir, memory_cache_bytes=0).run(
                g, overrides=[*TINY, f"scene.orbit_deg={angle}"])
            out.append((angle, res["tm.image"].tobytes()))
    return out

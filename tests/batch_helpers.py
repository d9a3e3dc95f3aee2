"""Work that the batch tests send to other processes (Dask workers, spawned writers): it must
be importable there, so it lives in a module of its own rather than in a test file."""

from __future__ import annotations

import os
import signal
import time
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from rendergraph import Executor, Graph
from rendergraph.batch import run_job
from rendergraph.observers import RunObserver

TINY = ("scene.width=24", "scene.height=20")


class _KillAfter(RunObserver):
    """Kills this process (SIGKILL: no clean-up, as a machine that dies) once ``node`` has
    run and been stored, in the middle of the run."""

    def __init__(self, node: str) -> None:
        self.node = node

    def on_node_start(self, node) -> None:  # noqa: ANN001 - a PlannedNode
        if node.id == self.node:
            os.kill(os.getpid(), signal.SIGKILL)


def dying_run(executor: Executor, job, progress=None, *, marker: str, victim: str, node: str = "ao"):  # noqa: ANN001
    """``run_job``, except that the first time the job labelled ``victim`` runs anywhere, its
    worker is killed when the run reaches ``node`` (``marker`` records that it happened)."""
    if job.label == victim and not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        executor.run(job.graph, outputs=list(job.outputs or ()) or None, overrides=list(job.overrides),
                     scene=job.scene, observers=[_KillAfter(node)])
    return run_job(executor, job, progress)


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


def hang_before_rename(cache_dir: str, ready: str) -> None:
    """A writer that stops dead after writing a cache entry's temporary file and before the
    rename that publishes it (``ready`` is created then), to be killed there."""
    import rendergraph.atomic as atomic

    def replace(src: str, dst: str) -> None:
        Path(ready).write_text(str(dst))
        time.sleep(120)

    atomic.os = SimpleNamespace(**{**vars(os), "replace": replace})  # this module's renames only
    Executor(cache_dir=cache_dir).run(Graph.load("builtin:deferred"), overrides=list(TINY))

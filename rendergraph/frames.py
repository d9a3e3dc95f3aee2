"""Frame batches: a list of frame jobs, run one after another by one executor.

A batch (a turntable, a parameter animation) is a list of :class:`FrameJob` s -- each the
parameter overrides that make one frame -- and :func:`run_frames` runs them through **one**
:class:`~rendergraph.executor.Executor`, so what the frames share is computed once: the
loaded scene, and every node whose inputs do not change from frame to frame (a turntable
moves only the camera, and passes are keyed by the scene parts they read; ``docs/cache-and-dumps.md``).
A shadow map fitted to the camera's view (the ``shadow_map`` pass's default) reads the camera,
so :func:`turntable_overrides` fits each one to the whole scene instead: it is rendered once,
for frame 0, and served from the cache for every other frame.

The jobs are plain data and each frame depends only on the graph, the scene and its own
overrides, so a batch can be split across processes or machines (Dask, a job queue): give
each worker its own executor and a slice of the jobs; frames then share only what each
worker's cache holds.

    jobs = turntable_jobs(8, 360.0)
    for job, result in run_frames(graph, jobs, scene=staged, overrides=turntable_overrides(graph)):
        write_png(f"frame_{job.index:03d}.png", result["tm.image"])
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from .errors import RenderGraphError
from .executor import Executor
from .graph import Graph
from .runreport import RunResult

__all__ = ["FrameJob", "TURNTABLE_SHADOW_RESOLUTION", "orbit_angles", "run_frames", "scene_nodes", "turntable_jobs",
           "turntable_overrides"]

#: Texels per side of a turntable's scene-fitted shadow maps (the pass's fixed size before it
#: learnt to size itself from the view).
TURNTABLE_SHADOW_RESOLUTION = 2048


@dataclass(frozen=True)
class FrameJob:
    """One frame of a batch.

    Attributes:
        index: the frame's number, from 0.
        overrides: parameter overrides (``"node.param=value"``) that make this frame, on top
            of the batch's own.
    """

    index: int
    overrides: tuple[str, ...] = ()


def orbit_angles(frames: int, orbit_deg: float) -> list[float]:
    """The turn of each of ``frames`` frames spread over ``orbit_deg``: ``orbit * i / frames``
    (so a full 360 loops without repeating its first frame), within (-360, 360)."""
    if frames < 1:
        raise RenderGraphError(f"a batch needs at least one frame, got {frames}", hint="e.g. --frames 36")
    return [math.fmod(orbit_deg * i / frames, 360.0) for i in range(frames)]


def scene_nodes(graph: Graph) -> list[str]:
    """The ids of the graph's ``scene`` nodes (what a turntable turns)."""
    return [n.id for n in graph.nodes.values() if n.pass_name == "scene"]


def turntable_overrides(graph: Graph) -> list[str]:
    """Overrides that let a turntable share its shadow maps: every ``shadow_map`` node fitted
    to the whole scene at :data:`TURNTABLE_SHADOW_RESOLUTION` texels, so it no longer reads
    the camera.  A map fitted to each frame's view would be rendered again every frame, and
    its texel grid would move under the shadows' edges from one frame to the next."""
    return [override for n in graph.nodes.values() if n.pass_name == "shadow_map"
            for override in (f"{n.id}.fit=scene", f"{n.id}.resolution={TURNTABLE_SHADOW_RESOLUTION}")]


def turntable_jobs(frames: int, orbit_deg: float, *, nodes: Sequence[str] = ("scene",)) -> list[FrameJob]:
    """``frames`` jobs turning the camera of each of ``nodes`` (scene nodes) by
    :func:`orbit_angles` through their ``orbit_deg`` parameter."""
    return [FrameJob(i, tuple(f"{node}.orbit_deg={angle!r}" for node in nodes))
            for i, angle in enumerate(orbit_angles(frames, orbit_deg))]


def run_frames(graph: Graph, jobs: Iterable[FrameJob], *, executor: Executor | None = None,
               scene: Any = None, overrides: Sequence[str] = (), outputs: Sequence[str] | None = None,
               progress: Any = None, observers: Sequence[Any] = ()) -> Iterator[tuple[FrameJob, RunResult]]:
    """Run every job through one executor, yielding each frame's result as it is done.

    Args:
        graph: the graph every frame runs.
        jobs: the frames, in order.
        executor: the executor to use (its caches carry over between frames); a new one by default.
        scene: the scene override of every frame (a path or a loaded scene, as
            :meth:`Executor.run`'s ``scene``).
        overrides: overrides of every frame, before each job's own.
        outputs, progress, observers: as :meth:`Executor.run`, for every frame.

    Yields:
        ``(job, result)``; a result holds the frame's requested outputs only, so a long batch
        keeps no more than the caller keeps.
    """
    ex = executor if executor is not None else Executor()
    for job in jobs:
        result = ex.run(graph, outputs=outputs, overrides=[*overrides, *job.overrides], scene=scene,
                        progress=progress, observers=observers)
        yield job, result

"""Batches of runs -- the frames of a turntable, the settings of a sweep, scenes times knobs --
in this process, or as tasks on a Dask cluster (``dask.distributed``).

A batch is a list of :class:`Job` s, each a graph, a scene, parameter overrides and the
outputs to keep.  :class:`Batch` runs them somewhere and hands back one :class:`JobOutcome`
per job, **in job order**:

* ``Batch.open()`` runs them here, one after another, through one executor (as
  :func:`rendergraph.frames.run_frames` does);
* ``Batch.open(workers=N)`` starts a ``LocalCluster`` of ``N`` worker processes on this
  machine (bound to 127.0.0.1), one task at a time each;
* ``Batch.open(scheduler="tcp://host:8786")`` uses a cluster someone else started
  (``dask scheduler`` / ``dask worker``, SSH, Kubernetes, SLURM: ``docs/scale-out.md``).

Scheduling, placement, retries after a lost worker and the dashboard are Dask's; this module
only decides what a task is and what each worker keeps:

* **One task per job.**  A task runs the job through its worker's **one long-lived**
  :class:`~rendergraph.executor.Executor` (:func:`worker_executor`: a per-process
  singleton), so numba's compiled kernels, loaded scenes (the process memo) and the memory
  cache of outputs carry over from task to task; every worker's executor uses the same
  content-keyed disk cache (``cache_dir``), so what one worker stored another reads.  A
  worker runs numba kernels on ``numba_threads`` threads (1 by default), so N workers use N
  cores without oversubscribing them.
* **Warm tasks.**  Nodes that several jobs share -- a sweep's G-buffer, a turntable's
  scene-fitted shadow map -- would otherwise be computed by every worker that starts a job
  before the first one has stored them.  Before submitting, the client keys every job
  (:meth:`Executor.keys <rendergraph.executor.Executor.keys>`, no pass runs) and, for each
  set of jobs sharing storable nodes, submits one *warm* task computing just those; the
  jobs depend on it, so they start once it is in the disk cache and each worker reads it
  from there.  Jobs that share nothing start at once.  ``benchmarks/batch.py`` measures
  both ways.
* **Workers store what was asked for.**  A job's run writes its requested outputs to the
  disk cache and keeps the intermediate buffers in memory (:attr:`WorkerConfig.store`);
  what jobs share is requested by their warm task, so it is stored too.
* **A re-run reads, it does not run.**  A job whose requested outputs are all in the shared
  cache is read by the client itself (its outcome's ``worker`` is ``"client"``), with no
  task and no warm task.
* **Failures stay with their job.**  A job that raises a :class:`RenderGraphError` (bad
  input) returns it as its outcome's ``error``; the other jobs finish.  A task whose worker
  dies is run again by Dask on another worker, and since its results depend only on its
  inputs and the cache holds only complete, verified entries, the batch ends with the same
  images.  :func:`raise_for_failures` turns the failed outcomes into one
  :class:`BatchError` listing each.

A staged model travels as a :class:`SceneRecipe` -- each worker stages it once, from files
it reads itself -- so tasks have no inputs to tie them to one worker; a loaded scene in a job
is sent to the cluster once instead, as a task returning it (recomputed if the worker holding
it dies), which its jobs then depend on; graphs and overrides travel with each task (a few KB).
Outputs come back to the client, which writes the files (``cli/render.py``, ``cli/batch.py``).

Progress (:class:`BatchProgress`): one status line, ``frame 12/32 done, 2 running, 1 failed |
about 8.0 s left``, and a line per finished job; the dashboard's address when one is up.

    with Batch.open(workers=2, cache_dir=".rendergraph-cache") as batch:
        outcomes = batch.run([Job(graph, overrides=(f"scene.orbit_deg={a}",)) for a in (0, 90, 180, 270)])
    raise_for_failures(outcomes)
    images = [o.value.outputs["tm.image"] for o in outcomes]
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import tempfile
import threading
import time
import traceback
import uuid
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .buffers import ResourceSpec, TypeSpec
from .cache import DiskCache, output_key
from .errors import RenderGraphError
from .executor import Executor
from .graph import Graph, PortRef
from .progress import StatusLine, format_seconds
from .memo import MEMO
from .registry import all_passes, get_pass
from .warn import RenderGraphWarning

__all__ = ["Batch", "BatchError", "BatchProgress", "BatchWarning", "Job", "JobOutcome", "JobRun", "SceneRecipe",
           "WorkerConfig",
           "WarmTask", "format_outcome", "plan_warm", "raise_for_failures", "run_job", "worker_executor"]

#: What to install for ``workers=`` / ``scheduler=``.
INSTALL_HINT = 'pip install "rendergraph[dask]" (dask.distributed)'

#: Errors that are the job's input's fault, reported without a traceback.
_USER_ERRORS = (RenderGraphError, FileNotFoundError, PermissionError, IsADirectoryError)


class BatchError(RenderGraphError, RuntimeError):
    """Jobs of a batch failed (each listed), or a batch cannot be started.

    Attributes:
        failures: the failed :class:`JobOutcome` s, in job order (empty when the batch
            could not start at all).
    """

    def __init__(self, message: str, *, failures: Sequence[JobOutcome] = (), **kwargs: Any) -> None:
        super().__init__(message, **kwargs)
        self.failures = list(failures)


class BatchWarning(RenderGraphWarning):
    """A batch runs, but not as well as it could (no shared cache for its workers)."""


@dataclass(frozen=True)
class Job:
    """One run of a batch.

    Attributes:
        graph: the graph to run.
        scene: the scene override (``Executor.run``'s ``scene``): a path, ``builtin:NAME``, a
            :class:`SceneRecipe` (each worker makes the scene once), a loaded scene (sent to
            the cluster once, however many jobs use it), or ``None`` for the graph's own.
        overrides: ``"node.param=value"`` overrides.
        outputs: the outputs to compute and bring back (default: the graph's).
        label: what progress and errors call the job (default ``job N``).
        work: what the task does with its worker's executor, ``work(executor, job,
            progress) -> value``; a module-level function (or a ``functools.partial`` of
            one), since it travels to the workers by reference.  Default :func:`run_job`.
        store: what the job's runs write to the disk cache (``Executor.run``'s ``store``):
            ``"all"`` here; on a cluster the workers' :attr:`WorkerConfig.store`
            (``"requested"``) replaces it.
    """

    graph: Graph
    scene: Any = None
    overrides: tuple[str, ...] = ()
    outputs: tuple[str, ...] | None = None
    label: str = ""
    work: Callable[..., Any] | None = None
    store: str = "all"


@dataclass
class JobRun:
    """What :func:`run_job` brings back from one run.

    Attributes:
        outputs: ``{"node.port": value}`` of the requested outputs.
        specs: each output's declared type (to write it: :func:`rendergraph.cli.output.save_output`).
        statuses: how many nodes ``ran``, were ``cached`` or ``skipped``.
        ran: the ids of the nodes that ran.
        seconds: the executor's time for the run.
    """

    outputs: dict[str, Any]
    specs: dict[str, TypeSpec]
    statuses: dict[str, int]
    ran: tuple[str, ...]
    seconds: float

    def summary(self) -> str:
        """``6 ran, 2 cached in 240 ms``."""
        said = ", ".join(f"{v} {k}" for k, v in self.statuses.items())
        return f"{said} in {self.seconds * 1e3:.0f} ms"


@dataclass
class JobOutcome:
    """How one job ended.

    Attributes:
        index: the job's place in the batch.
        label: the job's label.
        value: what the job's work returned (a :class:`JobRun` by default); ``None`` on failure.
        error: the failure's one-paragraph message, or ``None``.
        error_type: the failure's exception class name.
        internal: the failure is a bug (not a :class:`RenderGraphError` or a missing file):
            ``traceback`` has it.
        traceback: the failure's traceback text (bugs and user errors alike), for ``--debug``.
        seconds: wall time inside the task (on the worker), the work and the executor set-up.
        worker: the worker's address (``"in-process"`` here; ``"client"``: a cluster batch's
            job whose outputs the client found in the shared cache and read itself).
        numba_threads: the numba threads the worker ran the job with (``None`` in-process: as set).
        warnings: ``(category, message)`` of the warnings the job issued on a worker (in-process
            they are issued as they happen).
    """

    index: int
    label: str
    value: Any = None
    error: str | None = None
    error_type: str = ""
    internal: bool = False
    traceback: str = ""
    seconds: float = 0.0
    worker: str = "in-process"
    numba_threads: int | None = None
    warnings: list[tuple[type[Warning], str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class WorkerConfig:
    """What a worker's executor is made of (part of every task, so any worker can make it).

    Attributes:
        cache_dir: the disk cache every worker shares (absolute), or ``None`` (memory only).
        numba_threads: numba threads per worker; clamped to the worker's ``NUMBA_NUM_THREADS``.
        memory_cache_bytes: the executor's memory budget; ``None``: 2 GiB, or a quarter of
            the Dask worker's memory limit when that is smaller (so the cache never drives a
            worker into Dask's pause and restart thresholds).
        store: what a job's run writes to the shared disk cache.  ``"requested"`` (the
            default): its requested outputs only -- what jobs share is requested by their
            warm task, so it is stored once, and a re-run is served whole from the jobs'
            outputs -- which keeps the cache traffic of a 512x512 frame of the default look
            at its image (0.8 MB) instead of every intermediate buffer (26 MB, about 100 ms
            of a 300 ms frame here, and the shared file system's load on a big cluster).
            ``"all"``: every output (a re-run with a changed downstream parameter is then
            served up to that node, at that cost).
    """

    cache_dir: str | None = None
    numba_threads: int = 1
    memory_cache_bytes: int | None = None
    store: str = "requested"


def run_job(executor: Executor, job: Job, progress: Any = None) -> JobRun:
    """The default work of a job: run it and keep its requested outputs."""
    result = executor.run(job.graph, outputs=list(job.outputs) if job.outputs is not None else None,
                          overrides=list(job.overrides), scene=job.scene, progress=progress, store=job.store)
    statuses: dict[str, int] = {}
    for n in result.nodes:
        statuses[n.status] = statuses.get(n.status, 0) + 1
    specs = {str(ref): result.plan.node(ref.node).output_specs[ref.port] for ref in result.plan.requested}
    return JobRun(outputs=dict(result.outputs), specs=specs, statuses=statuses,
                  ran=tuple(n.node for n in result.nodes if n.status == "ran"), seconds=result.seconds)


def _warm_work(executor: Executor, job: Job, progress: Any = None) -> JobRun:
    """A warm task's work: compute (and store) the shared outputs, bring back none of them."""
    run = run_job(executor, job, progress)
    run.outputs = {}
    return run


@dataclass(frozen=True, eq=False)
class SceneRecipe:
    """A scene a worker makes for itself, once per process: ``fn(*args, **kwargs)`` (e.g.
    :func:`rendergraph.scene.stage.stage_model` of a model file every worker can read).

    A job's loaded scene goes to the cluster as data its tasks depend on, and Dask runs a
    task where its inputs are, so the jobs crowd onto the workers holding it; a recipe
    travels with each task (a few hundred bytes) and lets them go anywhere.

    Attributes:
        fn, args, kwargs: the recipe (a module-level function and picklable arguments).
        value: the scene the client made from it (not sent): its content key is the
            recipe's key, which each worker checks its own scene against (a model file that
            changed between the client reading it and a worker reading it is an error, not
            a frame of another model).
    """

    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)
    value: Any = None
    key: str = ""

    @classmethod
    def of(cls, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> SceneRecipe:
        """The recipe, made once here (``value``) and keyed by that scene's content key."""
        value = fn(*args, **kwargs)
        return cls(fn, args, kwargs, value, value.content_key())

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "value": None}  # the workers make their own

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def resolve(self) -> Any:
        """The scene: the client's own, or this process's, made on first use and kept in the
        process memo under the recipe's key."""
        if self.value is not None:
            return self.value
        scene = MEMO.get_or_build("batch_scene", self.key, lambda: self.fn(*self.args, **self.kwargs))
        if self.key and scene.content_key() != self.key:
            MEMO.discard("batch_scene", self.key)
            raise BatchError(f"the scene made on this worker differs from the client's ({self.fn.__name__} of "
                             f"{', '.join(map(str, self.args))}): a file it reads changed during the batch, or "
                             "the worker reads another copy", hint="run the batch again; give every worker the "
                             "same files (a shared file system)")
        return scene


def _is_loaded(scene: Any) -> bool:
    """A scene given as data (not a path, not a recipe)."""
    return scene is not None and not isinstance(scene, (str, SceneRecipe))


# -- the worker side ---------------------------------------------------------------------------

_EXECUTORS: dict[tuple[str | None, int | None], Executor] = {}
_EXECUTORS_LOCK = threading.Lock()


def worker_executor(config: WorkerConfig) -> Executor:
    """This process's executor for ``config``: made on the first task, kept for every later
    one (its memory cache, and the process memo it shares its budget with, live as long as
    the worker)."""
    budget = config.memory_cache_bytes if config.memory_cache_bytes is not None else _default_budget()
    key = (config.cache_dir, budget)
    with _EXECUTORS_LOCK:
        ex = _EXECUTORS.get(key)
        if ex is None:
            ex = _EXECUTORS[key] = Executor(cache_dir=config.cache_dir, memory_cache_bytes=budget)
        return ex


def _default_budget() -> int:
    limit = 0
    try:
        from distributed import get_worker

        limit = int(get_worker().memory_manager.memory_limit or 0)
    except (ImportError, ValueError, AttributeError):  # not on a Dask worker
        pass
    default = 2 << 30
    return min(default, limit // 4) if limit else default


def _preload() -> None:
    """Import the registered passes (and so numba and the render math) in this process."""
    all_passes()


def set_numba_threads(n: int) -> int:
    """Run this thread's numba kernels on ``n`` threads (numba's setting is per calling
    thread), at most the process's ``NUMBA_NUM_THREADS``; returns the number set."""
    import numba

    n = max(1, min(int(n), int(numba.config.NUMBA_NUM_THREADS)))
    numba.set_num_threads(n)
    return n


def _execute(index: int, job: Job, executor: Executor, progress: Any = None) -> JobOutcome:
    """Run one job's work; any failure becomes the outcome's error."""
    t0 = time.perf_counter()
    outcome = JobOutcome(index, job.label)
    try:
        if isinstance(job.scene, SceneRecipe):
            job = dataclasses.replace(job, scene=job.scene.resolve())
        outcome.value = (job.work or run_job)(executor, job, progress)
    except _USER_ERRORS as exc:
        outcome.error, outcome.error_type = str(exc), type(exc).__name__
        outcome.traceback = traceback.format_exc()
    except Exception as exc:  # noqa: BLE001 - a bug in one job must not end the batch
        outcome.error, outcome.error_type = f"{type(exc).__name__}: {exc}", type(exc).__name__
        outcome.internal, outcome.traceback = True, traceback.format_exc()
    outcome.seconds = time.perf_counter() - t0
    return outcome


def _task(index: int, job: Job, scene: Any, config: WorkerConfig, topic: str, *after: Any) -> JobOutcome:
    """One job on a Dask worker (``after``: the warm task it waited for, unused)."""
    from distributed import get_worker

    worker = get_worker()
    worker.log_event(topic, {"job": index, "worker": worker.address})
    threads = set_numba_threads(config.numba_threads)
    job = dataclasses.replace(job, store=config.store) if scene is None else \
        dataclasses.replace(job, scene=scene, store=config.store)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcome = _execute(index, job, worker_executor(config))
    outcome.worker, outcome.numba_threads = worker.address, threads
    outcome.warnings = [(w.category, str(w.message)) for w in caught]
    return outcome


def _hold(value: Any) -> Any:
    """A task whose result is its argument (a scene the cluster can recompute if lost)."""
    return value


# -- warm tasks --------------------------------------------------------------------------------


@dataclass(frozen=True)
class WarmTask:
    """Outputs several jobs share, computed once before them.

    Attributes:
        job: the run that computes them (a member job, asking for ``outputs``).
        members: the indices of the jobs that wait for it.
        nodes: the shared nodes' ids (for reports).
    """

    job: Job
    members: tuple[int, ...]
    nodes: tuple[str, ...]


def plan_warm(jobs: Sequence[Job], executor: Executor | None = None, *,
              cache_dir: str | os.PathLike[str] | None = None) -> list[WarmTask]:
    """The warm tasks of a batch (:func:`_plan`, less which jobs are served already)."""
    return _plan(jobs, executor, cache_dir=cache_dir)[0]


def _plan(jobs: Sequence[Job], executor: Executor | None = None, *,
          cache_dir: str | os.PathLike[str] | None = None) -> tuple[list[WarmTask], set[int]]:
    """The warm tasks of a batch: for each set of jobs that share storable outputs, one.

    Every job is keyed without running a pass (sources do read their files).  A node is
    shared when two jobs or more have it with the same key; a job's *frontier* is the
    shared outputs that a node of its own reads (or that it requested), less those the disk
    cache cannot hold (a loaded scene: each worker loads it once, through its memo).  Jobs
    with the same frontier form a group, and one warm task computes that frontier.  A job
    that cannot be keyed (bad input) waits for nothing and fails in its own task.  With
    ``cache_dir``, a group whose jobs' requested outputs are all in that disk cache already
    (a re-run) gets no warm task: its jobs read their outputs and need nothing shared.

    Returns:
        The warm tasks, and the indices of the jobs whose requested outputs are all in the
        disk cache at ``cache_dir`` (empty without one).
    """
    ex = executor if executor is not None else Executor(memory_cache_bytes=0)
    keyed: list[dict[str, str] | None] = []
    for job in jobs:
        try:
            scene = job.scene.resolve() if isinstance(job.scene, SceneRecipe) else job.scene
            keyed.append(ex.keys(job.graph, outputs=list(job.outputs) if job.outputs is not None else None,
                                 overrides=list(job.overrides), scene=scene))
        except _USER_ERRORS:
            keyed.append(None)
    count = Counter(k for keys in keyed if keys for k in set(keys.values()))
    groups: dict[frozenset[str], list[int]] = {}
    refs: dict[frozenset[str], tuple[list[str], list[str]]] = {}
    for i, (job, keys) in enumerate(zip(jobs, keyed)):
        if not keys:
            continue
        shared = {n for n, k in keys.items() if count[k] >= 2}
        if not shared:
            continue
        wanted = [str(r) for r in (PortRef.parse(o) for o in job.outputs)] if job.outputs is not None else \
            [str(r) for r in job.graph.outputs]
        frontier: set[PortRef] = set()
        for nid in keys:
            if nid in shared:
                continue
            for ref in job.graph.nodes[nid].inputs.values():
                if ref.node in shared and _storable(job.graph, ref):
                    frontier.add(ref)
        frontier |= {r for r in map(PortRef.parse, wanted) if r.node in shared and _storable(job.graph, r)}
        if not frontier:
            continue
        ordered = sorted(frontier, key=str)
        group = frozenset(output_key(keys[r.node], r.port) for r in ordered)
        groups.setdefault(group, []).append(i)
        refs.setdefault(group, ([str(r) for r in ordered], sorted({r.node for r in ordered})))
    disk = DiskCache(cache_dir) if cache_dir is not None else None

    def done(i: int) -> bool:
        job, keys = jobs[i], keyed[i]
        assert keys is not None
        wanted = [PortRef.parse(o) for o in job.outputs] if job.outputs is not None else list(job.graph.outputs)
        return disk is not None and all(r.node in keys and output_key(keys[r.node], r.port) in disk for r in wanted)

    tasks = []
    for group, members in groups.items():
        if len(members) < 2:
            continue  # shared with a job of another group only: that job's own run stores it
        if all(done(i) for i in members):
            continue  # a re-run: every member is served from the cache without what it shares
        first = jobs[members[0]]
        outputs, nodes = refs[group]
        tasks.append(WarmTask(dataclasses.replace(first, outputs=tuple(outputs), work=_warm_work,
                                                  label=f"shared {', '.join(nodes)}"),
                              tuple(members), tuple(nodes)))
    return tasks, {i for i, keys in enumerate(keyed) if keys and done(i)}


def _storable(graph: Graph, ref: PortRef) -> bool:
    """Whether the disk cache can hold ``ref`` (an unknown or dynamic port counts as storable)."""
    try:
        out = get_pass(graph.nodes[ref.node].pass_name).outputs.get(ref.port)
    except (RenderGraphError, KeyError):
        return True
    spec = getattr(out, "spec", None)
    return not (isinstance(spec, ResourceSpec) and not spec.serializable)


# -- progress ----------------------------------------------------------------------------------


class BatchProgress:
    """A batch's progress: jobs done, running, failed and the time left on one status line,
    and one permanent line per finished job (``log`` when there is no terminal).

    Safe to call from Dask's event thread (``started``) and the client's (``finished``).

    Args:
        line: the status line, or ``None`` (not a terminal: only the per-job lines).
        total: the number of jobs.
        name: the batch's word for a job (``frame``, ``setting``).
        log: where the per-job lines go without a terminal line (``None``: dropped).
    """

    def __init__(self, line: StatusLine | None, total: int, *, name: str = "job",
                 log: Callable[[str], None] | None = None) -> None:
        self.line = line
        self.total = max(1, int(total))
        self.name = name
        self.log = log
        self.done = self.failed = self.retried = 0
        self.running: dict[int, str] = {}  # job -> worker
        self._seen: set[int] = set()
        self._finished: set[int] = set()
        self._lock = threading.RLock()
        self._segment = line.push(self._text(), show_elapsed=True, show_fraction=False) if line is not None else None

    def _text(self) -> str:
        parts = [f"{self.name} {self.done}/{self.total} done", f"{len(self.running)} running"]
        if self.failed:
            parts.append(f"{self.failed} failed")
        if self.retried:
            parts.append(f"{self.retried} retried")
        return ", ".join(parts)

    def say(self, message: str) -> None:
        """A permanent line (above the status line, or through ``log``)."""
        if self.line is not None:
            self.line.log(message)
        elif self.log is not None:
            self.log(message)

    def started(self, index: int, worker: str = "") -> None:
        """Job ``index`` started on ``worker`` (again, if its last worker was lost)."""
        with self._lock:
            if index in self._finished:
                return  # a late event of a job already done
            if index in self._seen:
                self.retried += 1
            self._seen.add(index)
            self.running[index] = worker
            self._draw()

    def finished(self, outcome: JobOutcome, message: str = "") -> None:
        """Job ``outcome.index`` is done (or failed); ``message`` stays on screen."""
        with self._lock:
            self._finished.add(outcome.index)
            self.running.pop(outcome.index, None)
            self.done += 1
            if not outcome.ok:
                self.failed += 1
            self._draw(fraction=self.done / self.total)
            if message:
                self.say(message)

    def _draw(self, fraction: float | None = None) -> None:
        if self._segment is not None:
            self._segment.update(label=self._text(), fraction=fraction, force=True)

    def close(self) -> None:
        if self._segment is not None:
            self._segment.done()
            self._segment = None


# -- the batch ---------------------------------------------------------------------------------


class Batch:
    """Where a batch runs; open one with :meth:`open`, use it for any number of batches, close it.

    Attributes:
        client: the ``distributed.Client``, or ``None`` in-process.
        executor: the in-process executor (``None`` on a cluster).
        config: what each worker's executor is made of.
    """

    def __init__(self, *, client: Any = None, cluster: Any = None, executor: Executor | None = None,
                 config: WorkerConfig = WorkerConfig(), temp_cache: str | None = None) -> None:
        self.client = client
        self.cluster = cluster
        self.executor = executor if client is None else None
        if client is None and self.executor is None:
            self.executor = Executor(cache_dir=config.cache_dir)
        self.config = config
        self._temp_cache = temp_cache
        self._dashboard = True  # a local cluster without bokeh serves none
        self._reader: Executor | None = None  # the client's, for jobs already in the cache
        #: Of the last run on a cluster: ``plan_seconds`` (keying the jobs for the warm plan,
        #: on the client) and ``warm`` (the warm tasks' outcomes).
        self.last_stats: dict[str, Any] = {}

    @classmethod
    def open(cls, *, workers: int | None = None, scheduler: str | None = None,
             cache_dir: str | os.PathLike[str] | None = None, numba_threads: int = 1,
             executor: Executor | None = None, dashboard: bool = True,
             memory_cache_bytes: int | None = None, store: str = "requested") -> Batch:
        """A batch runner.

        Args:
            workers: start a ``LocalCluster`` of this many worker processes (one task at a
                time each, bound to 127.0.0.1).
            scheduler: the address of a running Dask scheduler (``tcp://host:8786``) instead.
            cache_dir: the disk cache the workers share.  Without one, a local cluster gets
                a temporary one (removed on :meth:`close`); a remote cluster gets none and
                warns, since its workers then each compute what the jobs share.
            numba_threads: numba threads per worker (1: N workers use N cores).
            executor: in-process (neither ``workers`` nor ``scheduler``): the executor to run
                on (default: a new one on ``cache_dir``).
            dashboard: serve the Dask dashboard on 127.0.0.1 (a free port) when bokeh is
                installed (a local cluster only).
            memory_cache_bytes: each worker's executor budget (default: see :class:`WorkerConfig`).
            store: what the workers write to the disk cache (:attr:`WorkerConfig.store`).

        Raises:
            BatchError: both ``workers`` and ``scheduler``, a bad count, dask.distributed not
                installed, or the scheduler cannot be reached.
        """
        if workers is not None and scheduler is not None:
            raise BatchError("give either a number of workers (a cluster on this machine) or the address of a "
                             "scheduler, not both", hint="drop --workers to use the cluster at --scheduler")
        if numba_threads < 1:
            raise BatchError(f"numba threads per worker must be at least 1, got {numba_threads}")
        if store not in ("all", "requested"):
            raise BatchError(f"store must be 'all' or 'requested', got {store!r}")
        if workers is None and scheduler is None:
            if executor is None:
                executor = Executor(cache_dir=cache_dir)
            return cls(executor=executor, config=WorkerConfig(
                None if cache_dir is None else os.path.abspath(cache_dir), numba_threads, memory_cache_bytes))
        if workers is not None and not 1 <= workers <= 1024:
            raise BatchError(f"a local cluster needs between 1 and 1024 workers, got {workers}")
        try:
            import distributed
        except ImportError:
            raise BatchError("running on workers needs dask.distributed, which is not installed",
                             hint=INSTALL_HINT) from None
        temp = None
        if cache_dir is None and workers is not None:
            temp = tempfile.mkdtemp(prefix="rendergraph-batch-cache-")
            cache_dir = temp
        elif cache_dir is None:
            warnings.warn("no cache directory for the cluster's workers: each computes what the jobs share "
                          "(a G-buffer, a shadow map) itself, and a re-run computes everything again; give one "
                          "on a file system every worker sees (--cache DIR)", BatchWarning, stacklevel=2)
        config = WorkerConfig(None if cache_dir is None else os.path.abspath(cache_dir), numba_threads,
                              memory_cache_bytes, store)
        cluster = None
        try:
            if workers is not None:
                import logging

                import importlib.util

                # The scheduler serves HTTP (metrics, and the dashboard with bokeh) in any case:
                # on loopback, on a free port.
                dashboard = dashboard and importlib.util.find_spec("bokeh") is not None
                cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
                client = distributed.Client(cluster)
            else:
                client = distributed.Client(scheduler, timeout="20s")
        except OSError as exc:
            if cluster is not None:
                cluster.close()
            if temp:
                shutil.rmtree(temp, ignore_errors=True)
            where = f"the scheduler at {scheduler}" if scheduler else "a local cluster"
            raise BatchError(f"cannot connect to {where}: {exc}",
                             hint="start one with `dask scheduler` and `dask worker ADDRESS`, or use --workers N "
                                  "for a cluster on this machine" if scheduler else None) from None
        # Each worker imports rendergraph and its passes now (about 1.5 s), while the client
        # goes on (staging a model, keying the jobs), rather than in its first task.
        for address in client.scheduler_info(n_workers=-1)["workers"]:
            distributed.fire_and_forget(client.submit(_preload, workers=[address], pure=False,
                                                      key=f"rendergraph-preload-{uuid.uuid4().hex[:8]}"))
        batch = cls(client=client, cluster=cluster, config=config, temp_cache=temp)
        batch._dashboard = dashboard
        return batch

    # -- what it is ----------------------------------------------------------------------------

    @property
    def in_process(self) -> bool:
        return self.client is None

    def workers(self) -> list[str]:
        """The workers' addresses (empty in-process)."""
        if self.client is None:
            return []
        return sorted(self.client.scheduler_info(n_workers=-1)["workers"])

    @property
    def dashboard_link(self) -> str | None:
        """The Dask dashboard's address, when the scheduler serves one."""
        if self.client is None or not self._dashboard:
            return None
        try:
            if "dashboard" not in self.client.scheduler_info(n_workers=0).get("services", {}):
                return None
            return self.client.dashboard_link
        except (KeyError, AttributeError, OSError):
            return None

    def describe(self) -> str:
        """``in-process`` or ``3 workers at tcp://127.0.0.1:40001 (1 numba thread each)``."""
        if self.client is None:
            return "in-process"
        n = len(self.workers())
        threads = self.config.numba_threads
        where = "a local cluster" if self.cluster is not None else f"the scheduler at {self.client.scheduler.address}"
        return (f"{n} worker{'s' if n != 1 else ''} on {where} ({threads} numba thread{'s' if threads != 1 else ''} "
                "each)")

    # -- running -------------------------------------------------------------------------------

    def run(self, jobs: Sequence[Job], *, progress: BatchProgress | None = None,
            on_done: Callable[[JobOutcome], str | None] | None = None, warm: bool = True,
            observer: Callable[[], Any] | None = None, keep_values: bool = True) -> list[JobOutcome]:
        """Run ``jobs``; return one outcome per job, in job order.

        Args:
            progress: where to show progress (:class:`BatchProgress`), or ``None``.
            on_done: called on the client with each outcome as it arrives (in any order, on
                the thread that called ``run``); the text it returns, if any, is the job's
                progress line.
            warm: plan warm tasks (:func:`plan_warm`) on a cluster with a shared cache.
            observer: in-process only, a factory of a run observer for each job's run (the
                node running now, drawn inside the batch's line).
            keep_values: keep each outcome's value after ``on_done`` (``False``: a long batch
                whose files ``on_done`` writes holds no more than one job's outputs at once).
        """
        jobs = [dataclasses.replace(job, label=job.label or f"job {i + 1}") for i, job in enumerate(jobs)]
        if self.client is None:
            return self._run_here(jobs, progress, on_done, observer, keep_values)
        return self._run_on_cluster(jobs, progress, on_done, warm, keep_values)

    def _run_here(self, jobs: list[Job], progress: BatchProgress | None,
                  on_done: Callable[[JobOutcome], str | None] | None, observer: Callable[[], Any] | None,
                  keep_values: bool) -> list[JobOutcome]:
        assert self.executor is not None
        outcomes = []
        for i, job in enumerate(jobs):
            if progress is not None:
                progress.started(i, "in-process")
            outcome = _execute(i, job, self.executor, observer() if observer is not None else None)
            outcomes.append(self._arrived(outcome, progress, on_done, keep_values))
        return outcomes

    def _run_on_cluster(self, jobs: list[Job], progress: BatchProgress | None,
                        on_done: Callable[[JobOutcome], str | None] | None, warm: bool,
                        keep_values: bool) -> list[JobOutcome]:
        import dask
        from distributed import as_completed

        client = self.client
        jobs = [_portable(job) for job in jobs]
        batch_id = uuid.uuid4().hex[:8]
        topic = f"rendergraph-batch-{batch_id}"
        if progress is not None:
            client.subscribe_topic(topic, lambda event: progress.started(event[1]["job"], event[1]["worker"]))
        t_plan = time.perf_counter()
        tasks, served = _plan(jobs, cache_dir=self.config.cache_dir) if self.config.cache_dir is not None \
            else ([], set())
        if not warm or len(jobs) < 2:
            tasks = []
        # A job whose outputs are all in the shared cache (a re-run) is read from it here, by
        # the client, rather than sent to a worker to read: a task costs 5 ms, about as much
        # as reading a frame's entry.  Work of the job's own (a sweep's timed runs) still goes.
        served = {i for i in served if jobs[i].work is None}
        self.last_stats = {"plan_seconds": time.perf_counter() - t_plan, "warm": [], "served": len(served)}
        # A loaded scene goes to the cluster once, as a task that returns it, so the scheduler
        # can run it again if the worker holding it dies (data given with scatter() would be
        # lost with it).  Its jobs then depend on it, and Dask places a task with the worker
        # holding its inputs: give a SceneRecipe instead, and each worker makes the scene
        # itself, with jobs free to go anywhere.  A million-triangle model is tens of MB, sent
        # on purpose: Dask's warning about large graphs is not raised for it.
        scenes: dict[int, Any] = {}  # id(loaded scene) -> its future
        with dask.config.set({"distributed.admin.large-graph-warning-threshold": "4GB"}):
            for i, job in enumerate(jobs):
                if i not in served and _is_loaded(job.scene) and id(job.scene) not in scenes:
                    scenes[id(job.scene)] = client.submit(_hold, job.scene, pure=False, priority=len(jobs) + 2,
                                                          key=f"rendergraph-scene-{batch_id}-{len(scenes)}")

        def submit(index: int, job: Job, key: str, priority: int) -> Any:
            scene = scenes.get(id(job.scene)) if _is_loaded(job.scene) else None
            bare = dataclasses.replace(job, scene=None) if scene is not None else job
            return client.submit(_task, index, bare, scene, self.config, topic, key=key, pure=False,
                                 priority=priority)

        # A warm task's jobs are submitted when it is done, not as its dependents: Dask places a
        # task on a worker holding its inputs, which would put every one of them on the worker
        # that ran the warm task.  What they share is in the disk cache by then.
        held_back: dict[str, tuple[int, ...]] = {}
        warm_futures = []
        for k, task in enumerate(tasks):
            f = submit(-1 - k, task.job, f"rendergraph-warm-{batch_id}-{k}", len(jobs) + 1)
            warm_futures.append(f)
            held_back[f.key] = task.members
        waiting = {i for members in held_back.values() for i in members} | served
        futures: dict[str, tuple[int, Any]] = {}

        def submit_job(i: int) -> Any:
            f = submit(i, jobs[i], f"rendergraph-{batch_id}-{i}", len(jobs) - i)
            futures[f.key] = (i, f)
            return f

        queue = as_completed([*warm_futures, *(submit_job(i) for i in range(len(jobs)) if i not in waiting)])
        outcomes: list[JobOutcome | None] = [None] * len(jobs)
        try:
            for i in sorted(served):  # while the workers run the rest
                if progress is not None:
                    progress.started(i, "client")
                outcome = _execute(i, dataclasses.replace(jobs[i], store=self.config.store), self._client_executor())
                outcome.worker = "client"
                outcomes[i] = self._arrived(outcome, progress, on_done, keep_values)
            for f in queue:
                if f.key in held_back:
                    with contextlib.suppress(Exception):  # a lost warm task: its jobs compute for themselves
                        self.last_stats["warm"].append(f.result())
                    for i in held_back.pop(f.key):
                        if i not in served:
                            queue.add(submit_job(i))
                    continue
                i, _ = futures.pop(f.key)
                try:
                    outcome = f.result()
                except Exception as exc:  # noqa: BLE001 - lost (KilledWorker) or not deserializable
                    outcome = JobOutcome(i, jobs[i].label, error=f"the task was lost: {type(exc).__name__}: {exc}",
                                         error_type=type(exc).__name__, internal=True,
                                         traceback="".join(traceback.format_exception(exc)))
                f.release()
                for category, message in outcome.warnings:
                    warnings.warn(message, category, stacklevel=2)
                outcomes[i] = self._arrived(outcome, progress, on_done, keep_values)
        finally:
            if progress is not None:
                client.unsubscribe_topic(topic)
            for f in [*warm_futures, *(f for _, f in futures.values())]:
                f.cancel()
        assert all(o is not None for o in outcomes)
        return outcomes  # type: ignore[return-value]

    def _client_executor(self) -> Executor:
        """The client's executor on the workers' cache, reading what a re-run finds there."""
        if self._reader is None:
            self._reader = Executor(cache_dir=self.config.cache_dir, memory_cache_bytes=0)
        return self._reader

    @staticmethod
    def _arrived(outcome: JobOutcome, progress: BatchProgress | None,
                 on_done: Callable[[JobOutcome], str | None] | None, keep_values: bool) -> JobOutcome:
        message = on_done(outcome) if on_done is not None else None
        if progress is not None:
            progress.finished(outcome, message or "")
        if not keep_values:
            outcome.value = None
        return outcome

    def close(self) -> None:
        """Stop the local cluster (a remote one keeps running) and remove a temporary cache."""
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
        if self._temp_cache:
            shutil.rmtree(self._temp_cache, ignore_errors=True)
            self._temp_cache = None

    def __enter__(self) -> Batch:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _portable(job: Job) -> Job:
    """The job with its graph's file and its scene path absolute, so a worker started in
    another folder (or on another machine sharing the file system) finds them."""
    graph = job.graph
    if graph.source and not graph.source.startswith("builtin:") and not os.path.isabs(graph.source) \
            and os.path.exists(graph.source):
        graph = graph.copy()
        graph.source = os.path.abspath(graph.source)
    scene = job.scene
    if isinstance(scene, os.PathLike):
        scene = os.fspath(scene)
    if isinstance(scene, str) and not scene.startswith("builtin:") and not os.path.isabs(scene) \
            and os.path.exists(scene):
        scene = os.path.abspath(scene)
    return dataclasses.replace(job, graph=graph, scene=scene) if graph is not job.graph or scene is not job.scene \
        else job


def raise_for_failures(outcomes: Sequence[JobOutcome], *, name: str = "job") -> None:
    """Raise one :class:`BatchError` listing every failed job (in job order), if any failed."""
    failed = [o for o in outcomes if not o.ok]
    if not failed:
        return
    lines = "\n".join(f"  {o.label}: {'internal error: ' if o.internal else ''}{o.error}" for o in failed)
    raise BatchError(f"{len(failed)} of {len(outcomes)} {name}s failed (the others finished):\n{lines}",
                     failures=failed,
                     hint="an internal error is a bug: run with --debug for its traceback and please report it"
                     if any(o.internal for o in failed) else None)


def format_outcome(outcome: JobOutcome, total: int, name: str = "job") -> str:
    """The progress line of a finished job: ``frame 3/32 on tcp://127.0.0.1:4001: 6 ran in 240 ms``."""
    where = "" if outcome.worker == "in-process" else f" on {outcome.worker}"
    head = f"{outcome.label} ({outcome.index + 1}/{total}){where}"
    if not outcome.ok:
        return f"{head}: failed: {outcome.error}"
    value = outcome.value
    said = value.summary() if isinstance(value, JobRun) else f"done in {format_seconds(outcome.seconds)}"
    return f"{head}: {said}"

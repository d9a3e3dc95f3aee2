"""``rendergraph batch JOBS.json``, and the options that put ``render --frames``, ``sweep``
and ``batch`` on Dask workers: ``--workers N`` (a ``LocalCluster`` of N processes on this
machine), ``--scheduler ADDRESS`` (a running cluster), ``--numba-threads N`` (per worker).

The work is library code: :mod:`rendergraph.jobfile` reads the jobs file,
:class:`rendergraph.batch.Batch` runs the jobs; this module writes each job's files as its
outputs arrive (on the client: workers need no access to the output folder) and says what
it wrote.  ``docs/scale-out.md`` has the jobs file's format and the clusters.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import time
from typing import Any

from ..errors import RenderGraphError
from .argtypes import count
from .terminal import warnings_above

__all__ = ["add_batch_options", "add_parsers", "cmd_batch", "open_batch"]


def add_batch_options(p: argparse.ArgumentParser, *, cache: bool = False) -> None:
    """``--workers``, ``--scheduler`` and ``--numba-threads`` (and ``--cache`` when the
    command has none of its own)."""
    g = p.add_argument_group("workers (Dask; docs/scale-out.md)")
    where = g.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count("workers", 1024), metavar="N",
                       help="run the jobs on N worker processes on this machine (a Dask LocalCluster on 127.0.0.1; "
                            'needs pip install "rendergraph[dask]"); without --workers or --scheduler they run here, '
                            "one after another")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the jobs on the Dask cluster whose scheduler is at ADDRESS (tcp://host:8786); "
                            "give --cache on a file system every worker sees")
    g.add_argument("--numba-threads", type=count("threads", 256), default=1, metavar="N",
                   help="numba threads per worker (default 1, so N workers use N cores)")
    if cache:
        g.add_argument("--cache", metavar="DIR",
                       help="on-disk cache (with --workers or --scheduler: the one the workers share; a local "
                            "cluster uses a temporary one without it)")


def open_batch(args: argparse.Namespace, executor: Any = None):  # noqa: ANN201 - a Batch, imported lazily
    """The :class:`~rendergraph.batch.Batch` the options ask for (in-process on ``executor``
    without ``--workers`` or ``--scheduler``); on a cluster, says where it runs."""
    from ..batch import Batch

    batch = Batch.open(workers=getattr(args, "workers", None), scheduler=getattr(args, "scheduler", None),
                       cache_dir=getattr(args, "cache", None), numba_threads=getattr(args, "numba_threads", 1),
                       executor=executor)
    if not batch.in_process and not getattr(args, "quiet", False):
        link = batch.dashboard_link
        print(f"rendergraph: running on {batch.describe()}" + (f"; dashboard {link}" if link else ""),
              file=sys.stderr)
    return batch


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``batch`` to the command line's subcommands."""
    p = sub.add_parser(
        "batch", help="run the jobs of a JOBS.json (graphs x scenes x settings), here or on Dask workers",
        description="Run every job of a jobs file -- graphs, scenes, parameter settings and grids of them -- and "
                    "write their outputs as they finish; with --workers N on N processes of this machine, with "
                    "--scheduler on a Dask cluster. The format: docs/scale-out.md.")
    p.add_argument("jobs", metavar="JOBS.json", help="the jobs file")
    p.add_argument("--cache", metavar="DIR",
                   help="on-disk cache (shared by the workers; a re-run against it computes nothing)")
    p.add_argument("--exposure", type=float, default=0.0, metavar="STOPS",
                   help="exposure in stops for outputs of linear colour written as PNG")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, per-job lines or warnings")
    add_batch_options(p)


def cmd_batch(args: argparse.Namespace) -> int:
    """``rendergraph batch``: read the jobs, run them, write each job's files as it finishes;
    exit 2 after the rest finished when any job failed, listing each."""
    from ..batch import BatchProgress, JobOutcome, raise_for_failures
    from ..jobfile import load_jobs
    from ..progress import status_line
    from .output import exr_companions

    t0 = time.perf_counter()
    file_jobs = load_jobs(args.jobs)
    linear: list[dict[str, str]] = []
    for fj in file_jobs:
        pairs = {}
        if fj.error is None:
            for ref, path in fj.out.items():
                if path.suffix.lower() == ".exr":
                    for src in exr_companions(fj.job.graph, [ref]):
                        pairs[ref] = str(src)
        if pairs:
            wanted = list(fj.job.outputs or [str(r) for r in fj.job.graph.outputs])
            fj.job = dataclasses.replace(fj.job, outputs=tuple(dict.fromkeys([*wanted, *pairs.values()])))
        linear.append(pairs)
    runnable = [i for i, fj in enumerate(file_jobs) if fj.error is None]
    total = len(file_jobs)
    outcomes: list[JobOutcome | None] = [None] * total
    for i, fj in enumerate(file_jobs):
        if fj.error is not None:
            outcomes[i] = JobOutcome(i, fj.job.label, error=str(fj.error), error_type=type(fj.error).__name__)
    say = None if args.quiet else _to_stderr
    for o in outcomes:
        if o is not None and say is not None:
            say(f"{o.label}: failed: {o.error}")

    def on_done(outcome: JobOutcome) -> str:
        k = runnable[outcome.index]
        fj = file_jobs[k]
        where = "" if outcome.worker == "in-process" else f" on {outcome.worker}"
        head = f"{fj.job.label} ({k + 1}/{total}){where}"
        if not outcome.ok:
            return f"{head}: failed: {outcome.error}"
        try:
            written = _write(fj, outcome.value, linear[k], args.exposure)
        except (RenderGraphError, OSError) as exc:
            outcome.error, outcome.error_type = str(exc), type(exc).__name__
            return f"{head}: failed: {exc}"
        return f"{head}: {outcome.value.summary()}" + (f" -> {', '.join(written)}" if written else "")

    line = None if args.quiet else status_line()
    with open_batch(args) as batch, line if line is not None else contextlib.nullcontext(), \
            warnings_above(args, line):
        progress = BatchProgress(line, len(runnable), name="job", log=say)
        try:
            ran = batch.run([file_jobs[i].job for i in runnable], progress=progress, on_done=on_done,
                            keep_values=False)
        finally:
            progress.close()
        where = batch.describe()
    for o in ran:
        o.index = runnable[o.index]
        outcomes[o.index] = o
    done = [o for o in outcomes if o is not None]
    failed = sum(not o.ok for o in done)
    if not args.quiet:
        print(f"{args.jobs}: {total - failed} of {total} job{'s' if total != 1 else ''} done"
              + (f", {failed} failed" if failed else "") + f" in {time.perf_counter() - t0:.1f} s ({where})",
              file=sys.stderr)
    if failed and getattr(args, "debug", False):
        for o in done:
            if not o.ok and o.traceback:
                print(f"--- {o.label}\n{o.traceback}", file=sys.stderr)
    raise_for_failures(done)
    return 0


def _write(fj: Any, run: Any, linear: dict[str, str], exposure: float) -> list[str]:
    """Write a finished job's files (atomically: :func:`rendergraph.cli.output.save_output`)."""
    from .output import save_output

    written = []
    for ref, path in fj.out.items():
        companion = None
        if ref in linear:
            src = linear[ref]
            companion = (run.outputs[src], run.specs[src], src)
        save_output(run.outputs[ref], run.specs[ref], path, exposure=exposure,
                    where=f"output '{ref}' of job '{fj.job.label}'", linear=companion)
        written.append(str(path))
    return written


def _to_stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)

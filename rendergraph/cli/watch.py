"""Watch mode: run, then run again whenever a file the run read changes.

``rendergraph run GRAPH --watch`` runs the graph, then polls every file the run read -- the
graph file, the scene file, the scene's meshes, MTL libraries and textures, an EXR dump read
by an ``exr`` source -- and runs again when one changes, through the same executor, so only
the nodes whose inputs changed run (everything else comes from its memory cache).

:func:`watch` is the loop, for any command that can say what it read (``rendergraph render
--watch`` uses it too).  It takes a *run once* callable, which is handed a set to add the
files to as soon as they are known -- so a run that fails half way still names what it had
read -- and may also return them.  Changes are found by polling ``os.stat`` (``st_mtime_ns``
and ``st_size``; a file that appears or disappears counts too) every ``interval`` seconds:
no dependency, and it sees a file replaced by an editor's rename as well as one written in
place.  A file written repeatedly (a save that streams, a script exporting a mesh in
pieces) causes one run: the loop waits until nothing has changed for ``settle`` seconds.
An error during a run is shown as the one-paragraph message and the loop keeps watching
(the files the error names are watched too: fix the file and the run starts again);
Ctrl-C stops it, with exit status 0.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from ..compile import PlannedNode
from ..observers import RunObserver
from ..runreport import NodeReport

__all__ = ["FilesObserver", "Stamp", "changed_files", "snapshot", "watch"]

#: What a poll records of a file: ``(st_mtime_ns, st_size)``, or ``None`` when it is missing.
Stamp = tuple[int, int] | None

#: Seconds between polls: short enough to feel immediate, cheap (a stat per file).
INTERVAL = 0.3
#: How the loop waits between polls (a test of the command line replaces it).
_sleep = time.sleep


def stamp(path: str, stat: Callable[[str], os.stat_result] = os.stat) -> Stamp:
    """``(mtime_ns, size)`` of ``path``, or ``None`` if it cannot be stat'ed (missing)."""
    try:
        st = stat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


def snapshot(paths: Iterable[str], stat: Callable[[str], os.stat_result] = os.stat) -> dict[str, Stamp]:
    """``{path: stamp}`` of every path."""
    return {p: stamp(p, stat) for p in paths}


def changed_files(before: Mapping[str, Stamp], after: Mapping[str, Stamp]) -> list[str]:
    """The paths whose stamps differ (present in either mapping), sorted."""
    return sorted(p for p in set(before) | set(after) if before.get(p) != after.get(p))


class FilesObserver(RunObserver):
    """Adds every file the run's sources read (:attr:`NodeReport.files`) to ``files`` as each
    node ends -- before a later node can fail."""

    def __init__(self, files: set[str]) -> None:
        self.files = files

    def on_node_end(self, node: PlannedNode, report: NodeReport, values: Mapping[str, Any]) -> None:
        self.files.update(_key(f) for f in report.files)


class _StampedSet(set):
    """The set a run adds its files to, noting each one's stamp when it is first added."""

    def __init__(self, stamp_of: Callable[[Any], Stamp]) -> None:
        super().__init__()
        self.stamps: dict[Any, Stamp] = {}
        self._stamp_of = stamp_of

    def add(self, path: Any) -> None:
        if path not in self:
            self.stamps[path] = self._stamp_of(path)
        super().add(path)

    def update(self, *others: Iterable[Any]) -> None:
        for other in others:
            for path in other:
                self.add(path)

    def __ior__(self, other: Iterable[Any]) -> _StampedSet:  # type: ignore[override,misc]
        self.update(other)
        return self


def _key(path: str | os.PathLike[str]) -> str:
    return os.path.abspath(os.fspath(path))


def _shown(path: str) -> str:
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive (Windows)
        return path
    return path if rel.startswith("..") else rel


def _error_files(exc: BaseException) -> set[str]:
    """Files an error names (``RenderGraphError.file``, ``OSError.filename``): watched too,
    so fixing (or creating) one starts the next run."""
    out = set()
    for name in ("file", "filename"):
        value = getattr(exc, name, None)
        if isinstance(value, (str, Path)) and str(value) and not str(value).startswith("builtin:"):
            out.add(_key(value))
    return out


def watch(run_once: Callable[[set[str]], Iterable[str | os.PathLike[str]] | None], *,
          always: Iterable[str | os.PathLike[str]] = (), on_error: Callable[[BaseException], None],
          say: Callable[[str], None] | None = None, interval: float | None = None, settle: float | None = None,
          stat: Callable[[str], os.stat_result] = os.stat, clock: Callable[[], float] = time.monotonic,
          sleep: Callable[[float], None] | None = None) -> int:
    """Run ``run_once``, then again each time a file it read changes, until Ctrl-C.

    Args:
        run_once: does one run.  It is handed a set to add the files it reads to (as soon
            as each is known: an observer such as :class:`FilesObserver` does it node by
            node), and may also return an iterable of them.
        always: files watched whatever the runs report (the graph file, ``--scene``).
        on_error: shows an error a run raised (an ``Exception``; the loop then keeps
            watching the files of the last run, those this one had read, and those the
            error names).
        say: prints the loop's own lines (``watching 4 files``, ``changed: ...``); ``None``
            for quiet.
        interval: seconds between polls (default :data:`INTERVAL`).
        settle: seconds the files must stay unchanged before a run starts (default:
            ``interval``, so a file still being written makes the loop wait a poll more).
        stat, clock, sleep: injectable for tests (``os.stat``, ``time.monotonic``, and by
            default :data:`_sleep`, which is ``time.sleep``).

    Returns:
        0, when Ctrl-C (``KeyboardInterrupt``) stops it, during a run or between runs.
    """
    interval = INTERVAL if interval is None else interval
    settle = interval if settle is None else settle
    sleep = sleep or _sleep
    fixed = {_key(p) for p in always}
    watched: set[str] = set(fixed)

    def attempt() -> tuple[set[str], dict[str, Stamp]]:
        # The baseline is each file's stamp from *before* the run (or, for a file the run is
        # the first to read, from when it said so): a file edited while the run reads it
        # makes the next poll differ, so the edit is never missed.
        before = snapshot(watched, stat)
        files = _StampedSet(lambda p: stamp(_key(p), stat))
        try:
            files.update(run_once(files) or ())
            now = fixed | {_key(f) for f in files}
        except Exception as exc:  # noqa: BLE001 - any failure of one run is shown; the loop goes on
            on_error(exc)
            now = watched | fixed | {_key(f) for f in files} | _error_files(exc)
        first = {_key(p): st for p, st in files.stamps.items()}
        return now, {p: before[p] if p in before else first[p] if p in first else stamp(p, stat) for p in now}

    try:
        watched, base = attempt()
        if say:
            say(f"watching {len(watched)} file(s) for changes; Ctrl-C to stop")
        seen, changed_at = base, clock()
        while True:
            sleep(interval)
            now = snapshot(watched, stat)
            if now != seen:  # still changing: wait until it settles
                seen, changed_at = now, clock()
                continue
            if now == base or clock() - changed_at < settle:
                continue
            if say:
                say("changed: " + ", ".join(_shown(p) for p in changed_files(base, now)) + "; running again")
            watched, base = attempt()
            seen, changed_at = base, clock()
            if say:
                say(f"watching {len(watched)} file(s) for changes; Ctrl-C to stop")
    except KeyboardInterrupt:
        if say:
            say("stopped watching")
        return 0

"""Progress on a terminal: one status line rewritten in place, with the time left.

Three pieces, from the bottom up:

* :class:`Eta` estimates the time left from the elapsed time and the fraction done,
  smoothed, so one slow or fast chunk does not make the estimate jump.
* :class:`StatusLine` owns one line of a terminal.  It holds a stack of :class:`Segment` s,
  outermost first -- ``sweep 2/6 ao.samples=16`` then ``[2/3] ao (ssao) 43% 1.2 s`` -- and draws
  them as one line, ending with the time left of the outermost segment that knows its
  fraction (the whole job's, when it can be estimated).  Every draw starts with
  ``"\\r\\x1b[K"`` (back to the start of the line, erase it); the text is cut to the
  terminal's width so it never wraps; a background tick redraws it twice a second so the
  elapsed time moves while a pass computes.  :meth:`StatusLine.log` prints a permanent line
  above it (a finished sweep setting, a warning) and :meth:`StatusLine.close` erases it, or
  on failure leaves it and ends it with a newline, so the error reads on a line of its own.
* :class:`Steps` counts the steps of a longer job -- the settings of a sweep, the frames of a
  batch -- as the outer segment; each step's runs draw inside it.

:func:`status_line` returns ``None`` when the stream is not a terminal: a piped or
redirected stderr gets no progress at all.  The run's own events reach the line through
:class:`rendergraph.observers.TerminalProgress`; a pass reports progress inside a long node
with :meth:`Pass.report_progress <rendergraph.passdef.Pass.report_progress>`.
"""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any, TextIO

__all__ = ["Eta", "Segment", "StatusLine", "Steps", "format_seconds", "is_terminal", "status_line"]

#: Prefix of every draw: carriage return, then erase to the end of the line.
CLEAR = "\r\x1b[K"


def is_terminal(stream: Any) -> bool:
    """Whether ``stream`` is an interactive terminal (``isatty()``; ``False`` when it has none)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


def format_seconds(seconds: float) -> str:
    """A duration for people: ``0.4 s``, ``12 s``, ``3 min 05 s``, ``2 h 10 min``."""
    s = max(0.0, float(seconds))
    if s < 10:
        return f"{s:.1f} s"
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        m, r = divmod(int(round(s)), 60)
        return f"{m} min {r:02d} s"
    h, r = divmod(int(round(s)) // 60, 60)
    return f"{h} h {r:02d} min"


class Eta:
    """The time left of a job from its elapsed time and the fraction done.

    Each :meth:`update` makes a raw estimate: the rate since the *first* update carried
    forward, ``(t - t1) * (1 - f) / (f - f1)`` -- the time before the first report (building
    a BVH, compiling a kernel) is not work that the rest of the job repeats -- or, until a
    second report moves the fraction, the average since the start, ``elapsed * (1 - f) / f``
    (which the first rate then replaces).  Later raw estimates are blended into the running
    one, which counts down with the clock
    between updates: ``est = pred + alpha * (raw - pred)``, where ``pred`` is the previous
    estimate less the time since it was made.  A steady job's raw estimates equal the
    predictions, so smoothing costs it nothing; a chunk that is slower or faster than the
    rest moves the estimate by ``alpha`` of its surprise only.  A finished job has 0 left.

    Args:
        start: the job's start on ``clock``'s scale.
        alpha: weight of a new raw estimate, in ``(0, 1]`` (1 = no smoothing).
        min_elapsed: seconds before any estimate is given (the first moments say little).
    """

    def __init__(self, start: float, *, alpha: float = 0.3, min_elapsed: float = 1.0) -> None:
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {alpha}")
        self.start = start
        self.alpha = alpha
        self.min_elapsed = min_elapsed
        self._est: float | None = None
        self._at = start
        self._first: tuple[float, float] | None = None  # (time, fraction) of the first report
        self._windowed = False  # the estimate comes from a rate since the first report

    def update(self, fraction: float, now: float) -> None:
        """``fraction`` (0 to 1) of the job is done at time ``now``."""
        elapsed = now - self.start
        if not (fraction > 0.0) or elapsed <= 0.0:
            return  # nothing done yet (or NaN): no rate to extrapolate
        f = min(1.0, float(fraction))
        if self._first is None:
            self._first = (now, f)
        t1, f1 = self._first
        windowed = f > f1 and now > t1
        if f >= 1.0:
            raw = 0.0
        elif windowed:
            raw = (now - t1) * (1.0 - f) / (f - f1)
        else:
            raw = elapsed * (1.0 - f) / f
        if self._est is None or f >= 1.0 or (windowed and not self._windowed):
            self._est = raw  # the first rate that leaves the setup out replaces the average
            self._windowed = self._windowed or windowed
        else:
            predicted = max(0.0, self._est - (now - self._at))
            self._est = predicted + self.alpha * (raw - predicted)
        self._at = now

    def remaining(self, now: float) -> float | None:
        """Seconds left at ``now``, or ``None`` before there is an estimate worth showing."""
        if self._est is None or now - self.start < self.min_elapsed:
            return None
        return max(0.0, self._est - (now - self._at))


class Segment:
    """One part of a :class:`StatusLine`: a label, the elapsed time since it was pushed and,
    when known, the fraction done (drawn as a percentage, and feeding its :class:`Eta`)."""

    def __init__(self, line: StatusLine, label: str, *, show_elapsed: bool, show_fraction: bool) -> None:
        self.line = line
        self.label = label
        self.show_elapsed = show_elapsed
        self.show_fraction = show_fraction
        self.started = line.clock()
        self.fraction: float | None = None
        self.eta = Eta(self.started)

    def update(self, label: str | None = None, fraction: float | None = None, *, force: bool = False) -> None:
        """Change the label and/or the fraction done, and redraw (at most every
        :attr:`StatusLine.min_interval` seconds unless ``force``)."""
        if label is not None:
            self.label = label
        if fraction is not None:
            self.fraction = min(1.0, max(0.0, float(fraction)))
            self.eta.update(self.fraction, self.line.clock())
        self.line.draw(force=force)

    def text(self, now: float) -> str:
        parts = [self.label]
        if self.fraction is not None and self.show_fraction:
            parts.append(f"{self.fraction:.0%}")
        if self.show_elapsed:
            elapsed = now - self.started
            parts.append(format_seconds(elapsed) if elapsed >= 0.5 else "...")
        return " ".join(parts)

    def done(self) -> None:
        """Remove this segment (and any inside it) from the line."""
        self.line.pop(self)


class StatusLine:
    """One line of a terminal, rewritten in place.

    Args:
        stream: the terminal (write it only through this object while the line is open).
        clock: seconds, monotonic (injectable for tests).
        width: columns to fit the text in (default: the terminal's, else 80).
        tick: seconds between background redraws (the elapsed time moves while a pass
            computes); ``None`` for no background thread.
        min_interval: a redraw asked sooner than this after the last one is skipped, unless
            forced (a pass may report progress thousands of times a second).
    """

    def __init__(self, stream: TextIO, *, clock: Callable[[], float] = time.monotonic, width: int | None = None,
                 tick: float | None = 0.5, min_interval: float = 0.1) -> None:
        self.stream = stream
        self.clock = clock
        self.width = width
        self.tick = tick
        self.min_interval = min_interval
        self.segments: list[Segment] = []
        self._shown = ""  # the text on the terminal now ("" = no open line)
        self._last_draw = float("-inf")
        self._lock = threading.RLock()
        self._ticker: threading.Thread | None = None
        self._stop = threading.Event()
        self.messages = _MessageStream(self)

    # -- segments ----------------------------------------------------------------------------

    def push(self, label: str, *, show_elapsed: bool = True, show_fraction: bool = True) -> Segment:
        """A new innermost segment, drawn at once: ``label``, then its fraction done as a
        percentage (once known, if ``show_fraction``) and its elapsed time (if
        ``show_elapsed``)."""
        with self._lock:
            seg = Segment(self, label, show_elapsed=show_elapsed, show_fraction=show_fraction)
            self.segments.append(seg)
            self._start_ticker()
            self.draw(force=True)
            return seg

    def pop(self, segment: Segment) -> None:
        """Remove ``segment`` and every segment inside it; no redraw (the next event draws)."""
        with self._lock:
            if segment in self.segments:
                del self.segments[self.segments.index(segment):]

    # -- drawing -----------------------------------------------------------------------------

    def text(self) -> str:
        """The line as it would be drawn now, before fitting it to the width."""
        now = self.clock()
        body = " | ".join(s.text(now) for s in self.segments)
        for seg in self.segments:  # the outermost estimate covers the most
            if seg.fraction is not None:
                left = seg.eta.remaining(now) if seg.fraction < 1.0 else None
                if left is not None and left >= 0.5:  # "about 0.1 s left" says nothing
                    body += f" | about {format_seconds(left)} left"
                break
        return body

    def draw(self, *, force: bool = False) -> None:
        """Rewrite the line (skipped when unchanged, or too soon after the last draw)."""
        with self._lock:
            now = self.clock()
            if not force and now - self._last_draw < self.min_interval:
                return
            text = self._fit(self.text()) if self.segments else ""
            if text == self._shown:
                return
            self._last_draw = now
            self._write(CLEAR + text)
            self._shown = text

    def log(self, text: str) -> None:
        """Print ``text`` as a permanent line above the status line, then redraw it."""
        with self._lock:
            self._write(CLEAR + text.rstrip("\n") + "\n")
            self._shown = ""
            self.draw(force=True)

    def close(self, *, failed: bool = False) -> None:
        """Stop the background tick and end the line: erased, or -- ``failed`` -- left as it
        is (it names the step that failed) and ended with a newline."""
        self._stop.set()
        ticker = self._ticker
        if ticker is not None and ticker is not threading.current_thread():
            ticker.join()
        self._ticker = None
        with self._lock:
            if self._shown:
                self._write("\n" if failed else CLEAR)
            self._shown = ""
            self.segments = []
        self._stop = threading.Event()

    def __enter__(self) -> StatusLine:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(failed=exc_type is not None)

    # -- internals ---------------------------------------------------------------------------

    def _fit(self, text: str) -> str:
        columns = self.width or _columns(self.stream)
        limit = max(10, columns - 1)  # the last column would wrap on some terminals
        return text if len(text) <= limit else text[:limit - 3] + "..."

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()

    def _start_ticker(self) -> None:
        if self.tick is None or self._ticker is not None:
            return
        stop, interval = self._stop, self.tick

        def loop() -> None:
            while not stop.wait(interval):
                try:
                    self.draw()
                except (OSError, ValueError):  # the terminal went away: stop drawing
                    return

        self._ticker = threading.Thread(target=loop, name="rendergraph-progress", daemon=True)
        self._ticker.start()


class _MessageStream:
    """A file-like view of a :class:`StatusLine` for code that prints messages (warnings):
    each complete line is written above the status line, which is then redrawn."""

    def __init__(self, line: StatusLine) -> None:
        self._line = line
        self._pending = ""

    def write(self, text: str) -> int:
        self._pending += text
        while "\n" in self._pending:
            head, self._pending = self._pending.split("\n", 1)
            self._line.log(head)
        return len(text)

    def flush(self) -> None:
        if self._pending:
            self._line.log(self._pending)
            self._pending = ""

    def isatty(self) -> bool:
        return is_terminal(self._line.stream)


def _columns(stream: Any) -> int:
    try:
        columns = os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, ValueError, OSError):  # no descriptor (a test's fake terminal)
        columns = 0
    # 0: a terminal that does not know its size (a pty nobody sized): $COLUMNS, else 80.
    return columns or shutil.get_terminal_size((80, 24)).columns


def status_line(stream: TextIO | None = None, **kwargs: Any) -> StatusLine | None:
    """A :class:`StatusLine` on ``stream`` (``sys.stderr`` by default), or ``None`` when the
    stream is not a terminal (piped or redirected: nothing is drawn at all)."""
    stream = stream if stream is not None else sys.stderr
    return StatusLine(stream, **kwargs) if is_terminal(stream) else None


class Steps:
    """The steps of a longer job on a :class:`StatusLine` -- a sweep's settings, a batch's
    frames -- with each step's runs drawn inside it and the job's time left.

    Example::

        steps = Steps(status_line(), total=len(frames), name="frame", log=print_to_stderr)
        for k, frame in enumerate(frames):
            steps.start(f"frame {k + 1}")
            ex.run(graph, progress=terminal_progress(line=steps.line))
            steps.end(f"frame {k + 1}: wrote {path}")

    Args:
        line: the status line, or ``None`` (not a terminal): then only :meth:`end`'s
            messages are written, through ``log``.
        total: how many steps.
        name: the job's word for a step, shown as ``name 2/6``.
        log: where each finished step's message goes when there is no terminal line (e.g. a
            function printing to stderr); ``None`` to drop it.
    """

    def __init__(self, line: StatusLine | None, total: int, *, name: str = "step",
                 log: Callable[[str], None] | None = None) -> None:
        self.line = line
        self.total = max(1, int(total))
        self.name = name
        self.log = log
        self.done = 0
        self._segment: Segment | None = None
        self._label = ""

    def start(self, label: str = "") -> None:
        """Step ``done + 1`` begins; ``label`` says what it is (``ao.samples=16``)."""
        self._label = label
        text = f"{self.name} {self.done + 1}/{self.total}" + (f" {label}" if label else "")
        if self.line is None:
            return
        if self._segment is None:
            self._segment = self.line.push(text, show_elapsed=False, show_fraction=False)
        self._segment.update(label=text, fraction=self.done / self.total, force=True)

    def advance(self, fraction: float) -> None:
        """``fraction`` (0 to 1) of the current step is done."""
        if self._segment is not None:
            self._segment.update(fraction=(self.done + min(1.0, max(0.0, fraction))) / self.total)

    def end(self, message: str = "") -> None:
        """The current step is done; ``message`` (if any) stays on screen above the line."""
        self.done += 1
        if self._segment is not None:
            self._segment.update(fraction=self.done / self.total)
        if message:
            if self.line is not None:
                self.line.log(message)
            elif self.log is not None:
                self.log(message)

    def close(self) -> None:
        """Remove the job's segment; the caller closes the line."""
        if self._segment is not None:
            self._segment.done()
            self._segment = None

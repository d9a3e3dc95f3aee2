"""Atomic file writes: a reader sees the old file or the complete new one, never half of it.

Data is written to a temporary file in the destination's directory (so the final
``os.replace`` is a rename on one file system), flushed and fsynced, then renamed over the
target.  If anything raises before the rename, the temporary file is removed.  A process
killed mid-write (SIGKILL, power loss before the rename) leaves at most a hidden
``.<name>.partial.<random>`` file beside the target, which no reader opens; the target
itself is untouched.

An operating-system error anywhere on the way (the directory cannot be created because a
file is in the way, no space left, a file-size limit, permission denied, the target is a
directory) is raised as a :class:`~rendergraph.errors.FileAccessError` that names the
*target* and the cause in words -- never the temporary file, never a bare errno.

``RENDERGRAPH_TEST_PAUSE`` (tests only): when set to ``"<point>:<marker file>"``, a write
reaching that point creates the marker file and sleeps, so a test can kill the process at
a known moment.  The points are ``atomic-before-rename`` (the data is complete in the
temporary file, the target not yet replaced) and those :func:`pause_point` is called with
elsewhere (``cache-mid-write``: half of a cache entry written).

``durable=False`` leaves the fsync out: the rename is just as atomic for every reader while
the machine runs, but after a power cut the file may be empty or torn.  That is for files a
reader verifies anyway and can make again -- the disk cache's entries, checked against their
checksum and key on every read -- where the fsync is the largest part of the write's cost
(about 17 ms an entry here, 0.2 s a frame of the default look at 512x512).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import RenderGraphError
from .fileerrors import check_name, file_error


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None, *,
                durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on clean exit rename it over ``path``.

    For libraries that insist on opening the file themselves (OpenEXR, Pillow with a
    format inferred from the suffix).  ``suffix`` defaults to the target's suffix so such
    libraries still see the right extension.  ``durable``: fsync before the rename (see the
    module docstring).
    """
    check_name(path)
    target = Path(path)
    if target.is_dir():
        raise file_error(IsADirectoryError(21, "Is a directory"), target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        # Hidden prefix and a ".partial" marker: a crash leaves a file no reader globs for.
        fd, tmp = tempfile.mkstemp(
            prefix=f".{target.name}.partial.",
            suffix=target.suffix if suffix is None else suffix,
            dir=target.parent,
        )
    except OSError as exc:
        raise file_error(exc, target) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        # mkstemp creates 0600 files; give the result the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        yield tmp_path
        if durable:
            with open(tmp_path, "rb+") as fh:
                os.fsync(fh.fileno())
        pause_point("atomic-before-rename")
        os.replace(tmp_path, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and not isinstance(exc, RenderGraphError):
            raise file_error(exc, target) from None
        raise


def pause_point(point: str) -> None:
    """Tests only: stop here (see the module docstring) when ``RENDERGRAPH_TEST_PAUSE`` names
    ``point``; a no-op otherwise."""
    setting = os.environ.get("RENDERGRAPH_TEST_PAUSE")
    if not setting:
        return
    name, _, marker = setting.partition(":")
    if name != point or not marker:
        return
    Path(marker).write_text(str(os.getpid()))
    while True:  # until the test kills the process
        time.sleep(60)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb", suffix: str | None = None, *,
                 durable: bool = True) -> Iterator[IO]:
    """Open a temporary file for writing; rename it over ``path`` when the block succeeds
    (``suffix``: of the temporary file, ``durable``: fsync first, as for :func:`atomic_path`)."""
    if "w" not in mode:
        raise ValueError(f"atomic_write needs a write mode, got {mode!r}")
    with atomic_path(path, suffix=suffix, durable=durable) as tmp:
        with open(tmp, mode) as fh:
            yield fh
            fh.flush()

"""Atomic file writes: a reader sees the old file or the complete new one, never half of it.

Data is written to a temporary file in the destination's directory (so the final
``os.replace`` is a rename on one file system), flushed and fsynced, then renamed over the
target.  If anything raises before the rename, the temporary file is removed.

``durable=False`` leaves the fsync out: the rename is just as atomic for every reader while
the machine runs, but after a power cut the file may be empty or torn.  That is for files a
reader verifies anyway and can make again -- the disk cache's entries, checked against their
checksum on every read -- where the fsync is the largest part of the write's cost (about
17 ms an entry here, 0.2 s a frame of the default look at 512x512).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None, *, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on clean exit rename it over ``path``.

    For libraries that insist on opening the file themselves (OpenEXR, Pillow with a
    format inferred from the suffix).  ``suffix`` defaults to the target's suffix so such
    libraries still see the right extension.  ``durable``: fsync before the rename (see the
    module docstring).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # Hidden prefix and a ".partial" marker: a crash leaves a file no reader globs for.
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.partial.",
        suffix=target.suffix if suffix is None else suffix,
        dir=target.parent,
    )
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp creates 0600 files; give the result the permissions a plain open() would.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)
    try:
        yield tmp_path
        if durable:
            with open(tmp_path, "rb+") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb", *, durable: bool = True) -> Iterator[IO]:
    """Open a temporary file for writing; rename it over ``path`` when the block succeeds
    (``durable``: fsync first; see the module docstring)."""
    if "w" not in mode:
        raise ValueError(f"atomic_write needs a write mode, got {mode!r}")
    with atomic_path(path, durable=durable) as tmp:
        with open(tmp, mode) as fh:
            yield fh
            fh.flush()

"""Operating-system errors as words a user can act on, naming the path they are about.

Python's ``OSError`` prints as ``[Errno 28] No space left on device: '/out/.x.png.partial.k2j1'``:
a number, and often the name of an internal temporary file rather than the file the user
asked for.  :func:`cause` turns the error into a few words ("no space left on the device",
"permission denied", "'out' is a file, not a directory"), and :func:`file_error` into a
:class:`~rendergraph.errors.FileAccessError` naming the path the user gave, which the CLI
prints as one line and exits 2 on.

The framework's file writes go through :mod:`rendergraph.atomic`, which raises these; the
CLI's last-resort handler uses :func:`cause` for any ``OSError`` that still gets through.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from .errors import FileAccessError

__all__ = ["blocking_file", "cause", "ensure_directory", "file_error", "is_whole_device", "os_error_message",
           "check_file_target", "check_directory_target", "check_name",
           "name_problem", "is_stdout_error"]

#: Causes in words, by errno.  Anything else uses the C library's text, lower-cased.
_WORDS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "the disk quota is exhausted",
    errno.EFBIG: "the file would be larger than the file-size limit (ulimit -f, or the file system's maximum)",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EROFS: "the file system is read-only",
    errno.EISDIR: "it is a directory",
    errno.ENOENT: "no such file or directory",
    errno.ENAMETOOLONG: "the name is too long",
    errno.EMFILE: "too many open files",
    errno.ENFILE: "too many open files in the system",
    errno.EIO: "an input/output error (a failing disk or network file system?)",
    errno.ELOOP: "too many symbolic links (a link loop?)",
    errno.EXDEV: "the temporary file and the target are on different file systems",
}


def blocking_file(path: str | os.PathLike[str]) -> Path | None:
    """The nearest ancestor of ``path`` (or ``path`` itself) that exists and is not a directory:
    the file that stops a directory from being created there; ``None`` if there is none."""
    p = Path(path)
    for candidate in (p, *p.parents):
        try:
            if candidate.exists() or candidate.is_symlink():
                return None if candidate.is_dir() else candidate
        except OSError:
            return None
    return None


def cause(exc: OSError, path: str | os.PathLike[str] | None = None) -> str:
    """Why ``exc`` happened, in words, without errno numbers or temporary file names.

    ``path`` is the file or directory the operation was about: for "not a directory" and
    "file exists" it is used to name the regular file that is in the way.
    """
    if isinstance(exc, FileAccessError) and exc.extra.get("cause"):
        return str(exc.extra["cause"])
    code = exc.errno
    if code in (errno.ENOTDIR, errno.EEXIST) and path is not None:
        blocker = blocking_file(path)
        if blocker is not None:
            return f"'{blocker}' is a file, not a directory"
    if code == errno.ENOTDIR:
        return "a part of the path is a file, not a directory"
    if code == errno.EEXIST:
        return "a file of that name already exists where a directory is needed"
    if code in _WORDS:
        return _WORDS[code]
    text = exc.strerror or (os.strerror(code) if code else str(exc) or type(exc).__name__)
    return text[:1].lower() + text[1:]


def is_whole_device(exc: OSError) -> bool:
    """Whether ``exc`` is about the device or directory as a whole (full, read-only, not
    permitted) rather than about one file (too large, a directory in its place)."""
    return exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO)


def file_error(exc: OSError, path: str | os.PathLike[str], what: str = "write",
               cls: type[FileAccessError] = FileAccessError) -> FileAccessError:
    """A :class:`FileAccessError` (or subclass ``cls``) for ``exc``: ``cannot write PATH: CAUSE``,
    with a fix."""
    where = os.fspath(path)
    err = cls(f"cannot {what} {where}: {cause(exc, where)}", hint=_hint(exc),
                          path=where, cause=cause(exc, where))
    err.errno = exc.errno
    err.strerror = exc.strerror
    return err


def _hint(exc: OSError) -> str | None:
    code = exc.errno
    if code in (errno.ENOSPC, errno.EDQUOT):
        return "free some space, or write somewhere else"
    if code in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "choose a directory you can write to"
    if code in (errno.ENOTDIR, errno.EEXIST):
        return "remove or rename that file, or choose another path"
    if code == errno.EISDIR:
        return "name a file, not a directory"
    if code == errno.EFBIG:
        return "raise the limit (ulimit -f) or write a smaller file"
    return None


def name_problem(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` names no file at all: empty (``Path("")`` would be the current directory),
    or holding a NUL byte (the operating system would raise ``ValueError``); else ``None``."""
    text = os.fspath(path)
    if text == "":
        return "an empty path names no file or directory"
    if "\0" in text:
        return "the path contains a NUL byte"
    return None


def check_name(path: str | os.PathLike[str], what: str = "write") -> None:
    """Raise a :class:`FileAccessError` for a path that names no file (:func:`name_problem`)."""
    why = name_problem(path)
    if why is not None:
        raise FileAccessError(f"cannot {what} {os.fspath(path)!r}: {why}", hint="give a file or directory name",
                              path=os.fspath(path), cause=why)


def ensure_directory(path: str | os.PathLike[str], what: str = "create the directory") -> Path:
    """``mkdir -p path``; an OS error becomes a :class:`FileAccessError` naming ``path``."""
    check_name(path, what)
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise file_error(exc, p, what) from None
    return p


def os_error_message(exc: OSError) -> str:
    """One line for an ``OSError`` that reached the command line: the path it names (or
    standard output) and the cause in words."""
    if isinstance(exc, FileAccessError):
        return str(exc)
    path = exc.filename
    if path is None:
        return f"cannot write to standard output: {cause(exc)}" if is_stdout_error(exc) else cause(exc)
    return f"{os.fsdecode(path)}: {cause(exc, os.fsdecode(path))}"


def is_stdout_error(exc: OSError) -> bool:
    """Whether ``exc`` most likely came from writing standard output (no file name, a write
    error such as ENOSPC or EIO)."""
    return not isinstance(exc, FileAccessError) and exc.filename is None and exc.errno in (errno.ENOSPC, errno.EIO, errno.EFBIG, errno.EDQUOT, errno.EPIPE)


def check_file_target(path: str | os.PathLike[str], what: str = "write") -> None:
    """Before a long run: refuse a file target that cannot be written whatever happens -- a
    directory of that name, or a regular file where one of its parent directories should be
    (permissions and space are found out by the write itself)."""
    check_name(path, what)
    p = Path(path)
    try:
        is_dir = p.is_dir()
    except OSError as exc:  # a name too long, a link loop
        raise file_error(exc, p, what) from None
    if is_dir:
        raise file_error(IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR)), p, what)
    blocker = blocking_file(p.parent)
    if blocker is not None:
        raise file_error(NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR)), p, what)


def check_directory_target(path: str | os.PathLike[str], what: str = "create the directory") -> None:
    """As :func:`check_file_target`, for a directory to be created: a regular file of that
    name, or in place of one of its parents, is refused."""
    check_name(path, what)
    blocker = blocking_file(path)
    if blocker is not None:
        raise file_error(NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR)), path, what)

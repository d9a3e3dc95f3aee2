"""Hostile paths for everything the CLI writes: ``-o``, ``--report``, ``--dump``, ``--dump-file``,
``schema -o``, ``show -o``, ``inspect --png``, ``bake-normals -o``, and standard output.

Rule: an operating-system error on a file the command writes -- a regular file where a
directory should be, a directory where the file should be, no space, a file-size limit,
permission denied, a read-only file system, a name too long -- is one line naming the path
the user gave and the cause in words (never an errno number, never the internal
``.partial`` name), exit 2, no traceback, nothing half-written left behind; a path whose
directories do not exist yet is created and written.  Targets that cannot work whatever
happens (a file in a parent's place, a directory of that name) are refused before the run.

Failures a test cannot cause for real here (tests run as root, and the disk is not full)
are injected where the operating system would report them: ``fsync`` of the file being
written (ENOSPC, EDQUOT, EFBIG, EIO), or creating its temporary file (EACCES, EROFS).
``test_limits.py`` runs a real file-size limit and a real read-only directory.
"""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

import rendergraph.atomic as atomic_mod

from .conftest import run_cli
from .corpus import ERROR, RENDERED, TINY_GRAPH


@dataclass(frozen=True)
class PathCase:
    """``args`` with ``{g}`` (the tiny graph), ``{file}`` (a regular file), ``{dir}`` (a
    directory) and ``{t}`` (the test's folder); ``fail``: (errno, where: "fsync" or "create",
    the path prefix under ``{t}`` it applies to)."""

    id: str
    args: tuple[str, ...]
    outcome: str
    expect: str = ""
    names: str = ""  # what the error must name (formatted like args)
    fail: tuple[int, str, str] | None = None
    written: str = ""  # for RENDERED: the file that must exist afterwards


def _run(*extra: str) -> tuple[str, ...]:
    return ("run", "{g}", "-q", *extra)


PARENT_FILE = r"'{file}' is a file, not a directory"
CASES = [
    # a regular file where a parent directory should be
    PathCase("out-parent-is-a-file", _run("-o", "{file}/x.png"), ERROR, rf"cannot write {{file}}/x\.png: {PARENT_FILE}",
             "{file}/x.png"),
    PathCase("out-exr-parent-is-a-file", _run("-o", "{file}/x.exr"), ERROR, PARENT_FILE, "{file}/x.exr"),
    PathCase("out-grandparent-is-a-file", _run("-o", "{file}/a/b/x.png"), ERROR, PARENT_FILE, "{file}/a/b/x.png"),
    PathCase("report-parent-is-a-file", _run("--report", "{file}/r.json"), ERROR, PARENT_FILE, "{file}/r.json"),
    PathCase("html-report-parent-is-a-file", _run("--report", "{file}/r.html"), ERROR, PARENT_FILE, "{file}/r.html"),
    PathCase("dump-dir-is-a-file", _run("--dump", "{file}"), ERROR, rf"cannot write dumps to {{file}}: {PARENT_FILE}",
             "{file}"),
    PathCase("dump-dir-parent-is-a-file", _run("--dump", "{file}/d"), ERROR, PARENT_FILE, "{file}/d"),
    PathCase("dump-file-parent-is-a-file", _run("--dump-file", "{file}/run.exr"), ERROR, PARENT_FILE,
             "{file}/run.exr"),
    PathCase("schema-out-parent-is-a-file", ("schema", "-o", "{file}/s.json"), ERROR, PARENT_FILE, "{file}/s.json"),
    PathCase("show-out-parent-is-a-file", ("show", "{g}", "-o", "{file}/g.dot"), ERROR, PARENT_FILE, "{file}/g.dot"),
    PathCase("bake-out-parent-is-a-file", ("bake-normals", "builtin:teapot", "--resolution", "8", "-o",
                                           "{file}/n.png"), ERROR, PARENT_FILE, "{file}/n.png"),
    # a directory where the file should be
    PathCase("out-is-a-directory", _run("-o", "{dir}"), ERROR, r"cannot write {dir}: it is a directory", "{dir}"),
    PathCase("out-png-is-a-directory", _run("-o", "{dir}/sub.png"), ERROR, r"it is a directory", "{dir}/sub.png"),
    PathCase("report-is-a-directory", _run("--report", "{dir}/sub.json"), ERROR, r"it is a directory",
             "{dir}/sub.json"),
    PathCase("dump-file-is-a-directory", _run("--dump-file", "{dir}/sub.exr"), ERROR, r"it is a directory",
             "{dir}/sub.exr"),
    PathCase("schema-out-is-a-directory", ("schema", "-o", "{dir}"), ERROR, r"it is a directory", "{dir}"),
    PathCase("inspect-png-is-a-directory", ("inspect", "{t}/in.exr", "--png", "{dir}"), ERROR, r"it is a directory",
             "{dir}"),
    PathCase("dump-a-node-onto-a-directory", _run("--dump", "{t}/dd", "--dump-nodes", "gb"), ERROR,
             r"cannot write {t}/dd/gb\.exr: it is a directory", "{t}/dd/gb.exr"),
    # names and suffixes
    PathCase("out-name-too-long", _run("-o", "{t}/" + "x" * 300 + ".png"), ERROR, r"the name is too long", "{t}/xxx"),
    PathCase("out-without-a-suffix", _run("-o", "{t}/image"), ERROR, r"cannot write a file without extension",
             "{t}/image"),
    # the file system says no while writing
    PathCase("out-disk-full", _run("-o", "{t}/o/x.png"), ERROR, r"cannot write {t}/o/x\.png: no space left on the "
                                                                 r"device; free some space", "{t}/o/x.png",
             fail=(errno.ENOSPC, "fsync", "o/")),
    PathCase("out-exr-disk-full", _run("-o", "{t}/o/x.exr"), ERROR, r"no space left on the device", "{t}/o/x.exr",
             fail=(errno.ENOSPC, "fsync", "o/")),
    PathCase("out-quota", _run("-o", "{t}/o/x.png"), ERROR, r"the disk quota is exhausted", "{t}/o/x.png",
             fail=(errno.EDQUOT, "fsync", "o/")),
    PathCase("out-file-size-limit", _run("-o", "{t}/o/x.png"), ERROR, r"larger than the file-size limit",
             "{t}/o/x.png", fail=(errno.EFBIG, "fsync", "o/")),
    PathCase("out-io-error", _run("-o", "{t}/o/x.png"), ERROR, r"an input/output error", "{t}/o/x.png",
             fail=(errno.EIO, "fsync", "o/")),
    PathCase("out-permission-denied", _run("-o", "{t}/o/x.png"), ERROR, r"cannot write {t}/o/x\.png: permission "
                                                                        r"denied; choose a directory you can write",
             "{t}/o/x.png", fail=(errno.EACCES, "create", "o")),
    PathCase("out-read-only-file-system", _run("-o", "{t}/o/x.png"), ERROR, r"the file system is read-only",
             "{t}/o/x.png", fail=(errno.EROFS, "create", "o")),
    PathCase("report-disk-full", _run("--report", "{t}/o/r.json"), ERROR, r"cannot write {t}/o/r\.json: no space",
             "{t}/o/r.json", fail=(errno.ENOSPC, "fsync", "o/")),
    PathCase("html-report-disk-full", _run("--report", "{t}/o/r.html"), ERROR, r"no space left", "{t}/o/r.html",
             fail=(errno.ENOSPC, "fsync", "o/")),
    PathCase("dump-disk-full", _run("--dump", "{t}/o"), ERROR, r"cannot write {t}/o/\w+\.exr: no space left",
             "{t}/o/", fail=(errno.ENOSPC, "fsync", "o/")),
    PathCase("dump-permission-denied", _run("--dump", "{t}/o"), ERROR, r"cannot write {t}/o/\w+\.exr: permission "
                                                                        r"denied", "{t}/o/",
             fail=(errno.EACCES, "create", "o")),
    PathCase("dump-file-disk-full", _run("--dump-file", "{t}/o/run.exr"), ERROR, r"no space left",
             "{t}/o/run.exr", fail=(errno.ENOSPC, "fsync", "o/")),
    PathCase("dump-file-size-limit", _run("--dump-file", "{t}/o/run.exr"), ERROR, r"file-size limit",
             "{t}/o/run.exr", fail=(errno.EFBIG, "fsync", "o/")),
    PathCase("schema-disk-full", ("schema", "-o", "{t}/o/s.json"), ERROR, r"no space left", "{t}/o/s.json",
             fail=(errno.ENOSPC, "fsync", "o/")),
    # what works: directories that do not exist yet are made
    PathCase("out-in-new-directories", _run("-o", "{t}/new/deep/x.png"), RENDERED, written="{t}/new/deep/x.png"),
    PathCase("report-in-new-directories", _run("--report", "{t}/new/r.json"), RENDERED, written="{t}/new/r.json"),
    PathCase("dump-into-new-directories", _run("--dump", "{t}/new/dumps"), RENDERED, written="{t}/new/dumps/gb.exr"),
    PathCase("dump-file-in-new-directories", _run("--dump-file", "{t}/new/run.exr"), RENDERED,
             written="{t}/new/run.exr"),
    PathCase("out-over-an-existing-file", _run("-o", "{t}/existing.png"), RENDERED, written="{t}/existing.png"),
    PathCase("out-through-a-symlinked-directory", _run("-o", "{t}/link/x.png"), RENDERED, written="{dir}/x.png"),
]


@pytest.fixture
def places(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "tiny.json").write_text(json.dumps(TINY_GRAPH))
    (tmp_path / "plain").write_text("a regular file")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "sub.png").mkdir()
    (tmp_path / "folder" / "sub.json").mkdir()
    (tmp_path / "folder" / "sub.exr").mkdir()
    (tmp_path / "dd" / "gb.exr").mkdir(parents=True)
    (tmp_path / "existing.png").write_bytes(b"old")
    (tmp_path / "link").symlink_to(tmp_path / "folder")
    from rendergraph.exr import write_exr
    import numpy as np

    write_exr(tmp_path / "in.exr", {"Y": np.zeros((2, 2), np.float32)})
    return {"g": str(tmp_path / "tiny.json"), "file": str(tmp_path / "plain"), "dir": str(tmp_path / "folder"),
            "t": str(tmp_path)}


def _inject(monkeypatch: pytest.MonkeyPatch, fail: tuple[int, str, str], under: str) -> None:
    code, where, prefix = fail
    target = os.path.join(under, prefix)
    if where == "fsync":
        real = os.fsync

        def fsync(fd: int) -> None:
            if os.readlink(f"/proc/self/fd/{fd}").startswith(target):
                raise OSError(code, os.strerror(code))
            real(fd)

        monkeypatch.setattr(atomic_mod.os, "fsync", fsync)
    else:
        real_mkstemp = atomic_mod.tempfile.mkstemp

        def mkstemp(*args: Any, dir: Any = None, **kw: Any) -> Any:  # noqa: A002 - the real parameter name
            if str(dir).startswith(target):
                raise OSError(code, os.strerror(code), str(dir))
            return real_mkstemp(*args, dir=dir, **kw)

        monkeypatch.setattr(atomic_mod.tempfile, "mkstemp", mkstemp)


def _leftovers(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".partial" in p.name]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_path_case(case: PathCase, places: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    args = [a.format(**places) for a in case.args]
    if case.fail is not None:
        _inject(monkeypatch, case.fail, places["t"])
    out = run_cli(*args)
    where = f"case {case.id}: rc {out.rc}, stderr:\n{out.stderr}"
    assert "Traceback" not in out.stderr and "internal error" not in out.stderr, where
    if case.outcome == RENDERED:
        assert out.rc == 0, where
        assert Path(case.written.format(**places)).is_file(), where
        return
    assert out.rc == 2 and len(out.error_lines) == 1, where
    line = out.error_lines[0]
    assert case.names.format(**places) in line, f"does not name {case.names}: {where}"
    assert re.search(case.expect.format(**{k: re.escape(v) for k, v in places.items()}), line), where
    assert "Errno" not in line and ".partial" not in line, where
    assert _leftovers(tmp_path) == [], "a failed write leaves no temporary file"
    assert (tmp_path / "existing.png").read_bytes() == b"old"


def _fresh(*args: str, stdout: Any = subprocess.PIPE) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rendergraph", *args], stdout=stdout, stderr=subprocess.PIPE,
                          text=True, timeout=120)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("args", [("passes",), ("schema",)],
                         ids=lambda a: " ".join(a))
def test_a_full_standard_output_is_one_line_and_exit_2(args: tuple[str, ...]) -> None:
    with open("/dev/full", "w") as full:
        proc = _fresh(*args, stdout=full)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == "rendergraph: error: cannot write to standard output: no space left on the device\n"


def test_a_closed_pipe_is_not_an_error() -> None:
    proc = subprocess.Popen([sys.executable, "-m", "rendergraph", "passes"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.readline()
    proc.stdout.close()  # `rendergraph passes | head -1`
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and err == "", err

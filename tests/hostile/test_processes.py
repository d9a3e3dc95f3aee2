"""Real processes: SIGKILL mid-write, two processes on one cache, real file-size and permission limits.

Rules:

* A process killed while it writes a cache entry or a dump leaves no entry and no dump that
  is later trusted: the target is absent (or the previous complete file), the next run
  neither trusts the leftover nor fails, and its output is an uncached run's.
* Two processes running the same graph on one cache directory at the same time both finish
  with identical outputs, and the cache is consistent afterwards (every entry self-consistent,
  the next run served from it).
* A real ``ulimit -f`` and a real read-only cache directory behave as the injected ones in
  ``test_cache_entries.py`` and ``test_paths.py`` do.

Kill points are deterministic where they can be: ``RENDERGRAPH_TEST_PAUSE`` makes the writer
stop at a named point (half of a cache entry written; a file complete but not yet renamed)
and create a marker file, and the test kills it there.  A few kills at seeded random delays
cover the rest.  Every wait has a generous timeout; nothing here depends on speed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph.cache import DiskCache
from rendergraph.exr import read_exr

from .conftest import run_cli
from .corpus import TINY_GRAPH

TIMEOUT = 180  # seconds any one process may take: generous, for a cold machine
#: A graph with no numba kernel (fast to start in a fresh process) and a 16 MiB entry.
BIG = {"format": "rendergraph.graph", "version": 1, "name": "big",
       "nodes": [{"id": "c", "pass": "constant", "params": {"width": 2048, "height": 2048, "fill": 0.25}}],
       "outputs": ["c.value"]}


def _spawn(args: list[str], env: dict[str, str] | None = None, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "rendergraph", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})}, **kw)


def _wait_for(path: Path, proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"the writer ended before its pause point: {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError("the writer never reached its pause point")
        time.sleep(0.02)


def _kill(proc: subprocess.Popen[str]) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == -signal.SIGKILL


@pytest.fixture
def big(tmp_path: Path) -> Path:
    path = tmp_path / "big.json"
    path.write_text(json.dumps(BIG))
    return path


def _pixels(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path))


@pytest.mark.parametrize("point", ["cache-mid-write", "atomic-before-rename"])
def test_killed_during_a_cache_write(point: str, big: Path, tmp_path: Path) -> None:
    cache, marker = tmp_path / "cache", tmp_path / "paused"
    proc = _spawn(["run", str(big), "--cache", str(cache), "-q"], env={"RENDERGRAPH_TEST_PAUSE": f"{point}:{marker}"})
    _wait_for(marker, proc)
    _kill(proc)
    entries = [p for p in cache.rglob("*") if p.is_file()]
    assert entries and all(p.name.startswith(".") and ".partial" in p.name for p in entries), entries
    # The next run: no warning (the leftover is no entry), the right output, a consistent cache.
    out = run_cli("run", big, "--cache", cache, "-o", tmp_path / "after.png")
    assert out.rc == 0 and out.warning_lines == [], out.stderr
    reference = run_cli("run", big, "-o", tmp_path / "ref.png", "-q")
    assert reference.rc == 0
    np.testing.assert_array_equal(_pixels(tmp_path / "after.png"), _pixels(tmp_path / "ref.png"))
    assert DiskCache(cache).verify() == {}
    again = run_cli("run", big, "--cache", cache, "-o", tmp_path / "again.png")
    assert again.rc == 0 and "1 cached" in again.stderr, again.stderr


def test_killed_during_a_dump_write_keeps_the_previous_dump(tmp_path: Path) -> None:
    graph = tmp_path / "tiny.json"
    graph.write_text(json.dumps(TINY_GRAPH))
    dumps, marker = tmp_path / "dumps", tmp_path / "paused"
    first = run_cli("run", graph, "--dump", dumps, "--dump-nodes", "gb", "-q")
    assert first.rc == 0, first.stderr
    before = (dumps / "gb.exr").read_bytes()
    proc = _spawn(["run", str(graph), "--dump", str(dumps), "--dump-nodes", "gb", "--set", "scene.width=16", "-q"],
                  env={"RENDERGRAPH_TEST_PAUSE": f"atomic-before-rename:{marker}"})
    _wait_for(marker, proc)
    _kill(proc)
    assert (dumps / "gb.exr").read_bytes() == before  # the old dump, whole
    assert read_exr(dumps / "gb.exr").shape == (8, 8)
    leftovers = [p for p in dumps.iterdir() if p.name != "gb.exr"]
    assert leftovers and all(p.name.startswith(".gb.exr.partial.") for p in leftovers), leftovers
    again = run_cli("run", graph, "--dump", dumps, "--dump-nodes", "gb", "--set", "scene.width=16", "-q")
    assert again.rc == 0 and read_exr(dumps / "gb.exr").shape == (8, 16), again.stderr


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_killed_at_a_random_moment(seed: int, big: Path, tmp_path: Path) -> None:
    # Somewhere in start-up, the run, the cache write or the dump: the next run must be right.
    cache, dumps = tmp_path / "cache", tmp_path / "dumps"
    delay = float(np.random.default_rng(seed).uniform(0.2, 2.5))
    proc = _spawn(["run", str(big), "--cache", str(cache), "--dump", str(dumps), "-q"])
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        pass
    if proc.poll() is None:
        _kill(proc)
    else:
        proc.communicate()
    for exr in dumps.glob("[!.]*.exr") if dumps.exists() else ():
        assert read_exr(exr).shape == (2048, 2048)  # a dump that exists is whole
    out = run_cli("run", big, "--cache", cache, "-o", tmp_path / "after.png")
    assert out.rc == 0 and out.warning_lines == [], out.stderr
    assert float(_pixels(tmp_path / "after.png").mean()) > 0
    assert DiskCache(cache).verify() == {}


def test_two_processes_share_one_cache(tmp_path: Path) -> None:
    graph = tmp_path / "tiny.json"
    doc = json.loads(json.dumps(TINY_GRAPH))
    doc["nodes"][0]["params"].update(width=96, height=96)
    graph.write_text(json.dumps(doc))
    cache = tmp_path / "cache"
    procs = [_spawn(["run", str(graph), "--cache", str(cache), "-o", str(tmp_path / f"p{i}.png"), "-q"])
             for i in range(2)]
    for proc in procs:
        _, err = proc.communicate(timeout=TIMEOUT)
        assert proc.returncode == 0 and err == "", err
    reference = run_cli("run", graph, "-o", tmp_path / "ref.png", "-q")
    assert reference.rc == 0
    for i in range(2):
        np.testing.assert_array_equal(_pixels(tmp_path / f"p{i}.png"), _pixels(tmp_path / "ref.png"))
    assert DiskCache(cache).verify() == {}
    assert not [p for p in cache.rglob(".*") if p.is_file()], "no temporary file left behind"
    served = run_cli("run", graph, "--cache", cache, "-o", tmp_path / "served.png")
    assert served.rc == 0 and served.warning_lines == [] and " ran" not in served.stderr, served.stderr
    np.testing.assert_array_equal(_pixels(tmp_path / "served.png"), _pixels(tmp_path / "ref.png"))


def test_a_real_file_size_limit(big: Path, tmp_path: Path) -> None:
    # ulimit -f 1 MB: the 16 MiB entry is skipped with one warning and the PNG is written; under
    # 10 kB, a dump is a clean error naming the file, leaving nothing half-written.
    def limited(size: int = 1_000_000) -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (size, resource.RLIM_INFINITY))

    proc = _spawn(["run", str(big), "--cache", str(tmp_path / "cache"), "-o", str(tmp_path / "o.png")],
                  preexec_fn=limited)
    _, err = proc.communicate(timeout=TIMEOUT)
    warnings = [ln for ln in err.splitlines() if ln.startswith("rendergraph: warning:")]
    assert proc.returncode == 0 and len(warnings) == 1, err
    assert "file-size limit" in warnings[0] and "entries this large are not stored" in warnings[0], err
    assert str(tmp_path / "cache") in warnings[0] and ".partial" not in err and "Errno" not in err
    assert (tmp_path / "o.png").is_file()
    assert not [p for p in (tmp_path / "cache").rglob("*") if p.is_file()], "no entry, no temporary file"
    proc = _spawn(["run", str(big), "--dump", str(tmp_path / "d"), "--dump-precision", "float", "-q"],
                  preexec_fn=lambda: limited(10_000))  # the dump compresses to 22 kB
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 2 and err.count("\n") == 1, err
    assert f"cannot write {tmp_path / 'd' / 'c.exr'}: the file would be larger than the file-size limit" in err, err
    assert list((tmp_path / "d").iterdir()) == []


def _without_privileges() -> dict[str, object]:
    """Popen arguments under which permissions apply: as root, the child drops every capability
    (no CAP_DAC_OVERRIDE: root's files' mode bits bind it, as any owner's) before it starts."""
    if os.geteuid() != 0:
        return {}
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    pr_capbset_drop = 24

    def drop() -> None:
        for cap in range(64):
            libc.prctl(pr_capbset_drop, cap, 0, 0, 0)  # unknown capabilities fail harmlessly

    return {"preexec_fn": drop}


def _read_only(path: Path) -> None:
    for p in [path, *path.rglob("*")]:
        p.chmod(0o555 if p.is_dir() else 0o444)


@pytest.mark.skipif(not hasattr(os, "geteuid") or not Path("/proc/self/status").exists(), reason="Linux permissions")
@pytest.mark.parametrize("corrupt", [True, False], ids=["one-corrupt-entry", "empty"])
def test_a_real_read_only_cache(corrupt: bool, tmp_path: Path) -> None:
    graph = tmp_path / "g.json"
    graph.write_text(json.dumps({**BIG, "nodes": [{**BIG["nodes"][0], "params": {"width": 64, "height": 32}}]}))
    cache, out = tmp_path / "cache", tmp_path / "out"
    out.mkdir()
    cache.mkdir()
    if corrupt:
        first = run_cli("run", graph, "--cache", cache, "-q")
        assert first.rc == 0, first.stderr
        entry = next(cache.rglob("*.rgc"))
        entry.write_bytes(entry.read_bytes()[:-10])
    _read_only(cache)
    try:
        proc = _spawn(["run", str(graph), "--cache", str(cache), "-o", str(out / "o.png")], **_without_privileges())
        _, err = proc.communicate(timeout=TIMEOUT)
    finally:
        for p in [cache, *cache.rglob("*")]:
            p.chmod(0o755 if p.is_dir() else 0o644)  # so pytest can clean up
    warnings = [ln for ln in err.splitlines() if ln.startswith("rendergraph: warning:")]
    assert proc.returncode == 0 and len(warnings) == 1, err
    if corrupt:
        assert str(entry) in warnings[0] and "could not be deleted (permission denied)" in warnings[0], err
        assert "was discarded" not in warnings[0]
    else:
        assert f"cannot store entries in the disk cache {cache}: permission denied" in warnings[0], err
    assert ".partial" not in err and "Errno" not in err
    assert (out / "o.png").is_file()

"""The on-disk cache survives across runs and never trusts a damaged entry."""

from __future__ import annotations

import numpy as np
import pytest
from toypasses import CALLS, chain_graph

from rendergraph import Executor
from rendergraph.buffers import BufferSpec
from rendergraph.cache import (
    MAGIC,
    CacheWarning,
    DiskCache,
    MemoryCache,
    node_key,
    output_key,
)

SPEC = BufferSpec("float32", 1, "scalar")


def entries(root):
    return sorted(root.rglob("*.rgc"))


def test_disk_cache_survives_a_new_executor(tmp_path):
    g = chain_graph(2)
    Executor(cache_dir=tmp_path).run(g)
    assert CALLS == {"src": 1, "add1": 1, "add2": 1}
    r = Executor(cache_dir=tmp_path).run(g)
    assert CALLS == {"src": 1, "add1": 1, "add2": 1}
    assert r.status("add2") == "cached"
    assert len(entries(tmp_path)) == 3


def test_store_requested_writes_only_the_requested_outputs_to_disk(tmp_path):
    # What a batch worker does: the intermediate outputs stay in memory, the requested one
    # goes to disk, and a new executor on that disk runs nothing.
    g = chain_graph(2)
    ex = Executor(cache_dir=tmp_path)
    ex.run(g, store="requested")
    assert len(entries(tmp_path)) == 1
    CALLS.clear()
    assert ex.run(g, outputs=["add1.out"]).status("add1") == "cached" and CALLS == {}  # memory kept it
    r = Executor(cache_dir=tmp_path).run(g)
    assert CALLS == {} and r.status("add2") == "cached"
    with pytest.raises(ValueError, match="store must be 'all' or 'requested', got 'some'"):
        ex.run(g, store="some")


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty", "garbage", "wrong_type"])
def test_damaged_entry_is_reported_discarded_and_recomputed(tmp_path, damage):
    g = chain_graph(1)
    first = Executor(cache_dir=tmp_path).run(g)["add1.out"].copy()
    ex = Executor(cache_dir=tmp_path)
    key = output_key(next(n.key for n in ex.run(g).nodes if n.node == "add1"), "out")
    path = ex.disk.path(key)
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "flip":
        b = bytearray(raw)
        b[-10] ^= 0xFF
        path.write_bytes(bytes(b))
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "garbage":
        path.write_bytes(b"not a cache entry at all" * 10)
    elif damage == "wrong_type":
        # A valid entry holding the wrong array: passes the checksum, fails the type check.
        DiskCache(tmp_path).put(key, np.zeros((2, 2, 3), np.float32), BufferSpec("float32", 3, "color"))
    CALLS.clear()
    with pytest.warns(CacheWarning, match="discarded and will be recomputed"):
        r = Executor(cache_dir=tmp_path).run(g)
    assert CALLS == {"add1": 1}  # src was still good; only the damaged node re-ran
    np.testing.assert_array_equal(r["add1.out"], first)
    assert r.cache_events and "add1" in r.cache_events[0]
    # The recomputed entry replaced the damaged one and is trusted next time.
    CALLS.clear()
    Executor(cache_dir=tmp_path).run(g)
    assert CALLS == {}


def test_entry_format(tmp_path):
    dc = DiskCache(tmp_path)
    a = np.arange(6, dtype=np.float32).reshape(2, 3, 1)
    assert dc.put("ab" * 32, a, SPEC)
    raw = dc.path("ab" * 32).read_bytes()
    assert raw.startswith(MAGIC)
    np.testing.assert_array_equal(dc.get("ab" * 32, SPEC), a)
    assert dc.get("cd" * 32, SPEC) is None
    assert not list(tmp_path.rglob("*.partial*"))


def test_interrupted_write_leaves_no_entry(tmp_path, monkeypatch):
    dc = DiskCache(tmp_path)
    import rendergraph.cache as cache_mod

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    # The disk fills up with half of the entry written (entries are not fsynced, so the
    # write itself is where a full disk shows).
    monkeypatch.setattr(cache_mod, "pause_point", boom)
    with pytest.warns(CacheWarning, match="no space left on the device"):
        assert not dc.put("ef" * 32, np.zeros((1, 1, 1), np.float32), SPEC)  # said, not raised
    assert entries(tmp_path) == [] and list(tmp_path.rglob("*")) != []
    assert not list(tmp_path.rglob(".*partial*"))


def test_keys_depend_on_everything_that_matters():
    base = node_key("p", "v1", {"a": 1}, {"x": "k1"}, None)
    assert base == node_key("p", "v1", {"a": 1}, {"x": "k1"}, None)
    variants = [node_key("q", "v1", {"a": 1}, {"x": "k1"}), node_key("p", "v2", {"a": 1}, {"x": "k1"}),
                node_key("p", "v1", {"a": 2}, {"x": "k1"}), node_key("p", "v1", {"a": 1}, {"x": "k2"}),
                node_key("p", "v1", {"a": 1}, {"y": "k1"}), node_key("p", "v1", {"a": 1}, {"x": "k1"}, "t")]
    assert len({base, *variants}) == 7
    assert output_key(base, "a") != output_key(base, "b")


def test_memory_cache_lru_budget():
    mc = MemoryCache(max_bytes=100)
    for i in range(5):
        mc.put(str(i), np.zeros(10, np.float32))  # 40 bytes each
    assert len(mc) == 2 and "4" in mc and "3" in mc and mc.bytes == 80
    mc.put("big", np.zeros(1000, np.float32))
    assert "big" not in mc


def test_atomic_files_get_ordinary_permissions(tmp_path):
    import os

    from rendergraph.atomic import atomic_write

    with atomic_write(tmp_path / "f.bin") as fh:
        fh.write(b"x")
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "f.bin").stat().st_mode & 0o777 == 0o666 & ~umask

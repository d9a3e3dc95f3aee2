"""The process memo: one bounded LRU for derived data, with per-kind statistics."""

from __future__ import annotations

import numpy as np

from rendergraph.memo import ProcessMemo, estimate_nbytes


def test_builds_once_then_hits():
    memo = ProcessMemo(1 << 20)
    calls = []

    def build():
        calls.append(1)
        return np.zeros(10)

    a = memo.get_or_build("bvh", "k", build)
    b = memo.get_or_build("bvh", "k", build)
    assert a is b and len(calls) == 1
    assert memo.stats()["bvh"] == {"hits": 1, "misses": 1, "entries": 1, "bytes": 80}


def test_bounded_by_bytes_least_recently_used_first():
    memo = ProcessMemo(250)
    for k in "abc":
        memo.put("t", k, np.zeros(10))  # 80 bytes each: all three fit
    memo.get("t", "a")  # a is now the most recent
    memo.put("t", "d", np.zeros(10))  # 320 > 250: evict b (least recent)
    assert memo.get("t", "b") is None and memo.get("t", "a") is not None
    assert memo.bytes <= 250
    assert memo.stats()["t"]["entries"] == 3


def test_an_entry_larger_than_the_bound_is_not_kept():
    memo = ProcessMemo(100)
    v = memo.get_or_build("scene", "big", lambda: np.zeros(100))
    assert v.shape == (100,) and len(memo) == 0 and memo.bytes == 0


def test_zero_budget_keeps_nothing_and_shrinking_evicts():
    memo = ProcessMemo(1000)
    memo.put("t", 1, np.zeros(10))
    memo.set_budget(0)
    assert len(memo) == 0 and memo.bytes == 0


def test_estimate_follows_containers_and_dataclasses():
    import dataclasses

    @dataclasses.dataclass
    class Holder:
        a: np.ndarray
        rest: tuple

    h = Holder(np.zeros(4), (np.zeros(2, np.float32), {"x": np.zeros(1)}))
    assert estimate_nbytes(h) == 32 + 8 + 8
    assert estimate_nbytes("abc") == 3 and estimate_nbytes(None) == 0


def test_a_held_value_that_fails_its_check_is_a_miss_and_is_replaced():
    memo = ProcessMemo(1 << 20)
    version = {"file": 1}

    def build():
        return (version["file"], np.zeros(10))

    def valid(entry):
        return entry[0] == version["file"]

    first = memo.get_or_build("scene", "s.json", build, valid=valid)
    assert memo.get_or_build("scene", "s.json", build, valid=valid) is first
    version["file"] = 2  # the file changed since the entry was built
    second = memo.get_or_build("scene", "s.json", build, valid=valid)
    assert second is not first and second[0] == 2
    assert memo.stats()["scene"] == {"hits": 1, "misses": 2, "entries": 1, "bytes": 80}
    assert memo.get_or_build("scene", "s.json", build, valid=valid) is second


def test_memoize_keys_on_the_function_and_its_arguments():
    memo = ProcessMemo(1 << 20)
    calls = []

    @memo.memoize("table")
    def table(n: int, scale: float = 1.0) -> np.ndarray:
        calls.append((n, scale))
        return np.arange(n) * scale

    @memo.memoize("table")
    def other(n: int, scale: float = 1.0) -> np.ndarray:
        return np.zeros(n)

    assert table(3) is table(3) and table(3, scale=2.0) is table(3, scale=2.0)
    assert calls == [(3, 1.0), (3, 2.0)]
    assert other(3).tolist() == [0.0, 0.0, 0.0]  # same arguments, another function: another entry
    assert table.__name__ == "table" and memo.stats()["table"]["entries"] == 3

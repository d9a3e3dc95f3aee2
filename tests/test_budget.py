"""One memory budget for the output cache and the process memo; the memo in the run report."""

from __future__ import annotations

import gc
import weakref
from dataclasses import dataclass

import numpy as np
from toypasses import SCALAR, chain_graph

from rendergraph import Executor, Graph, Output, Pass, param, register_pass
from rendergraph.budget import MemoryBudget
from rendergraph.cache import MemoryCache
from rendergraph.memo import MEMO, ProcessMemo


def test_the_least_recently_used_entry_of_either_store_goes_first():
    budget = MemoryBudget(250)
    cache, memo = MemoryCache(budget=budget), ProcessMemo()
    memo.set_budget(budget)
    memo.put("scene", "s", np.zeros(10))  # 80 bytes, oldest
    cache.put("a", np.zeros(10))
    cache.put("b", np.zeros(10))  # 240 bytes: all fit
    cache.put("c", np.zeros(10))  # 320 > 250: the scene is the least recently used
    assert memo.get("scene", "s") is None and len(cache) == 3
    memo.put("scene", "s", np.zeros(10))
    cache.get("a")  # now b is the oldest of all
    cache.put("d", np.zeros(10))
    assert "b" not in cache and "c" in cache and memo.get("scene", "s") is not None
    assert budget.used == cache.bytes + memo.bytes <= 250


def test_a_memo_on_its_own_budget_is_not_counted_against_another():
    budget = MemoryBudget(100)
    cache, memo = MemoryCache(budget=budget), ProcessMemo(1000)
    memo.put("scene", "s", np.zeros(100))
    cache.put("a", np.zeros(10))
    assert memo.bytes == 800 and len(cache) == 1
    memo.set_budget(budget)  # moving it in evicts at once
    assert budget.used <= 100


def test_an_executor_puts_the_process_memo_on_its_budget():
    ex = Executor(memory_cache_bytes=12345)
    ex.run(chain_graph(1))
    assert MEMO.budget is ex.budget and MEMO.max_bytes == 12345
    assert ex.memory.budget is ex.budget
    assert ex.budget.used == ex.memory.bytes + MEMO.bytes <= 12345


def test_a_dropped_executor_frees_its_cache_although_the_memo_still_uses_its_budget():
    ex = Executor()
    r = ex.run(chain_graph(1))
    out = weakref.ref(r["add1.out"])
    budget = ex.budget
    del ex, r
    gc.collect()
    assert MEMO.budget is budget and out() is None  # the budget holds its stores weakly


def test_a_zero_budget_disables_the_output_cache_but_leaves_the_memo_alone():
    # Cold-run timings and rendergraph.testing.run_node use memory_cache_bytes=0 to re-run
    # every node; they must not discard every loaded scene on the way.
    before = MEMO.budget
    ex = Executor(memory_cache_bytes=0)
    g = Graph.from_json({"version": 1, "nodes": [{"id": "m", "pass": "toy_memo", "params": {"value": 3.5}}],
                         "outputs": ["m.out"]})
    ex.run(g)
    assert len(ex.memory) == 0 and MEMO.budget is before
    assert ex.run(g).report()["memo"]["toy_table"]["hits"] == 1


@register_pass("toy_memo")
class ToyMemo(Pass):
    """Builds its output through the process memo (kind ``toy_table``), as scene loading does."""

    out = Output(SCALAR)
    builds = 0

    @dataclass(frozen=True)
    class Params:
        value: float = param(1.0)

    def run(self):
        def build():
            type(self).builds += 1
            return np.full((4, 4, 1), self.params.value, np.float32)

        table = MEMO.get_or_build("toy_table", ("table", self.params.value), build)
        return {"out": table + np.float32(0)}


def test_the_run_report_counts_memo_hits_and_misses_of_that_run():
    g = Graph.from_json({"version": 1, "nodes": [{"id": "m", "pass": "toy_memo", "params": {"value": 0.25}}],
                         "outputs": ["m.out"]})
    MEMO.clear()  # entries of this kind that other tests left would be counted in "entries"
    builds = ToyMemo.builds
    ex = Executor()
    first = ex.run(g)
    nbytes = 4 * 4 * 4
    assert first.report()["memo"] == {"toy_table": {"hits": 0, "misses": 1, "entries": 1, "bytes": nbytes}}
    second = ex.run(g, force=["m"])  # runs again: the memo serves the table
    assert second.report()["memo"] == {"toy_table": {"hits": 1, "misses": 0, "entries": 1, "bytes": nbytes}}
    assert ToyMemo.builds == builds + 1
    third = ex.run(g)  # served from the output cache: the memo is not asked
    assert third.status("m") == "cached" and third.report()["memo"] == {}

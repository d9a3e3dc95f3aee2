"""One memory budget for the output cache and the process memo; the memo in the run report."""

from __future__ import annotations

import numpy as np

from rendergraph.budget import MemoryBudget
from rendergraph.cache import MemoryCache
from rendergraph.memo import ProcessMemo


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

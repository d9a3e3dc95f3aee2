"""The suite is as large as issue 10 asks: at least 150 hostile cases, across every kind of input."""

from __future__ import annotations

from .tally import tally


def test_at_least_150_cases_across_every_kind_of_input() -> None:
    table = tally()
    assert sum(sum(c.values()) for c in table.values()) >= 150
    for kind in ("meshes", "graph files", "scene files", "EXR dumps (per reader)", "cache entries and directories",
                 "paths", "parameters (range ends)"):
        assert sum(table[kind].values()) >= 10, kind

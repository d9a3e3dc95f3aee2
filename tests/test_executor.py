"""Pruning, scheduling, demanded outputs, buffer release, recompute-only-what-changed."""

from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest
import toypasses
from toypasses import CALLS, chain_graph

from rendergraph import Executor, Graph, compile_graph
from rendergraph.errors import PassExecutionError


def test_runs_and_computes():
    r = Executor().run(chain_graph(2, width=3, height=2))
    ramp = np.arange(6, dtype=np.float32).reshape(2, 3, 1)
    np.testing.assert_array_equal(r["add2.out"], ramp * 3)


def test_pruned_nodes_are_reported_with_reason():
    g = chain_graph(2)
    g.add("unused", "toy_add", {"a": "src.out"})
    r = Executor().run(g)
    assert r.status("unused") == "pruned"
    entry = next(n for n in r.report()["nodes"] if n["node"] == "unused")
    assert "not needed for the requested outputs (add2.out)" in entry["reason"]
    assert "unused" not in CALLS


def test_order_is_deterministic_and_topological():
    def graph(order):
        g = Graph()
        g.add("src", "toy_source")
        for name in order:
            g.add(name, "toy_add", {"a": "src.out"})
        g.add("sink", "toy_add", {"a": f"{order[0]}.out", "b": f"{order[-1]}.out"})
        g.request("sink.out")
        return g

    ids = [[n.id for n in compile_graph(graph(["p", "q", "r"])).order] for _ in range(5)]
    assert all(i == ids[0] for i in ids)
    # ties are broken by declaration order
    assert ids[0] == ["src", "p", "r", "sink"]
    assert [n.id for n in compile_graph(graph(["r", "q", "p"])).order] == ["src", "r", "p", "sink"]


def test_multi_output_pass_learns_what_is_demanded():
    g = Graph()
    g.add("src", "toy_source")
    g.add("split", "toy_split", {"src": "src.out"})
    g.request("split.high")
    r = Executor().run(g)
    assert toypasses.ToySplit.last_demanded == {"high"}
    assert list(r.report()["nodes"][1]["outputs"]) == ["high"]


def test_rerun_after_param_change_recomputes_only_changed_node_and_descendants():
    ex = Executor()
    g = chain_graph(3)
    ex.run(g)
    assert CALLS == {"src": 1, "add1": 1, "add2": 1, "add3": 1}
    r = ex.run(g)  # nothing changed: everything served from the cache
    assert CALLS == {"src": 1, "add1": 1, "add2": 1, "add3": 1}
    assert {n.status for n in r.nodes} == {"cached"}
    g.set_param("add2", "k", 3.0)
    r = ex.run(g)
    assert CALLS == {"src": 1, "add1": 1, "add2": 2, "add3": 2}
    assert r.ran() == ["add2", "add3"]


def test_same_key_for_equal_params_written_differently():
    ex = Executor()
    g = chain_graph(1)
    ex.run(g)
    g.set_param("add1", "k", 1)  # int 1 == default float 1.0: canonicalized, so no re-run
    ex.run(g)
    assert CALLS["add1"] == 1


def test_code_version_change_invalidates(monkeypatch):
    ex = Executor()
    g = chain_graph(1)
    ex.run(g)
    monkeypatch.setattr(toypasses.ToyAdd, "version", "edited")
    ex.run(g)
    assert CALLS["add1"] == 2 and CALLS["src"] == 1


def test_default_code_version_hashes_the_module_source():
    v = toypasses.ToyAdd.code_version()
    assert len(v) == 16 and v == toypasses.ToySource.code_version()  # same module, same version


def test_buffers_are_released_after_last_consumer():
    refs = {}

    class Spy(Executor):
        def _store(self, key, value, spec, *where):
            refs[key] = weakref.ref(value)
            super()._store(key, value, spec, *where)

    ex = Spy(memory_cache_bytes=0)  # no cache: the executor alone holds intermediates
    r = ex.run(chain_graph(3))
    gc.collect()
    alive = sum(ref() is not None for ref in refs.values())
    assert alive == 1  # only the requested output survives
    assert r["add3.out"] is not None


def test_buffers_are_read_only_for_consumers():
    r = Executor().run(chain_graph(1))
    with pytest.raises(ValueError):
        r["add1.out"][0, 0, 0] = 1.0


def test_nan_output_is_refused_with_node_and_port():
    g = Graph()
    g.add("src", "toy_source")
    g.add("bad", "toy_nan", {"src": "src.out"})
    g.request("bad.out")
    with pytest.raises(PassExecutionError, match=r"node 'bad' \(toy_nan\): output 'out' .*1 NaN or Inf"):
        Executor().run(g)


def test_inf_allowed_only_where_spec_says():
    g = Graph()
    g.add("src", "toy_source")
    g.add("c", "toy_color", {"src": "src.out"})
    g.request("c.depth")
    r = Executor().run(g)
    assert np.isinf(r["c.depth"][0, 0, 0])


def test_exception_in_pass_is_wrapped_with_location():
    g = Graph()
    g.add("src", "toy_source")
    g.add("f", "toy_fail", {"src": "src.out"})
    g.request("f.out")
    with pytest.raises(PassExecutionError, match=r"node 'f' \(toy_fail\): the pass raised ZeroDivisionError: boom") as e:
        Executor().run(g)
    assert isinstance(e.value.__cause__, ZeroDivisionError)


def test_outputs_override_and_report_shape():
    r = Executor().run(chain_graph(2, width=5, height=4), outputs=["add1.out"])
    assert r.status("add2") == "pruned"
    rep = r.report()
    assert rep["requested"] == ["add1.out"]
    entry = next(n for n in rep["nodes"] if n["node"] == "add1")
    assert entry["outputs"] == {"out": {"shape": [4, 5, 1], "dtype": "float32"}}
    assert set(entry) >= {"node", "pass", "status", "seconds", "peak_bytes", "outputs"}


def test_peak_bytes_measured_when_asked():
    r = Executor(measure_memory=True).run(chain_graph(1, width=256, height=256))
    src = next(n for n in r.nodes if n.node == "src")
    assert src.peak_bytes >= 256 * 256 * 4


@pytest.mark.parametrize("bad, allow_inf, expected", [
    (np.nan, False, "1 NaN or Inf"), (np.inf, False, "1 NaN or Inf"), (-np.inf, False, "1 NaN or Inf"),
    (np.nan, True, "1 NaN or -inf"), (-np.inf, True, "1 NaN or -inf"), (np.inf, True, None), (0.5, False, None),
])
def test_output_check_finds_every_non_finite_value(bad, allow_inf, expected):
    from rendergraph.buffers import BufferSpec

    spec = BufferSpec("float32", 1, "depth" if allow_inf else "scalar", "view" if allow_inf else "none",
                      allow_inf=allow_inf)
    buf = np.zeros((5, 4, 1), np.float32)
    buf[3, 2, 0] = bad
    why = spec.check_array(buf)
    assert (why is None) if expected is None else (expected in why)

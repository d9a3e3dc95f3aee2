"""The executor's observers: event order, what each observer sees, clean-up when a run fails,
and errors from passes re-raised with their attributes kept."""

from __future__ import annotations

import io
import tracemalloc
from dataclasses import dataclass

import numpy as np
import pytest
from toypasses import SCALAR, chain_graph

from rendergraph import Executor, Graph, Input, Output, Pass, param, register_pass
from rendergraph.errors import BufferTypeError, ParameterError, PassExecutionError
from rendergraph.observers import RunObserver, TerminalProgress, terminal_progress


class Recorder(RunObserver):
    def __init__(self):
        self.events = []

    def on_start(self, plan):
        self.events.append(("start", [n.id for n in plan.order]))

    def on_node_start(self, node):
        self.events.append(("node_start", node.id))

    def on_node_end(self, node, report, values):
        self.events.append(("node_end", node.id, report.status, sorted(values), report.peak_bytes,
                            dict(report.outputs)))

    def on_end(self, result):
        self.events.append(("end", list(result.dumped)))

    def on_abort(self, error):
        self.events.append(("abort", type(error).__name__))


def test_events_come_in_run_order_around_every_scheduled_node():
    g = chain_graph(2)
    g.add("unused", "toy_add", {"a": "src.out"})  # pruned: no events
    rec = Recorder()
    result = Executor().run(g, observers=[rec])
    assert [e[:2] for e in rec.events] == [
        ("start", ["src", "add1", "add2"]),
        ("node_start", "src"), ("node_end", "src"), ("node_start", "add1"), ("node_end", "add1"),
        ("node_start", "add2"), ("node_end", "add2"), ("end", [])]
    ends = [e for e in rec.events if e[0] == "node_end"]
    assert [(e[2], e[3]) for e in ends] == [("ran", ["out"])] * 3
    assert result.status("unused") == "pruned"


def test_a_users_observer_sees_the_report_complete(tmp_path):
    # Built-in observers sit innermost: by a user's on_node_end the outputs are described
    # and the memory peak measured; by on_end the dumps are listed.
    rec = Recorder()
    Executor(measure_memory=True).run(chain_graph(1, width=64, height=64), observers=[rec], dump_dir=tmp_path)
    src_end = next(e for e in rec.events if e[:2] == ("node_end", "src"))
    assert src_end[4] >= 64 * 64 * 4
    assert src_end[5] == {"out": {"shape": [64, 64, 1], "dtype": "float32"}}
    assert rec.events[-1] == ("end", [str(tmp_path / "src.exr"), str(tmp_path / "add1.exr")])


def test_cached_and_skipped_nodes_get_events_too():
    ex = Executor()
    g = chain_graph(2)
    ex.run(g)
    g.set_param("add2", "k", 2.0)
    rec = Recorder()
    ex.run(g, observers=[rec])
    ends = {e[1]: (e[2], e[3]) for e in rec.events if e[0] == "node_end"}
    # add2 reads src and add1 from the cache; they are loaded, so their values are in hand.
    assert ends == {"src": ("cached", ["out"]), "add1": ("cached", ["out"]), "add2": ("ran", ["out"])}


def test_a_failing_run_aborts_the_observers_and_stops_tracing():
    g = Graph()
    g.add("src", "toy_source")
    g.add("f", "toy_fail", {"src": "src.out"})
    g.request("f.out")
    rec = Recorder()
    assert not tracemalloc.is_tracing()
    with pytest.raises(PassExecutionError):
        Executor(measure_memory=True).run(g, observers=[rec])
    assert rec.events[-1] == ("abort", "PassExecutionError")
    assert ("node_start", "f") in rec.events and not any(e[0] == "end" for e in rec.events)
    assert not tracemalloc.is_tracing()


def test_progress_callback_is_still_called_after_each_node():
    calls = []
    Executor().run(chain_graph(2), progress=lambda *a: calls.append(a))
    assert [c[:5] for c in calls] == [(1, 3, "src", "toy_source", "ran"), (2, 3, "add1", "toy_add", "ran"),
                                      (3, 3, "add2", "toy_add", "ran")]
    assert all(c[5] >= 0 for c in calls)


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_terminal_progress_shows_the_node_running_now():
    assert terminal_progress(io.StringIO()) is None  # not a terminal: no progress line
    out = FakeTerminal()
    progress = terminal_progress(out)
    assert isinstance(progress, TerminalProgress)
    Executor().run(chain_graph(1), progress=progress)
    frames = out.getvalue().split("\r\x1b[K")[1:]
    assert frames[0] == "[1/2] src (toy_source) ..."
    assert frames[1].startswith("[1/2] src (toy_source) ran ") and frames[1].endswith(" ms")
    assert frames[2] == "[2/2] add1 (toy_add) ..."
    assert frames[3].startswith("[2/2] add1 (toy_add) ran ") and frames[3].endswith(" ms")
    assert frames[4] == ""  # erased at the end (tests/test_progress.py has the details)


def test_terminal_progress_ends_its_line_when_the_run_fails():
    g = Graph()
    g.add("src", "toy_source")
    g.add("f", "toy_fail", {"src": "src.out"})
    g.request("f.out")
    out = FakeTerminal()
    with pytest.raises(PassExecutionError):
        Executor().run(g, progress=terminal_progress(out))
    assert out.getvalue().endswith("[2/2] f (toy_fail) ...\n")


@register_pass("toy_raises_typed")
class RaisesTyped(Pass):
    """Raises a RenderGraphError carrying attributes, from cache_token() or run()."""

    src = Input(SCALAR)
    out = Output(SCALAR)

    @dataclass(frozen=True)
    class Params:
        where: str = param("run", choices=("run", "token"))

    def cache_token(self):
        if self.params.where == "token":
            raise BufferTypeError("the recorded buffer has the wrong type", expected=SCALAR, got="float16x1")

    def run(self, src):
        raise ParameterError("k is too large for this input", param="k", hint="use k <= 2", expected=2, got=7)


@pytest.mark.parametrize("where", ["run", "token"])
def test_errors_from_a_pass_keep_their_attributes_with_the_node_added(where):
    g = Graph(source="g.json")
    g.add("src", "toy_source")
    g.add("t", "toy_raises_typed", {"src": "src.out"}, where=where)
    g.request("t.out")
    with pytest.raises((ParameterError, BufferTypeError)) as info:
        Executor().run(g)
    err = info.value
    assert (err.node, err.extra["pass_name"]) == ("t", "toy_raises_typed")
    assert str(err).startswith("node 't' (toy_raises_typed): ")  # placed once, not prefixed twice
    assert str(err).count("node 't'") == 1
    if where == "run":
        assert type(err) is ParameterError and (err.expected, err.got, err.param) == (2, 7, "k")
        assert str(err).endswith("k is too large for this input; use k <= 2")
    else:
        assert type(err) is BufferTypeError and err.expected == SCALAR and err.got == "float16x1"
    assert err.__cause__ is not None and err.__cause__.node is None  # the original, chained


def test_buffers_given_to_observers_are_read_only():
    class Editor(RunObserver):
        def on_node_end(self, node, report, values):
            for v in values.values():
                with pytest.raises(ValueError):
                    v[0, 0, 0] = np.float32(1)

    Executor().run(chain_graph(1), observers=[Editor()])

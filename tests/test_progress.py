"""Progress: the time-left estimate, the one-line terminal display, passes reporting their
progress through the executor, and the ray tracers reporting theirs per chunk.

The display is tested on a fake terminal (a ``StringIO`` whose ``isatty()`` is true) with a
fake clock, so every frame is known exactly; one test runs the background tick for real.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass

import numpy as np
import pytest
from toypasses import SCALAR

from rendergraph import Executor, Graph, Input, Output, Pass, param, register_pass
from rendergraph.errors import PassExecutionError
from rendergraph.observers import RunObserver, TerminalProgress, terminal_progress
from rendergraph.progress import CLEAR, Eta, StatusLine, Steps, format_seconds, status_line


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True

    def frames(self) -> list[str]:
        """Each draw's text: what follows every ``\\r\\x1b[K``."""
        return self.getvalue().split(CLEAR)[1:]


class Clock:
    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def line_on(term: FakeTerminal, clock: Clock, **kw) -> StatusLine:
    return StatusLine(term, clock=clock, tick=None, width=kw.pop("width", 200), min_interval=kw.pop("min_interval", 0.0),
                      **kw)


# -- the estimate -------------------------------------------------------------------------------


def test_format_seconds():
    assert [format_seconds(s) for s in (0.04, 9.94, 12.4, 59.4, 61, 3599, 3600 + 600, -1)] == [
        "0.0 s", "9.9 s", "12 s", "59 s", "1 min 01 s", "59 min 59 s", "1 h 10 min", "0.0 s"]


def test_eta_of_a_steady_job_is_exact_and_counts_down():
    # Rule: at a constant rate the raw estimate elapsed * (1 - f) / f is the truth, and each
    # new one equals the prediction, so smoothing leaves it exact.
    eta = Eta(0.0, min_elapsed=0.0)
    for t in (1.0, 2.0, 3.0):
        eta.update(t / 10, t)
        assert eta.remaining(t) == pytest.approx(10 - t)
    assert eta.remaining(4.5) == pytest.approx(5.5)  # between updates it counts down with the clock
    assert eta.remaining(20.0) == 0.0  # never negative


def test_eta_moves_by_alpha_of_a_surprise():
    # Rule: a chunk that says the job is slower than predicted moves the estimate by alpha
    # of the difference only.
    eta = Eta(0.0, alpha=0.25, min_elapsed=0.0)
    eta.update(0.5, 1.0)  # raw 1.0 s left
    eta.update(0.5, 3.0)  # no progress for 2 s: raw 3.0, predicted 0.0
    assert eta.remaining(3.0) == pytest.approx(0.25 * 3.0)


def test_eta_says_nothing_before_progress_or_too_early():
    eta = Eta(0.0, min_elapsed=1.0)
    assert eta.remaining(5.0) is None  # no fraction yet
    eta.update(0.0, 2.0)
    eta.update(float("nan"), 2.0)
    assert eta.remaining(5.0) is None
    early = Eta(0.0, min_elapsed=1.0)
    early.update(0.5, 0.5)
    assert early.remaining(0.5) is None and early.remaining(1.0) == pytest.approx(0.0)
    done = Eta(0.0, min_elapsed=0.0)
    done.update(1.0, 2.0)
    assert done.remaining(2.0) == 0.0
    with pytest.raises(ValueError):
        Eta(0.0, alpha=0.0)


# -- the line ----------------------------------------------------------------------------------


def test_a_line_draws_its_segments_with_percentage_elapsed_time_and_time_left():
    term, clock = FakeTerminal(), Clock()
    line = line_on(term, clock)
    outer = line.push("sweep 1/2", show_elapsed=False, show_fraction=False)
    inner = line.push("[2/3] ao (raytraced_ao)")
    assert term.frames()[-1] == "sweep 1/2 | [2/3] ao (raytraced_ao) ..."
    clock.t += 2.0
    inner.update(fraction=0.25)
    # The outer segment knows no fraction yet: the time left is the node's.
    assert term.frames()[-1] == "sweep 1/2 | [2/3] ao (raytraced_ao) 25% 2.0 s | about 6.0 s left"
    outer.update(fraction=0.5)
    # Now the outer segment's estimate covers more: it is the one shown.
    assert term.frames()[-1] == "sweep 1/2 | [2/3] ao (raytraced_ao) 25% 2.0 s | about 2.0 s left"
    n = len(term.frames())
    line.draw()
    assert len(term.frames()) == n  # unchanged text is not written again


def test_redraws_are_throttled_unless_forced():
    term, clock = FakeTerminal(), Clock()
    line = line_on(term, clock, min_interval=0.1)
    seg = line.push("node")
    for k in range(1, 100):  # a pass reporting a thousand times a second
        clock.t += 0.001
        seg.update(fraction=k / 100)
    assert len(term.frames()) == 1
    clock.t += 0.1
    seg.update(fraction=1.0)
    seg.update(label="node ran", force=True)
    assert [f.split(" ")[:2] for f in term.frames()] == [["node", "..."], ["node", "100%"], ["node", "ran"]]


def test_the_text_is_cut_to_the_terminal_width():
    term = FakeTerminal()
    line = line_on(term, Clock(), width=20)
    line.push("a-node-with-a-very-long-name (some_pass)")
    assert term.frames()[-1] == "a-node-with-a-ve..." and len(term.frames()[-1]) == 19


def test_log_prints_a_permanent_line_above_and_close_erases_or_ends_the_line():
    term, clock = FakeTerminal(), Clock()
    line = line_on(term, clock)
    line.push("working")
    line.log("ao.samples=4: 12 ms")
    assert term.getvalue().endswith(CLEAR + "ao.samples=4: 12 ms\n" + CLEAR + "working ...")
    line.close()
    assert term.getvalue().endswith("working ..." + CLEAR)  # erased: the terminal is as it was
    term2 = FakeTerminal()
    with pytest.raises(RuntimeError):
        with line_on(term2, clock) as line2:
            line2.push("step 3")
            raise RuntimeError
    assert term2.getvalue().endswith(CLEAR + "step 3 ...\n")  # kept, so the error reads below it


def test_messages_written_while_the_line_is_open_go_above_it():
    term = FakeTerminal()
    line = line_on(term, Clock())
    line.push("[1/2] scene (scene)")
    print("rendergraph: warning: objects[0]: mesh has no normals", file=line.messages)
    assert term.getvalue().endswith(CLEAR + "rendergraph: warning: objects[0]: mesh has no normals\n"
                                    + CLEAR + "[1/2] scene (scene) ...")
    assert line.messages.isatty()


def test_nothing_is_drawn_when_the_stream_is_not_a_terminal():
    piped = io.StringIO()
    assert status_line(piped) is None and terminal_progress(piped) is None
    Executor().run(chain(), progress=terminal_progress(piped))
    assert piped.getvalue() == ""


# -- passes report progress; the executor forwards it ------------------------------------------


@register_pass("toy_chunks")
class ChunkedPass(Pass):
    """Copies its input in ``chunks`` steps, reporting each; ``fail_at`` raises at that chunk."""

    src = Input(SCALAR)
    out = Output(SCALAR)

    @dataclass(frozen=True)
    class Params:
        chunks: int = param(4, range=(0, 100))
        fail_at: int = param(-1, range=(-1, 100))
        sleep: float = param(0.0, range=(0.0, 2.0))

    def run(self, src):
        p = self.params
        if p.chunks == 0:
            self.report_progress(0, 0)
        for k in range(1, p.chunks + 1):
            time.sleep(p.sleep / max(1, p.chunks))
            if k == p.fail_at:
                raise RuntimeError(f"chunk {k} failed")
            self.report_progress(k, p.chunks)
        return {"out": src.copy()}


def chain(**params) -> Graph:
    g = Graph()
    g.add("src", "toy_source")
    g.add("work", "toy_chunks", {"src": "src.out"}, **params)
    g.request("work.out")
    return g


class Recorder(RunObserver):
    def __init__(self):
        self.events = []

    def on_node_start(self, node):
        self.events.append(("start", node.id))

    def on_node_progress(self, node, fraction):
        self.events.append(("progress", node.id, fraction))

    def on_node_end(self, node, report, values):
        self.events.append(("end", node.id, report.status))


def test_a_pass_reports_its_progress_to_observers_between_start_and_end():
    rec = Recorder()
    ex = Executor()
    ex.run(chain(chunks=4), observers=[rec])
    assert rec.events == [("start", "src"), ("end", "src", "ran"), ("start", "work"),
                          ("progress", "work", 0.25), ("progress", "work", 0.5), ("progress", "work", 0.75),
                          ("progress", "work", 1.0), ("end", "work", "ran")]
    rec.events.clear()
    ex.run(chain(chunks=4), observers=[rec])  # served from the cache: nothing runs, nothing reports
    assert [e[0] for e in rec.events] == ["start", "end", "start", "end"]


def test_nothing_to_do_is_done_and_outside_a_run_reporting_is_a_no_op():
    rec = Recorder()
    Executor().run(chain(chunks=0), observers=[rec])
    assert ("progress", "work", 1.0) in rec.events
    alone = ChunkedPass(ChunkedPass.Params(chunks=3))
    np.testing.assert_array_equal(alone.run(np.ones((1, 1, 1), np.float32))["out"], 1.0)


def test_fractions_are_clamped_to_0_1():
    seen = []
    p = ChunkedPass()
    p._progress_sink = seen.append
    for done, total in ((-1, 4), (5, 4), (2, 4), (1, 0)):
        p.report_progress(done, total)
    assert seen == [0.0, 1.0, 0.5, 1.0]


def test_terminal_progress_shows_the_node_its_fraction_and_ends_clean():
    term, clock = FakeTerminal(), Clock()
    progress = TerminalProgress(term, clock=clock, tick=None, min_interval=0.0, width=200)
    Executor().run(chain(chunks=2), progress=progress)
    frames = term.frames()
    assert frames[0] == "[1/2] src (toy_source) ..."
    assert frames[1].startswith("[1/2] src (toy_source) ran ") and frames[1].endswith(" ms")
    assert frames[2:5] == ["[2/2] work (toy_chunks) ...", "[2/2] work (toy_chunks) 50% ...",
                           "[2/2] work (toy_chunks) 100% ..."]
    assert frames[5].startswith("[2/2] work (toy_chunks) ran ")
    assert frames[6] == ""  # the run is over: the line is erased, the summary prints on a clean line
    assert term.getvalue().endswith(CLEAR) and "\n" not in term.getvalue()


def test_terminal_progress_ends_its_line_when_a_node_fails():
    term = FakeTerminal()
    with pytest.raises(PassExecutionError, match="chunk 2 failed"):
        Executor().run(chain(chunks=3, fail_at=2), progress=TerminalProgress(term, tick=None, min_interval=0.0))
    assert term.getvalue().endswith(CLEAR + "[2/2] work (toy_chunks) 33% ...\n")


def test_the_elapsed_time_moves_while_a_pass_computes():
    # The background tick redraws the line (real threads, real clock: a 0.8 s node).
    term = FakeTerminal()
    progress = TerminalProgress(term, tick=0.02, width=200)
    Executor().run(chain(chunks=1, sleep=0.8), progress=progress)
    during = [f for f in term.frames() if f.startswith("[2/2] work (toy_chunks)") and f.endswith(" s")
              and "ran" not in f]
    assert during, term.frames()
    assert all(0.5 <= float(f.split()[-2]) < 5 for f in during)
    assert progress.line._ticker is None  # stopped with the run


def test_one_observer_serves_run_after_run():
    term = FakeTerminal()
    progress = TerminalProgress(term, tick=None, min_interval=0.0)
    ex = Executor()
    ex.run(chain(chunks=1), progress=progress)
    first = term.getvalue()
    ex.run(chain(chunks=2), progress=progress)
    second = term.getvalue()[len(first):]
    assert second.startswith(CLEAR + "[1/2] src (toy_source) ...") and second.endswith(CLEAR)


# -- steps of a longer job -----------------------------------------------------------------------


def test_steps_draw_the_job_around_each_run_and_log_each_step():
    term, clock = FakeTerminal(), Clock()
    line = line_on(term, clock)
    steps = Steps(line, total=2, name="sweep")
    ex = Executor()
    for k in range(2):
        steps.start(f"work.chunks={k + 1}")
        clock.t += 1.0
        ex.run(chain(chunks=k + 1), progress=TerminalProgress(line=line))
        steps.end(f"work.chunks={k + 1}: done")
    steps.close()
    line.close()
    frames = term.frames()
    assert "sweep 1/2 work.chunks=1 | [2/2] work (toy_chunks) 100% ..." in frames
    assert any(f.startswith("sweep 2/2 work.chunks=2 | [1/2] src (toy_source)") for f in frames)
    assert "work.chunks=1: done\n" in frames and "work.chunks=2: done\n" in frames
    # Half the job took 1 s: about 1 s left is shown in the second step.
    assert any(f.startswith("sweep 2/2 work.chunks=2") and f.endswith("| about 1.0 s left") for f in frames)
    assert term.getvalue().endswith(CLEAR)


def test_steps_without_a_terminal_only_log():
    logged = []
    steps = Steps(None, total=2, name="frame", log=logged.append)
    steps.start("frame 1")
    steps.advance(0.5)
    steps.end("frame 1: wrote f1.png")
    steps.close()
    assert logged == ["frame 1: wrote f1.png"]


# -- the ray tracers report per chunk ----------------------------------------------------------


def _teapot_buffers(w=40, h=32):
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.scene import builtin_scene

    s = builtin_scene("teapot", resolution=3).with_resolution(w, h)
    return s, render_gbuffer(s, outputs=("position", "normal", "depth", "mask"))


def test_raytraced_ao_reports_each_chunk_and_chunking_changes_nothing(monkeypatch):
    import rendergraph.render.raytraced_ao as rtao

    s, g = _teapot_buffers()
    args = (g["position"], g["normal"], s.camera.view_matrix(), s.geometry())
    whole = rtao.raytraced_ao(*args, samples=8, depth=g["depth"])
    monkeypatch.setattr(rtao, "_RAYS_PER_CHUNK", 8 * 100)  # 100 pixels a chunk
    calls = []
    chunked = rtao.raytraced_ao(*args, samples=8, depth=g["depth"], progress=lambda d, t: calls.append((d, t)))
    covered = int(np.isfinite(g["depth"]).sum())
    assert covered > 300
    assert [d for d, _ in calls] == [min(covered, k) for k in range(100, covered + 100, 100)]
    assert {t for _, t in calls} == {covered}
    np.testing.assert_array_equal(chunked, whole)


def test_raytraced_shadow_reports_each_chunk_and_chunking_changes_nothing(monkeypatch):
    import rendergraph.render.raytraced_shadow as rts

    s, g = _teapot_buffers()
    whole = rts.raytraced_visibility(s, g["position"], g["normal"], 0, mask=g["mask"])
    monkeypatch.setattr(rts, "RAYS_PER_CHUNK", 64)
    calls = []
    chunked = rts.raytraced_visibility(s, g["position"], g["normal"], 0, mask=g["mask"],
                                       progress=lambda d, t: calls.append((d, t)))
    total = calls[-1][1]
    assert len(calls) == -(-total // 64) > 3 and calls[-1][0] == total
    assert all(b[0] - a[0] == 64 for a, b in zip(calls, calls[1:-1]))
    np.testing.assert_array_equal(chunked, whole)


@pytest.mark.parametrize("pass_name", ["raytraced_ao", "raytraced_shadow"])
def test_the_ray_traced_passes_report_through_the_executor(pass_name, monkeypatch):
    import rendergraph.render.raytraced_ao as rtao
    import rendergraph.render.raytraced_shadow as rts

    monkeypatch.setattr(rtao, "_RAYS_PER_CHUNK", 16 * 64)
    monkeypatch.setattr(rts, "RAYS_PER_CHUNK", 64)
    g = Graph()
    g.add("scene", "scene", path="builtin:teapot", width=24, height=20)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.add("rt", pass_name, {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal"},
          **({"samples": 16} if pass_name == "raytraced_ao" else {}))
    g.request(f"rt.{'ao' if pass_name == 'raytraced_ao' else 'visibility'}")
    rec = Recorder()
    Executor().run(g, observers=[rec])
    fractions = [e[2] for e in rec.events if e[0] == "progress"]
    assert len(fractions) >= 2 and fractions == sorted(fractions) and fractions[-1] == 1.0
    assert all(e[1] == "rt" for e in rec.events if e[0] == "progress")


def test_eta_leaves_out_the_time_before_the_first_report():
    # Rule: a job that spends 4 s setting up (a BVH), then does 10% a second.  One report
    # cannot tell setup from work (the average since the start: 45 s left at 10%); from the
    # second on, the rate since the first report leaves the setup out (8 s left at 20%).
    eta = Eta(0.0, alpha=1.0, min_elapsed=0.0)
    eta.update(0.1, 5.0)
    assert eta.remaining(5.0) == pytest.approx(45.0)  # one report: the average since the start
    eta.update(0.2, 6.0)
    assert eta.remaining(6.0) == pytest.approx(8.0)
    eta.update(1.0, 14.0)
    assert eta.remaining(14.0) == 0.0  # done: nothing left, whatever the smoothing


@register_pass("toy_warns_midway")
class WarnsMidway(Pass):
    """Reports half its work, then warns, then finishes."""

    src = Input(SCALAR)
    out = Output(SCALAR)

    def run(self, src):
        import warnings

        from rendergraph.warn import RenderGraphWarning

        self.report_progress(1, 2)
        warnings.warn("toy: something was repaired", RenderGraphWarning)
        self.report_progress(2, 2)
        return {"out": src.copy()}


def test_the_cli_prints_a_warning_above_the_progress_line_not_into_it(tmp_path, monkeypatch):
    import sys

    from rendergraph.cli.main import main

    g = Graph()
    g.add("src", "toy_source")
    g.add("w", "toy_warns_midway", {"src": "src.out"})
    g.request("w.out")
    g.save(tmp_path / "g.json")
    term = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", term)
    assert main(["run", str(tmp_path / "g.json")]) == 0
    out = term.getvalue()
    # The warning has a line of its own, and the status line is drawn again below it.
    assert CLEAR + "rendergraph: warning: toy: something was repaired\n" + CLEAR + "[2/2] w (toy_warns_midway)" in out
    assert out.count("something was repaired") == 1
    last = out.split(CLEAR)[-1]  # after the line was erased: the summary, on a line of its own
    assert last.startswith(f"{tmp_path / 'g.json'}: 2 ran in ") and last.count("\n") == 1

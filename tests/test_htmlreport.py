"""The HTML run report: `rendergraph run --report run.html` and rendergraph.htmlreport."""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass
from html.parser import HTMLParser

import numpy as np
import pytest
from scenes import wall_scene
from toypasses import SCALAR, chain_graph

from rendergraph import Executor, Graph, Input, Output, Pass, param, register_pass
from rendergraph.cli.main import main
from rendergraph.htmlreport import HtmlReport, write_html_report
from rendergraph.registry import unregister_pass


class Page(HTMLParser):
    """The tags of a page, and every URL it would fetch."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def find(self, tag, **attrs):
        return [a for t, a in self.tags if t == tag and all(a.get(k) == v for k, v in attrs.items())]

    def fetched(self):
        urls = []
        for _, a in self.tags:
            for key in ("src", "href"):
                if key in a and not a[key].startswith(("data:", "#")):
                    urls.append(a[key])
        return urls


@pytest.fixture
def graph_file(tmp_path):
    path = tmp_path / "chain.json"
    g = chain_graph(2, width=4, height=3)
    g.add("extra", "toy_add", {"a": "src.out"})  # pruned
    g.save(path)
    return path


def test_cli_writes_a_self_contained_page(graph_file, tmp_path, capsys):
    out = tmp_path / "run.html"
    assert main(["run", str(graph_file), "-q", "--report", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    page = Page(text)
    assert page.fetched() == []  # nothing from the network, nothing from disk
    assert "<script" not in text and "@import" not in text and re.findall(r"url\((?!#)", text) == []
    assert len(page.find("svg")) == 1
    imgs = page.find("img", **{"class": "thumb"})
    assert len(imgs) == 3 and all(i["src"].startswith("data:image/png;base64,") for i in imgs)
    cards = [a["data-output"] for a in page.find("div", **{"class": "card"})]
    assert cards == ["src.out", "add1.out", "add2.out"]
    # statuses in the picture and the table, the pruned node's reason
    assert re.findall(r'data-node="(\w+)" data-status="(\w+)"', text) == [
        ("src", "ran"), ("add1", "ran"), ("add2", "ran"), ("extra", "pruned")]
    assert "not needed for the requested outputs (add2.out)" in text
    # statistics of add2.out = 3 * ramp(0..11): min 0, max 33, mean 16.5
    card = text[text.index('data-output="add2.out"'):]
    cells = re.findall(r"<td class=num>([^<]*)</td>", card[:card.index("</table>")])
    assert cells[:5] == ["0", "33", "16.5", "0", "0"]
    assert "No warnings." in text
    assert list(tmp_path.glob("*.tmp*")) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["chain.json",
                                                                                                "run.html"]


def test_cli_json_report_still_json(graph_file, tmp_path):
    out = tmp_path / "run.json"
    assert main(["run", str(graph_file), "-q", "--report", str(out)]) == 0
    assert json.loads(out.read_text())["name"] == "chain"


def test_cli_refuses_an_unknown_report_suffix_before_running(graph_file, tmp_path, capsys):
    import toypasses

    assert main(["run", str(graph_file), "-q", "--report", str(tmp_path / "run.txt")]) == 2
    err = capsys.readouterr().err
    assert "--report" in err and "FILE.json" in err and "FILE.html" in err and "Traceback" not in err
    assert toypasses.CALLS == {}  # refused before anything ran
    assert not (tmp_path / "run.txt").exists()


@register_pass("toy_warns")
class ToyWarns(Pass):
    """Warns, then passes its input through."""

    src = Input(SCALAR)
    out = Output(SCALAR)

    @dataclass(frozen=True)
    class Params:
        text: str = param("careful")

    def run(self, src):
        warnings.warn(f"toy warning: {self.params.text}", UserWarning, stacklevel=1)
        return {"out": src}


@pytest.fixture(scope="module", autouse=True)
def _unregister_toy_warns():
    yield
    unregister_pass("toy_warns")


def test_report_lists_the_warnings_of_the_run_and_still_shows_them(tmp_path):
    g = chain_graph(1, width=3, height=2)
    g.add("w", "toy_warns", {"src": "add1.out"}, text="<dim> light")
    g.outputs = []
    g.request("w.out")
    report = HtmlReport()
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        before = warnings.showwarning
        Executor().run(g, observers=[report])
        assert warnings.showwarning is before  # the run's hook is gone
    assert [str(w.message) for w in seen] == ["toy warning: <dim> light"]  # passed on as usual
    assert [(w.category, w.message) for w in report.warnings] == [("UserWarning", "toy warning: <dim> light")]
    page = report.write(tmp_path / "r.html").read_text()
    assert "toy warning: &lt;dim&gt; light" in page  # escaped


def test_report_loads_cached_outputs_to_show_them(tmp_path):
    g = chain_graph(2, width=4, height=3)
    ex = Executor()
    ex.run(g)
    report = HtmlReport()
    r = ex.run(g, observers=[report])
    assert [n.status for n in r.nodes] == ["cached", "cached", "cached"]
    assert [len(report.outputs[n]) for n in ("src", "add1", "add2")] == [1, 1, 1]
    assert report.outputs["src"][0].stats[0].max == 11.0


def test_report_shows_the_scene(tmp_path):
    g = Graph("gb")
    g.add("scene", "scene")
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.request("gb.object_id", "gb.depth")
    report = HtmlReport()
    r = Executor(measure_memory=True).run(g, scene=wall_scene(8, 6), observers=[report])
    page = report.write(tmp_path / "r.html").read_text()
    section = page[page.index('<div id="scene">'):]
    assert "camera</th>" in section and "position (0, 0, 0), target (0, 0, -1)" in section and "8x6" in section
    assert section.count("<th>light</th>") == 2 and "directional" in section
    assert "wall: 4 vertices, 2 triangles" in section
    ids = next(o for o in report.outputs["gb"] if o.port == "object_id")
    assert ids.nearest and ids.stats[0].min == 0 and ids.stats[0].max == 0
    depth = next(o for o in report.outputs["gb"] if o.port == "depth")
    assert depth.stats[0].name == "depth.Z" and depth.stats[0].posinf == 0
    assert "peak memory" in page and r.nodes[1].peak_bytes > 0


def test_report_needs_a_finished_run(tmp_path):
    with pytest.raises(RuntimeError, match="has not finished"):
        HtmlReport().html()
    g = chain_graph(1, width=2, height=2)
    r = Executor().run(g)
    # Without the observer: the result's own small previews, no statistics.
    page = write_html_report(r, tmp_path / "plain.html").read_text()
    assert page.count('class="thumb"') == 2 and "<th class=num>min" not in page
    assert "float32x1 scalar/none, 2x2x1 float32" in page
    other = HtmlReport()
    Executor().run(g, observers=[other])
    with pytest.raises(ValueError, match="another run"):
        write_html_report(r, tmp_path / "x.html", other)


def test_report_of_an_aborted_run_stops_recording_warnings():
    g = Graph("f")
    g.add("src", "toy_source")
    g.add("bad", "toy_fail", {"src": "src.out"})
    g.request("bad.out")
    before = warnings.showwarning
    report = HtmlReport()
    with pytest.raises(Exception, match="boom"):
        Executor().run(g, observers=[report])
    assert warnings.showwarning is before
    assert report.result is None


def test_nan_free_pictures_of_every_output_dtype(tmp_path):
    g = Graph("types")
    src = g.add("src", "toy_source", width=5, height=4)
    col = g.add("col", "toy_color", {"src": src.out})
    g.request(col.normal, col.depth, col.half)
    report = HtmlReport(thumbnail_side=2)
    with np.errstate(all="raise"):
        Executor().run(g, observers=[report])
    by_port = {o.port: o for o in report.outputs["col"]}
    assert by_port["depth"].stats[0].posinf == 1
    assert max(by_port["normal"].image.shape[:2]) <= 2 and by_port["half"].image.dtype == np.uint8

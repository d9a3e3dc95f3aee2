"""What the notebook display and the HTML report cost a run, printed as JSON lines.

    python benchmarks/display_cost.py

* ``thumbnail``: the 128 px preview the run report keeps of every output of every run
  (:func:`rendergraph.preview.thumbnail`), per buffer, at two sizes: a stride, so the cost
  does not grow with the buffer.
* ``layered_svg``: the built-in layout and SVG of each shipped graph.
* ``html_report``: the extra time of ``--report run.html`` over no report on the deferred
  graph at 256x256 with warm caches off (every node runs), and the page's size.
"""

from __future__ import annotations

import json
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    from rendergraph import Executor, Graph
    from rendergraph.buffers import DEPTH, NORMAL_VIEW
    from rendergraph.drawing import graph_drawing, layered_svg
    from rendergraph.htmlreport import HtmlReport
    from rendergraph.preview import thumbnail

    rng = np.random.default_rng(0)
    for side in (512, 2048):
        for name, channels, spec in (("normal", 3, NORMAL_VIEW), ("depth", 1, DEPTH)):
            a = rng.random((side, side, channels)).astype(np.float32)
            t = min(timeit.repeat(lambda: thumbnail(a, spec), number=20, repeat=3)) / 20
            print(json.dumps({"thumbnail": name, "size": side, "ms": round(t * 1e3, 3)}))
    for path in sorted((ROOT / "graphs").glob("*.json")):
        g = Graph.load(path)
        t = min(timeit.repeat(lambda: layered_svg(graph_drawing(g)), number=5, repeat=3)) / 5
        print(json.dumps({"layered_svg": path.name, "nodes": len(g.nodes), "ms": round(t * 1e3, 2)}))
    g = Graph.load(ROOT / "graphs" / "deferred.json")
    sets = ["scene.width=256", "scene.height=256"]
    Executor().run(g, overrides=sets)  # compile the kernels and load the scene once
    plain = []
    report = []
    for _ in range(3):
        t = time.perf_counter()
        Executor(memory_cache_bytes=0).run(g, overrides=sets)
        plain.append(time.perf_counter() - t)
        t = time.perf_counter()
        rep = HtmlReport()
        Executor(memory_cache_bytes=0).run(g, overrides=sets, observers=[rep])
        with tempfile.TemporaryDirectory() as tmp:
            size = rep.write(Path(tmp) / "run.html").stat().st_size
        report.append(time.perf_counter() - t)
    print(json.dumps({"html_report": "deferred 256x256", "run_s": round(min(plain), 3),
                      "run_with_report_s": round(min(report), 3), "page_kb": round(size / 1024, 1)}))


if __name__ == "__main__":
    main()

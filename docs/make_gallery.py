"""Render every graph in graphs/ to a small PNG and write docs/gallery.md beside them.

    python docs/make_gallery.py [--size 256]

Each image is the graph's first requested output, rendered with `--set scene.width/height`
at SIZE (graphs whose scene node has another id are rendered at their own size). Nothing in
docs/gallery/ is drawn by hand.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    args = ap.parse_args()
    from rendergraph import Executor, Graph
    from rendergraph.cli.output import save_output

    out_dir = ROOT / "docs" / "gallery"
    out_dir.mkdir(exist_ok=True)
    lines = ["# Gallery", "",
             "Every graph in `graphs/`, rendered by `python docs/make_gallery.py` "
             f"(at {args.size}x{args.size}; the graphs' own default is 512x512). Click a graph to see its file.", ""]
    for path in sorted((ROOT / "graphs").glob("*.json")):
        g = Graph.load(path)
        sets = []
        for node in g.nodes.values():
            if node.pass_name == "scene":
                sets += [f"{node.id}.width={args.size}", f"{node.id}.height={args.size}"]
        t = time.perf_counter()
        r = Executor().run(g, overrides=sets)
        ms = (time.perf_counter() - t) * 1e3
        ref = r.plan.requested[0]
        spec = r.plan.node(ref.node).output_specs[ref.port]
        png = out_dir / f"{path.stem}.png"
        save_output(r[str(ref)], spec, png)
        passes = " -> ".join(dict.fromkeys(n.pass_name for n in g.nodes.values()))
        lines += [f"## [{path.name}](../graphs/{path.name})", "", g.description or "", "",
                  f"![{path.stem}](gallery/{png.name})", "",
                  f"Passes: {passes}. Output `{ref}`; {len(r.ran())} nodes ran in {ms:.0f} ms (cold, this machine).",
                  ""]
        print(json.dumps({"graph": path.name, "ms": round(ms, 1), "png": str(png.relative_to(ROOT)),
                          "kb": round(png.stat().st_size / 1024, 1)}))
    (ROOT / "docs" / "gallery.md").write_text("\n".join(lines))


if __name__ == "__main__":
    main()

"""Render every shipped graph to a small PNG, and a model through every look, and write docs/gallery.md.

    python docs/make_gallery.py [--size 256]

Each graph's image is its first requested output, rendered with `--set scene.width/height`
at SIZE (graphs whose scene node has another id are rendered at their own size). The model
section is `rendergraph render torus.glb --look NAME --size SIZE` for every look whose output
is a picture, on a torus made with trimesh (`trimesh.creation.torus(1.0, 0.35)`, the README's).
Nothing in docs/gallery/ is drawn by hand.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    args = ap.parse_args()
    import trimesh

    from rendergraph import Executor, Graph
    from rendergraph.cli.output import save_output
    from rendergraph.looks import looks
    from rendergraph.scene.stage import stage_model

    out_dir = ROOT / "docs" / "gallery"
    out_dir.mkdir(exist_ok=True)
    items = looks()
    lines = ["# Gallery", "",
             "Every shipped graph (a *look*), installed with the package in `rendergraph/looks/` and named "
             "`builtin:NAME` from anywhere (`rendergraph run builtin:NAME`, `rendergraph render MODEL --look NAME`; "
             "`rendergraph looks` prints this list). Rendered by `python docs/make_gallery.py` "
             f"(at {args.size}x{args.size}; the graphs' own default is 512x512).", "",
             "| look | what it is | picture |", "| --- | --- | --- |"]
    for look in items:
        lines.append(f"| [`builtin:{look.name}`](#{look.name}) | {look.summary.replace('|', '/')} | "
                     f"[gallery/{look.name}.png](gallery/{look.name}.png) |")
    lines += ["", "## A model through each look", "",
              "`rendergraph render torus.glb --look NAME` on the README's torus "
              "(`trimesh.creation.torus(1.0, 0.35)`): staged as `docs/scenes.md` says (framed to 80% of the frame, "
              "the default rig, a ground that catches the shadow).", ""]
    with tempfile.TemporaryDirectory() as tmp:
        model = Path(tmp) / "torus.glb"
        model.write_bytes(trimesh.creation.torus(1.0, 0.35).export(file_type="glb"))
        staged = stage_model(model, size=(args.size, args.size))
        row_names, row_images = [], []
        ex = Executor()
        for look in items:
            g = Graph.load(f"builtin:{look.name}")
            if [str(o) for o in g.outputs[:1]] != ["tm.image"]:
                continue  # measurement graphs: their output is AO or visibility, shown below
            r = ex.run(g, scene=staged, outputs=["tm.image"])
            png = out_dir / f"model_{look.name}.png"
            save_output(r["tm.image"], r.plan.node("tm").output_specs["image"], png)
            row_names.append(f"`{look.name}`")
            row_images.append(f"![{look.name}](gallery/{png.name})")
            print(json.dumps({"model_look": look.name, "png": str(png.relative_to(ROOT)),
                              "kb": round(png.stat().st_size / 1024, 1)}))
    for start in range(0, len(row_names), 4):
        names, images = row_names[start:start + 4], row_images[start:start + 4]
        lines += ["| " + " | ".join(names) + " |", "|" + " --- |" * len(names), "| " + " | ".join(images) + " |", ""]
    lines += ["## Each graph on its own scene", "", "Click a graph to see its file.", ""]
    for look in items:
        g = Graph.load(look.path)
        sets = []
        for node in g.nodes.values():
            if node.pass_name == "scene":
                sets += [f"{node.id}.width={args.size}", f"{node.id}.height={args.size}"]
        t = time.perf_counter()
        r = Executor().run(g, overrides=sets)
        ms = (time.perf_counter() - t) * 1e3
        ref = r.plan.requested[0]
        spec = r.plan.node(ref.node).output_specs[ref.port]
        png = out_dir / f"{look.name}.png"
        save_output(r[str(ref)], spec, png)
        passes = " -> ".join(dict.fromkeys(n.pass_name for n in g.nodes.values()))
        lines += [f'<a id="{look.name}"></a>', "",
                  f"### [{look.name}](../rendergraph/looks/{look.path.name}) (`builtin:{look.name}`)", "",
                  g.description or "", "", f"![{look.name}](gallery/{png.name})", "",
                  f"Passes: {passes}. Output `{ref}`; {len(r.ran())} nodes ran in {ms:.0f} ms (cold, this machine).",
                  ""]
        print(json.dumps({"graph": look.name, "ms": round(ms, 1), "png": str(png.relative_to(ROOT)),
                          "kb": round(png.stat().st_size / 1024, 1)}))
    (ROOT / "docs" / "gallery.md").write_text("\n".join(lines))


if __name__ == "__main__":
    main()

"""How many 8-bit pixels of each shipped graph move when its linear colour moves by a few ulps.

The golden-image tolerance of tests/test_shipped_graphs.py allows an 8-bit image to change by
one level on a small fraction of pixels: a float within a few ulps of a rounding boundary
lands on either side when pow/exp differ in their last bits between CPUs or library
versions. This script measures that fraction: it renders each graph that ends in a
``tonemap`` node at the golden size (96x96), multiplies every channel of the tone mapper's
input by ``1 +- k * 2**-23`` (random sign per value, k float32 ulps), tone maps it again with
``rendergraph.testing.run_node`` and counts the pixels that changed.

    python benchmarks/golden_sensitivity.py [--ulps 1 4 16] [--json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from common import ROOT  # noqa: F401 - puts the repository on sys.path

from rendergraph import Executor, Graph
from rendergraph.testing import run_node

SIZE = 96


def measure(path: Path, ulps: list[int]) -> list[dict]:
    g = Graph.load(path)
    tm = next((n for n in g.nodes.values() if n.pass_name == "tonemap"), None)
    if tm is None:
        return []
    sets = [f"{n.id}.{d}={SIZE}" for n in g.nodes.values() if n.pass_name == "scene" for d in ("width", "height")]
    src = str(tm.inputs["color"])
    r = Executor().run(g, overrides=sets, outputs=[src, f"{tm.id}.image"])
    color, image = r[src].astype(np.float64), r[f"{tm.id}.image"].astype(np.int64)
    rows = []
    for k in ulps:
        sign = np.random.default_rng(0).choice([-1.0, 1.0], size=color.shape)
        moved = (color * (1.0 + sign * k * 2.0 ** -23)).astype(np.float32)
        again = run_node("tonemap", inputs={"color": moved}, params=tm.params)["image"].astype(np.int64)
        diff = np.abs(again - image).max(axis=-1)
        rows.append({"graph": path.stem, "ulps": k, "changed": int(np.count_nonzero(diff)),
                     "fraction": float(np.count_nonzero(diff)) / diff.size, "max_levels": int(diff.max())})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ulps", type=int, nargs="+", default=[1, 4, 16])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = [row for p in sorted((ROOT / "graphs").glob("*.json")) for row in measure(p, args.ulps)]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"| graph | ulps | pixels changed (of {SIZE * SIZE}) | fraction | max levels |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row['graph']} | {row['ulps']} | {row['changed']} | {row['fraction']:.3%} | {row['max_levels']} |")


if __name__ == "__main__":
    main()

"""The default look (graphs/deferred.json, Fig. 4.2) per node, and what an interactive re-run costs.

Prints JSON: per-node medians of cold runs (fresh executor, memory cache off) at the given
size, and the time of a re-run after changing one Phong parameter in the same executor
(for the teapot and, with --big, the 1M-triangle bunny, whose scene load would otherwise
dominate).

    python benchmarks/default_look.py [--size 512] [--repeat 9] [--big]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from common import ROOT, machine, scene_path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--big", action="store_true", help="also the 1M-triangle bunny re-run")
    args = ap.parse_args()
    from rendergraph import Executor, Graph

    g = Graph.load(ROOT / "graphs" / "deferred.json")
    sets = [f"scene.width={args.size}", f"scene.height={args.size}"]
    Executor().run(g, overrides=sets)  # numba warm-up
    per_node: dict[str, list[float]] = {}
    totals = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        r = Executor(memory_cache_bytes=0).run(g, overrides=sets)
        totals.append((time.perf_counter() - t) * 1e3)
        for n in r.nodes:
            per_node.setdefault(n.node, []).append(n.seconds * 1e3)
    result = {"machine": machine(), "size": args.size,
              "cold_nodes_ms": {k: round(statistics.median(v), 2) for k, v in per_node.items()},
              "cold_total_ms": round(statistics.median(totals), 1), "rerun_after_phong_change": []}

    phong = Graph.load(ROOT / "graphs" / "phong.json")
    for name in (["teapot", "bunny1m"] if args.big else ["teapot"]):
        ex = Executor()
        src = scene_path(name)
        ex.run(phong, scene=src, overrides=["lit.model=blinn"])
        times = []
        for i in range(args.repeat):
            t = time.perf_counter()
            # A background never used before, so phong (and tonemap) really re-run.
            r = ex.run(phong, scene=src, overrides=[f"lit.background=[{0.001 * (i + 1)}, 0, 0]"])
            times.append((time.perf_counter() - t) * 1e3)
        result["rerun_after_phong_change"].append({"scene": name, "ran": r.ran(),
                                                   "ms": round(statistics.median(times), 2)})
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

"""Supersampling 1..16 at 512 x 512: time and peak memory, whole frames against screen tiles.

Each case runs in a child process of its own (so the peak is that case's alone, and numba's
compiled kernels are loaded from the on-disk cache, not compiled, after a warm-up child), which
prints the wall time of one run and its peak resident set (``VmHWM`` from
``/proc/self/status``, sampled at exit).  Two looks:

* ``plain``: ``graphs/phong.json`` with a ``resolve`` (box) before the tonemap;
* ``ao_shadows``: ``graphs/deferred.json`` (GTAO, blur, a shadow map) with the same resolve.

and two modes: ``whole`` (``memory_limit=0``: no budget, never tiled) and ``tiled``
(``memory_limit`` = ``--budget``, 1.5 GiB by default: a frame whose estimate exceeds it is
rendered in the largest tiles that fit; one that cannot be tiled is refused, and the case
says so).  Prints one JSON object per case, then a summary object.

    python benchmarks/supersample.py [--max-factor 16] [--budget 1.5G] [--size 512]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _graph(look: str, factor: int, size: int):
    from rendergraph.graph import Graph

    path = {"plain": "graphs/phong.json", "ao_shadows": "graphs/deferred.json"}[look]
    d = Graph.load(ROOT / path).to_json()
    for n in d["nodes"]:
        if n["id"] == "scene":
            n["params"] = {"supersample": factor, "width": size, "height": size}
        if n["pass"] == "tonemap":
            n["inputs"]["color"] = "aa.out"
    d["nodes"].append({"id": "aa", "pass": "resolve", "inputs": {"color": "lit.color"},
                       "params": {"factor": factor}})
    return Graph.from_json(d, source=str(ROOT / path))


def _vmhwm() -> int:
    m = re.search(r"^VmHWM:\s+(\d+)\s*kB", Path("/proc/self/status").read_text(), re.M)
    return int(m.group(1)) * 1024 if m else 0


def child(look: str, factor: int, size: int, budget: int) -> dict:
    from rendergraph.estimate import MemoryEstimateError, parse_bytes  # noqa: F401
    from rendergraph.executor import Executor

    g = _graph(look, factor, size)
    ex = Executor(memory_cache_bytes=0, memory_limit=budget)
    t = time.perf_counter()
    try:
        r = ex.run(g)
    except MemoryEstimateError as exc:
        return {"refused": str(exc).split("; nothing was run")[0][-240:], "seconds": time.perf_counter() - t,
                "peak_rss_bytes": _vmhwm()}
    seconds = time.perf_counter() - t
    return {"seconds": round(seconds, 3), "peak_rss_bytes": _vmhwm(), "tiled": r.tiling.tiled,
            "tiles": r.tiling.tiles, "tile_size": r.tiling.tile_size, "reason": r.tiling.reason,
            "estimate_bytes": r.tiling.estimate_bytes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--max-factor", type=int, default=16, help="stop after this supersampling factor")
    ap.add_argument("--size", type=int, default=512, help="display pixels per side")
    ap.add_argument("--budget", default="1.5G", help="memory_limit of the tiled mode (bytes, or 1.5G, 512M)")
    ap.add_argument("--looks", default="plain,ao_shadows")
    ap.add_argument("--modes", default="whole,tiled")
    ap.add_argument("--child", nargs=4, metavar=("LOOK", "FACTOR", "SIZE", "BUDGET"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        look, factor, size, budget = args.child
        print(json.dumps(child(look, int(factor), int(size), int(budget))))
        return
    from rendergraph.estimate import parse_bytes

    budget = parse_bytes(args.budget) or 0
    env = dict(os.environ)

    def run(look: str, factor: int, limit: int) -> dict:
        out = subprocess.run([sys.executable, __file__, "--child", look, str(factor), str(args.size), str(limit)],
                             capture_output=True, text=True, env=env, check=False)
        if out.returncode:
            return {"error": out.stderr.strip().splitlines()[-1:]}
        return json.loads(out.stdout.strip().splitlines()[-1])

    looks = args.looks.split(",")
    for look in looks:  # warm-up: kernels compiled into numba's cache, not timed
        run(look, 2, 0)
    cases = []
    factor = 1
    while factor <= args.max_factor:
        for look in looks:
            for mode in args.modes.split(","):
                r = {"look": look, "factor": factor, "size": args.size, "mode": mode,
                     "budget_bytes": budget if mode == "tiled" else 0,
                     **run(look, factor, budget if mode == "tiled" else 0)}
                print(json.dumps(r), flush=True)
                cases.append(r)
        factor *= 2
    print(json.dumps({"summary": [{k: c.get(k) for k in ("look", "mode", "factor", "seconds", "peak_rss_bytes",
                                                          "tiles", "refused")} for c in cases],
                      "load_average": os.getloadavg(), "cpus": os.cpu_count()}))


if __name__ == "__main__":
    main()

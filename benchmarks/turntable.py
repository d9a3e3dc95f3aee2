"""A turntable of the default look: the per-frame cost of an orbit, one executor against a fresh one per frame.

The orbit is a parameter sweep of the scene node's ``orbit_deg`` (frame ``i`` turns the
camera ``360 * i / frames`` degrees about its target).  ``long-lived`` renders every frame
with one :class:`~rendergraph.executor.Executor`, so what does not read the camera -- the
loaded mesh, the scene-fitted shadow map -- is kept between frames; ``fresh`` renders each
frame with a new executor and an empty process memo, as a separate ``rendergraph run`` per
frame would (less interpreter start-up and numba's cache load); ``fresh_executor_memo_kept``
renders each frame with a new executor in the same process, whose memo still holds the
loaded mesh (what the node cache alone adds).  Frame 0 warms the
long-lived executor and is reported on its own; the per-frame figures are over the rest.

Prints JSON: per-frame medians and means of both, and per node of the long-lived run how
often it ran and its median time when it did.

    python benchmarks/turntable.py [--scene bunny1m] [--size 512] [--frames 32]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from common import ROOT, machine, scene_path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="bunny1m", help="teapot, bunny or bunny1m (default)")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=32)
    args = ap.parse_args()
    from rendergraph import Executor, Graph
    from rendergraph.memo import MEMO

    g = Graph.load(ROOT / "graphs" / "deferred.json")
    src = scene_path(args.scene)

    def frame(i: int) -> list[str]:
        return [f"scene.width={args.size}", f"scene.height={args.size}",
                f"scene.orbit_deg={360.0 * i / args.frames:.6f}"]

    Executor(memory_cache_bytes=0).run(Graph.load(ROOT / "graphs" / "deferred.json"),
                                       overrides=["scene.width=64", "scene.height=64"])  # numba warm-up

    MEMO.clear()
    ex = Executor()
    t = time.perf_counter()
    first = ex.run(g, scene=src, overrides=frame(0))
    first_ms = (time.perf_counter() - t) * 1e3
    long_ms: list[float] = []
    ran_ms: dict[str, list[float]] = {}
    statuses: dict[str, dict[str, int]] = {}
    memo: dict[str, dict[str, int]] = {}
    for i in range(1, args.frames):
        t = time.perf_counter()
        r = ex.run(g, scene=src, overrides=frame(i))
        long_ms.append((time.perf_counter() - t) * 1e3)
        for n in r.nodes:
            statuses.setdefault(n.node, {}).setdefault(n.status, 0)
            statuses[n.node][n.status] += 1
            if n.status == "ran":
                ran_ms.setdefault(n.node, []).append(n.seconds * 1e3)
        for kind, s in r.memo.items():
            acc = memo.setdefault(kind, {"hits": 0, "misses": 0})
            acc["hits"] += s["hits"]
            acc["misses"] += s["misses"]

    fresh_ms: list[float] = []
    for i in range(1, args.frames):
        MEMO.clear()
        t = time.perf_counter()
        Executor().run(g, scene=src, overrides=frame(i))
        fresh_ms.append((time.perf_counter() - t) * 1e3)
    kept_ms: list[float] = []  # a new executor per frame, but the loaded mesh kept in the memo
    for i in range(1, args.frames):
        t = time.perf_counter()
        Executor().run(g, scene=src, overrides=frame(i))
        kept_ms.append((time.perf_counter() - t) * 1e3)

    def summary(ms: list[float]) -> dict[str, float]:
        return {"median_ms": round(statistics.median(ms), 1), "mean_ms": round(statistics.mean(ms), 1),
                "total_s": round(sum(ms) / 1e3, 2)}

    nodes = {}
    for n in first.nodes:
        ran = ran_ms.get(n.node, [])
        nodes[n.node] = {"statuses": statuses.get(n.node, {}), "scene_parts": n.scene_parts,
                         "median_ms_when_ran": round(statistics.median(ran), 1) if ran else None}
    print(json.dumps({"machine": machine(), "scene": args.scene, "size": args.size, "frames": args.frames,
                      "long_lived": {"first_frame_ms": round(first_ms, 1), **summary(long_ms)},
                      "fresh_per_frame": summary(fresh_ms),
                      "fresh_executor_memo_kept": summary(kept_ms),
                      "speedup": round(statistics.median(fresh_ms) / statistics.median(long_ms), 2),
                      "memo_over_frames_1_on": memo, "nodes": nodes}, indent=2))


if __name__ == "__main__":
    main()

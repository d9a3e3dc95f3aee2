"""G-buffer and Phong graph timings and peak memory, per scene and resolution.

Each case runs in its own process so its peak RSS is its own. Prints a JSON list.

    python benchmarks/raster.py                   # all cases
    python benchmarks/raster.py --case teapot:512 # one case (what the driver runs)
    python benchmarks/raster.py --cli             # `rendergraph run graphs/phong.json`: warm, and from an
                                                  # empty numba cache (the first render after installing)
    python benchmarks/raster.py --cli --graphs all  # ... and every shipped graph's first run, each from
                                                    # an empty cache
    python benchmarks/raster.py --first-run       # only the empty-cache runs of phong.json, --repeat times

``gbuffer_ms`` is the pass's default (nothing culled, so open meshes have no holes);
``gbuffer_cull_back_ms`` the same outputs with back faces culled, timed alternately with it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

from common import ROOT, machine, median_ms, peak_rss_mb, scene_path

CASES = [f"{s}:{r}" for s in ("teapot", "bunny", "bunny1m") for r in (512, 1024)]
PHONG_INPUTS = ("position", "normal", "albedo", "ambient", "specular", "shininess", "mask")


def run_case(case: str, repeat: int) -> dict:
    from rendergraph import Executor, Graph
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.scene import load_scene

    name, res = case.split(":")
    size = int(res)
    src = scene_path(name)
    t = time.perf_counter()
    scene = load_scene(src).with_resolution(size, size)
    load_ms = (time.perf_counter() - t) * 1e3
    geo = scene.geometry()
    base_rss = peak_rss_mb()
    render_gbuffer(scene, outputs=PHONG_INPUTS)  # JIT / cache load, not timed
    gb, gb_back = [], []
    for _ in range(repeat):  # alternate, so both see the same machine load
        gb.append(median_ms(lambda: render_gbuffer(scene, outputs=PHONG_INPUTS), 1)[0])
        gb_back.append(median_ms(lambda: render_gbuffer(scene, outputs=PHONG_INPUTS, cull="back"), 1)[0])
    gb_ms = statistics.median(gb)

    graph = Graph.load(ROOT / "graphs" / "phong.json")
    overrides = [f"scene.width={size}", f"scene.height={size}"]
    ex_kw = dict(scene=src, overrides=overrides)
    Executor().run(graph, **ex_kw)
    per_node: dict[str, list[float]] = {}

    def graph_run():
        r = Executor(memory_cache_bytes=0).run(graph, **ex_kw)  # cold: nothing cached
        for n in r.nodes:
            per_node.setdefault(n.node, []).append(n.seconds * 1e3)
        return r

    total_ms, _ = median_ms(graph_run, repeat)

    return {
        "case": case, "triangles": geo.n_faces, "vertices": geo.n_vertices, "pixels": size * size,
        "scene_load_ms": round(load_ms, 1),
        "gbuffer_ms": round(gb_ms, 2),
        "gbuffer_cull_back_ms": round(statistics.median(gb_back), 2),
        "phong_graph_ms": round(total_ms, 2),
        "graph_nodes_ms": {k: round(statistics.median(v), 2) for k, v in per_node.items()},
        "peak_rss_mb": round(peak_rss_mb(), 1), "rss_before_render_mb": round(base_rss, 1),
        "repeat": repeat,
    }


def run_cli(repeat: int, graphs: list[str] | None = None) -> dict:
    """Start-up plus first frame of ``rendergraph run graphs/phong.json``: with numba's cache
    warm, and from an empty one (``first_render``, what a fresh install pays once); with
    ``graphs``, also each of those graphs' first run from an empty cache of its own (the
    worst case: nothing compiled before it)."""
    out = "/tmp/rendergraph-bench.png"
    cmd = [sys.executable, "-m", "rendergraph", "run", str(ROOT / "graphs" / "phong.json"), "-o", out, "-q"]
    subprocess.run(cmd, check=True)  # warm numba's on-disk cache
    ms, _ = median_ms(lambda: subprocess.run(cmd, check=True), repeat)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import rendergraph.render.phong, rendergraph.render.gbuffer"], check=True)
    import_ms = (time.perf_counter() - t) * 1e3
    result = {"case": "cli teapot:512 (start-up + first frame, warm numba cache)", "ms": round(ms, 1),
              "interpreter_and_imports_ms": round(import_ms, 1),
              "first_render": run_first(max(1, min(repeat, 3)))}
    if graphs:
        result["first_run_per_graph_s"] = {g: _cold_seconds(ROOT / "graphs" / f"{g}.json") for g in graphs}
    return result


def _cold_seconds(graph) -> float:
    """Seconds of one ``rendergraph run graph`` with an empty ``NUMBA_CACHE_DIR``."""
    import os
    import tempfile

    env = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(prefix="numba-cache-")}
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rendergraph", "run", str(graph), "-o", "/tmp/rendergraph-bench.png", "-q"],
                   check=True, env=env)
    return round(time.perf_counter() - t, 1)


def run_first(repeat: int) -> dict:
    """The README's first command on a fresh install: every numba kernel compiles.  Each run
    gets an empty ``NUMBA_CACHE_DIR`` (numba then caches only there, ignoring the
    ``__pycache__`` beside the package); the warm time reuses the last run's."""
    import os
    import statistics
    import tempfile

    out = "/tmp/rendergraph-bench.png"
    cmd = [sys.executable, "-m", "rendergraph", "run", str(ROOT / "graphs" / "phong.json"), "-o", out, "-q"]
    load = os.getloadavg()[0]
    cold = []
    for _ in range(repeat):
        cache = tempfile.mkdtemp(prefix="numba-cache-")
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        t = time.perf_counter()
        subprocess.run(cmd, check=True, env=env)
        cold.append(time.perf_counter() - t)
    warm_ms, _ = median_ms(lambda: subprocess.run(cmd, check=True, env=env), 3)
    return {"case": "cli teapot:512, empty numba cache (first run after installing)",
            "cold_s": {"median": round(statistics.median(cold), 1), "min": round(min(cold), 1),
                       "max": round(max(cold), 1), "runs": repeat},
            "warm_ms": round(warm_ms, 1), "load_average_at_start": round(load, 2), "machine": machine()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", help="scene:resolution, e.g. teapot:512")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cli", action="store_true")
    ap.add_argument("--first-run", action="store_true", help="--cli with an empty numba cache, --repeat times")
    ap.add_argument("--graphs", default="", help="with --cli: shipped graphs (names, or 'all') whose first run to time")
    args = ap.parse_args()
    if args.first_run:
        print(json.dumps(run_first(min(args.repeat, 3)), indent=2))
        return
    if args.case:
        print(json.dumps(run_case(args.case, args.repeat)))
        return
    if args.cli:
        names = sorted(p.stem for p in (ROOT / "graphs").glob("*.json")) if args.graphs == "all" else \
            [g for g in args.graphs.split(",") if g]
        print(json.dumps(run_cli(args.repeat, names), indent=2))
        return
    results = [{"machine": machine()}]
    for case in CASES:
        repeat = args.repeat if not case.startswith("bunny1m") else max(3, args.repeat // 2)
        proc = subprocess.run([sys.executable, __file__, "--case", case, "--repeat", str(repeat)],
                              capture_output=True, text=True, check=True)
        results.append(json.loads(proc.stdout))
        print(json.dumps(results[-1]), file=sys.stderr)
    results.append(run_cli(max(3, args.repeat // 2)))
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()

"""GTAO vs SSAO against ray-traced AO: time and error of every setting, on the teapot and the bunny.

    PYTHONPATH=. python benchmarks/gtao_study.py                  # 512 x 512, both scenes (~3 minutes)
    PYTHONPATH=. python benchmarks/gtao_study.py --quick          # 128 x 128, a small grid (smoke run)
    PYTHONPATH=. python benchmarks/gtao_study.py --json out.json  # also write every row as JSON

For each scene: the G-buffer once, the reference once (``raytraced_ao``, 256 rays, radius 0.5;
cached as ``.npy`` under ``--cache``, keyed by the G-buffer, camera and settings), then every
setting of

* ``ssao`` at 4, 8, 16, 32, 64 samples (its defaults otherwise),
* ``gtao`` over slices x steps at its default thickness and falloff, and its default's
  neighbours in thickness and falloff,

each followed by the default blur (``blur``'s default mode, edge since issue 11; size 4).  ``ms`` is the median (and ``min ms`` the
best) of ``--repeat`` runs of the AO function plus the blur only (the graph's ``ao`` and
``ao_blur`` nodes), after a warm-up run; the runs are interleaved across settings, so a busy
spell on a shared machine tends to slow every setting alike rather than one.  For the
target itself, 16-sample SSAO and the GTAO defaults are also run back to back ``--pairs``
times, and the median of the per-pair time ratios is reported.  Errors are over covered pixels (``gb.mask``), from
``rendergraph.metrics.compare_buffers``.  ``front`` marks the settings no other setting
beats in both time and RMSE on that scene.

The bunny scene is ``scenes/bunny.json``; its mesh (``bunny.obj``, not shipped) is looked for
beside it, in ``--shared``, and in ``shared/data/meshes`` in the repository's parent folders.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rendergraph.passes.gtao import GTAOPass  # noqa: E402
from rendergraph.render import raytrace  # noqa: E402
from rendergraph.render.blur import DEFAULT_MODE, blur  # noqa: E402
from rendergraph.render.gbuffer import render_gbuffer  # noqa: E402
from rendergraph.render.gtao import gtao  # noqa: E402
from rendergraph.render.metrics import compare_buffers  # noqa: E402
from rendergraph.render.raytraced_ao import raytraced_ao  # noqa: E402
from rendergraph.render.ssao import ssao  # noqa: E402
from rendergraph.scene import builtin_scene  # noqa: E402
from rendergraph.scene.loader import scene_from_json  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RADIUS = 0.5
BLUR = {"mode": DEFAULT_MODE, "size": 4}  # the blur pass's default (edge-aware since issue 11)


def find_bunny_mesh(shared: str | None) -> Path:
    rel = json.loads((ROOT / "scenes" / "bunny.json").read_text())["objects"][0]["mesh"]
    candidates = [ROOT / "scenes" / rel]
    if shared:
        candidates.append(Path(shared) / "data" / "meshes" / "bunny.obj")
    candidates += [p / "shared" / "data" / "meshes" / "bunny.obj" for p in ROOT.parents]
    for c in candidates:
        if c.exists():
            return c.resolve()
    raise SystemExit("bunny.obj not found (looked in " + ", ".join(map(str, candidates)) + "); pass --shared DIR")


def load(name: str, size: int, shared: str | None):
    if name == "teapot":
        return builtin_scene("teapot").with_resolution(size, size)
    if name == "bunny":
        data = json.loads((ROOT / "scenes" / "bunny.json").read_text())
        data["objects"][0]["mesh"] = str(find_bunny_mesh(shared))
        s = scene_from_json(data, base_dir=ROOT / "scenes", source="scenes/bunny.json")
        return s.with_resolution(size, size)
    raise SystemExit(f"unknown scene {name!r}")


def reference(scene, g, samples: int, cache: Path) -> tuple[np.ndarray, float | None, bool]:
    """``(ao, seconds, cached)``: 256-ray AO, from the cache when this exact G-buffer was seen."""
    h = hashlib.sha256()
    for a in (g["position"], g["normal"], g["depth"], scene.camera.view_matrix()):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(f"{samples} {RADIUS} seed0 numba face_id {scene.geometry().positions.shape}".encode())
    key = h.hexdigest()[:20]
    cache.mkdir(parents=True, exist_ok=True)
    path, meta = cache / f"rt_{key}.npy", cache / f"rt_{key}.json"
    if path.exists() and meta.exists():
        return np.load(path), json.loads(meta.read_text()).get("seconds"), True
    t = time.perf_counter()
    ao = raytraced_ao(g["position"], g["normal"], scene.camera.view_matrix(), scene.geometry(), samples=samples,
                      radius=RADIUS, depth=g["depth"], engine="numba", face_id=g["face_id"])  # as ao_reference.json
    seconds = time.perf_counter() - t
    np.save(path, ao)
    meta.write_text(json.dumps({"seconds": seconds}))
    return ao, seconds, False


def settings(quick: bool) -> list[dict[str, Any]]:
    d = GTAOPass.Params()
    rows: list[dict[str, Any]] = [{"method": "ssao", "samples": n} for n in ((4, 16) if quick else (4, 8, 16, 32, 64))]
    grid_slices, grid_steps = ((1, 2), (2, 4, 6)) if quick else ((1, 2, 3, 4), (2, 3, 4, 6, 8, 12))
    for sl in grid_slices:
        for st in grid_steps:
            rows.append({"method": "gtao", "slices": sl, "steps": st, "thickness": d.thickness, "falloff": d.falloff})
    if not quick:
        for th in (1.0, 1.5, 2.0, 2.5, 3.5, 4.0):
            rows.append({"method": "gtao", "slices": d.slices, "steps": d.steps, "thickness": th, "falloff": d.falloff})
        for fo in (0.1, 0.3, 0.6):
            rows.append({"method": "gtao", "slices": d.slices, "steps": d.steps, "thickness": d.thickness, "falloff": fo})
    default = {"method": "gtao", "slices": d.slices, "steps": d.steps, "thickness": d.thickness, "falloff": d.falloff}
    if default not in rows:
        rows.append(default)
    return rows


def runner(cfg: dict[str, Any], scene, g):
    proj = scene.camera.projection_matrix()
    pos, nrm, dep = g["position"], g["normal"], g["depth"]
    if cfg["method"] == "ssao":
        def ao():
            return ssao(pos, nrm, proj, samples=cfg["samples"], radius=RADIUS, depth=dep)
    else:
        def ao():
            return gtao(pos, nrm, proj, slices=cfg["slices"], steps=cfg["steps"], radius=RADIUS,
                        thickness=cfg["thickness"], falloff=cfg["falloff"], depth=dep)

    def run():
        return blur(ao(), position=pos, normal=nrm, depth=dep, **BLUR)
    return run


def label(cfg: dict[str, Any]) -> str:
    if cfg["method"] == "ssao":
        return f"ssao samples={cfg['samples']}"
    return f"gtao {cfg['slices']}x{cfg['steps']} thickness={cfg['thickness']:g} falloff={cfg['falloff']:g}"


def head_to_head(runs: list, pairs: int) -> dict[str, Any]:
    """``ssao`` 16 and the ``gtao`` defaults run back to back ``pairs`` times (alternating which goes
    first): each pair sees the same load, so the median of the per-pair ratios is the figure
    least moved by other work on the machine."""
    a_ms, b_ms = [], []
    for k in range(pairs):
        order = (0, 1) if k % 2 == 0 else (1, 0)
        t = [0.0, 0.0]
        for which in order:
            t0 = time.perf_counter()
            runs[which]()
            t[which] = time.perf_counter() - t0
        a_ms.append(t[0] * 1e3)
        b_ms.append(t[1] * 1e3)
    return {"pairs": pairs, "ssao16_ms": round(statistics.median(a_ms), 1), "gtao_ms": round(statistics.median(b_ms), 1),
            "ratio": round(statistics.median(b / a for a, b in zip(a_ms, b_ms)), 3)}


def study(name: str, size: int, repeat: int, ref_samples: int, cache: Path, shared: str | None,
          quick: bool, pairs: int) -> dict[str, Any]:
    scene = load(name, size, shared)
    g = render_gbuffer(scene, outputs=("position", "normal", "depth", "mask", "face_id"))
    ref, rt_seconds, cached = reference(scene, g, ref_samples, cache)
    mask = g["mask"][..., 0] > 0
    cfgs = settings(quick)
    runs = [runner(c, scene, g) for c in cfgs]
    outputs = [r() for r in runs]  # warm-up (numba compiles on first use) and the measured outputs
    times: list[list[float]] = [[] for _ in cfgs]
    for _ in range(repeat):
        for k, r in enumerate(runs):
            t = time.perf_counter()
            r()
            times[k].append(time.perf_counter() - t)
    rows = []
    for cfg, out, ts in zip(cfgs, outputs, times):
        m = compare_buffers(out, ref, kind="ao", mask=mask)
        rows.append({"scene": name, **cfg, "ms": round(statistics.median(ts) * 1e3, 1),
                     "ms_min": round(min(ts) * 1e3, 1), "rmse": round(m["rmse"], 4), "mean_bias": round(m["mean_bias"], 4),
                     "max_error": round(m["max_error"], 3)})
    d = GTAOPass.Params()
    i16 = next(k for k, c in enumerate(cfgs) if c == {"method": "ssao", "samples": 16})
    idef = next(k for k, c in enumerate(cfgs) if c == {"method": "gtao", "slices": d.slices, "steps": d.steps,
                                                         "thickness": d.thickness, "falloff": d.falloff})
    h2h = head_to_head([runs[i16], runs[idef]], pairs)
    for r in rows:
        r["front"] = not any(o["ms"] <= r["ms"] and o["rmse"] <= r["rmse"] and (o["ms"], o["rmse"]) != (r["ms"], r["rmse"])
                             for o in rows)
    return {"scene": name, "size": f"{size}x{size}", "pixels": int(mask.sum()),
            "reference": f"raytraced_ao, {ref_samples} rays, radius {RADIUS}, numba engine",
            "reference_seconds": None if rt_seconds is None else round(rt_seconds, 2), "reference_cached": cached,
            "head_to_head": h2h, "rows": rows}


def table(res: dict[str, Any]) -> str:
    lines = [f"### {res['scene']}, {res['size']} ({res['pixels']} covered pixels; reference: {res['reference']}, "
             f"{res['reference_seconds']} s{' when cached' if res['reference_cached'] else ''})", "",
             "| method | settings | ms | min ms | RMSE | mean bias | max error | front |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in res["rows"]:
        lines.append(f"| {r['method']} | {label(r).split(' ', 1)[1]} | {r['ms']} | {r['ms_min']} | {r['rmse']} | "
                     f"{r['mean_bias']:+} | {r['max_error']} | {'*' if r['front'] else ''} |")
    return "\n".join(lines)


def summary(results: list[dict[str, Any]]) -> str:
    d = GTAOPass.Params()
    lines = ["", f"gtao defaults: slices={d.slices} steps={d.steps} thickness={d.thickness:g} falloff={d.falloff:g}"]
    for res in results:
        s16 = next(r for r in res["rows"] if r["method"] == "ssao" and r["samples"] == 16)
        ours = next(r for r in res["rows"] if r["method"] == "gtao" and (r["slices"], r["steps"], r["thickness"],
                                                                            r["falloff"]) == (d.slices, d.steps,
                                                                                              d.thickness, d.falloff))
        h = res["head_to_head"]
        met = ours["rmse"] <= 0.04 and h["ratio"] <= 1.0
        lines.append(f"{res['scene']}: ssao16 RMSE {s16['rmse']}, gtao RMSE {ours['rmse']}; back to back x{h['pairs']}: "
                     f"ssao16 {h['ssao16_ms']} ms, gtao {h['gtao_ms']} ms, median ratio {h['ratio']:.2f}; "
                     f"target (RMSE <= 0.04, time <= ssao16) {'met' if met else 'NOT met'}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=None, help="image side (default 512, 128 with --quick)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per setting (median)")
    ap.add_argument("--scenes", default="teapot,bunny")
    ap.add_argument("--ref-samples", type=int, default=256)
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "rendergraph-gtao-study"))
    ap.add_argument("--shared", default=None, help="the shared/ folder holding data/meshes/bunny.obj")
    ap.add_argument("--quick", action="store_true", help="128 x 128 and a small grid")
    ap.add_argument("--json", default=None, help="also write the results here")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    ap.add_argument("--pairs", type=int, default=15, help="back-to-back runs of ssao 16 and the gtao defaults")
    a = ap.parse_args()
    size = a.size or (128 if a.quick else 512)
    import numba

    if a.threads:
        numba.set_num_threads(a.threads)

    machine = {"cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
               "engines": list(raytrace.available_engines()),
               "load_average_before": [round(x, 2) for x in os.getloadavg()]}
    results = [study(n, size, a.repeat, a.ref_samples, Path(a.cache), a.shared, a.quick, a.pairs)
               for n in a.scenes.split(",")]
    machine["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"machine: {json.dumps(machine)}\n")
    for res in results:
        print(table(res) + "\n")
    print(summary(results))
    if a.json:
        Path(a.json).write_text(json.dumps({"machine": machine, "results": results}, indent=2) + "\n")


if __name__ == "__main__":
    main()

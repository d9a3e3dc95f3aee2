"""Timings of the stylized passes on the built-in teapot (and the bunnies), one function per pass.

Run from the repository root::

    python benchmarks/stylized.py                      # every pass, 512 and 1024, as a table
    python benchmarks/stylized.py --json               # the same, as one JSON document
    python benchmarks/stylized.py --only toon,halftone --sizes 512 --repeat 20
    python benchmarks/stylized.py --only wireframe,outline,line_art --scenes teapot,bunny,bunny1m

Each ``bench_<pass>(scene, gbuffer, repeat)`` times the pass's pure function on a G-buffer
rendered once beforehand (the G-buffer itself is not timed) and returns a list of rows
``{"pass", "case", "ms_median", "ms_min"}``; :data:`BENCHES` lists them.  Kernels are
warmed up (JIT compile or cache load) before timing.  Sections below are owned by the
engineers of the passes they time; add a function and a :data:`BENCHES` entry for yours.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from common import machine

GBUFFER_PORTS = ("position", "normal", "albedo", "mask", "depth")


def _time(fn: Callable[[], Any], repeat: int) -> tuple[float, float]:
    fn()  # warm-up: JIT compile or on-disk cache load, first touch of the output
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts), 1e3 * min(ts)


def _row(name: str, case: str, timing: tuple[float, float]) -> dict[str, Any]:
    return {"pass": name, "case": case, "ms_median": round(timing[0], 3), "ms_min": round(timing[1], 3)}


def _shading_args(scene, g):
    return (g["position"], g["normal"], g["albedo"], scene.lights, scene.camera.view_matrix())


# -- toon, halftone, composite ---------------------------------------------------------------

def bench_toon(scene, g, repeat: int) -> list[dict[str, Any]]:
    """``shade_toon`` with the default 3 bands; with AO and one visibility channel too."""
    from rendergraph.render.toon import shade_toon

    args = _shading_args(scene, g)
    h, w = g["mask"].shape[:2]
    ao = np.full((h, w, 1), 0.7, np.float32)
    vis = np.full((h, w, 1), 0.5, np.float32)
    return [
        _row("toon", "3 bands", _time(lambda: shade_toon(*args, mask=g["mask"]), repeat)),
        _row("toon", "3 bands + ao + visibility",
             _time(lambda: shade_toon(*args, mask=g["mask"], ao=ao, visibility=vis), repeat)),
    ]


def bench_halftone(scene, g, repeat: int) -> list[dict[str, Any]]:
    """``halftone`` at the default screen (8 px, 45 degrees), antialiased and hard-edged.

    The radius table is calibrated once per (cell, angle, antialias) and cached; the
    "cold" row times that first call (calibration included, kernel already compiled).
    """
    from rendergraph.render import halftone as ht

    args = _shading_args(scene, g)
    rows = [
        _row("halftone", "cell 8, 45 deg, antialias",
             _time(lambda: ht.halftone(*args, mask=g["mask"]), repeat)),
        _row("halftone", "cell 8, 45 deg, hard",
             _time(lambda: ht.halftone(*args, mask=g["mask"], antialias=False), repeat)),
    ]
    # No row above uses 44 degrees, so its table is not in the process memo yet.
    t = time.perf_counter()
    ht.halftone(*args, mask=g["mask"], angle=44.0)
    cold = 1e3 * (time.perf_counter() - t)
    rows.append(_row("halftone", "cold: first call at a new angle (calibration)", (cold, cold)))
    return rows


def bench_composite(scene, g, repeat: int) -> list[dict[str, Any]]:
    """``composite`` over and multiply of two colour images through a mask."""
    from rendergraph.render.composite import composite

    rng = np.random.default_rng(0)
    h, w = g["mask"].shape[:2]
    a = rng.uniform(0, 1, (h, w, 3)).astype(np.float32)
    b = rng.uniform(0, 1, (h, w, 3)).astype(np.float32)
    return [_row("composite", f"{mode} with mask", _time(lambda: composite(a, b, mask=g["mask"], mode=mode), repeat))
            for mode in ("over", "multiply")]


def seed_style_toon_estimate(scene, g, size: int) -> dict[str, Any]:
    """A per-pixel Python loop of toon (the seed renderer's structure), timed on a 64 x 64
    crop of the centre and scaled to ``size`` x ``size`` pixels: an estimate, not the seed's
    own code (which is not available)."""
    from rendergraph.render.lighting import pack_lights

    packed = pack_lights(scene.lights, scene.camera.view_matrix())
    c0 = size // 2 - 32
    n, alb, msk = (g[k][c0:c0 + 64, c0:c0 + 64] for k in ("normal", "albedo", "mask"))
    thresholds, shades = (0.2, 0.6), (0.15, 0.6, 1.0)
    out = np.zeros((64, 64, 3))
    t = time.perf_counter()
    for i in range(64):
        for j in range(64):
            if msk[i, j, 0] <= 0:
                continue
            col = packed.ambient * alb[i, j]
            for k in range(packed.count):
                v = max(float(np.dot(n[i, j], packed.vecs[k])), 0.0)
                band = sum(v >= t_ for t_ in thresholds)
                col = col + shades[band] * alb[i, j] * packed.radiance[k]
            out[i, j] = col
    ms = 1e3 * (time.perf_counter() - t) * (size * size) / (64 * 64)
    return {"pass": "toon", "case": "per-pixel Python loop (seed-style estimate)", "ms_median": round(ms, 1),
            "ms_min": round(ms, 1)}


def halftone_tone_accuracy(size: int = 128) -> list[dict[str, Any]]:
    """Mean ink coverage of a flat ``size`` x ``size`` region vs the darkness it encodes.

    For each screen (cell, angle, antialias), the largest ``|mean coverage - d|`` over
    d = 0.02 .. 0.98 (49 tones), measured through :func:`halftone` on a head-on lit wall.
    """
    from rendergraph.render.halftone import halftone
    from rendergraph.scene import Light

    normal = np.zeros((size, size, 3), np.float32)
    normal[..., 2] = 1.0
    position = np.zeros_like(normal) + np.float32([0, 0, -5])
    albedo = np.ones_like(normal)
    rows = []
    for antialias in (True, False):
        for cell in (1.0, 2.0, 4.0, 5.5, 8.0, 12.0, 16.0):
            for angle in (0.0, 15.0, 45.0, -20.0):
                worst = 0.0
                for d in np.linspace(0.02, 0.98, 49):
                    sun = (Light("directional", direction=[0.0, 0.0, -1.0], intensity=1.0 - d),)
                    out = halftone(position, normal, albedo, sun, np.eye(4), cell=cell, angle=angle,
                                   antialias=antialias, thresholds=(), shades=(1.0,), background=(0.0, 0.0, 0.0))
                    worst = max(worst, abs(float(out[..., 0].astype(np.float64).mean()) - d))
                rows.append({"antialias": antialias, "cell": cell, "angle": angle, "max_abs_error": round(worst, 4)})
    return rows


def toon_band_accuracy() -> list[dict[str, Any]]:
    """Pixel fraction of each toon band on a sphere lit along the view axis vs ``t_{i+1}^2 - t_i^2``.

    The sphere (128 x 64 segments) fills ~90% of a square image seen from 1000 radii away
    (nearly orthographic, so N.L ~ the view normal's z); the disc's radius R in pixels sets
    the pixelization scale (perimeter / area ~ 2 / R).
    """
    import math

    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.render.toon import shade_toon
    from rendergraph.scene import Camera, Light, Material, MeshObject, Scene
    from rendergraph.scene.primitives import sphere

    rows = []
    m = sphere(1.0, 128, 64)
    ball = MeshObject("ball", m.positions, m.faces, m.normals, m.uv)
    for size in (64, 96, 128, 256):
        cam = Camera(position=np.array([0.0, 0.0, 1000.0]), target=np.zeros(3),
                     fov_y_deg=2.0 * math.degrees(math.atan(1.1 / 1000.0)), near=998.0, far=1002.0,
                     width=size, height=size)
        scene = Scene(cam, (Light("directional", direction=[0.0, 0.0, -1.0]),), (ball,),
                      (Material("white", diffuse=1.0, specular=0.0),))
        g = render_gbuffer(scene)
        covered = g["mask"][..., 0] > 0
        radius = math.sqrt(covered.sum() / math.pi)
        for thresholds in ((0.2, 0.6), (0.3, 0.5, 0.7, 0.9)):
            shades = np.linspace(0.1, 1.0, len(thresholds) + 1)
            c = shade_toon(g["position"], g["normal"], g["albedo"], scene.lights, cam.view_matrix(), mask=g["mask"],
                           thresholds=thresholds, shades=tuple(shades))
            band = np.abs(c[..., :1] - shades.astype(np.float32)).argmin(-1)[covered]
            frac = np.bincount(band, minlength=len(shades)) / covered.sum()
            exact = np.diff(np.array((0.0, *thresholds, 1.0)) ** 2)
            rows.append({"size": size, "radius_px": round(radius, 1), "thresholds": list(thresholds),
                         "max_abs_error": round(float(np.abs(frac - exact).max()), 4),
                         "error_times_R": round(float(np.abs(frac - exact).max() * radius), 3)})
    return rows


# -- wireframe, outline, line_art -----------------------------------------------------------

def _fresh(scene):
    """The same scene as a new object: no cached welding, edges or noise (a "cold" run)."""
    import dataclasses

    new = dataclasses.replace(scene, objects=scene.objects)
    new.geometry()  # flattening the scene is the scene's cost, not the pass's
    return new


def _once(fn: Callable[[], Any]) -> tuple[float, float]:
    t = time.perf_counter()
    fn()
    ms = 1e3 * (time.perf_counter() - t)
    return ms, ms


def bench_wireframe(scene, g, repeat: int) -> list[dict[str, Any]]:
    """``render_wireframe``: hidden lines against the G-buffer depth, 1 px and 3 px disk;
    without depth; and a cold first call on a fresh scene (welding + edge deduplication)."""
    from rendergraph.render.wireframe import render_wireframe

    d = g["depth"]
    return [
        _row("wireframe", "hidden lines, 1 px", _time(lambda: render_wireframe(scene, depth=d), repeat)),
        _row("wireframe", "all edges, 1 px", _time(lambda: render_wireframe(scene), repeat)),
        _row("wireframe", "hidden lines, 3 px disk",
             _time(lambda: render_wireframe(scene, depth=d, width=3, shape="disk"), repeat)),
        _row("wireframe", "cold: fresh scene (weld + edges)",
             _once(lambda: render_wireframe(_fresh(scene), depth=d))),
    ]


_HULL = {"thickness": 2.0, "units": "pixels", "noise_amount": 0.5, "noise_scale": 1.0, "seed": 1}


def bench_outline(scene, g, repeat: int) -> list[dict[str, Any]]:
    """``render_outline`` (2 px, noise 0.5, depth test against the G-buffer); a cold first
    call on a fresh scene (welding + Perlin noise per vertex); the noise alone; and the
    ``perlin-noise`` package called per vertex, timed on 300 vertices and scaled."""
    from perlin_noise import PerlinNoise

    from rendergraph.render.lines import object_positions, scene_topology
    from rendergraph.render.outline import perlin_noise, render_outline

    d = g["depth"]
    pts = object_positions(scene)[scene_topology(scene)["representative"]]
    noise = PerlinNoise(seed=1)
    sample = pts[:300]
    t = time.perf_counter()
    for p in sample:
        noise(list(p))
    per_vertex = 1e3 * (time.perf_counter() - t) * len(pts) / len(sample)
    return [
        _row("outline", "2 px, noise 0.5, depth test",
             _time(lambda: render_outline(scene, surface_depth=d, **_HULL), repeat)),
        _row("outline", "cold: fresh scene (weld + noise)",
             _once(lambda: render_outline(_fresh(scene), surface_depth=d, **_HULL))),
        _row("outline", f"perlin_noise, {len(pts):,} vertices", _time(lambda: perlin_noise(pts, seed=1), 3)),
        _row("outline", f"package PerlinNoise per vertex (300 scaled to {len(pts):,})", (per_vertex, per_vertex)),
    ]


def bench_line_art(scene, g, repeat: int) -> list[dict[str, Any]]:
    """``render_line_art`` with the G-buffer depth given, and standalone (its own depth raster)."""
    from rendergraph.render.line_art import render_line_art

    d = g["depth"]
    return [
        _row("line_art", "with G-buffer depth", _time(lambda: render_line_art(scene, surface_depth=d, **_HULL),
                                                        repeat)),
        _row("line_art", "standalone (renders its depth)", _time(lambda: render_line_art(scene, **_HULL), repeat)),
    ]



#: pass name -> benchmark function; one entry per pass.
BENCHES: dict[str, Callable[..., list[dict[str, Any]]]] = {
    "toon": bench_toon,
    "halftone": bench_halftone,
    "composite": bench_composite,
    "wireframe": bench_wireframe,
    "outline": bench_outline,
    "line_art": bench_line_art,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=",".join(BENCHES), help="comma-separated pass names")
    parser.add_argument("--sizes", default="512,1024", help="comma-separated square resolutions")
    parser.add_argument("--scenes", default="teapot",
                        help="comma-separated scenes of benchmarks/common.py: teapot, bunny, bunny1m")
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--no-seed-estimate", action="store_true", help="skip the per-pixel Python loop estimate")
    parser.add_argument("--accuracy", action="store_true",
                        help="instead of timings, report toon band areas and halftone mean coverage vs closed forms")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.accuracy:
        acc, bands = halftone_tone_accuracy(), toon_band_accuracy()
        if args.json:
            print(json.dumps({"halftone_tone_accuracy": acc, "toon_band_accuracy": bands}, indent=2))
        else:
            print("toon: max |band pixel fraction - (t_{i+1}^2 - t_i^2)| on a sphere lit along the view axis")
            print(f"{'size':>5} {'R px':>6} {'thresholds':<22} {'max error':>10} {'error x R':>10}")
            for r in bands:
                print(f"{r['size']:>5} {r['radius_px']:>6.1f} {str(r['thresholds']):<22} {r['max_abs_error']:>10.4f} "
                      f"{r['error_times_R']:>10.3f}")
            print("halftone: max |mean coverage - darkness| over 49 tones, flat 128 x 128 region")
            print(f"{'antialias':>9} {'cell':>6} {'angle':>6} {'max error':>10}")
            for r in acc:
                print(f"{str(r['antialias']):>9} {r['cell']:>6.1f} {r['angle']:>6.1f} {r['max_abs_error']:>10.4f}")
        return 0

    from common import scene_path

    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.scene import load_scene

    names = [n for n in args.only.split(",") if n]
    unknown = sorted(set(names) - set(BENCHES))
    if unknown:
        parser.error(f"unknown pass(es) {', '.join(unknown)}; known: {', '.join(BENCHES)}")
    rows = []
    scene_names = [n for n in args.scenes.split(",") if n]
    for scene_name in scene_names:
        base = load_scene(scene_path(scene_name))
        for size in (int(s) for s in args.sizes.split(",")):
            scene = base.with_resolution(size, size)
            g = render_gbuffer(scene, outputs=GBUFFER_PORTS)
            for name in names:
                for row in BENCHES[name](scene, g, args.repeat):
                    rows.append({"scene": scene_name, "size": f"{size}x{size}", **row})
            if "toon" in names and not args.no_seed_estimate:
                rows.append({"scene": scene_name, "size": f"{size}x{size}", **seed_style_toon_estimate(scene, g, size)})
    if args.json:
        print(json.dumps({"machine": machine(), "scenes": scene_names, "rows": rows}, indent=2))
    else:
        m = machine()
        print(f"{', '.join(scene_names)}; {m['cpus']} cpus, numba {m['numba']} with {m['numba_threads']} threads")
        print(f"{'scene':<8} {'size':>9}  {'pass':<10} {'case':<48} {'median ms':>10} {'min ms':>8}")
        for r in rows:
            print(f"{r['scene']:<8} {r['size']:>9}  {r['pass']:<10} {r['case']:<48} {r['ms_median']:>10.3f} "
                  f"{r['ms_min']:>8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

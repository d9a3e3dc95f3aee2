"""Ambient-occlusion benchmark: SSAO and blur timings, ray-casting throughput, and SSAO's error
against ray-traced AO on the teapot.  Prints one JSON document.

    PYTHONPATH=. python benchmarks/ao.py            # everything (~2 minutes on 2 cores)
    PYTHONPATH=. python benchmarks/ao.py --quick    # smaller sizes, for a smoke run
    PYTHONPATH=. python benchmarks/ao.py --only ground   # one section (ssao, blur, rays, accuracy, ground)

``ground``: the built-in teapot and camera on ground planes 20, 2000 and 2e5 units wide; the
ray-traced AO (256 rays, 128 x 128) and sun visibility of the teapot's pixels and of the ground
inside the small plane, against the 20-unit run, for each ray-origin rule (``face_id``:
recomputed on the triangles; ``position``: the float32 G-buffer position).  It runs on older
commits too (``position`` only), which is where the "before" figures in docs/ao.md come from.

Timings are the best of ``--repeat`` runs after one warm-up run (numba compiles on first use).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rendergraph.render import raytrace  # noqa: E402
from rendergraph.render.blur import blur  # noqa: E402
from rendergraph.render.gbuffer import render_gbuffer  # noqa: E402
from rendergraph.render.metrics import compare_buffers  # noqa: E402
from rendergraph.render.raytraced_ao import raytraced_ao  # noqa: E402
from rendergraph.render.ssao import ssao  # noqa: E402
from rendergraph.scene import builtin_scene  # noqa: E402


def best_ms(fn, repeat):
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return round(min(times) * 1e3, 2)


def gbuffer(size):
    s = builtin_scene("teapot").with_resolution(size, size)
    return s, render_gbuffer(s, outputs=("position", "normal", "depth"))


def bench_ssao(sizes, sample_counts, repeat):
    out = {}
    for size in sizes:
        s, g = gbuffer(size)
        proj = s.camera.projection_matrix()
        row = {}
        for n in sample_counts:
            row[str(n)] = best_ms(lambda: ssao(g["position"], g["normal"], proj, samples=n, depth=g["depth"]), repeat)
        out[f"{size}x{size}"] = row
    return out


BLUR_MODES = ("none", "box", "edge", "bilateral")


def bench_blur(sizes, repeat):
    """Per mode: best wall ms, and the error against the 2-D bilateral over all covered pixels
    and over the silhouette band (covered pixels within 2 px of an empty pixel or of a
    neighbour more than 5% deeper or nearer), on the teapot's 16-sample SSAO."""
    out = {}
    for size in sizes:
        s, g = gbuffer(size)
        ao = ssao(g["position"], g["normal"], s.camera.projection_matrix(), depth=g["depth"])
        row = {}
        res = {}
        for mode in BLUR_MODES:
            def run(mode=mode):
                return blur(ao, mode=mode, size=4, position=g["position"], normal=g["normal"], depth=g["depth"])
            row[mode] = best_ms(run, repeat)
            res[mode] = run()[..., 0]
        d = g["depth"][..., 0]
        cov = np.isfinite(d)
        dz = np.where(cov, d, 0.0)
        step = np.zeros_like(cov)
        for ax in (0, 1):
            a, b = np.take(dz, range(dz.shape[ax] - 1), ax), np.take(dz, range(1, dz.shape[ax]), ax)
            ca, cb = np.take(cov, range(dz.shape[ax] - 1), ax), np.take(cov, range(1, dz.shape[ax]), ax)
            jump = (ca != cb) | (ca & cb & (np.abs(a - b) > 0.05 * np.minimum(a, b)))
            pad = [(0, 0), (0, 0)]
            pad[ax] = (0, 1)
            step |= np.pad(jump, pad)
            pad[ax] = (1, 0)
            step |= np.pad(jump, pad)
        band = step.copy()
        for _ in range(2):
            band = band | np.roll(band, 1, 0) | np.roll(band, -1, 0) | np.roll(band, 1, 1) | np.roll(band, -1, 1)
        band &= cov
        errors = {}
        for mode in ("none", "box", "edge"):
            e = np.abs(res[mode] - res["bilateral"])
            errors[mode] = {"mean_all": round(float(e[cov].mean()), 4), "max_all": round(float(e[cov].max()), 3),
                            "mean_silhouette": round(float(e[band].mean()), 4),
                            "max_silhouette": round(float(e[band].max()), 3)}
        out[f"{size}x{size}"] = {"ms": row, "vs_bilateral": errors, "silhouette_pixels": int(band.sum())}
    return out


def bench_rays(size, samples, repeat):
    s, g = gbuffer(size)
    n_rays = int(np.isfinite(g["depth"]).sum()) * samples
    out = {"image": f"{size}x{size}", "rays_per_pixel": samples, "rays": n_rays}
    for engine in raytrace.available_engines():
        ms = best_ms(lambda: raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(),
                                          samples=samples, engine=engine, depth=g["depth"]), repeat)
        out[engine] = {"ms": ms, "mrays_per_s": round(n_rays / (ms * 1e-3) / 1e6, 2)}
    if "embree" not in out:
        out["embree"] = "not installed (pip install 'rendergraph[embree]')"
    return out


def accuracy(size, ref_samples, ssao_samples):
    s, g = gbuffer(size)
    fid = render_gbuffer(s, outputs=("face_id",))["face_id"]  # the reference's exact ray origins
    engine = "embree" if "embree" in raytrace.available_engines() else "numba"
    ref = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), samples=ref_samples,
                       engine=engine, depth=g["depth"], face_id=fid)
    mask = np.isfinite(g["depth"][..., 0])
    rows = {}
    for n in ssao_samples:
        ao = ssao(g["position"], g["normal"], s.camera.projection_matrix(), samples=n, depth=g["depth"])
        for mode in BLUR_MODES:
            b = blur(ao, mode=mode, size=4, position=g["position"], normal=g["normal"], depth=g["depth"])
            m = compare_buffers(b, ref, kind="ao", mask=mask)
            rows[f"ssao{n}+{mode}"] = {k: round(m[k], 4) for k in ("rmse", "mean_bias", "max_error")}
    # The reference's own noise floor: two independent 256-ray estimates differ by sqrt(2) x it.
    ref2 = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), samples=ref_samples,
                        seed=1, engine=engine, depth=g["depth"], face_id=fid)
    noise = compare_buffers(ref2, ref, kind="ao", mask=mask)["rmse"] / np.sqrt(2)
    return {"image": f"{size}x{size}", "reference": f"raytraced_ao, {ref_samples} rays, radius 0.5",
            "reference_noise_rmse": round(float(noise), 4), "pixels": int(mask.sum()), "rows": rows}


def growing_ground(size=128, samples=256):
    import dataclasses
    import inspect

    from rendergraph.render.raytraced_shadow import raytraced_visibility
    from rendergraph.scene import MeshObject
    from rendergraph.scene.primitives import plane

    rules = ["position"] + (["face_id"] if "face_id" in inspect.signature(raytraced_ao).parameters else [])
    out = {"image": f"{size}x{size}", "rays_per_pixel": samples, "rows": []}
    for rule in rules:
        runs = {}
        for ground in (20.0, 2000.0, 2e5):
            s = builtin_scene("teapot").with_resolution(size, size)
            s = dataclasses.replace(s, objects=(s.objects[0], MeshObject("ground", *plane(ground), material_index=1)))
            g = render_gbuffer(s, outputs=("position", "normal", "depth", "mask", "object_id")
                               + (("face_id",) if rule == "face_id" else ()))
            kw = {"face_id": g["face_id"]} if rule == "face_id" else {}
            ao = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), samples=samples,
                              depth=g["depth"], **kw)
            vis = raytraced_visibility(s, g["position"], g["normal"], 0, mask=g["mask"], **kw)
            runs[ground] = ao[..., 0], vis[..., 0], g["object_id"][..., 0]
        a0, v0, o0 = runs[20.0]
        for ground in (2000.0, 2e5):
            a, v, o = runs[ground]
            row = {"origins": rule, "ground": ground}
            for name, obj in (("teapot", 0), ("ground", 1)):
                m = (o0 == obj) & (o == obj)
                d = a[m] - a0[m]
                row[f"{name}_ao_rmse"] = round(float(np.sqrt(np.mean(d ** 2))), 4)
                row[f"{name}_ao_max"] = round(float(np.abs(d).max()), 4)
                row[f"{name}_visibility_changed"] = int((v[m] != v0[m]).sum())
            out["rows"].append(row)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes only")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", choices=("ssao", "blur", "rays", "accuracy", "ground"), help="run one section")
    a = ap.parse_args()
    sizes = (128, 256) if a.quick else (512, 1024)
    report = {
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "engines": list(raytrace.available_engines()),
                    # Other work on the machine inflates the timings; the load says how much.
                    "load_average_before": [round(x, 2) for x in os.getloadavg()]},
    }
    sections = {
        "ssao_ms": ("ssao", lambda: bench_ssao(sizes, (4, 8, 16, 32, 64), a.repeat)),
        "blur": ("blur", lambda: bench_blur((256,) + sizes, a.repeat)),
        "raytraced_ao": ("rays", lambda: bench_rays(128 if a.quick else 512, 16, a.repeat)),
        "accuracy_vs_raytraced": ("accuracy", lambda: accuracy(64 if a.quick else 256, 256,
                                                               (16,) if a.quick else (8, 16, 32, 64))),
        "growing_ground": ("ground", lambda: growing_ground(64 if a.quick else 128)),
    }
    for key, (name, run) in sections.items():
        if a.only in (None, name):
            report[key] = run()
    report["machine"]["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()

"""Shadow timings and accuracy on the built-in teapot; prints JSON (or Markdown tables).

Timings (median of ``--repeat`` runs after one warm-up, JIT excluded):

* ``shadow_map`` at resolutions 256 .. 4096;
* ``shadow`` at 512x512 and 1024x1024 for PCF 1, 3, 5 (map at the default 2048);
* ``raytraced_shadow`` at the same image sizes, per available ray engine.

Accuracy: ``shadow`` against ``raytraced_shadow`` at 256x256, as the fraction of the pixels
where the light matters (covered and facing it) that are **false-shadow** (shadowed by the map,
lit by the rays: acne) or **false-lit** (lit by the map, shadowed by the rays: leaks and
peter-panning); a PCF value counts as shadow below 0.5.  Swept over map resolution x PCF x
bias, and, at 2048 / PCF 3, over the other knobs and the cull mode.  The ``low_sun`` rows
repeat the sweep with the sun 75 degrees from the zenith, where acne is hardest.

    python benchmarks/shadows.py                  # everything, JSON
    python benchmarks/shadows.py --markdown       # the tables in docs/shadows.md
    python benchmarks/shadows.py --only accuracy  # skip the timings
    python benchmarks/shadows.py --only fit --markdown   # the map's fit and resolution, before/after

``fit``: at 512x512, the old default map (fitted to the whole scene, 2048 texels) against the
new one (fitted to what the camera sees, resolution 0 = auto) and the camera fit at 2048, on
the teapot, the bunny (when ../shared has it) and a unit box on a ground 1e4 units wide: map
time (median of ``--repeat``), texels, half-width of the box, and the misclassified percent of
the pixels facing the light against ``raytraced_shadow`` (with face ids).  The reference is
``raytraced_shadow`` with the G-buffer's face ids throughout.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys

import numpy as np
from common import SHARED_MESHES, machine, median_ms

from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.metrics import visibility_confusion
from rendergraph.render.raytrace import available_engines
from rendergraph.render.raytraced_shadow import raytraced_visibility
from rendergraph.render.shadow import shadow_visibility
from rendergraph.render.shadow_map import render_shadow_map
from rendergraph.scene import Light, builtin_scene

MAP_SIZES = (256, 512, 1024, 2048, 4096)
IMAGE_SIZES = (512, 1024)
PCFS = (1, 3, 5)
BIASES = (0.25, 0.5, 1.0, 2.0, 4.0)
ACCURACY_SIZE = 256
DEFAULTS = dict(bias=1.0, slope_bias=1.0, normal_offset=0.0, receiver_plane=True)  # the pass defaults


def teapot(size: int, low_sun: bool = False):
    s = builtin_scene("teapot").with_resolution(size, size)
    if low_sun:
        t = math.radians(75.0)
        sun = Light("directional", direction=(math.sin(t) * 0.96, -math.cos(t), -math.sin(t) * 0.28),
                    color=(1.0, 0.97, 0.92), casts_shadows=True, name="sun")
        s = s.with_lights((s.lights[0], sun))
    return s


def gbuf(scene):
    return render_gbuffer(scene, outputs=("position", "normal", "mask", "face_id"))


def truth_of(scene, g):
    return raytraced_visibility(scene, g["position"], g["normal"], 0, mask=g["mask"], face_id=g["face_id"])


def timings(repeat: int) -> dict:
    scene = teapot(512)
    out: dict = {"shadow_map_ms": {}, "shadow_ms": {}, "raytraced_shadow_ms": {}}
    render_shadow_map(scene, 0, resolution=256)  # JIT / cache load
    for r in MAP_SIZES:
        out["shadow_map_ms"][str(r)] = round(median_ms(lambda: render_shadow_map(scene, 0, resolution=r), repeat)[0], 2)
    sm = render_shadow_map(scene, 0, resolution=2048)
    for size in IMAGE_SIZES:
        s = teapot(size)
        g = gbuf(s)
        view = s.camera.view_matrix()
        row = {}
        for pcf in PCFS:
            def run(pcf=pcf):
                return shadow_visibility(g["position"], g["normal"], sm, view, mask=g["mask"], pcf=pcf)
            run()
            row[str(pcf)] = round(median_ms(run, repeat)[0], 2)
        out["shadow_ms"][f"{size}x{size}"] = row
        rt = {}
        for engine in available_engines():
            def trace(engine=engine):
                return raytraced_visibility(s, g["position"], g["normal"], 0, mask=g["mask"], face_id=g["face_id"],
                                            engine=engine)
            trace()  # JIT and the BVH build (cached per geometry), not timed
            rt[engine] = round(median_ms(trace, repeat)[0], 2)
        out["raytraced_shadow_ms"][f"{size}x{size}"] = rt
    out["triangles"] = int(scene.geometry().n_faces)
    return out


def dilate(a: np.ndarray, r: int) -> np.ndarray:
    """Binary dilation of an (H, W) bool image by a (2r+1)^2 square."""
    h, w = a.shape
    p = np.pad(a, r)
    out = np.zeros_like(a)
    for di in range(2 * r + 1):
        for dj in range(2 * r + 1):
            out |= p[di:di + h, dj:dj + w]
    return out


def classify(vis: np.ndarray, truth: np.ndarray, relevant: np.ndarray) -> dict:
    shadow = vis[..., 0] < 0.5
    lit_truth = truth[..., 0] == 1.0
    # Within 2 pixels of a ray-traced shadow edge an error is the edge moving, not acne or a leak.
    edge = dilate(lit_truth, 2) & dilate(~lit_truth, 2)
    fs = shadow & lit_truth & relevant
    fl = ~shadow & ~lit_truth & relevant
    c = visibility_confusion(vis, truth, threshold=0.5, mask=relevant)  # the same counts, as fractions
    assert (c["n_false_shadow"], c["n_false_lit"]) == (int(fs.sum()), int(fl.sum()))
    mae = float(np.abs(vis[..., 0] - truth[..., 0])[relevant].mean())
    return {"false_shadow": c["false_shadow"], "false_lit": c["false_lit"], "misclassified": c["misclassified"],
            "mean_abs": mae, "false_shadow_off_edge": int((fs & ~edge).sum()),
            "false_lit_off_edge": int((fl & ~edge).sum())}


def accuracy(low_sun: bool) -> dict:
    s = teapot(ACCURACY_SIZE, low_sun)
    g = gbuf(s)
    truth = truth_of(s, g)
    # Where the light matters: covered, and facing it (both passes give 0 elsewhere).
    n = g["normal"].reshape(-1, 3).astype(np.float64) @ s.camera.view_matrix()[:3, :3]
    sun = s.lights[1].direction
    relevant = ((g["mask"][..., 0] > 0).reshape(-1) & (n @ -sun > 0)).reshape(truth.shape[:2])
    view = s.camera.view_matrix()
    rows, knobs, cull = [], [], []
    maps = {r: render_shadow_map(s, 0, resolution=r) for r in MAP_SIZES}
    for r, pcf, bias in itertools.product(MAP_SIZES, PCFS, BIASES):
        v = shadow_visibility(g["position"], g["normal"], maps[r], view, mask=g["mask"], pcf=pcf,
                              **dict(DEFAULTS, bias=bias))
        rows.append({"resolution": r, "pcf": pcf, "bias": bias, **classify(v, truth, relevant)})
    for rp, slope, offset, bias in itertools.product((True, False), (0.0, 1.0, 2.0), (0.0, 1.0, 2.0), (0.5, 1.0)):
        v = shadow_visibility(g["position"], g["normal"], maps[2048], view, mask=g["mask"], pcf=3, bias=bias,
                              slope_bias=slope, normal_offset=offset, receiver_plane=rp)
        knobs.append({"receiver_plane": rp, "slope_bias": slope, "normal_offset": offset, "bias": bias,
                      **classify(v, truth, relevant)})
    for mode in ("none", "back", "front"):
        sm = render_shadow_map(s, 0, resolution=2048, cull=mode)
        v = shadow_visibility(g["position"], g["normal"], sm, view, mask=g["mask"], pcf=3)
        cull.append({"cull": mode, **classify(v, truth, relevant)})
    return {"image": f"{ACCURACY_SIZE}x{ACCURACY_SIZE}", "relevant_pixels": int(relevant.sum()),
            "sweep": rows, "knobs_at_2048_pcf3": knobs, "cull_at_2048_pcf3": cull}


def fit_scenes():
    import dataclasses
    from pathlib import Path

    from rendergraph.scene import MeshObject, load_scene
    from rendergraph.scene.primitives import box, plane

    out = [("teapot", teapot(512))]
    bunny = Path(__file__).resolve().parents[1] / "scenes" / "bunny.json"
    if (SHARED_MESHES / "bunny.obj").exists():  # common puts it on $RENDERGRAPH_MESH_PATH
        out.append(("bunny", load_scene(str(bunny)).with_resolution(512, 512)))
    lift = np.eye(4)
    lift[1, 3] = 0.5
    base = teapot(512)
    ground = dataclasses.replace(base, objects=(MeshObject("ground", *plane(1e4), material_index=1),
                                                MeshObject("box", *box(1.0), transform=lift, material_index=0)))
    out.append(("box on a 1e4 ground", ground.with_camera(position=(3.0, 5.0, 4.0), target=(0.5, 0.0, 0.0))))
    return out


def fit_comparison(repeat: int) -> list[dict]:
    rows = []
    for name, s in fit_scenes():
        g = gbuf(s)
        truth = truth_of(s, g)
        view = s.camera.view_matrix()
        n = g["normal"].reshape(-1, 3).astype(np.float64) @ view[:3, :3]
        sun = [lt for lt in s.lights if lt.casts_shadows][0].direction
        relevant = ((g["mask"][..., 0] > 0).reshape(-1) & (n @ -np.asarray(sun) > 0)).reshape(truth.shape[:2])
        for label, kw in (("before: scene, 2048", dict(resolution=2048, fit="scene")),
                          ("after: camera, auto", dict(resolution=0, fit="camera")),
                          ("camera, 2048", dict(resolution=2048, fit="camera"))):
            render_shadow_map(s, 0, **kw)  # JIT / cache load
            ms, sm = median_ms(lambda kw=kw: render_shadow_map(s, 0, **kw), repeat)
            v = shadow_visibility(g["position"], g["normal"], sm, view, mask=g["mask"])
            rows.append({"scene": name, "map": label, "texels": sm.resolution, "half_width": round(sm.tan_half, 3),
                         "map_ms": round(ms, 1), **classify(v, truth, relevant)})
    return rows


def pct(x: float) -> str:
    return f"{100 * x:.3f}"


def markdown(result: dict) -> str:
    lines = []
    if result.get("fit"):
        lines += ["### Fit and resolution at 512x512", "",
                  "| scene | map | texels | half-width | map ms | misclassified % | false-shadow % | false-lit % "
                  "| of them farther than 2 px from an edge |", "|---|---|---|---|---|---|---|---|---|"]
        for r in result["fit"]:
            lines.append(f"| {r['scene']} | {r['map']} | {r['texels']} | {r['half_width']:g} | {r['map_ms']} | "
                         f"{pct(r['misclassified'])} | {pct(r['false_shadow'])} | {pct(r['false_lit'])} | "
                         f"{r['false_shadow_off_edge'] + r['false_lit_off_edge']} |")
        lines.append("")
    t = result.get("timing")
    if t:
        lines += ["### Timings (ms, median)", "", f"teapot, {t['triangles']} triangles; {result['machine']}", "",
                  "| shadow_map resolution | " + " | ".join(t["shadow_map_ms"]) + " |",
                  "|---" * (len(t["shadow_map_ms"]) + 1) + "|",
                  "| ms | " + " | ".join(str(v) for v in t["shadow_map_ms"].values()) + " |", "",
                  "| image | shadow PCF 1 | PCF 3 | PCF 5 | " + " | ".join(
                      f"raytraced ({e})" for e in next(iter(t["raytraced_shadow_ms"].values()))) + " |",
                  "|---" * (4 + len(next(iter(t["raytraced_shadow_ms"].values())))) + "|"]
        for size, row in t["shadow_ms"].items():
            rt = t["raytraced_shadow_ms"][size]
            lines.append(f"| {size} | " + " | ".join(str(v) for v in row.values()) + " | "
                         + " | ".join(str(v) for v in rt.values()) + " |")
        lines.append("")
    for name, acc in result.get("accuracy", {}).items():
        lines += [f"### Accuracy: {name} ({acc['image']}, {acc['relevant_pixels']} pixels facing the light)", "",
                  "Percent of those pixels false-shadow (acne) / false-lit (leaks), then the mean |v - v_rt|; "
                  "other knobs at their defaults.",
                  "", "| resolution | PCF | " + " | ".join(f"bias {b:g}" for b in BIASES) + " |",
                  "|---" * (2 + len(BIASES)) + "|"]
        for r, pcf in itertools.product(MAP_SIZES, PCFS):
            cells = [row for row in acc["sweep"] if row["resolution"] == r and row["pcf"] == pcf]
            lines.append(f"| {r} | {pcf} | " + " | ".join(
                f"{pct(c['false_shadow'])} / {pct(c['false_lit'])} / {c['mean_abs']:.4f}" for c in cells) + " |")
        lines += ["", "Of those errors, pixels farther than 2 pixels from a ray-traced shadow edge "
                  "(false-shadow / false-lit counts; the rest only move an edge), at bias 1:", "",
                  "| resolution | " + " | ".join(f"PCF {p}" for p in PCFS) + " |", "|---" * (1 + len(PCFS)) + "|"]
        for r in MAP_SIZES:
            cells = [row for row in acc["sweep"] if row["resolution"] == r and row["bias"] == 1.0]
            lines.append(f"| {r} | " + " | ".join(f"{c['false_shadow_off_edge']} / {c['false_lit_off_edge']}"
                                                  for c in cells) + " |")
        lines += ["", "At resolution 2048, PCF 3:", "",
                  "| receiver_plane | slope_bias | normal_offset | bias | false-shadow % | false-lit % | mean abs |",
                  "|---|---|---|---|---|---|---|"]
        for k in acc["knobs_at_2048_pcf3"]:
            lines.append(f"| {k['receiver_plane']} | {k['slope_bias']:g} | {k['normal_offset']:g} | {k['bias']:g} | "
                         f"{pct(k['false_shadow'])} | {pct(k['false_lit'])} | {k['mean_abs']:.4f} |")
        lines += ["", "| cull | false-shadow % | false-lit % | mean abs |", "|---|---|---|---|"]
        for c in acc["cull_at_2048_pcf3"]:
            lines.append(f"| {c['cull']} | {pct(c['false_shadow'])} | {pct(c['false_lit'])} | {c['mean_abs']:.4f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", choices=("timing", "accuracy", "fit"))
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables instead of JSON")
    args = ap.parse_args(argv)
    result: dict = {"machine": machine()}
    if args.only in (None, "timing"):
        result["timing"] = timings(args.repeat)
    if args.only in (None, "accuracy"):
        result["accuracy"] = {"teapot": accuracy(False), "low_sun": accuracy(True)}
    if args.only in (None, "fit"):
        result["fit"] = fit_comparison(args.repeat)
    print(markdown(result) if args.markdown else json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

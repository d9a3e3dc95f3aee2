"""Measure every quality knob against its reference and write docs/accuracy.md (+ plots in docs/img/).

    python docs/make_accuracy.py [--size 256] [--ao-size 512] [--repeat 3] [--quick]

Runs `rendergraph.cli.sweep` (the machinery behind `rendergraph sweep`) for
  * SSAO samples {4, 8, 16, 32, 64} x blur {none, box, edge, bilateral}, GTAO steps {2, 4, 6, 8, 12}
    x slices {1, 2, 4}, and ray-traced AO with {4, 16, 64} rays, all vs ray-traced AO (256 rays), the
    three methods on one time-vs-error plot per scene (at --ao-size),
  * shadow-map resolution {256 ... 4096} x PCF {1, 3, 5} x bias vs ray-traced shadows,
on the built-in teapot and the bunny scene (skipped when ../shared is absent), and the
supersampling benchmark. Times are medians on this machine, of the nodes that depend on the
varied parameters only (the G-buffer is shared and cached).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
IMG = ROOT / "docs" / "img"


def scenes() -> list[tuple[str, str | None]]:
    out = [("teapot", None)]
    bunny = ROOT / "scenes" / "bunny.json"
    # scenes/bunny.json names bunny.obj (not shipped): the workplace's shared meshes, next to
    # the repository or one level further up (a worktree), go on the loader's mesh path.
    shared = next((p / "shared" / "data" / "meshes" for p in (ROOT.parent, ROOT.parent.parent)
                   if (p / "shared" / "data" / "meshes" / "bunny.obj").exists()), None)
    if shared is not None:
        os.environ.setdefault("RENDERGRAPH_MESH_PATH", str(shared))
        out.append(("bunny", str(bunny)))
    return out


def run_sweep(graph, ref, vary, compare, ref_port, size, scene_path, repeat, plot, error_key, executor=None):
    from rendergraph import Graph
    from rendergraph.cli.sweep import sweep, write_outputs

    sets = [f"scene.width={size}", f"scene.height={size}"]
    if scene_path:
        sets.append(f"scene.path={json.dumps(scene_path)}")
    res = sweep(Graph.load(ROOT / "graphs" / graph), vary, Graph.load(ROOT / "graphs" / ref), compare,
                reference_port=ref_port, mask="gb.mask", overrides=sets, repeat=repeat, executor=executor)
    out_dir = ROOT / "out" / "accuracy" / plot
    written = write_outputs(res, out_dir, error_key=error_key)
    png = out_dir / "sweep.png"
    if png in written:
        IMG.mkdir(parents=True, exist_ok=True)
        (IMG / f"{plot}.png").write_bytes(png.read_bytes())
    return res


def ao_sections(name: str, path: str | None, args: argparse.Namespace, samples: str) -> list[str]:
    """SSAO, GTAO and ray-traced AO against the 256-ray reference, three tables and one plot."""
    from rendergraph import Executor

    ex = Executor()  # one executor: the 256-ray reference is traced once per scene
    size = args.ao_size
    ssao = run_sweep("ssao.json", "ao_reference.json",
                     [f"ao.samples={samples}", "ao_blur.mode=none,box,edge,bilateral"], "ao_blur.ao", "ao.ao",
                     size, path, args.repeat, f"ssao_{name}", "rmse", executor=ex)
    steps, slices = ("2,6", "1") if args.quick else ("2,4,6,8,12", "1,2,4")
    gtao = run_sweep("gtao.json", "ao_reference.json", [f"ao.steps={steps}", f"ao.slices={slices}"],
                     "ao_blur.ao", "ao.ao", size, path, args.repeat, f"gtao_{name}", "rmse", executor=ex)
    # Ray-traced AO with fewer rays, and another seed, against the same 256-ray reference: how
    # fast the ground truth itself converges (one timed run each: these take seconds).
    rays = "4,16" if args.quick else "4,16,64"
    rtao = run_sweep("ao_reference.json", "ao_reference.json", [f"ao.samples={rays}", "ao.seed=1"], "ao.ao",
                     "ao.ao", size, path, 1, f"rtao_{name}", "rmse", executor=ex)
    plot_ao_front(name, size, ssao, gtao, rtao)
    title = f"{name}, {size}x{size}, against ray-traced AO (256 rays, radius 0.5)"
    return [f"## Ambient occlusion: SSAO, GTAO and ray-traced AO, {title}", "",
            f"![AO error vs time, {name}](img/ao_{name}.png)", "",
            "Each point is one setting: time of the AO node and its blur (or of the ray tracer), median of "
            f"{args.repeat} runs, against RMSE over covered pixels. SSAO and GTAO are followed by the default "
            "`edge` blur; the ray tracer is unblurred, with another seed than the reference.", "",
            "### GTAO (`graphs/gtao.json`)", "", gtao.to_markdown(),
            "### SSAO (`graphs/ssao.json`)", "", ssao.to_markdown(),
            "### Ray-traced AO with fewer rays (`graphs/ao_reference.json`, seed 1)", "", rtao.to_markdown()]


def plot_ao_front(name: str, size: int, ssao, gtao, rtao) -> None:
    """One time-vs-RMSE plot of the three methods (``docs/img/ao_<scene>.png``)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing (pip install '.[plot]'): no AO plot", file=sys.stderr)
        return
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    series = [("SSAO (samples), edge blur", [r for r in ssao.rows if r["ao_blur.mode"] == "edge"], "ao.samples", "o-"),
              ("ray-traced AO (rays)", rtao.rows, "ao.samples", "s-")]
    for slices in sorted({r["ao.slices"] for r in gtao.rows}):
        series.append((f"GTAO, {slices} slice(s) (steps)", [r for r in gtao.rows if r["ao.slices"] == slices],
                       "ao.steps", "^-"))
    for label, rows, knob, style in series:
        rows = sorted(rows, key=lambda r: r[knob])
        ax.plot([r["ms"] for r in rows], [r["rmse"] for r in rows], style, label=label)
        for r in rows:
            ax.annotate(str(r[knob]), (r["ms"], r["rmse"]), textcoords="offset points", xytext=(3, 3), fontsize=7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("ms (AO node + blur, median)")
    ax.set_ylabel("RMSE vs 256-ray AO")
    ax.set_title(f"AO, {name} {size}x{size}: time vs error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    IMG.mkdir(parents=True, exist_ok=True)
    fig.savefig(IMG / f"ao_{name}.png")
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256, help="image size of the shadow sweeps")
    ap.add_argument("--ao-size", type=int, default=512, help="image size of the AO sweeps (the GTAO target's)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer settings (for a smoke test)")
    args = ap.parse_args()
    samples = "4,16" if args.quick else "4,8,16,32,64"
    resolutions = "256,1024" if args.quick else "256,512,1024,2048,4096"
    lines = ["# Accuracy: every quality knob against its reference", "",
             f"Generated by `python docs/make_accuracy.py --size {args.size} --ao-size {args.ao_size}` on "
             f"{datetime.date.today().isoformat()} (2-core machine; times are medians of {args.repeat} runs of only "
             "the nodes that depend on the varied parameters). Errors are over covered pixels (`gb.mask`). The same "
             "tables come from the command line, e.g.", "",
             "```sh",
             "rendergraph sweep graphs/ssao.json --reference graphs/ao_reference.json --compare ao_blur.ao \\",
             "    --reference-port ao.ao --mask gb.mask --vary ao.samples=4,8,16,32,64 --vary ao_blur.mode=none,box,edge,bilateral \\",
             f"    --set scene.width={args.size} --set scene.height={args.size}",
             "```", ""]
    for name, path in scenes():
        lines += ao_sections(name, path, args, samples)
        res = run_sweep("shadow.json", "shadow_reference.json",
                        [f"sun_map.resolution={resolutions}", "sun.pcf=1,3,5", "sun.bias=0.5,1,2"], "sun.visibility",
                        "sun.visibility", args.size, path, args.repeat, f"shadow_{name}", "misclassified")
        keep = ["sun_map.resolution", "sun.pcf", "sun.bias", "ms", "misclassified", "false_shadow", "false_lit",
                "rmse"]
        res.rows = [{k: r[k] for k in keep if k in r} for r in res.rows]
        lines += [f"## Shadow map vs ray-traced shadows, {name}, {args.size}x{args.size}", "",
                  "`misclassified` = `false_shadow` (acne: dark where the ray says lit) + `false_lit` (leaks, "
                  "peter-panning), as fractions of covered pixels.", "", res.to_markdown(),
                  f"![shadow misclassification vs time, {name}](img/shadow_{name}.png)", ""]
    aa = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "antialias.py"), "--size", "128",
                         "--plot", str(IMG / "antialias.png")], capture_output=True, text=True, check=True)
    aa_rows = json.loads(aa.stdout)["rows"]
    lines += ["## Supersampling vs a 16x16-supersampled reference (teapot, 128x128)", "",
              "`python benchmarks/antialias.py --size 128`: the reference is the box-filtered (area-sampled) "
              "16x16 image, so the tent filter is measured against a box ideal and pays for its softer edges.", "",
              "| factor | filter | ms | RMSE all | RMSE edges | max error edges |", "| --- | --- | --- | --- | --- | --- |"]
    for r in aa_rows:
        lines.append(f"| {r['factor']} | {r['filter']} | {r['ms']} | {r['rmse_all']} | {r['rmse_edges']} | "
                     f"{r['max_error_edges']} |")
    lines += ["", "![supersampling error vs time](img/antialias.png)", ""]
    lines += ["## Defaults and why", "",
              "* The default look (`graphs/deferred.json`, `toon.json`, `halftone_ao_shadows.json`) uses `gtao`: "
              "on the plots above its curve lies below SSAO's at every time, and at its defaults (1 slice, 6 "
              "steps) it reaches less than half of SSAO-16's error (its RMSE rows above: 0.040 against 0.096 on "
              "the teapot, 0.027 against 0.061 on the bunny) in less time than SSAO-16 with the same blur. "
              "`graphs/ssao.json` keeps SSAO for measuring it.",
              "* `gtao.steps = 6`, `slices = 1`: the knee of the GTAO curve; more steps or slices cost linearly "
              "for little gain, because the 4x4 `edge` blur already averages 16 slice rotations.",
              "* `ssao.samples = 16`: past 16 samples the error against ray tracing stops falling (it is "
              "dominated by SSAO's systematic bias, see [ao.md](ao.md)), while the time keeps growing linearly.",
              "* `blur.mode = edge` (size 4 = the noise tile): the mode barely moves the RMSE against ray "
              "tracing (SSAO's own bias dominates it), but the box bleeds AO across every silhouette and "
              "`edge` does not, at 2-4x the box's cost and a fifth of `bilateral`'s or less (the silhouette "
              "figures are in [ao.md](ao.md), `blur`).",
              "* `shadow_map.resolution = 0` (auto: about two texels per pixel of the receivers the camera "
              "sees; 1152 for the teapot at 512x512) with `fit = camera`, `shadow.pcf = 3`, `bias = 1` texel: "
              "the sweep above shows the explicit resolutions (all fitted to what the camera sees); past "
              "about two texels per pixel the remaining error halves only at four times the cost (see "
              "[shadows.md](shadows.md)).",
              "* Supersampling is off by default (`scene.supersample = 1`); 2x cuts edge error about 3x for "
              "about 2x the time.",
              "* The references changed with issue 11 (`raytraced_ao` and `raytraced_shadow` start their rays a "
              "few float64 ulps off the surface, with face ids and the terminator lift, instead of 1e-4 of the "
              "scene's size). The sweeps' errors at the highest settings moved with them, not with the passes: "
              "against the same reference the camera-fitted map is better than the old scene-fitted one at every "
              "resolution (teapot, 2048: 0.00049 vs 0.00056 misclassified with the new reference, 0.00034 vs "
              "0.00042 with the old offset; `rendergraph sweep graphs/shadow.json --reference "
              "graphs/shadow_reference.json ... --vary sun_map.fit=scene,camera`, [shadows.md](shadows.md)).", ""]
    (ROOT / "docs" / "accuracy.md").write_text("\n".join(lines))
    print("wrote docs/accuracy.md")


if __name__ == "__main__":
    main()

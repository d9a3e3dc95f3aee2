"""Supersampling: edge error against a 16x16-supersampled reference, and the time each factor costs.

Renders the built-in teapot's deferred Phong image at a base resolution with supersample
factors 1, 2 and 4 (box and tent resolve) and compares, in display sRGB in [0, 1], with the
same image rendered at 16x per axis and box-resolved. "Edge" pixels are those whose
reference coverage is fractional (silhouettes). Prints JSON; with --plot PNG also draws
error against time (needs matplotlib).

    python benchmarks/antialias.py [--size 128] [--repeat 3] [--plot docs/img/aa.png]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from common import median_ms


def render(scene, factor, kind):
    from rendergraph.imageio import linear_to_srgb
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.render.phong import shade_phong
    from rendergraph.render.resolve import resolve

    s = scene.with_resolution(scene.camera.width * factor, scene.camera.height * factor)
    g = render_gbuffer(s, outputs=("position", "normal", "albedo", "ambient", "specular", "shininess", "mask"))
    c = shade_phong(g["position"], g["normal"], g["albedo"], g["specular"], g["shininess"], s.lights,
                    s.camera.view_matrix(), ambient_albedo=g["ambient"], mask=g["mask"], background=(1.0, 1.0, 1.0))
    out = resolve(c, factor, kind)
    mask = resolve(np.repeat(g["mask"], 3, axis=2), factor, "box")[..., 0]
    return linear_to_srgb(np.clip(out, 0.0, 1.0)).astype(np.float64), mask


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--plot", help="write error-vs-time PNG here")
    args = ap.parse_args()
    from rendergraph.scene import builtin_scene

    scene = builtin_scene("teapot").with_resolution(args.size, args.size)
    render(scene, 1, "box")  # JIT warm-up
    ref, ref_mask = render(scene, 16, "box")
    edge = (ref_mask > 0.0) & (ref_mask < 1.0)
    rows = []
    for factor in (1, 2, 4):
        for kind in (("box",) if factor == 1 else ("box", "tent")):
            ms, (img, _) = median_ms(lambda: render(scene, factor, kind), args.repeat)
            err = np.abs(img - ref)
            rows.append({"factor": factor, "filter": kind, "ms": round(ms, 2),
                         "rmse_all": round(float(np.sqrt((err ** 2).mean())), 5),
                         "rmse_edges": round(float(np.sqrt((err[edge] ** 2).mean())), 5),
                         "max_error_edges": round(float(err[edge].max()), 4)})
    result = {"base": f"{args.size}x{args.size}", "reference": "16x16 supersampled, box", "edge_pixels": int(edge.sum()),
              "rows": rows}
    print(json.dumps(result, indent=2))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5), dpi=100)
        for kind, marker in (("box", "o"), ("tent", "s")):
            pts = [r for r in rows if r["filter"] == kind or r["factor"] == 1]
            ax.plot([r["ms"] for r in pts], [r["rmse_edges"] for r in pts], marker=marker, label=kind)
            for r in pts:
                ax.annotate(f"{r['factor']}x", (r["ms"], r["rmse_edges"]), textcoords="offset points", xytext=(4, 4))
        ax.set_xlabel("ms per frame (G-buffer + Phong + resolve)")
        ax.set_ylabel("RMSE on edge pixels (sRGB)")
        ax.set_title(f"Supersampling, teapot {args.size}x{args.size}")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot)


if __name__ == "__main__":
    main()

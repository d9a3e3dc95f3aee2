"""Dump precision: the error of storing each buffer meaning as half, and the file sizes.

Runs graphs/deferred.json and graphs/wireframe.json on the built-in teapot (every G-buffer
output, the tangent included, SSAO, shadow visibility, lit colour, the sRGB image, line
coverage of the wireframe), rounds every float buffer to half exactly as ``--dump-precision half`` stores it,
and reports per meaning the largest absolute error, the largest relative error over values
of magnitude >= 2**-14 (half's smallest normal), and for unit vectors the largest angle.
Then writes the run as one multi-layer file with ``--dump-precision auto`` and ``float``
and prints both sizes.  Prints JSON, or a Markdown table with --markdown (the one
docs/cache-and-dumps.md quotes).

    python benchmarks/dump_precision.py [--size 512] [--markdown]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
from common import ROOT

BUFFERS = {  # semantic -> the outputs that carry it
    "color": ["lit.color"], "srgb": ["tm.image"], "albedo": ["gb.albedo", "gb.ambient"], "specular": ["gb.specular"],
    "normal": ["gb.normal"], "tangent": ["gb.tangent"], "ao": ["ao.ao", "ao_blur.ao"], "visibility": ["sun.visibility"],
    "mask": ["gb.mask"], "lines": ["wire.lines"],
    "depth": ["gb.depth"], "position": ["gb.position"], "uv": ["gb.uv"], "shininess": ["gb.shininess"],
}


def errors(semantic: str, value: np.ndarray) -> dict[str, float]:
    from rendergraph.imageio import srgb_to_linear

    a = value.astype(np.float64)
    if semantic == "srgb":  # stored as the linear colour it encodes
        a = srgb_to_linear(a / 255.0)
    h = a.astype(np.float32).astype(np.float16).astype(np.float64)
    finite = np.isfinite(a)
    err = np.abs(h[finite] - a[finite])  # +inf (empty depth) stays +inf
    big = finite & (np.abs(a) >= 2.0 ** -14)
    rel = np.abs(h[big] - a[big]) / np.abs(a[big]) if big.any() else np.zeros(1)
    out = {"max_abs": float(err.max(initial=0.0)), "max_rel": float(rel.max(initial=0.0)),
           "max_value": float(np.abs(a[finite]).max(initial=0.0))}
    if semantic in ("normal", "tangent"):
        v, hv = a[..., :3], h[..., :3]
        n = np.linalg.norm(v, axis=-1)
        ok = n > 0.5
        cos = (v[ok] * hv[ok]).sum(-1) / (n[ok] * np.linalg.norm(hv[ok], axis=-1))
        out["max_angle_deg"] = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max(initial=0.0))
    if semantic == "srgb":
        from rendergraph.dump import encode_port, _decode_buffer
        from rendergraph.buffers import SRGB8

        layer = encode_port("", "image", SRGB8, value, precision="half")
        stored = {k: v.astype(np.float16) for k, v in layer.channels.items()}
        out["codes_changed"] = int(np.count_nonzero(_decode_buffer(SRGB8, layer.info, stored) != value))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()

    from rendergraph import Executor, Graph

    sets = [f"scene.width={args.size}", f"scene.height={args.size}"]
    values = {}
    for name, wanted in (("deferred", [o for os_ in BUFFERS.values() for o in os_ if not o.startswith("wire.")]),
                         ("wireframe", ["wire.lines"])):
        values.update(Executor().run(Graph.load(ROOT / "graphs" / f"{name}.json"), overrides=sets,
                                     outputs=wanted).outputs)
    rows = {}
    for semantic, refs in BUFFERS.items():
        per = [errors(semantic, values[r]) for r in refs]
        rows[semantic] = {k: max(p.get(k, 0.0) for p in per) for k in per[0]} | {"buffers": refs}
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp:
        outs = [o for o in sum(BUFFERS.values(), []) if not o.startswith("wire.")] + ["sun_map.map"]
        graph = Graph.load(ROOT / "graphs" / "deferred.json")
        for precision in ("auto", "float"):
            for label, nodes in (("", None), (" without shadow map", [n for n in graph.nodes if n != "sun_map"])):
                path = Path(tmp) / f"{precision}.exr"
                Executor().run(graph, overrides=sets, outputs=outs, dump_file=path, dump_precision=precision,
                               dump_nodes=nodes)
                sizes[precision + label] = path.stat().st_size
    if not args.markdown:
        print(json.dumps({"size": args.size, "half_error": rows, "file_bytes": sizes}, indent=2))
        return
    from rendergraph.dump import HALF_SEMANTICS

    print(f"teapot, {args.size}x{args.size}, `python benchmarks/dump_precision.py --size {args.size} --markdown`\n")
    print("| semantic | auto stores | largest value | max abs error of half | max rel error (>= 2^-14) | other |")
    print("| --- | --- | --- | --- | --- | --- |")
    for semantic, r in rows.items():
        other = []
        if "max_angle_deg" in r:
            other.append(f"max angle {r['max_angle_deg']:.3g} deg")
        if "codes_changed" in r:
            other.append(f"{r['codes_changed']} 8-bit codes changed")
        print(f"| {semantic} | {'half' if semantic in HALF_SEMANTICS else 'float'} | {r['max_value']:.4g} | "
              f"{r['max_abs']:.3g} | {r['max_rel']:.3g} | {', '.join(other)} |")
    from rendergraph.render.shadow_map import render_shadow_map
    from rendergraph.scene import builtin_scene

    r = render_shadow_map(builtin_scene("teapot").with_resolution(args.size, args.size), 0).resolution
    print(f"\nmulti-layer file of the deferred run: auto {sizes['auto'] / 1e6:.2f} MB, float "
          f"{sizes['float'] / 1e6:.2f} MB; without the {r}x{r} shadow map (always float): auto "
          f"{sizes['auto without shadow map'] / 1e6:.2f} MB, float {sizes['float without shadow map'] / 1e6:.2f} MB")


if __name__ == "__main__":
    main()

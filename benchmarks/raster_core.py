"""Benchmark and precision report of the shared triangle rasterizer (``rendergraph.render.raster``).

Run from the repository root::

    python benchmarks/raster_core.py             # everything, as tables
    python benchmarks/raster_core.py --json      # the same, as one JSON document
    python benchmarks/raster_core.py --only timing|jit|precision

* **timing**: wall-clock ms of ``rasterize`` (best and median of ``--repeat`` calls after
  a warm-up) on the Stanford bunny (3,674 triangles) and the bunny subdivided four times
  with ``trimesh.remesh.subdivide`` (940,544 triangles), at 1024 x 1024, with one numba
  thread and with all of them.  The machine should be otherwise idle: a parallel region
  waits for its slowest thread, so another busy process inflates the multi-thread
  figures most.
* **jit**: numba compile time of the kernels in a fresh process with an empty cache, and
  the time to load them from the on-disk cache in a second fresh process.
* **precision**: relative error of linear depth reconstructed from ``Fragments.ndc_z``
  against a long-double ray-plane ground truth, on a ground plane running from behind
  the camera past the far plane, for near/far ratios 1e-2 .. 1e-6 (the figures quoted in
  ``docs/rasterizer.md``).
* **gbuffer**: relative error of the G-buffer's linear depth and view-space position
  against a float64 ray/plane intersection, on a ground quad growing from 80 to 1e6 units
  under a fixed camera (the visible depths stay 2.5 .. 662), beside what interpolating the
  vertices' view positions with the float32 barycentrics gives (the method used before).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BUNNY = Path("/work/shared/data/meshes/bunny.obj")


def _mvp(eye, target, fov, aspect, near, far):
    from rendergraph.render.transforms import look_at, perspective

    return perspective(fov, aspect, near, far) @ look_at(eye, target)


def _bunny(subdivisions: int):
    import trimesh

    mesh = trimesh.load(BUNNY, force="mesh")
    v, f = mesh.vertices, mesh.faces
    for _ in range(subdivisions):
        v, f = trimesh.remesh.subdivide(v, f)
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def timing(repeat: int) -> list[dict]:
    import numba

    from rendergraph.render.raster import interpolate, rasterize
    from rendergraph.render.transforms import transform_points

    size = 1024
    mvp = _mvp((0.0, 5.0, 22.0), (0.0, 4.8, 0.0), 40.0, 1.0, 0.1, 100.0)
    cases = []  # (name, triangles, call)
    for sub in (0, 4):
        v, f = _bunny(sub)
        clip = transform_points(mvp, v)
        cases.append((f"bunny {len(f):,} tris, cull back", len(f), lambda c=clip, f=f: rasterize(c, f, size, size)))
        if sub == 0:
            frags = rasterize(clip, f, size, size)
            attr = np.ascontiguousarray(v)
            cases.append(
                ("interpolate 3 channels (that bunny)", len(f), lambda a=attr, f=f, fr=frags: interpolate(a, f, fr))
            )
        else:
            cases.append(
                (f"bunny {len(f):,} tris, cull none + overdraw", len(f),
                 lambda c=clip, f=f: rasterize(c, f, size, size, cull="none", overdraw=True))
            )
    quad = np.array([[-1, -1, 0, 1], [1, -1, 0, 1], [1, 1, 0, 1], [-1, 1, 0, 1]], dtype=np.float64)
    quad_f = np.array([[0, 1, 2], [0, 2, 3]])
    cases.append(("full-screen quad, 2 tris (fill rate)", 2, lambda: rasterize(quad, quad_f, size, size, cull="none")))
    empty_c, empty_f = np.zeros((0, 4)), np.zeros((0, 3), dtype=np.int64)
    cases.append(("no triangles (fixed cost: output buffers)", 0, lambda: rasterize(empty_c, empty_f, size, size)))

    threads = numba.get_num_threads()
    counts = sorted({1, threads})
    rows = []
    for name, n_tris, call in cases:
        row = {"case": name, "size": f"{size}x{size}", "triangles": int(n_tris)}
        times: dict[int, list[float]] = {n: [] for n in counts}
        try:
            for n in counts:  # warm-up: JIT or cache load, first touch of the buffers
                numba.set_num_threads(n)
                call()
            # Thread counts alternate call by call, so a burst of load from another
            # process hits both about equally.
            for _ in range(repeat):
                for n in counts:
                    numba.set_num_threads(n)
                    t0 = time.perf_counter()
                    call()
                    times[n].append(1e3 * (time.perf_counter() - t0))
        finally:
            numba.set_num_threads(threads)
        for n in counts:
            row[f"best_ms_{n}t"] = round(min(times[n]), 2)
            row[f"median_ms_{n}t"] = round(float(np.median(times[n])), 2)
        rows.append(row)
    return rows


_JIT_PROBE = """
import time
t0 = time.perf_counter()
import numpy as np
from rendergraph.render.raster import rasterize
t1 = time.perf_counter()
clip = np.array([[-0.5, -0.5, 0, 1], [0.5, -0.5, 0, 1], [0, 0.5, 0.5, 1], [0, 0, -2, 1]], float)
rasterize(clip, [[0, 1, 2], [0, 1, 3]], 8, 8, overdraw=True)  # one face needs clipping
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def jit() -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        out = {}
        for label in ("cold_compile", "cache_load"):
            res = subprocess.run(
                [sys.executable, "-c", _JIT_PROBE], env=env, capture_output=True, text=True, check=True
            )
            imp, first = map(float, res.stdout.split())
            out[f"{label}_first_call_s"] = round(first, 3)
            out[f"{label}_import_s"] = round(imp, 3)
        return out


def _ground_errors(near: float, far: float, height: float, quad: np.ndarray, size: int) -> tuple[np.ndarray, ...]:
    """Rasterize a quad in the plane y = 0 seen from ``height``; compare with exact rays.

    Returns, per covered pixel: the true view depth, the relative error of the depth
    reconstructed from ``ndc_z``, the error of ``ndc_z`` in units of 2**-52, and the
    relative error the exactly rounded NDC z of the true depth would give in float64 (the
    floor of any float64 NDC-z buffer) and in float32 (for comparison).
    """
    from rendergraph.render.raster import rasterize
    from rendergraph.render.transforms import look_at, perspective, transform_points

    proj = perspective(60.0, 1.0, near, far)
    view = look_at((0.0, height, 0.0), (0.0, height * 0.98, -1.0 * height))  # horizon just above centre
    frags = rasterize(transform_points(proj @ view, quad), [[0, 1, 2], [0, 2, 3]], size, size, cull="back")
    covered = frags.face_id >= 0
    # Ground truth in long double: the ray through each pixel centre meets y = 0.
    ld = np.longdouble
    j, i = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    ndc_x, ndc_y = (2 * j / size - 1)[covered].astype(ld), (1 - 2 * i / size)[covered].astype(ld)
    tan_half = ld(np.tan(np.radians(30.0)))
    d_view = np.stack([ndc_x * tan_half, ndc_y * tan_half, -np.ones_like(ndc_x)], axis=1)  # z_view = -1
    d_world = d_view @ np.asarray(view[:3, :3], dtype=ld)  # rows of view[:3, :3] are the camera axes
    true_depth = ld(height) / -d_world[:, 1]  # the hit's view depth, as d_view has z = -1
    n, f = ld(near), ld(far)

    def linear(z):
        return 2 * f * n / ((f + n) - z * (f - n))

    z = frags.ndc_z[covered].astype(ld)
    z_true = (f + n) / (f - n) - 2 * f * n / ((f - n) * true_depth)
    rel = np.abs(linear(z) / true_depth - 1).astype(np.float64)
    ulps = (np.abs(z - z_true) / ld(2.0**-52)).astype(np.float64)
    floor = np.abs(linear(z_true.astype(np.float64).astype(ld)) / true_depth - 1).astype(np.float64)
    floor32 = np.abs(linear(z_true.astype(np.float32).astype(ld)) / true_depth - 1).astype(np.float64)
    return true_depth.astype(np.float64), rel, ulps, floor, floor32


def precision(size: int = 512) -> list[dict]:
    """Relative error of reconstructed linear depth, for near/far ratios 1e-2 .. 1e-6.

    A 512 x 512 view of a ground plane covers depths from ~1.8 to ~900 times the camera
    height, so each ratio stacks several renders at heights growing by 500x until the
    union spans [near, far].  These quads lie in front of the near plane and inside the
    guard band (ordinary triangles).  Separately, one huge quad from behind the camera to
    4x the far distance (near-plane and guard-band clipping) shows the extra error of
    triangles far larger than the view: clip-space rounding of their vertices, relative
    to the depth seen, grows like 2**-53 * extent / depth.
    """
    rows = []
    for ratio in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6):
        near, far = 0.1, 0.1 / ratio
        depth, rel, ulps, floor, floor32 = [], [], [], [], []
        height = 1.01 * near / 1.7
        while True:
            lo, hi = max(1.7 * height, 1.01 * near), min(1000.0 * height, 0.99 * far)
            quad = np.array([[-0.7 * lo, 0, -lo], [0.7 * lo, 0, -lo], [0.7 * hi, 0, -hi], [-0.7 * hi, 0, -hi]])
            for acc, new in zip((depth, rel, ulps, floor, floor32), _ground_errors(near, far, height, quad, size)):
                acc.append(new)
            if hi >= 0.99 * far:
                break
            height *= 500.0
        depth, rel, ulps, floor, floor32 = (np.concatenate(a) for a in (depth, rel, ulps, floor, floor32))
        far_decade = depth >= far / 10
        e = 4.0 * far
        huge = np.array([[-e, 0, e], [e, 0, e], [e, 0, -e], [-e, 0, -e]])
        huge_rel = _ground_errors(near, far, 1.0, huge, size)[1]
        rows.append(
            {
                "near/far": ratio,
                "pixels": int(len(depth)),
                "depths": f"{depth.min():.3g}..{depth.max():.3g}",
                "median_rel": float(np.median(rel)),
                "max_rel": float(rel.max()),
                "max_rel_far_decade": float(rel[far_decade].max()),
                "max_ulps_ndc_z": float(ulps.max()),
                "float64_floor_max_rel": float(floor.max()),
                "float32_floor_max_rel": float(floor32.max()),
                "huge_quad_max_rel": float(huge_rel.max()),
            }
        )
    return rows


def gbuffer_precision(size: int = 256) -> list[dict]:
    """G-buffer depth and position against float64 ray/plane, for ground quads of growing size."""
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.render.raster import rasterize
    from rendergraph.render.raster.gather import interpolate_fast
    from rendergraph.render.transforms import transform_points
    from rendergraph.scene import Camera, Light, Material, MeshObject, Scene

    rows = []
    for half in (80.0, 1e3, 1e4, 1e5, 1e6):
        q = np.array([[0.0, 0.0, -half], [half, 0.0, 0.0], [0.0, 0.0, half], [-half, 0.0, 0.0]])
        obj = MeshObject.from_arrays("ground", q, np.array([[0, 2, 1], [0, 3, 2]]), np.tile([0.0, 1.0, 0.0], (4, 1)))
        cam = Camera(position=(0.0, 1.5, 0.0), target=(0.0, 1.5 - np.tan(np.radians(8.0)), -1.0), fov_y_deg=50.0,
                     near=0.5, far=662.0, width=size, height=size)
        scene = Scene(cam, (Light("ambient"),), (obj,), (Material("m"),), name="ground")
        g = render_gbuffer(scene, outputs=("position", "depth"))
        proj, view = cam.projection_matrix(), cam.view_matrix()
        jj, ii = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
        d = np.stack([(2 * jj / size - 1) / proj[0, 0], (1 - 2 * ii / size) / proj[1, 1], -np.ones(jj.shape)], -1)
        n = view[:3, :3] @ [0.0, 1.0, 0.0]
        with np.errstate(divide="ignore"):
            t = (n @ view[:3, 3]) / (d @ n)
        ok = np.isfinite(g["depth"][..., 0]) & (t > 0)
        ref_p = (t[..., None] * d)[ok]
        rel_d = np.abs(g["depth"][..., 0][ok] - t[ok]) / t[ok]
        rel_p = np.linalg.norm(g["position"][ok] - ref_p, axis=1) / np.linalg.norm(ref_p, axis=1)
        # The method used before: the vertices' view positions interpolated with float32 barycentrics.
        pos_view = transform_points(view, obj.positions)[:, :3]
        frags = rasterize(transform_points(proj, pos_view), obj.faces, size, size, cull="none")
        old = interpolate_fast(pos_view, obj.faces, frags.face_id, frags.bary)
        rel_old = np.abs(-old[..., 2][ok] - t[ok]) / t[ok]
        rows.append({"ground half-size": half, "depths": f"{t[ok].min():.3g}..{t[ok].max():.4g}",
                     "max_rel_depth": float(rel_d.max()), "median_rel_depth": float(np.median(rel_d)),
                     "max_rel_position": float(rel_p.max()), "interpolated_max_rel_depth": float(rel_old.max())})
    return rows


def _table(rows: list[dict]) -> str:
    keys = list(rows[0])
    cells = [[str(k) for k in keys]]
    cells += [[f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in keys] for r in rows]
    width = [max(len(c[i]) for c in cells) for i in range(len(keys))]
    return "\n".join("  ".join(c[i].ljust(width[i]) for i in range(len(keys))) for c in cells)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of tables")
    ap.add_argument("--only", choices=["timing", "jit", "precision", "gbuffer"], help="run one section")
    ap.add_argument("--repeat", type=int, default=15, help="timed calls per case and thread count (default 15)")
    args = ap.parse_args(argv)
    import numba

    report: dict = {"numba": numba.__version__, "numpy": np.__version__, "threads": numba.get_num_threads()}
    if args.only in (None, "jit"):
        report["jit"] = jit()
    if args.only in (None, "timing"):
        report["timing"] = timing(args.repeat)
    if args.only in (None, "precision"):
        report["precision"] = precision()
    if args.only in (None, "gbuffer"):
        report["gbuffer"] = gbuffer_precision()
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"numba {report['numba']}, numpy {report['numpy']}, {report['threads']} threads")
    for section in ("jit", "timing", "precision", "gbuffer"):
        if section in report:
            print(f"\n## {section}")
            data = report[section]
            print(_table(data if isinstance(data, list) else [data]))


if __name__ == "__main__":
    main()

"""Accuracy of ``depth_to_normal`` against analytic normals, by mode and grid spacing.

Two surfaces with closed-form normals:

* **sine** -- ``z = -5 + 0.15 sin(2x) cos(2y)`` over ``[-2, 2]^2``, orthographic view, so
  only the difference scheme is measured (grid spacing ``h = 4 / N``);
* **sphere** -- a unit sphere 3 units in front of a 50-degree perspective camera, ray-cast
  per pixel (silhouette pixels included).

Depth is stored as float32, as the G-buffer writes it.  Prints a Markdown table (angular
error in degrees: mean and 95th percentile over covered pixels) and, with ``--json``, JSON.

    python benchmarks/depth_to_normal.py
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from common import machine  # noqa: F401 - puts the repository on sys.path

from rendergraph.render.depth_to_normal import MODES, depth_to_normal
from rendergraph.render.transforms import orthographic, perspective

SIZES = (32, 64, 128, 256, 512)


def sine(n: int):
    half, amp, k = 2.0, 0.15, 2.0
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(c * half, -c * half)
    h = amp * np.sin(k * x) * np.cos(k * y)
    nrm = np.stack([-amp * k * np.cos(k * x) * np.cos(k * y), amp * k * np.sin(k * x) * np.sin(k * y),
                    np.ones_like(h)], -1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    return (5.0 - h)[..., None].astype(np.float32), orthographic(-half, half, -half, half, 0.1, 20.0), nrm


def sphere(n: int):
    fov, dist = 50.0, 3.0
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    t = np.tan(np.radians(fov) / 2)
    x, y = np.meshgrid(c * t, -c * t)
    d = np.stack([x, y, -np.ones_like(x)], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    centre = np.array([0.0, 0.0, -dist])
    b = d @ centre
    disc = b * b - (centre @ centre - 1.0)
    hit = disc > 0
    s = np.where(hit, b - np.sqrt(np.where(hit, disc, 0.0)), 0.0)
    p = d * s[..., None]
    depth = np.where(hit, -p[..., 2], np.inf)[..., None].astype(np.float32)
    return depth, perspective(fov, 1.0, 0.1, 20.0), np.where(hit[..., None], p - centre, 0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for name, field in (("sine", sine), ("sphere", sphere)):
        for n in SIZES:
            depth, proj, exact = field(n)
            covered = np.isfinite(depth[..., 0])
            row = {"surface": name, "N": n, "h": 4.0 / n if name == "sine" else None}
            for mode in MODES:
                t = time.perf_counter()
                got = depth_to_normal(depth, proj, mode=mode).astype(np.float64)
                ms = (time.perf_counter() - t) * 1e3
                err = np.degrees(np.arccos(np.clip(np.sum(got[covered] * exact[covered], -1), -1.0, 1.0)))
                row[mode] = (round(float(err.mean()), 4), round(float(np.percentile(err, 95)), 4), round(ms, 1))
            rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print("| surface | N | " + " | ".join(f"{m} mean / p95" for m in MODES) + " |")
    print("| --- | --- | " + " | ".join("---" for _ in MODES) + " |")
    for r in rows:
        cells = " | ".join(f"{r[m][0]:.3f} / {r[m][1]:.3f}" for m in MODES)
        print(f"| {r['surface']} | {r['N']} | {cells} |")
    print()
    print("time per call (ms) at N = 512: " + ", ".join(f"{m} {rows[len(SIZES) - 1][m][2]}" for m in MODES))


if __name__ == "__main__":
    main()

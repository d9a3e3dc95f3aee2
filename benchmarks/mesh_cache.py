"""A mesh file's load in a new process, without and with the mesh cache (``rendergraph.scene.meshcache``).

For the ``bunny1m`` PLY (the bunny subdivided four times: 940k triangles, 17.9 MB), each
measurement runs in a fresh Python process with its own empty cache directory
(``$RENDERGRAPH_CACHE_DIR``): ``cold`` is the first load (parse, checks, repairs, and storing
the entry), ``warm`` a load by another process afterwards; each child times ``load_scene``
alone (from before the call to after it, imports excluded), wall and CPU.  Also the costs the
key's design weighs: hashing the file with SHA-256 and BLAKE2b, reading it, and ``os.stat``.
Prints JSON (medians of --repeat children).

    python benchmarks/mesh_cache.py [--scene bunny1m] [--repeat 5]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import ROOT, scene_path

CHILD = """
import json, sys, time
from rendergraph.scene import load_scene
t, c = time.perf_counter(), time.process_time()
scene = load_scene(sys.argv[1])
wall, cpu = time.perf_counter() - t, time.process_time() - c
print(json.dumps({"wall_ms": wall * 1e3, "cpu_ms": cpu * 1e3, "trimesh_imported": "trimesh" in sys.modules,
                  "triangles": sum(len(o.faces) for o in scene.objects)}))
"""


def child(source: str, cache_dir: str) -> dict:
    env = dict(os.environ, RENDERGRAPH_CACHE_DIR=cache_dir, PYTHONPATH=str(ROOT))
    env.pop("RENDERGRAPH_MESH_CACHE", None)
    out = subprocess.run([sys.executable, "-c", CHILD, source], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def hashing(path: Path, repeat: int) -> dict:
    data = path.read_bytes()

    def ms(fn) -> float:
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return round(statistics.median(times) * 1e3, 2)

    return {"file_mb": round(len(data) / 1e6, 1), "sha256_ms": ms(lambda: hashlib.sha256(data).digest()),
            "blake2b_ms": ms(lambda: hashlib.blake2b(data).digest()), "read_ms": ms(path.read_bytes),
            "stat_ms": ms(lambda: os.stat(path))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="bunny1m")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    source = scene_path(args.scene)
    colds, warms, entry_bytes = [], [], 0
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory(prefix="rendergraph-meshcache-") as tmp:
            colds.append(child(source, tmp))
            warms.append(child(source, tmp))
            entry_bytes = sum(p.stat().st_size for p in Path(tmp).rglob("*.rgc"))
    med = lambda runs, k: round(statistics.median(r[k] for r in runs), 1)  # noqa: E731
    print(json.dumps({
        "scene": args.scene, "triangles": warms[0]["triangles"],
        "cold": {"wall_ms": med(colds, "wall_ms"), "cpu_ms": med(colds, "cpu_ms")},
        "warm": {"wall_ms": med(warms, "wall_ms"), "cpu_ms": med(warms, "cpu_ms"),
                 "trimesh_imported": any(r["trimesh_imported"] for r in warms)},
        "entry_mb": round(entry_bytes / 1e6, 1),
        "hashing": hashing(Path(source), 5) if os.path.isfile(source) else None,
        "repeat": args.repeat,
    }, indent=2))


if __name__ == "__main__":
    main()

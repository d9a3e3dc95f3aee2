"""Shared helpers for the benchmark scripts: scenes, timing, peak memory."""

from __future__ import annotations

import os
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
# shared/ sits next to the repository; a git worktree under wt/ has it one level further up.
SHARED_MESHES = next((p / "shared" / "data" / "meshes" for p in (ROOT.parent, ROOT.parent.parent)
                      if (p / "shared" / "data" / "meshes").is_dir()), ROOT.parent / "shared" / "data" / "meshes")
# scenes/bunny.json and scenes/seed_teapot.json name their meshes bare; the scene loader also
# looks in $RENDERGRAPH_MESH_PATH (set here for the benchmark and its subprocesses).
os.environ.setdefault("RENDERGRAPH_MESH_PATH", str(SHARED_MESHES))


def scene_path(name: str) -> str:
    """A scene source for ``name``: ``teapot`` (built in), ``bunny`` (shared mesh) or ``bunny1m``
    (the bunny subdivided four times, written once to a temporary PLY)."""
    if name == "teapot":
        return "builtin:teapot"
    bunny = SHARED_MESHES / "bunny.obj"
    if not bunny.exists():
        raise SystemExit(f"{bunny} not found: the bunny cases need ../shared/data/meshes")
    if name == "bunny":
        return str(bunny)
    if name == "bunny1m":
        out = Path(tempfile.gettempdir()) / "rendergraph-bunny1m.ply"
        if not out.exists():
            import trimesh

            m = trimesh.load(bunny, process=False, force="mesh")
            v, f = m.vertices, m.faces
            for _ in range(4):
                v, f = trimesh.remesh.subdivide(v, f)
            trimesh.Trimesh(v, f, process=False).export(out)
        return str(out)
    raise SystemExit(f"unknown scene {name!r}")


def median_ms(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, result = [], None
    for _ in range(repeat):
        result = None
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3, result


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, in MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def threads() -> int:
    import numba

    return numba.get_num_threads()


def machine() -> dict[str, Any]:
    import numba
    import numpy

    return {"cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(), "numpy": numpy.__version__,
            "numba": numba.__version__, "python": sys.version.split()[0]}

"""What ``rendergraph render`` costs beyond the look itself: staging a model, and a turntable's frames.

* **staging** (``stage_model``) of a generated model at several sizes: the load (trimesh and
  the checks), the framing (``fit_camera`` solves the distance over every vertex, for one view
  and for a 36-frame orbit) and the whole call, median of ``--repeat``;
* **a turntable** of ``--frames`` frames of ``--look`` at ``--size``: frame 0, the median of
  the others, and which nodes ran or came from the cache in frames 1..N-1 (with the
  scene-fitted shadow maps ``render --frames`` asks for, ``turntable_overrides``).

Prints JSON.

    python benchmarks/render_model.py [--look deferred] [--size 512] [--frames 12] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from common import machine, median_ms


def _model(folder: Path, subdivisions: int) -> Path:
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    mesh.vertices *= [2.0, 0.6, 1.0]  # long and low, like the models that came out small
    path = folder / f"ico{subdivisions}.ply"
    path.write_bytes(mesh.export(file_type="ply"))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--look", default="deferred")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from rendergraph import Executor, Graph
    from rendergraph.frames import orbit_angles, run_frames, turntable_jobs, turntable_overrides
    from rendergraph.scene.framing import fit_camera
    from rendergraph.scene.loader import load_scene_info
    from rendergraph.scene.stage import stage_model

    out: dict = {"machine": machine(), "staging": []}
    with tempfile.TemporaryDirectory() as tmp:
        for sub in (4, 6, 8):
            path = _model(Path(tmp), sub)
            load_ms, loaded = median_ms(lambda: load_scene_info(path), args.repeat)
            points = loaded.scene.geometry().positions
            one_ms, _ = median_ms(lambda: fit_camera(points), args.repeat)
            orbit_ms, _ = median_ms(lambda: fit_camera(points, orbits_deg=orbit_angles(36, 360.0)), args.repeat)
            stage_ms, _ = median_ms(lambda: stage_model(path), args.repeat)
            out["staging"].append({"vertices": len(points), "triangles": loaded.scene.geometry().n_faces,
                                   "load_ms": round(load_ms, 1), "fit_one_view_ms": round(one_ms, 1),
                                   "fit_36_frame_orbit_ms": round(orbit_ms, 1), "stage_model_ms": round(stage_ms, 1)})

        path = _model(Path(tmp), 6)
        graph = Graph.load(f"builtin:{args.look}")
        angles = orbit_angles(args.frames, 360.0)
        scene = stage_model(path, size=(args.size, args.size), orbits_deg=angles)
        Executor().run(graph, scene=scene.with_resolution(64, 64))  # numba warm-up
        times, statuses = [], {}
        t = time.perf_counter()
        for job, result in run_frames(graph, turntable_jobs(args.frames, 360.0), scene=scene,
                                      overrides=turntable_overrides(graph)):
            times.append((time.perf_counter() - t) * 1e3)
            t = time.perf_counter()
            if job.index:
                for n in result.nodes:
                    statuses.setdefault(n.node, {}).setdefault(n.status, 0)
                    statuses[n.node][n.status] += 1
        out["turntable"] = {"look": args.look, "size": args.size, "frames": args.frames,
                            "triangles": scene.geometry().n_faces, "frame0_ms": round(times[0], 1),
                            "median_ms_frames_1_on": round(statistics.median(times[1:]), 1),
                            "statuses_frames_1_on": statuses}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

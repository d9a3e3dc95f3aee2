"""What the guarded scene view and the per-part keys cost.

Prints JSON: nanoseconds per attribute read through a :class:`~rendergraph.scene.parts.SceneView`
against the scene itself (and for building one view), and the default look
(``graphs/deferred.json``) on the teapot, fully cached and after a camera move, with the
guard on and with it switched off (``Scene.part_view`` returning the scene itself), as
medians of interleaved runs.

    python benchmarks/scene_parts.py [--size 256] [--repeat 15]
"""

from __future__ import annotations

import argparse
import json
import statistics
import timeit

from common import ROOT, machine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    from rendergraph import Executor, Graph
    from rendergraph.scene import load_scene
    from rendergraph.scene.model import Scene

    scene = load_scene("builtin:teapot")
    view = scene.part_view(frozenset({"camera", "lights"}), "pass 'bench'")
    n = 200_000
    ns = {
        "scene.camera": timeit.timeit(lambda: scene.camera, number=n) / n * 1e9,
        "view.camera": timeit.timeit(lambda: view.camera, number=n) / n * 1e9,
        "view.lights": timeit.timeit(lambda: view.lights, number=n) / n * 1e9,
        "build a view": timeit.timeit(lambda: scene.part_view(frozenset({"camera"}), "x"), number=n) / n * 1e9,
    }

    g = Graph.load(ROOT / "graphs" / "deferred.json")
    sets = [f"scene.width={args.size}", f"scene.height={args.size}"]
    guarded = Scene.part_view

    def unguarded(self, parts, reader):
        return self

    ex = {"on": Executor(), "off": Executor()}
    for e in ex.values():
        e.run(g, overrides=sets)
    cached = {"on": [], "off": []}
    moved = {"on": [], "off": []}
    for i in range(args.repeat):
        for mode in ("on", "off"):
            Scene.part_view = guarded if mode == "on" else unguarded
            cached[mode].append(ex[mode].run(g, overrides=sets).seconds * 1e3)
            moved[mode].append(ex[mode].run(g, overrides=[*sets, f"scene.orbit_deg={i + 1}"]).seconds * 1e3)
    Scene.part_view = guarded
    ms = {f"{what}_guard_{mode}_ms": round(statistics.median(v[mode]), 2)
          for what, v in (("cached_run", cached), ("camera_move", moved)) for mode in ("on", "off")}
    print(json.dumps({"machine": machine(), "size": args.size, "ns_per_read": {k: round(v, 1) for k, v in ns.items()},
                      **ms}, indent=2))


if __name__ == "__main__":
    main()

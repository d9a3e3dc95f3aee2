"""The up-front memory estimate against what each shipped graph really uses, per node and per run.

    python benchmarks/memory_estimate.py [--size 1024] [--graphs phong,deferred] [--markdown]

Each graph runs in a fresh process (numba kernels and the scene warmed up first at 16x16) at
``--size`` square (times the graph's own supersampling).  Around every node the process's
peak resident memory is reset (``/proc/self/clear_refs``) and read back (``VmHWM``), so a
node's *measured* need is its peak minus the resident memory when it started; its *working*
memory is that less the bytes of the outputs it returned, per pixel of its largest output.
The run's measured peak is the highest of those high-water marks less the resident memory
before the run.  Printed per node: pass, frame, outputs, measured working bytes per pixel and the
estimate's (``Pass.working_bytes``); per graph: the estimate
(:meth:`rendergraph.Executor.estimate`) and the measured peak.  Linux only.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _status(field: str) -> int:
    text = Path("/proc/self/status").read_text()
    return int(re.search(rf"^{field}:\s+(\d+) kB", text, re.M).group(1)) * 1024


def _reset_peak() -> None:
    Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS


def child(graph_name: str, size: int) -> None:
    """Measure one graph (run in its own process)."""
    import numpy as np

    from rendergraph import Executor, Graph
    from rendergraph.observers import RunObserver

    graph = Graph.load(ROOT / "graphs" / f"{graph_name}.json")
    small = ["scene.width=16", "scene.height=16"]
    Executor(memory_cache_bytes=0).run(graph, overrides=small)  # compile kernels, load the scene

    class PerNode(RunObserver):
        def __init__(self) -> None:
            self.rows: list[dict] = []
            self.highest = 0  # the largest absolute high-water mark seen: the run's peak

        def on_node_start(self, node):  # noqa: ANN001, ANN201
            _reset_peak()
            self._start = _status("VmRSS")

        def on_node_end(self, node, report, values):  # noqa: ANN001, ANN201
            high = _status("VmHWM")
            self.highest = max(self.highest, high)
            peak = high - self._start
            out = sum(int(getattr(v, "nbytes", 0) or 0) for v in values.values())
            arrays = [v if isinstance(v, np.ndarray) else getattr(v, "depth", getattr(v, "ranks", None))
                      for v in values.values()]  # a shadow map's depth, a Cryptomatte's ranks
            frames = [a.shape[:2] for a in arrays if isinstance(a, np.ndarray)]
            pixels = max((f[0] * f[1] for f in frames), default=0)
            self.rows.append({"node": node.id, "pass": node.pass_cls.name, "status": report.status,
                              "pixels": pixels, "output_bytes": out, "measured_bytes": peak,
                              "working_per_pixel": round(max(0, peak - out) / pixels, 1) if pixels else None,
                              "estimated_per_pixel": round(estimate.node(node.id).working_bytes / pixels, 1)
                              if pixels else None})

    overrides = [f"scene.width={size}", f"scene.height={size}"]
    # Every Cryptomatte too (the shipped graph requests only the image unless asked).
    outputs = [str(r) for r in graph.outputs] + [f"{n.id}.object" for n in graph.nodes.values()
                                                  if n.pass_name == "cryptomatte"]
    ex = Executor(memory_cache_bytes=2 << 30)
    estimate = ex.estimate(graph, overrides=overrides, outputs=outputs)
    observer = PerNode()
    _reset_peak()
    before = _status("VmRSS")
    ex.run(graph, overrides=overrides, outputs=outputs, observers=[observer])
    measured = max(observer.highest, _status("VmHWM")) - before
    print(json.dumps({"graph": graph_name, "size": size, "estimate_bytes": estimate.peak_bytes,
                      "measured_bytes": measured, "ratio": round(estimate.peak_bytes / max(measured, 1), 2),
                      "nodes": observer.rows}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--graphs", default="")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.size)
        return
    names = args.graphs.split(",") if args.graphs else sorted(p.stem for p in (ROOT / "graphs").glob("*.json"))
    results = []
    for name in names:
        proc = subprocess.run([sys.executable, __file__, "--child", name, "--size", str(args.size)],
                              capture_output=True, text=True, cwd=ROOT)
        if proc.returncode != 0:
            print(json.dumps({"graph": name, "error": proc.stderr.strip().splitlines()[-1:]}))
            continue
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        results.append(result)
        if not args.markdown:
            print(json.dumps(result))
    if args.markdown:
        which = f" --graphs {args.graphs}" if args.graphs else ""
        print(f"{args.size}x{args.size}, `python benchmarks/memory_estimate.py --size {args.size}{which} --markdown`\n")
        print("| graph | estimate | measured peak | estimate / measured |\n| --- | --- | --- | --- |")
        for r in results:
            print(f"| {r['graph']} | {r['estimate_bytes'] / 1e6:.0f} MB | {r['measured_bytes'] / 1e6:.0f} MB | "
                  f"{r['ratio']} |")
        worst: dict[str, tuple[float, float]] = {}
        for r in results:
            for n in r["nodes"]:
                if n["status"] == "ran" and n["working_per_pixel"] is not None:
                    seen = worst.get(n["pass"], (0.0, 0.0))
                    worst[n["pass"]] = (max(seen[0], n["working_per_pixel"]), max(seen[1], n["estimated_per_pixel"]))
        print("\n| pass | working bytes per output pixel: measured (largest) | estimated |\n| --- | --- | --- |")
        for name, (got, estimated) in sorted(worst.items()):
            print(f"| {name} | {got:.1f} | {estimated:.1f} |")


if __name__ == "__main__":
    main()

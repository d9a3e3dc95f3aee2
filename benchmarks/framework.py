"""Framework overhead on a generated graph of trivial passes.

Prints JSON: compile (validate + prune + schedule) time, executor overhead per node, a cold
run, a fully cached re-run and a re-run after one leaf parameter change, in memory and with
the on-disk cache.

    python benchmarks/framework.py [--nodes 200] [--size 512] [--repeat 5]
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rendergraph import (  # noqa: E402
    BufferSpec,
    Executor,
    Graph,
    Input,
    Output,
    Pass,
    compile_graph,
    param,
    register_pass,
)

SCALAR = BufferSpec("float32", 1, "scalar")


@register_pass("bench_mix")
class BenchMix(Pass):
    """a * w + b (b optional): one cheap whole-buffer numpy op."""

    a = Input(BufferSpec("float32", 1, "any", "any"))
    b = Input(BufferSpec("float32", 1, "any", "any"), optional=True, default="0")
    out = Output(SCALAR)

    @dataclass(frozen=True)
    class Params:
        w: float = param(0.5)

    def run(self, a, b):
        out = a * np.float32(self.params.w)
        if b is not None:
            out += b
        return {"out": out}


def make_graph(n: int, size: int, seed: int = 0) -> Graph:
    """A random layered DAG: node i reads one or two of the previous 8 nodes."""
    rng = np.random.default_rng(seed)
    g = Graph("bench")
    g.add("n0", "constant", width=size, height=size, fill=1.0)
    port = {"n0": "value"}
    for i in range(1, n):
        lo = max(0, i - 8)
        picks = rng.choice(np.arange(lo, i), size=min(2, i - lo), replace=False)
        inputs = {"a": f"n{picks[0]}.{port[f'n{picks[0]}']}"}
        if len(picks) > 1:
            inputs["b"] = f"n{picks[1]}.{port[f'n{picks[1]}']}"
        g.add(f"n{i}", "bench_mix", inputs, w=float(rng.uniform(0.1, 0.9)))
        port[f"n{i}"] = "out"
    g.request(f"n{n - 1}.out", f"n{n - 2}.out")
    return g


def timed(fn, repeat: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeat):
        result = None  # free the previous run's buffers outside the timed region
        gc.collect()
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=200)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    g = make_graph(args.nodes, args.size)
    n_run = len(compile_graph(g).order)

    compile_s, _ = timed(lambda: compile_graph(g), args.repeat)

    def cold():
        return Executor(memory_cache_bytes=4 << 30).run(g)

    cold_s, cold_result = timed(cold, args.repeat)
    pass_s = sum(n.seconds for n in cold_result.nodes)
    overhead_per_node = (cold_s - pass_s) / n_run

    ex = Executor(memory_cache_bytes=4 << 30)
    ex.run(g)
    cached_s, cached_result = timed(lambda: ex.run(g), args.repeat)
    assert {n.status for n in cached_result.nodes} <= {"cached", "pruned"}

    leaf = cold_result.plan.requested[0].node
    counter = [0]

    def leaf_change():
        counter[0] += 1  # a value never seen before, so the leaf is never a cache hit
        g.set_param(leaf, "w", 0.1 + 1e-3 * counter[0])
        return ex.run(g)

    leaf_s, leaf_result = timed(leaf_change, args.repeat)
    assert leaf_result.ran() == [leaf], leaf_result.ran()

    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        Executor(cache_dir=d, memory_cache_bytes=0).run(g)
        disk_cold_s = time.perf_counter() - t
        disk_warm_s, warm = timed(lambda: Executor(cache_dir=d, memory_cache_bytes=0).run(g), args.repeat)
        assert not warm.ran()

    # The per-output NaN/Inf check the executor runs, on one of these buffers.
    buf = np.random.default_rng(0).random((args.size, args.size, 1), dtype=np.float32)
    t = time.perf_counter()
    for _ in range(200):
        SCALAR.check_array(buf)
    check_s = (time.perf_counter() - t) / 200

    print(json.dumps({
        "nodes": args.nodes, "nodes_run": n_run, "buffer": f"{args.size}x{args.size}x1 float32",
        "compile_ms": round(compile_s * 1e3, 3),
        "compile_us_per_node": round(compile_s / args.nodes * 1e6, 2),
        "executor_overhead_us_per_node": round(overhead_per_node * 1e6, 2),
        "of_which_output_check_us": round(check_s * 1e6, 2),
        "cold_run_ms": round(cold_s * 1e3, 2),
        "pass_time_ms": round(pass_s * 1e3, 2),
        "cached_rerun_ms": round(cached_s * 1e3, 2),
        "cached_rerun_fraction_of_cold": round(cached_s / cold_s, 4),
        "leaf_change_rerun_ms": round(leaf_s * 1e3, 2),
        "disk_cache_cold_ms": round(disk_cold_s * 1e3, 2),
        "disk_cache_warm_ms": round(disk_warm_s * 1e3, 2),
    }, indent=2))


if __name__ == "__main__":
    main()

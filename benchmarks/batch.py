"""Batches in-process and on Dask workers: a turntable and a sweep, cold and against a warm cache.

Two batches of the issue's size:

* **turntable**: 32 frames of the default look (``deferred``) of the staged teapot at
  512x512, as ``rendergraph render builtin:teapot --frames 32`` runs them (the scene-fitted
  shadow map shared by every frame);
* **sweep**: ``rendergraph sweep`` of GTAO ``steps`` x ``radius`` (4 x 4) on the teapot at
  512x512 against the ray-traced reference (64 rays, to keep the reference from dominating),
  one timed run per setting (``repeat=1``).

* **grid**: the sweep's 16 settings as plain jobs (what a ``JOBS.json`` with ``vary`` runs):
  the sweep less its reference, which is one job and so its serial part.

Each runs in three places -- **in-process** (one executor, numba's threads on every core, no
disk cache: ``render --frames`` without ``--cache``; the turntable also **in-process with the
cache**, which stores every output), **1 worker** and **2 workers** (``LocalCluster``
processes, one numba thread each, a shared cache storing the jobs' requested outputs) -- with
a new, empty disk cache every time, and the workers' executors and process memo emptied
(``reset``), so each run is cold but for the compiled kernels: the clusters are started and
every worker primed (numba's kernels loaded) before timing, and that start-up is reported
apart.  The rounds are interleaved (in-process, 1 worker, 2 workers, then again) so the
ratios come from one sitting of a shared machine; the load average is printed with them.
**Per-task overhead** is measured on empty tasks (``noop_work``: each still carries its
graph and overrides), in a row on each cluster.

Then, on 2 workers: the same batch **without warm tasks** (what the shared nodes cost when
every worker computes them itself), and **re-runs against the warm cache** -- with the
workers' memory kept, and with it emptied (every output then read from disk).  Cache
traffic is counted on the workers (bytes each ``DiskCache.get``/``put`` moved), and
``overhead`` is the wall time per task that is not spent inside a task's work or the
client's own planning.

Prints JSON.  ``python benchmarks/batch.py [--rounds 2] [--frames 32] [--size 512] [--only turntable|sweep|grid]
[--noop-tasks 200]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from common import machine

STEPS = (2, 4, 8, 16)
RADII = (0.25, 0.5, 1.0, 2.0)


# -- run on every worker (and here) ----------------------------------------------------------------

def count_cache_traffic() -> None:
    """Count the bytes the disk cache moves in this process (patches ``DiskCache`` once; the
    counts live on the class, since these functions reach the workers pickled by value)."""
    from rendergraph.cache import DiskCache

    if getattr(DiskCache, "_counted", False):
        return
    get, put = DiskCache.get, DiskCache.put
    DiskCache._traffic = _TRAFFIC = {"read": 0, "written": 0, "reads": 0, "writes": 0}

    def counted_get(self, key, spec, **kw):  # noqa: ANN001, ANN202
        value = get(self, key, spec, **kw)
        if value is not None:
            _TRAFFIC["reads"] += 1
            _TRAFFIC["read"] += os.path.getsize(self.path(key))
        return value

    def counted_put(self, key, value, spec, **kw):  # noqa: ANN001, ANN202
        stored = put(self, key, value, spec, **kw)
        if stored:
            _TRAFFIC["writes"] += 1
            _TRAFFIC["written"] += os.path.getsize(self.path(key))
        return stored

    DiskCache.get, DiskCache.put, DiskCache._counted = counted_get, counted_put, True


def take_traffic() -> dict[str, int]:
    from rendergraph.cache import DiskCache

    counts = DiskCache._traffic
    out = dict(counts)
    for k in counts:
        counts[k] = 0
    return out


def reset() -> None:
    """Forget every executor, its memory cache and the process memo (compiled kernels stay)."""
    import gc

    from rendergraph import batch
    from rendergraph.memo import MEMO

    batch._EXECUTORS.clear()
    MEMO.clear()
    gc.collect()


def prime() -> float:
    """Load numba's compiled kernels of the looks measured here (a tiny run of each)."""
    from rendergraph import Executor, Graph

    t = time.perf_counter()
    ex = Executor(memory_cache_bytes=0)
    for look, extra in (("deferred", ["sun_map.fit=scene"]), ("gtao", []), ("ao_reference", ["ao.samples=2"])):
        ex.run(Graph.load(f"builtin:{look}"), overrides=["scene.width=16", "scene.height=16", *extra])
    return time.perf_counter() - t


def noop_work(executor: Any, job: Any, progress: Any = None) -> None:
    """A job that does nothing on its worker: what is left of its wall time is the batch's
    own cost per task (Dask's scheduling, sending the task and its graph, the result back,
    the worker's executor lookup and its progress event)."""
    return None


# -- the two batches -----------------------------------------------------------------------------------


def turntable(frames: int, size: int) -> tuple[Any, Any]:
    from rendergraph import Graph
    from rendergraph.batch import Job
    from rendergraph.frames import orbit_angles, scene_nodes, turntable_jobs, turntable_overrides
    from rendergraph.scene.stage import stage_model

    graph = Graph.load("builtin:deferred")
    scene = stage_model("builtin:teapot", size=(size, size), orbits_deg=orbit_angles(frames, 360.0))
    shared = turntable_overrides(graph)
    jobs = [Job(graph, scene=scene, overrides=(*shared, *f.overrides), label=f"frame {f.index + 1}")
            for f in turntable_jobs(frames, 360.0, nodes=scene_nodes(graph))]
    return jobs, scene


def grid_jobs(size: int) -> list[Any]:
    """The sweep's settings as plain jobs (what ``rendergraph batch`` with ``vary`` runs)."""
    from rendergraph import Graph
    from rendergraph.batch import Job

    g = Graph.load("builtin:gtao")
    return [Job(g, overrides=(f"scene.width={size}", f"scene.height={size}", f"ao.steps={s}", f"ao.radius={r}"),
                label=f"steps {s} radius {r}") for s in STEPS for r in RADII]


def overhead(place: Place, n: int, jobs: list[Any], cache_dir: str) -> dict[str, Any]:
    """Per-task overhead: ``n`` jobs whose work is nothing (each carrying the turntable's
    graph and overrides), one round to warm the path, then one timed."""
    import dataclasses

    from rendergraph.batch import raise_for_failures

    empty = [dataclasses.replace(jobs[i % len(jobs)], scene=None, work=noop_work, label=f"noop {i}")
             for i in range(n)]
    batch = place.batch(cache_dir)
    batch.run(empty[:8], warm=False)
    t = time.perf_counter()
    outcomes = batch.run(empty, warm=False)
    wall = time.perf_counter() - t
    raise_for_failures(outcomes)
    inside = sum(o.seconds for o in outcomes)
    return {"tasks": n, "wall_s": round(wall, 3), "per_task_ms": round(wall / n * 1e3, 2),
            "inside_tasks_ms": round(inside / n * 1e3, 3)}


def run_turntable(batch: Any, jobs: list[Any], warm: bool = True) -> dict[str, Any]:
    from rendergraph.batch import raise_for_failures

    t = time.perf_counter()
    outcomes = batch.run(jobs, warm=warm)
    wall = time.perf_counter() - t
    raise_for_failures(outcomes)
    return {"wall_s": wall, "outcomes": outcomes}


def run_sweep(batch: Any, size: int) -> dict[str, Any]:
    from rendergraph import Graph
    from rendergraph.cli.sweep import sweep

    ref = Graph.load("builtin:ao_reference")
    ref.set_param("ao", "samples", 64)
    t = time.perf_counter()
    res = sweep(Graph.load("builtin:gtao"), [f"ao.steps={','.join(map(str, STEPS))}",
                                             f"ao.radius={','.join(map(str, RADII))}"],
                ref, "ao_blur.ao", reference_port="ao.ao", mask="gb.mask",
                overrides=[f"scene.width={size}", f"scene.height={size}"], repeat=1, batch=batch)
    wall = time.perf_counter() - t
    assert len(res.rows) == len(STEPS) * len(RADII)
    return {"wall_s": wall, "rows": res.rows}


# -- driving -----------------------------------------------------------------------------------------


class Place:
    """One place a batch runs: in-process (with or without the disk cache), or a local
    cluster of ``workers``."""

    def __init__(self, workers: int | None, *, cache: bool = True) -> None:
        from rendergraph.batch import Batch

        self.workers = workers
        self.cache = cache
        self.name = ("in_process" + ("_cache" if cache else "")) if workers is None else \
            f"{workers}_worker{'s' if workers > 1 else ''}"
        t = time.perf_counter()
        self.cluster = Batch.open(workers=workers, dashboard=False) if workers else None
        self.start_s = time.perf_counter() - t
        count_cache_traffic()  # the client's too: a re-run's jobs are read from the cache there
        if self.cluster is not None:
            client = self.cluster.client
            client.run(count_cache_traffic)
            t = time.perf_counter()
            self.prime_s = max(client.run(prime).values())
            self.prime_wall_s = time.perf_counter() - t
        else:
            count_cache_traffic()
            self.prime_s = self.prime_wall_s = prime()

    def batch(self, cache_dir: str) -> Any:
        from rendergraph import Executor
        from rendergraph.batch import Batch, WorkerConfig

        if self.cluster is None:
            reset()
            return Batch(executor=Executor(cache_dir=cache_dir if self.cache else None))
        self.cluster.client.run(reset)
        return Batch(client=self.cluster.client, config=WorkerConfig(cache_dir=cache_dir))

    def traffic(self) -> dict[str, int]:
        if self.cluster is None:
            return take_traffic()
        total: dict[str, int] = take_traffic()
        for t in self.cluster.client.run(take_traffic).values():
            for k, v in t.items():
                total[k] = total.get(k, 0) + v
        return total

    def close(self) -> None:
        if self.cluster is not None:
            self.cluster.close()


def summarise(wall: list[float]) -> dict[str, float]:
    return {"median_s": round(statistics.median(wall), 3), "min_s": round(min(wall), 3),
            "runs_s": [round(w, 3) for w in wall]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--frames", type=int, default=32)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--only", choices=("turntable", "sweep", "grid"))
    ap.add_argument("--noop-tasks", type=int, default=200, help="empty tasks for the per-task overhead")
    args = ap.parse_args()

    report: dict[str, Any] = {"machine": machine(), "load_before": os.getloadavg()}
    places = [Place(None, cache=False), Place(None), Place(1), Place(2)]
    report["startup"] = {p.name: {"cluster_start_s": round(p.start_s, 2), "prime_s": round(p.prime_s, 2),
                                  "prime_wall_s": round(p.prime_wall_s, 2)} for p in places}
    jobs, _scene = turntable(args.frames, args.size)
    root = Path(tempfile.mkdtemp(prefix="rendergraph-bench-batch-"))
    walls: dict[str, dict[str, list[float]]] = {"turntable": {}, "sweep": {}, "grid": {}}
    detail: dict[str, Any] = {"turntable": {}, "sweep": {}, "grid": {}}
    loads = []
    try:
        for r in range(args.rounds):
            for place in places:
                for kind in ("turntable", "sweep", "grid"):
                    if args.only and kind != args.only:
                        continue
                    if kind != "turntable" and place.name == "in_process_cache":
                        continue  # the sweep and the grid: their in-process run has the cache
                    cache = str(root / f"{kind}-{place.name}-{r}")
                    batch = place.batch(cache)
                    place.traffic()
                    loads.append(os.getloadavg()[0])
                    if kind == "turntable":
                        res = run_turntable(batch, jobs)
                    elif kind == "grid":
                        res = run_turntable(batch, grid_jobs(args.size))
                    else:
                        res = run_sweep(batch, args.size)
                    walls[kind].setdefault(place.name, []).append(res["wall_s"])
                    traffic = place.traffic()
                    if r == 0:
                        d = {"cache_traffic": traffic, "cache_dir_bytes": _du(cache)}
                        if kind == "turntable":
                            d.update(_tasks(res, batch, len(jobs)))
                            d["client_png_write_ms"] = _png_write_ms(res["outcomes"], root / "png")
                        detail[kind][place.name] = d
        # Per-task overhead: the wall time per empty task on each cluster (throughput: with 2
        # workers two tasks are in flight at once).
        report["overhead"] = {p.name: overhead(p, args.noop_tasks, jobs, str(root / f"noop-{p.name}")) for p in places}
        two = places[3]
        if not args.only or args.only == "turntable":
            # What the warm task buys: the same cold batch with every worker left to compute
            # the shared shadow map itself.
            cache = str(root / "turntable-nowarm")
            res = run_turntable(two.batch(cache), jobs, warm=False)
            ran = sum("sun_map" in o.value.ran for o in res["outcomes"])
            detail["turntable"]["2_workers_no_warm"] = {"wall_s": round(res["wall_s"], 3),
                                                        "frames_that_ran_sun_map": ran}
            # Re-runs against the warm cache of the last cold 2-worker run.
            cache = str(root / f"turntable-{two.name}-{args.rounds - 1}")
            hot = Place.batch(two, cache)  # reset: empty memory, disk only
            two.traffic()
            rerun = run_turntable(hot, jobs)
            traffic = two.traffic()
            assert all(o.value.ran == () for o in rerun["outcomes"])
            again = run_turntable(hot, jobs)["wall_s"]
            cold = statistics.median(walls["turntable"][two.name])
            first = rerun["wall_s"]
            detail["turntable"]["warm_rerun"] = {
                "first_s": round(first, 3), "again_s": round(again, 3),
                "first_over_cold": round(first / cold, 4), "again_over_cold": round(again / cold, 4),
                "served_by_client": hot.last_stats.get("served"), "plan_s": round(hot.last_stats["plan_seconds"], 4),
                "traffic": traffic}
        if not args.only or args.only == "sweep":
            cache = str(root / f"sweep-{two.name}-{args.rounds - 1}")
            t = time.perf_counter()
            run_sweep(two.batch(cache), args.size)
            cold = statistics.median(walls["sweep"][two.name])
            detail["sweep"]["warm_rerun"] = {"disk_only_s": round(time.perf_counter() - t, 3),
                                             "note": "a sweep times each setting again (forced past the cache) "
                                                     "by design: only the reference and the G-buffer are served"}
            detail["sweep"]["warm_rerun"]["over_cold"] = round(detail["sweep"]["warm_rerun"]["disk_only_s"] / cold, 3)
            # The sweep's serial part: its one reference job, on one worker's thread.
            from rendergraph import Graph
            from rendergraph.batch import Job

            ref = Graph.load("builtin:ao_reference")
            ref.set_param("ao", "samples", 64)
            (o,) = places[2].batch(str(root / "reference")).run(
                [Job(ref, overrides=(f"scene.width={args.size}", f"scene.height={args.size}"), outputs=("ao.ao",))])
            detail["sweep"]["reference_job_on_1_worker_s"] = round(o.seconds, 3)
        if not args.only or args.only == "grid":
            # The sweep's 16 settings as plain jobs (a JOBS.json grid, nothing timed), again on
            # the warm cache of the last cold 2-worker run with the workers' memory emptied.
            cache = str(root / f"grid-{two.name}-{args.rounds - 1}")
            warm_grid = run_turntable(two.batch(cache), grid_jobs(args.size))
            assert all(o.value.ran == () for o in warm_grid["outcomes"])
            cold = statistics.median(walls["grid"][two.name])
            detail["grid"]["warm_rerun"] = {"disk_only_s": round(warm_grid["wall_s"], 3),
                                            "disk_only_over_cold": round(warm_grid["wall_s"] / cold, 4)}
    finally:
        for p in places:
            p.close()
        shutil.rmtree(root, ignore_errors=True)
    report["load_during"] = {"min": round(min(loads), 2), "max": round(max(loads), 2)}
    for kind in ("turntable", "sweep", "grid"):
        w = walls[kind]
        if not w:
            continue
        s = {name: summarise(v) for name, v in w.items()}
        med = {name: statistics.median(v) for name, v in w.items()}
        report[kind] = {"wall": s, **detail[kind],
                        "speedup_1_to_2_workers": round(med["1_worker"] / med["2_workers"], 3),
                        "in_process_over_2_workers": round(med["in_process"] / med["2_workers"], 3),
                        "per_round_ratios_1_to_2": [round(a / b, 3) for a, b in zip(w["1_worker"], w["2_workers"])]}
        if "in_process_cache" in med:
            report[kind]["in_process_cache_over_2_workers"] = round(med["in_process_cache"] / med["2_workers"], 3)
    print(json.dumps(report, indent=2, default=str))


def _tasks(res: dict[str, Any], batch: Any, n: int) -> dict[str, Any]:
    """Where a turntable's wall time went: inside the tasks, the client's planning, the rest."""
    outcomes = res["outcomes"]
    inside = sum(o.seconds for o in outcomes)
    stats = getattr(batch, "last_stats", {}) or {}
    warm = stats.get("warm", [])
    warm_s = sum(w.seconds for w in warm)
    plan_s = stats.get("plan_seconds", 0.0)
    workers = max(1, len({o.worker for o in outcomes}))
    tasks = n + len(warm)
    # Work is spread over the workers; what the wall time holds beyond that is overhead
    # (scheduling, transfers, result handling on the client) plus the serial warm task.
    overhead = (res["wall_s"] - plan_s - (inside + warm_s) / workers) / tasks * workers
    return {"task_seconds_sum": round(inside, 3), "warm_task_s": round(warm_s, 3), "plan_s": round(plan_s, 4),
            "tasks": tasks, "workers_used": workers,
            "overhead_per_task_ms": round(overhead * 1e3, 1),
            "first_task_s": round(max(o.seconds for o in outcomes), 3),
            "median_task_s": round(statistics.median(o.seconds for o in outcomes), 3)}


def _png_write_ms(outcomes: list[Any], folder: Path) -> float:
    """The client's own work per frame in ``render --frames``: writing its PNG (median, ms)."""
    from rendergraph.imageio import write_png

    times = []
    for o in outcomes:
        t = time.perf_counter()
        write_png(folder / f"frame_{o.index:03d}.png", o.value.outputs["tm.image"])
        times.append(time.perf_counter() - t)
    return round(statistics.median(times) * 1e3, 2)


def _du(path: str) -> int:
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file()) if os.path.isdir(path) else 0


if __name__ == "__main__":
    main()

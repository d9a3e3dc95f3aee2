"""Batches (``rendergraph.batch``): in-process, and on a real two-worker Dask ``LocalCluster``
of processes -- a turntable and a sweep compared image by image with the in-process result,
a worker killed in the middle of a task, a bad job failing alone, several writers on one
cache.  Images are tiny (24x20) so the module stays within a few tens of seconds.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import batch_helpers
from batch_helpers import TINY
from rendergraph import Executor, Graph
from rendergraph.batch import (Batch, BatchError, BatchProgress, Job, SceneRecipe, WorkerConfig, plan_warm,
                               raise_for_failures)
from rendergraph.frames import orbit_angles, scene_nodes, turntable_jobs, turntable_overrides

FRAMES = 5


@pytest.fixture(scope="module")
def look():
    return Graph.load("builtin:deferred")


@pytest.fixture(scope="module")
def staged():
    from rendergraph.scene.stage import stage_model

    return stage_model("builtin:teapot", size=(24, 20), orbits_deg=orbit_angles(FRAMES, 360.0))


def frame_jobs(look, staged, **kw):
    shared = turntable_overrides(look)
    return [Job(look, scene=staged, overrides=(*shared, *f.overrides), label=f"frame {f.index + 1}", **kw)
            for f in turntable_jobs(FRAMES, 360.0, nodes=scene_nodes(look))]


@pytest.fixture(scope="module")
def in_process(look, staged):
    """The turntable's images rendered here, one executor, no disk cache: what every
    cluster run must reproduce exactly."""
    with Batch.open() as batch:
        outcomes = batch.run(frame_jobs(look, staged))
    raise_for_failures(outcomes)
    return [o.value.outputs["tm.image"] for o in outcomes]


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("distributed")
    batch = Batch.open(workers=2)  # 127.0.0.1 only, the dashboard too
    yield batch
    batch.close()


def on(cluster, cache_dir, **config):
    """The cluster's workers with executors on ``cache_dir`` (a new cache dir: new executors)."""
    return Batch(client=cluster.client, config=WorkerConfig(cache_dir=str(cache_dir), **config))


# -- in-process ---------------------------------------------------------------------------------


def test_in_process_batch_matches_running_each_job_alone(look, staged, in_process):
    # The batch is one executor over the jobs; each frame must equal a fresh executor's run.
    for job, image in zip(frame_jobs(look, staged), in_process):
        alone = Executor().run(job.graph, overrides=list(job.overrides), scene=job.scene)["tm.image"]
        assert np.array_equal(alone, image)


@pytest.mark.parametrize("where", ["in-process", "cluster"])
def test_a_bad_job_fails_alone_with_its_message(look, staged, where, request, tmp_path):
    jobs = frame_jobs(look, staged)[:3]
    jobs.insert(1, Job(look, scene=staged, overrides=("ao.steps=-3",), label="bad steps"))
    jobs.append(Job(look, scene="no/such/scene.json", label="missing scene"))
    batch = Batch.open() if where == "in-process" else on(request.getfixturevalue("cluster"), tmp_path)
    outcomes = batch.run(jobs)
    assert [o.ok for o in outcomes] == [True, False, True, True, False]
    bad, missing = outcomes[1], outcomes[4]
    assert "node 'ao' (gtao): parameter 'steps'" in bad.error and "must be >= 1, got -3" in bad.error
    assert not bad.internal and bad.error_type == "ParameterError"
    assert "scene.json" in missing.error and not missing.internal
    with pytest.raises(BatchError) as info:
        raise_for_failures(outcomes, name="frame")
    text = str(info.value)
    assert text.startswith("2 of 5 frames failed (the others finished):")
    assert "\n  bad steps: " in text and "\n  missing scene: " in text
    assert [o.label for o in info.value.failures] == ["bad steps", "missing scene"]


def test_a_recipe_whose_scene_differs_from_the_clients_fails_its_jobs(look):
    from rendergraph.scene.stage import stage_model

    recipe = SceneRecipe(stage_model, ("builtin:teapot",), {"size": (24, 20)}, key="0" * 64)
    (outcome,) = Batch.open().run([Job(look, scene=recipe, label="frame 1")])
    assert "the scene made on this worker differs from the client's (stage_model of builtin:teapot)" in outcome.error
    recipe = SceneRecipe.of(stage_model, "builtin:teapot", size=(24, 20))
    assert recipe.key == recipe.value.content_key()
    import pickle

    sent = pickle.loads(pickle.dumps(recipe))  # what a worker receives: the recipe, not the scene
    assert sent.value is None and sent.resolve().content_key() == recipe.key


def test_warm_plan_shares_the_turntables_shadow_map_and_a_sweeps_gbuffer(look, staged):
    (warm,) = plan_warm(frame_jobs(look, staged))
    assert warm.nodes == ("sun_map",) and warm.members == tuple(range(FRAMES))
    assert warm.job.outputs == ("sun_map.map",)
    ssao = Graph.load("builtin:ssao")
    jobs = [Job(ssao, overrides=(*TINY, f"ao.samples={s}")) for s in (4, 8, 16)]
    (warm,) = plan_warm(jobs)
    assert warm.nodes == ("gb",) and set(warm.job.outputs) == {"gb.depth", "gb.mask", "gb.normal", "gb.position"}
    # Two image sizes: two groups, each warming its own G-buffer; a lone job warms nothing.
    jobs = [Job(ssao, overrides=(f"scene.width={w}", "scene.height=20", f"ao.samples={s}"))
            for w in (24, 16) for s in (4, 8)]
    jobs.append(Job(ssao, overrides=("scene.width=8", "scene.height=8")))
    assert sorted(w.members for w in plan_warm(jobs)) == [(0, 1), (2, 3)]
    assert plan_warm([jobs[0]]) == []


def test_progress_counts_done_running_failed_and_retried():
    from rendergraph.batch import JobOutcome

    logged = []
    p = BatchProgress(None, 3, name="frame", log=logged.append)
    p.started(0, "w1")
    p.started(1, "w2")
    assert p._text() == "frame 0/3 done, 2 running"
    p.started(0, "w2")  # its worker was lost: started again
    p.finished(JobOutcome(0, "frame 1"), "frame 1: ok")
    p.finished(JobOutcome(1, "frame 2", error="boom"), "frame 2: failed")
    p.started(1, "w1")  # a late event of a finished job changes nothing
    assert p._text() == "frame 2/3 done, 0 running, 1 failed, 1 retried"
    assert logged == ["frame 1: ok", "frame 2: failed"]


# -- on a two-worker LocalCluster ----------------------------------------------------------------


@pytest.mark.parametrize("scene", ["recipe", "loaded"])
def test_turntable_on_two_workers_matches_in_process_and_reruns_compute_nothing(
        cluster, look, staged, in_process, tmp_path, scene):
    # "recipe": each worker stages the model itself (what `render --workers` sends); "loaded":
    # the client's staged scene is sent to the cluster once.
    if scene == "recipe":
        from rendergraph.scene.stage import stage_model

        staged = SceneRecipe(stage_model, ("builtin:teapot",), {"size": (24, 20),
                                                                "orbits_deg": orbit_angles(FRAMES, 360.0)},
                             staged, staged.content_key())
    outcomes = on(cluster, tmp_path).run(frame_jobs(look, staged))
    raise_for_failures(outcomes)
    assert [o.index for o in outcomes] == list(range(FRAMES))  # job order, whatever the finishing order
    assert all(o.worker.startswith("tcp://127.0.0.1:") and o.numba_threads == 1 for o in outcomes)
    for o, image in zip(outcomes, in_process):
        assert np.array_equal(o.value.outputs["tm.image"], image), o.label
    # The scene-fitted shadow map was computed once, by the warm task, before any frame.
    assert not any("sun_map" in o.value.ran for o in outcomes)
    # The workers stored what was asked for (WorkerConfig.store="requested"): each frame's
    # image and the warm task's map, no intermediate buffer.
    assert len([p for p in tmp_path.rglob("*.rgc") if not p.name.startswith(".")]) == FRAMES + 1
    # Again, with new executors on both workers (empty memory) and the same disk cache:
    # every frame is served from it, nothing runs.
    rerun = on(cluster, tmp_path, memory_cache_bytes=64 << 20)
    again = rerun.run(frame_jobs(look, staged))
    for o, image in zip(again, in_process):
        assert o.ok and o.value.ran == () and set(o.value.statuses) <= {"cached", "skipped"}
        assert np.array_equal(o.value.outputs["tm.image"], image)
    # Every frame was in the cache: no warm task, and the client read each frame itself.
    assert rerun.last_stats["warm"] == [] and rerun.last_stats["served"] == FRAMES
    assert {o.worker for o in again} == {"client"}


def test_sweep_on_two_workers_matches_in_process(cluster, tmp_path):
    from rendergraph.cli.sweep import sweep

    ssao, ref = Graph.load("builtin:ssao"), Graph.load("builtin:ao_reference")
    fixed = [*TINY, "ao.seed=3"]
    vary = ["ao.samples=4,8", "ao.radius=0.3,0.6"]
    here = sweep(ssao, vary, ref, "ao_blur.ao", reference_port="ao.ao", mask="gb.mask", overrides=fixed, repeat=1)
    there = sweep(ssao, vary, ref, "ao_blur.ao", reference_port="ao.ao", mask="gb.mask", overrides=fixed, repeat=1,
                  batch=on(cluster, tmp_path / "sweep"))
    assert len(there.rows) == 4 and not there.failures
    for a, b in zip(here.rows, there.rows):
        assert {k: v for k, v in a.items() if k != "ms"} == {k: v for k, v in b.items() if k != "ms"}
    # Every setting's image, on the workers and here.
    jobs = [Job(ssao, overrides=(*fixed, f"ao.samples={s}", f"ao.radius={r}"), outputs=("ao_blur.ao",))
            for s in (4, 8) for r in (0.3, 0.6)]
    remote = on(cluster, tmp_path / "jobs").run(jobs)
    for job, o in zip(jobs, remote):
        local = Executor().run(job.graph, overrides=list(job.overrides), outputs=list(job.outputs))
        assert np.array_equal(o.value.outputs["ao_blur.ao"], local["ao_blur.ao"])
    assert not any("gb" in o.value.ran for o in remote)  # the G-buffer: once, in the warm task


@contextlib.contextmanager
def helpers_by_value():
    """Send ``batch_helpers``' functions to the workers by value (the workers cannot import
    the tests folder)."""
    import cloudpickle

    cloudpickle.register_pickle_by_value(batch_helpers)
    try:
        yield
    finally:
        cloudpickle.unregister_pickle_by_value(batch_helpers)


def test_a_worker_killed_in_the_middle_of_a_task_is_retried_with_identical_results(
        cluster, look, staged, in_process, tmp_path):
    # Frame 3's first run stops at its AO node (the G-buffer already run) and
    # says its process id; this test SIGKILLs that worker process from outside, as a machine
    # that dies would, while the task is running.  Dask must run frame 3 again elsewhere.
    marker = tmp_path / "stalled"
    pids = cluster.client.run(os.getpid)  # worker address -> process id
    killed = {}

    def killer() -> None:
        deadline = time.monotonic() + 120
        while not marker.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        if marker.exists():
            pid = int(marker.read_text())
            killed["pid"] = pid
            if pid in pids.values() and pid != os.getpid():  # a worker, never this process
                os.kill(pid, signal.SIGKILL)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    work = functools.partial(batch_helpers.stalling_run, marker=str(marker), victim="frame 3")
    with helpers_by_value():
        outcomes = on(cluster, tmp_path / "cache").run(frame_jobs(look, staged, work=work))
    thread.join(timeout=10)
    assert killed.get("pid") in pids.values()  # a worker was killed in the middle of frame 3...
    raise_for_failures(outcomes)  # ...and Dask ran it again on a live worker
    by_label = {o.label: o for o in outcomes}
    assert pids.get(by_label["frame 3"].worker) != killed["pid"]
    assert [o.index for o in outcomes] == list(range(FRAMES))
    for o, image in zip(outcomes, in_process):
        assert np.array_equal(o.value.outputs["tm.image"], image), o.label
        assert not [m for c, m in o.warnings if c.__name__ == "CacheWarning"]
    cluster.client.wait_for_workers(2, timeout=60)  # the nanny restarts the killed one


def test_workers_run_numba_on_one_thread_unless_told(cluster, look, tmp_path):
    # What numba kernels see inside a task: 1 thread by default, more when asked (at most
    # the worker's NUMBA_NUM_THREADS).
    job = Job(look, overrides=TINY, work=batch_helpers.numba_threads_seen)
    with helpers_by_value():
        (default,) = on(cluster, tmp_path).run([job])
        (two,) = on(cluster, tmp_path, numba_threads=2).run([job])
    seen, most = default.value
    assert seen == 1 and default.numba_threads == 1
    seen, most = two.value
    assert seen == min(2, most) == two.numba_threads


# -- several writers on one cache ------------------------------------------------------------------


def test_writers_on_one_cache_never_trust_a_partial_or_wrong_entry(tmp_path):
    # A fourth writer stops half-way through writing its first entry (the G-buffer of the
    # 0-degree view) and stays there while three others render the same frames on the same
    # cache at once, each round through a fresh executor with no memory cache, so every
    # round reads entries the others may be writing.  Then the fourth is SIGKILLed.  None of
    # the three may find an entry failing its checks (a warning is an error in them), every
    # image must equal an uncached render here, every entry left must verify, and a last run
    # must be served whole from the cache.
    from rendergraph.cache import DiskCache

    cache, marker = tmp_path / "cache", tmp_path / "paused"
    stuck = subprocess.Popen([sys.executable, "-m", "rendergraph", "run", "builtin:deferred", "--cache", str(cache),
                              *(a for kv in TINY for a in ("--set", kv)), "--set", "scene.orbit_deg=0", "-q"],
                             env={**os.environ, "RENDERGRAPH_TEST_PAUSE": f"cache-mid-write:{marker}"})
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert stuck.poll() is None and time.monotonic() < deadline, "the fourth writer never paused"
            time.sleep(0.05)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(3, mp_context=ctx) as pool:
            results = list(pool.map(batch_helpers.write_repeatedly, [str(cache)] * 3, [4] * 3, [0, 1, 2]))
    finally:
        stuck.send_signal(signal.SIGKILL)
        stuck.wait()
    assert stuck.returncode == -signal.SIGKILL
    g = Graph.load("builtin:deferred")
    reference = {a: Executor().run(g, overrides=[*TINY, f"scene.orbit_deg={a}"])["tm.image"].tobytes()
                 for a in (0.0, 90.0, 180.0)}
    by_angle: dict[float, set[bytes]] = {}
    for rounds in results:
        for angle, image in rounds:
            by_angle.setdefault(angle, set()).add(image)
    assert {a: v for a, v in by_angle.items()} == {a: {image} for a, image in reference.items()}
    assert list(cache.rglob(".*.partial.*"))  # the killed writer's half entry is still there...
    assert DiskCache(cache).verify() == {}  # ...and is no entry: every entry is whole and right
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        last = Executor(cache_dir=cache).run(g, overrides=[*TINY, "scene.orbit_deg=0"])
    assert {n.status for n in last.nodes} <= {"cached", "skipped"}
    assert last["tm.image"].tobytes() == reference[0.0]


def test_the_dashboard_link_is_a_live_page_when_bokeh_serves_one(cluster):
    # Dask's dashboard needs bokeh (the dask extra brings it); without it the link is None
    # rather than an address that answers 404.
    import urllib.request

    link = cluster.dashboard_link
    if importlib.util.find_spec("bokeh") is None:
        assert link is None
        pytest.skip("bokeh is not installed: no dashboard (pip install \".[dask]\")")
    assert link is not None and re.fullmatch(r"http://127\.0\.0\.1:\d+/status", link), link
    with urllib.request.urlopen(link, timeout=60) as page:
        assert page.status == 200 and b"Dask" in page.read()


def test_a_batch_on_a_running_scheduler_leaves_the_cluster_running(cluster, look, tmp_path):
    # --scheduler ADDRESS: the client connects to a cluster someone else started (here the
    # module's) and, closed, disconnects without stopping it.
    address = cluster.client.scheduler.address
    with Batch.open(scheduler=address, cache_dir=tmp_path) as batch:
        assert batch.describe() == f"2 workers on the scheduler at {address} (1 numba thread each)"
        outcomes = batch.run([Job(look, overrides=(*TINY, f"scene.orbit_deg={a}")) for a in (0, 90)])
    raise_for_failures(outcomes)
    assert all(o.worker.startswith("tcp://127.0.0.1:") for o in outcomes)
    assert Executor().run(look, overrides=[*TINY, "scene.orbit_deg=90"])["tm.image"].tobytes() == \
        outcomes[1].value.outputs["tm.image"].tobytes()
    assert len(cluster.workers()) == 2  # still up


def test_open_refuses_both_workers_and_a_scheduler():
    with pytest.raises(BatchError, match="not both"):
        Batch.open(workers=2, scheduler="tcp://127.0.0.1:1")


def test_open_without_distributed_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(BatchError, match=r'pip install "rendergraph\[dask\]"'):
        Batch.open(workers=2)


def test_errors_keep_their_context_once_dask_is_imported():
    # dask.distributed installs tblib's exception reducers for every exception class; an error
    # that is a ValueError and a FileNotFoundError at once must still take its node.
    pytest.importorskip("distributed")
    import tblib.pickling_support

    from rendergraph.errors import SceneFileNotFoundError

    tblib.pickling_support.install()
    err = SceneFileNotFoundError("scene file not found", file="a.json", hint="check the path")
    moved = err.with_context(node="scene", pass_name="scene")
    assert type(moved) is SceneFileNotFoundError and moved.hint == "check the path"
    assert str(moved) == "node 'scene' (scene): a.json: scene file not found; check the path"

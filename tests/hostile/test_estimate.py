"""The up-front memory estimate: its arithmetic, where the available figure comes from, the refusal.

Rules: a buffer counts ``H * W * channels * itemsize`` over the frame its pass gives it
(supersampling multiplies the frame, ``resolve`` divides it, a shadow map is its resolution
squared); a run is refused before anything runs when the estimate exceeds the budget; the
budget is the memory available (MemAvailable, a cgroup limit, ``ulimit -v``), or the user's.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from rendergraph import Executor, Graph
from rendergraph import estimate as est
from rendergraph.errors import RenderGraphError
from rendergraph.estimate import BASE_BYTES, MemoryEstimateError, available_memory, parse_bytes

from .conftest import run_cli

GRAPHS = Path(__file__).resolve().parents[2] / "graphs"


def _constant_graph(width: int, height: int) -> Graph:
    g = Graph(name="c")
    g.add("c", "constant", width=width, height=height)
    g.request("c.value")
    return g


def test_a_buffer_counts_its_pixels_channels_and_itemsize() -> None:
    e = Executor(memory_cache_bytes=0).estimate(_constant_graph(100, 50))
    assert e.node("c").frame == (50, 100) and e.node("c").output_bytes == 100 * 50 * 1 * 4
    assert e.peak_bytes == BASE_BYTES + 100 * 50 * 4


def test_supersampling_multiplies_the_frame_and_resolve_divides_it() -> None:
    g = Graph.load(GRAPHS / "cryptomatte.json")  # scene supersample 4, resolve factor 4
    e = Executor().estimate(g, overrides=["scene.width=10", "scene.height=6"])
    assert e.node("gb").frame == (24, 40)
    assert e.node("lit").output_bytes == 24 * 40 * 3 * 4
    assert e.node("aa").frame == (6, 10) and e.node("tm").output_bytes == 6 * 10 * 3


def test_a_shadow_map_is_its_resolution_squared_and_does_not_size_the_image() -> None:
    e = Executor().estimate(Graph.load(GRAPHS / "shadow.json"),
                            overrides=["scene.width=8", "scene.height=8", "sun_map.resolution=64"])
    assert e.node("sun_map").frame == (64, 64) and e.node("sun_map").output_bytes == 64 * 64 * 4
    assert e.node("sun").frame == (8, 8)  # the shadow's frame is the camera's, not the map's


def test_released_buffers_count_only_as_far_as_the_memory_cache_keeps_them() -> None:
    g = Graph.load(GRAPHS / "phong.json")
    kept = Executor(memory_cache_bytes=2 << 30).estimate(g, overrides=["scene.width=256", "scene.height=256"])
    dropped = Executor(memory_cache_bytes=0).estimate(g, overrides=["scene.width=256", "scene.height=256"])
    # With no cache, what the tonemap runs beside is only the lit colour; with one, the G-buffer too.
    assert dropped.node("tm").peak_bytes < kept.node("tm").peak_bytes
    assert dropped.node("tm").peak_bytes == BASE_BYTES + 256 * 256 * (12 + 3)


def test_an_explicit_budget_refuses_and_zero_switches_the_check_off() -> None:
    g = _constant_graph(2048, 2048)  # 16 MiB
    with pytest.raises(MemoryEstimateError) as info:
        Executor(memory_limit=1 << 20).run(g)
    err = info.value
    assert isinstance(err, RenderGraphError) and isinstance(err, MemoryError)
    assert err.available == 1 << 20 and err.source == "memory_limit" and err.estimate.peak_node == "c"
    assert Executor(memory_limit=0).run(g)["c.value"].shape == (2048, 2048, 1)


@pytest.mark.parametrize(("text", "value"), [("8G", 8 << 30), ("512m", 512 << 20), ("2.5GB", int(2.5 * (1 << 30))),
                                             ("1e9", 10 ** 9), ("123", 123), ("0", None), ("off", None), ("", None)])
def test_budget_sizes_parse(text: str, value: int | None) -> None:
    assert parse_bytes(text) == value


def test_a_bad_budget_in_the_environment_is_a_clean_error(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("RENDERGRAPH_MEMORY_LIMIT", "lots")
    out = run_cli("run", GRAPHS / "phong.json", "--set", "scene.width=4096", "--set", "scene.height=4096", "-q")
    assert out.rc == 2 and len(out.error_lines) == 1, out.stderr
    assert "RENDERGRAPH_MEMORY_LIMIT=lots: not a size" in out.error_lines[0], out.stderr


def test_available_memory_is_the_smallest_figure(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:       16000000 kB\nMemFree:         1000000 kB\nMemAvailable:    8000000 kB\n")
    assert est._meminfo_available(str(meminfo)) == 8000000 * 1024
    monkeypatch.setattr(est, "_meminfo_available", lambda: 8 << 30)
    monkeypatch.setattr(est, "_cgroup_available", lambda: 2 << 30)
    monkeypatch.setattr(est, "_rlimit_available", lambda: (None, ""))
    assert available_memory() == (2 << 30, "the memory limit of this process's cgroup (container) less its usage")
    monkeypatch.setattr(est, "_cgroup_available", lambda: None)
    assert available_memory() == (8 << 30, "MemAvailable in /proc/meminfo")


def test_the_machines_own_figure_refuses_what_no_machine_holds(tmp_path: Path) -> None:
    # 262144 x 262144 pixels (16384 at supersample 16): terabytes, whatever this machine has.
    out = run_cli("run", GRAPHS / "phong.json", "--set", "scene.width=16384", "--set", "scene.height=16384",
                  "--set", "scene.supersample=16", "-o", tmp_path / "o.png", "-q")
    assert out.rc == 2 and len(out.error_lines) == 1, out.stderr
    assert re.search(r"about [\d.]+ TB at its peak.*262144x262144 pixels.* is available \(", out.error_lines[0])


def test_a_frame_that_fits_runs() -> None:
    e = Executor().estimate(Graph.load(GRAPHS / "phong.json"), overrides=["scene.width=64", "scene.height=64"])
    assert e.peak_bytes < 100 << 20
    result = Executor().run(Graph.load(GRAPHS / "phong.json"), overrides=["scene.width=64", "scene.height=64"])
    assert result["tm.image"].shape == (64, 64, 3)


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads VmSize from /proc")
def test_an_address_space_limit_is_respected_in_a_fresh_process(tmp_path: Path) -> None:
    # ulimit -v 2 GiB: a 4096x4096 Phong frame (about 2.3 GB estimated) is refused, naming the
    # limit; without the estimate it would die of MemoryError half-way.
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, resource.RLIM_INFINITY)); "
            "from rendergraph.cli.main import main; sys.exit(main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", code, "run", str(GRAPHS / "phong.json"), "--set", "scene.width=4096",
                           "--set", "scene.height=4096", "-o", str(tmp_path / "o.png"), "-q"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "RLIMIT_AS (ulimit -v) 2.1 GB" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "o.png").exists()


def test_the_estimate_is_made_before_any_pass_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    ran = []
    from rendergraph.passes.gbuffer import GBufferPass

    monkeypatch.setattr(GBufferPass, "run", lambda self, scene: ran.append(1) or {})
    with pytest.raises(MemoryEstimateError):
        Executor(memory_limit=1 << 20).run(Graph.load(GRAPHS / "phong.json"),
                                           overrides=["scene.width=2048", "scene.height=2048"])
    assert ran == []

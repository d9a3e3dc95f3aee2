"""Every built-in pass's parameters at the ends of their declared ranges, and just past them.

Rule: a declared range is a promise.  Every value it admits runs on a tiny scene and gives
finite buffers (or, where the value depends on the scene, such as a light index, a clean
error naming it); every value past it -- including inf and NaN, and integers beyond 64 bits --
is refused when the graph is compiled, before anything runs.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.errors import ParameterError, PassExecutionError, RenderGraphError
from rendergraph.passdef import INT_RANGE, ParamInfo
from rendergraph.registry import get_pass
from rendergraph.schema import builtin_passes

GRAPHS = Path(__file__).resolve().parents[2] / "graphs"
BIG = 1.7976931348623157e308

#: pass -> (shipped graph, node) that exercises it; passes no shipped graph uses get one below.
WHERE = {"blur": ("ssao.json", "ao_blur"), "composite": ("toon.json", "inked"), "gbuffer": ("phong.json", "gb"),
         "halftone": ("halftone.json", "halftone"), "line_art": ("line_art.json", "art"),
         "outline": ("toon.json", "hull"), "phong": ("phong.json", "lit"),
         "raytraced_ao": ("ao_reference.json", "ao"), "raytraced_shadow": ("shadow_reference.json", "sun"),
         "scene": ("phong.json", "scene"), "shadow": ("shadow.json", "sun"), "shadow_map": ("shadow.json", "sun_map"),
         "ssao": ("ssao.json", "ao"), "tonemap": ("phong.json", "tm"), "toon": ("toon.json", "toon"),
         "wireframe": ("wireframe.json", "wire"), "gtao": ("gtao.json", "ao"),
         "cryptomatte": ("cryptomatte.json", "cm")}


def _extra_graph(name: str) -> tuple[Graph, str]:
    g = Graph(name=name, scene="builtin:teapot")
    if name == "constant":
        g.add("c", "constant", width=8, height=8)
        g.request("c.value")
        return g, "c"
    g.add("scene", "scene", width=8, height=8, supersample=2)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    if name == "depth_to_normal":
        g.add("d2n", "depth_to_normal", {"scene": "scene.scene", "depth": "gb.depth"})
        g.request("d2n.normal")
        return g, "d2n"
    g.add("lit", "phong", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                           "albedo": "gb.albedo", "ambient": "gb.ambient", "specular": "gb.specular",
                           "shininess": "gb.shininess", "mask": "gb.mask"})
    if name == "resolve":
        g.add("res", "resolve", {"color": "lit.color"})
        g.request("res.out")
        return g, "res"
    assert name == "stack_visibility", name
    g.add("map", "shadow_map", {"scene": "scene.scene"}, resolution=64)
    g.add("sun", "shadow", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                            "shadow_map": "map.map"})
    g.add("stack", "stack_visibility", {"v0": "sun.visibility"}, count=1)
    g.request("stack.visibility")
    return g, "stack"


def _graph(pass_name: str) -> tuple[Graph, str]:
    if pass_name in WHERE:
        file, node = WHERE[pass_name]
        return Graph.load(GRAPHS / file), node
    return _extra_graph(pass_name)


def _ends(info: ParamInfo) -> tuple[list[Any], list[Any]]:
    """(values the declaration admits at its ends, values just past them)."""
    t = info.type_name
    if info.choices is not None:
        return list(info.choices), ["no-such-choice" if isinstance(info.choices[0], str) else -12345]
    lo, hi = info.range if info.range is not None else (None, None)
    if t == "int":
        lo_i = INT_RANGE[0] if lo is None else int(lo)
        hi_i = INT_RANGE[1] if hi is None else int(hi)
        return [lo_i, hi_i], [lo_i - 1, hi_i + 1]
    if t == "float" or t.startswith("tuple[float"):
        inside, outside = [], [math.inf, math.nan]
        if lo is None:
            inside.append(-BIG)
        else:
            inside.append(math.nextafter(lo, math.inf) if info.open_range else lo)
            outside.append(lo if info.open_range else math.nextafter(lo, -math.inf))
        if hi is None:
            inside.append(BIG)
        else:
            inside.append(math.nextafter(hi, -math.inf) if info.open_range else hi)
            outside.append(hi if info.open_range else math.nextafter(hi, math.inf))
        if t == "float":
            return inside, outside
        # Tuples: the first element at one end and the last at the other (keeps increasing
        # sequences increasing), or every element at a bad value.
        default = list(info.default)
        a, b = inside[0], inside[-1]
        ends = [[a] + default[1:-1] + [b]] if len(default) > 1 else [[a], [b]]
        return ends, [[v] * len(default) for v in outside]
    return [], []


#: Values a range admits whose outcome depends on the scene or the machine, and what it is.
SCENE_DEPENDENT = {
    ("raytraced_shadow", "light", 255): r"light 255 does not exist: the scene has 1 shadow-casting light",
    ("shadow_map", "light", 255): r"light 255 does not exist: the scene has 1 shadow-casting light",
    ("stack_visibility", "count", 4): r"count|connected",
    # elevation_deg is added to the camera's own elevation: past a pole is the scene's doing.
    ("scene", "elevation_deg", -179.0): r"elevation would be .* outside \(-90, 90\); use a smaller elevation_deg",
    ("scene", "elevation_deg", 179.0): r"elevation would be .* outside \(-90, 90\); use a smaller elevation_deg",
}
#: A range end reached on one axis runs (16384 x 8 is cheap); both axes at 16384 are the
#: up-front memory estimate's to refuse: see test_the_largest_frames_are_refused_up_front.


def _cases() -> list[tuple[str, str, Any, bool]]:
    out = []
    for name in builtin_passes():
        for pname, info in get_pass(name).param_info.items():
            inside, outside = _ends(info)
            for v in inside:
                out.append((name, pname, v, True))
            for v in outside:
                out.append((name, pname, v, False))
    return out


CASES = _cases()


@pytest.fixture(scope="module")
def executor() -> Executor:
    return Executor()


def _id(case: tuple[str, str, Any, bool]) -> str:
    name, pname, value, ok = case
    text = repr(value)
    return f"{name}.{pname}={text if len(text) < 30 else text[:27] + '...'}{'' if ok else '-refused'}"


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_param_range_end(case: tuple[str, str, Any, bool], executor: Executor) -> None:
    name, pname, value, inside = case
    graph, node = _graph(name)
    graph.set_param(node, pname, value)
    small = [] if name == "constant" else ["scene.width=8", "scene.height=8"]
    if name == "scene" and pname in ("width", "height"):
        small = [o for o in small if not o.startswith(f"scene.{pname}=")]
    if not inside:
        with pytest.raises(ParameterError, match=rf"parameter '{pname}'"):
            executor.run(graph, overrides=small)
        return
    expected_error = SCENE_DEPENDENT.get((name, pname, value)) if not isinstance(value, list) else None
    engine = pname == "engine" and value == "embree"
    try:
        result = executor.run(graph, overrides=small)
    except RenderGraphError as exc:
        if expected_error and re.search(expected_error, str(exc)):
            return
        if engine and isinstance(exc, PassExecutionError) and "embreex" in str(exc):
            return  # the optional engine is not installed here: a clean error with the install hint
        raise
    assert expected_error is None, f"expected a clean error matching {expected_error!r}"
    for key, buf in result.outputs.items():
        if isinstance(buf, np.ndarray) and buf.dtype.kind == "f":
            bad = ~np.isfinite(buf)
            if key.endswith(".depth") or key.endswith("_depth"):
                bad &= ~np.isposinf(buf)  # depth is +inf where there is no surface, by convention
            assert not bad.any(), f"{key} has {int(bad.sum())} non-finite values"


#: The documented maximum on both axes (and with supersampling), each refused before it runs.
LARGEST = [("phong.json", ["scene.width=16384", "scene.height=16384"]),
           ("deferred.json", ["scene.width=16384", "scene.height=16384"]),
           # (cryptomatte.json, supersample 4 with a resolve, is no longer refused: it renders in
           # screen tiles, tests/test_tiling.py.)
           ("phong.json", ["scene.width=16384", "scene.height=16384", "scene.supersample=16"]),
           ("shadow.json", ["scene.width=16384", "scene.height=16384", "sun_map.resolution=8192"])]


@pytest.mark.parametrize(("file", "overrides"), LARGEST, ids=[f"{f}:{' '.join(o)}" for f, o in LARGEST])
def test_the_largest_frames_are_refused_up_front(file: str, overrides: list[str], tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    # Rule: a frame that cannot fit is refused with the estimate and the fix before any pass
    # runs, allocating nothing of the frame -- not after 20 s of rendering by MemoryError.  The budget is fixed (8 GiB) so the outcome does not depend on
    # the machine; test_estimate.py checks the machine's own figure.
    import tracemalloc

    from .conftest import run_cli

    monkeypatch.setenv("RENDERGRAPH_MEMORY_LIMIT", "8G")
    args = [a for o in overrides for a in ("--set", o)]
    tracemalloc.start()
    out = run_cli("run", GRAPHS / file, *args, "-o", tmp_path / "out.png", "-q")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert out.rc == 2 and len(out.error_lines) == 1, out.stderr
    line = out.error_lines[0]
    assert str(GRAPHS / file) in line and "nothing was run" in line, line
    assert re.search(r"the run would need about [\d.]+ (GB|TB) at its peak, while node '\w+' \(\w+\) runs at "
                     r"\d+x\d+ pixels.*but 8\.6 GB is available \(RENDERGRAPH_MEMORY_LIMIT\)", line), line
    assert "not tiled: " in line, line  # and why: these graphs have no resolve, or a pass with no apron
    assert "lower the size or supersampling, or let it render in screen tiles" in line, line
    assert not (tmp_path / "out.png").exists()
    assert peak < 64 << 20, f"the refusal allocated {peak / 1e6:.0f} MB"  # so it rendered nothing

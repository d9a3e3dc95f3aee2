"""Screen tiles (rendergraph.tiling): a tiled run gives the same bits as the untiled one.

Every comparison here is exact (``np.array_equal``): each pass in a tiled region computes a
pixel from the same inputs, in the same order, at the same image coordinates as the whole
frame does, so there is no tolerance to state.
"""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.errors import ParameterError
from rendergraph.estimate import MemoryEstimateError
from rendergraph.executor import Executor
from rendergraph.graph import Graph
from rendergraph.render.gbuffer import GBUFFER_PORTS, render_gbuffer
from rendergraph.render.halftone import halftone, halftone_reference
from rendergraph.scene import builtin_scene
from rendergraph.errors import SceneError
from rendergraph.tiling import tile_grid


def _with_resolve(path: str, shaded: str, *, factor: int, filt: str = "box", width: int = 40, height: int = 30,
                  params: dict | None = None) -> Graph:
    """``path`` rendered at ``supersample = factor`` with a resolve between ``shaded`` (the
    shading output) and the tonemap."""
    d = Graph.load(path).to_json()
    for n in d["nodes"]:
        if n["id"] == "scene":
            n["params"] = {"supersample": factor, "width": width, "height": height}
        if n["pass"] == "tonemap":
            n["inputs"]["color"] = "aa.out"
        if params and n["id"] in params:
            n.setdefault("params", {}).update(params[n["id"]])
    d["nodes"].append({"id": "aa", "pass": "resolve", "inputs": {"color": shaded},
                       "params": {"factor": factor, "filter": filt}})
    return Graph.from_json(d, source=path)


def _untiled_and_tiled(graph: Graph, tile: int, **kw):
    whole = Executor(memory_cache_bytes=0, memory_limit=0).run(graph, **kw)
    tiled = Executor(memory_cache_bytes=0, memory_limit=0, tile_size=tile).run(graph, **kw)
    return whole, tiled


# -- the G-buffer and the dots at global pixel coordinates -------------------------------------------


@pytest.mark.parametrize("window", [(0, 0, 1, 1), (46, 30, 1, 1), (5, 7, 20, 11), (30, 0, 17, 31)])
def test_a_windowed_camera_renders_the_crop_of_every_gbuffer_channel(window):
    # Rule: with camera.window = (x0, y0, w, h), every G-buffer channel is the whole image's crop.
    scene = builtin_scene("builtin:teapot").with_resolution(47, 31)
    whole = render_gbuffer(scene, outputs=GBUFFER_PORTS)
    part = render_gbuffer(scene.with_window(window), outputs=GBUFFER_PORTS)
    x0, y0, w, h = window
    for port, v in whole.items():
        np.testing.assert_array_equal(part[port], v[y0:y0 + h, x0:x0 + w], err_msg=port)


def test_halftone_dots_are_placed_by_image_coordinates():
    # Rule: halftone(origin=(x0, y0)) of a crop is the crop of the whole image's halftone.
    scene = builtin_scene("builtin:teapot").with_resolution(40, 32)
    gb = render_gbuffer(scene, outputs=("position", "normal", "albedo", "mask"))
    view = scene.camera.view_matrix()
    args = (scene.lights, view)
    whole = halftone(gb["position"], gb["normal"], gb["albedo"], *args, mask=gb["mask"], cell=5.0, angle=30.0)
    ref = halftone_reference(gb["position"], gb["normal"], gb["albedo"], *args, mask=gb["mask"], cell=5.0,
                             angle=30.0)
    sl = (slice(9, 25), slice(13, 40))
    crop = {k: v[sl] for k, v in gb.items()}
    part = halftone(crop["position"], crop["normal"], crop["albedo"], *args, mask=crop["mask"], cell=5.0,
                    angle=30.0, origin=(13, 9))
    part_ref = halftone_reference(crop["position"], crop["normal"], crop["albedo"], *args, mask=crop["mask"],
                                  cell=5.0, angle=30.0, origin=(13, 9))
    np.testing.assert_array_equal(part, whole[sl])
    np.testing.assert_array_equal(part_ref, ref[sl])


def test_a_window_outside_the_image_is_refused():
    scene = builtin_scene("builtin:teapot").with_resolution(16, 16)
    with pytest.raises(SceneError, match="not inside the 16x16 image"):
        scene.with_window((10, 0, 7, 4))
    g = Graph.load("graphs/phong.json")
    with pytest.raises(ParameterError, match="window"):
        Executor(memory_cache_bytes=0).run(g, overrides=["scene.width=16", "scene.height=16",
                                                         "scene.window=[0,0,17,1]"])


def test_tiles_never_share_a_key_with_each_other_or_the_whole_frame():
    # Rule: through the window part, which the G-buffer reads.
    g = Graph.load("graphs/phong.json")
    ex = Executor(memory_cache_bytes=0)
    base = ["scene.width=32", "scene.height=32"]
    keys = [ex.keys(g, overrides=base + ([f"scene.window={w}"] if w else []))
            for w in (None, "[0,0,16,16]", "[16,0,16,16]", "[0,0,16,32]")]
    assert len({k["gb"] for k in keys}) == 4
    assert len({k["lit"] for k in keys}) == 4


# -- the grid --------------------------------------------------------------------------------------


@pytest.mark.parametrize("frame,factor,apron,tile", [((60, 80), 4, 8, 7), ((4, 4), 4, 4, 1), ((2, 6), 2, 0, 2),
                                                     ((1, 1), 1, 3, 5)])
def test_tiles_cover_every_display_pixel_once_and_stay_aligned(frame, factor, apron, tile):
    hd, wd = frame[0] // factor, frame[1] // factor
    seen = np.zeros((hd, wd), dtype=int)
    for t in tile_grid(frame, factor, apron, tile):
        x, y, w, h = t.keep
        seen[y:y + h, x:x + w] += 1
        x0, y0, ww, wh = t.window
        assert x0 % factor == 0 and y0 % factor == 0 and ww % factor == 0 and wh % factor == 0
        assert 0 <= x0 <= x * factor and x0 + ww <= frame[1] and y0 + wh <= frame[0]
        # the window reaches apron samples beyond the tile, or the image's edge
        assert x0 == max(0, x * factor - apron) and y0 == max(0, y * factor - apron)
        assert t.crop == ((x * factor - x0) // factor, (y * factor - y0) // factor)
    assert (seen == 1).all()


# -- tiled == untiled ------------------------------------------------------------------------------


@pytest.mark.parametrize("factor,filt", [(2, "box"), (2, "tent"), (4, "box"), (4, "tent")])
def test_tiled_phong_is_the_untiled_image(factor, filt):
    # 37 x 23 display pixels in tiles of 8: edge tiles of 5 and 7 pixels on the right and bottom.
    g = _with_resolve("graphs/phong.json", "lit.color", factor=factor, filt=filt, width=37, height=23)
    whole, tiled = _untiled_and_tiled(g, tile=8)
    assert tiled.tiling.tiled and not whole.tiling.tiled
    assert tiled.tiling.tiles == 5 * 3
    assert tiled.tiling.apron == (0 if filt == "box" else factor)  # factor // 2 rounded up to a block
    np.testing.assert_array_equal(tiled["tm.image"], whole["tm.image"])
    reasons = {n.node: n.reason for n in tiled.nodes}
    assert "per screen tile" in reasons["gb"] and "15 screen tiles" in reasons["aa"]


def test_a_1x1_image_in_tiles():
    g = _with_resolve("graphs/phong.json", "lit.color", factor=4, filt="tent", width=1, height=1)
    whole, tiled = _untiled_and_tiled(g, tile=1)
    assert tiled.tiling.tiles == 1
    np.testing.assert_array_equal(tiled["tm.image"], whole["tm.image"])


def test_tiled_halftone_is_the_untiled_image():
    # The stylized look: dots fixed to the image, whatever the tile.
    g = _with_resolve("graphs/halftone.json", "halftone.color", factor=2, width=45, height=29)
    whole, tiled = _untiled_and_tiled(g, tile=11)
    assert tiled.tiling.tiled
    np.testing.assert_array_equal(tiled["tm.image"], whole["tm.image"])


def test_tiled_shadows_and_a_blur_are_the_untiled_image():
    # A shadow map fitted to the whole view (not the tile) and a blur reading 3 pixels around.
    g = _with_resolve("graphs/phong.json", "lit.color", factor=2, filt="tent", width=41, height=33)
    d = g.to_json()
    d["nodes"][2:2] = [
        {"id": "sun_map", "pass": "shadow_map", "inputs": {"scene": "scene.scene"}},
        {"id": "sun", "pass": "shadow", "inputs": {"scene": "scene.scene", "shadow_map": "sun_map.map",
                                                   "position": "gb.position", "normal": "gb.normal",
                                                   "mask": "gb.mask"}},
        {"id": "soft", "pass": "blur", "params": {"size": 6},
         "inputs": {"visibility_in": "sun.visibility", "position": "gb.position", "normal": "gb.normal",
                    "depth": "gb.depth"}}]
    next(n for n in d["nodes"] if n["id"] == "lit")["inputs"]["visibility"] = "soft.visibility"
    g = Graph.from_json(d, source="graphs/phong.json")
    whole, tiled = _untiled_and_tiled(g, tile=9)
    assert tiled.tiling.tiled and tiled.tiling.apron == 4  # blur 3 + tent 1, rounded up to 2 samples
    assert not np.array_equal(whole["tm.image"], _with_resolve_run_unshadowed(41, 33))  # the shadow shows
    np.testing.assert_array_equal(tiled["tm.image"], whole["tm.image"])


def _deferred_with(ao_pass: str, **kw) -> Graph:
    """graphs/deferred.json (GTAO) with another AO pass in node 'ao' (same inputs), resolved."""
    d = _with_resolve("graphs/deferred.json", "lit.color", **kw).to_json()
    next(n for n in d["nodes"] if n["id"] == "ao")["pass"] = ao_pass
    return Graph.from_json(d, source="graphs/deferred.json")


def _ao_reach(ao_pass: str, clamp: float) -> int:
    return int(np.floor(0.5 + clamp + 1.3)) + 1 if ao_pass == "gtao" else int(np.ceil(clamp)) + 1


@pytest.mark.parametrize("ao_pass", ["gtao", "ssao"])
@pytest.mark.parametrize("max_radius", [None, 0.03])
def test_tiled_deferred_look_is_the_untiled_image(ao_pass, max_radius):
    # The default look: GTAO (or SSAO; clamped screen radius, noise at image coordinates) + edge
    # blur + a camera-fitted shadow map + phong.  61 x 43 display pixels in tiles of 16: edge
    # tiles of 13 and 11.  max_radius 0.03 makes the clamp bite (2.6 samples against ~7 projected).
    params = {} if max_radius is None else {"ao": {"max_radius": max_radius}}
    g = _deferred_with(ao_pass, factor=2, filt="tent", width=61, height=43, params=params)
    whole, tiled = _untiled_and_tiled(g, tile=16)
    assert tiled.tiling.tiled and tiled.tiling.tiles == 4 * 3
    clamp = (0.125 if max_radius is None else max_radius) * 86  # samples, of the 86-sample height
    # The AO's reach + the edge blur's 2 + the tent's 1, rounded up to whole display pixels.
    assert tiled.tiling.apron == -(-(_ao_reach(ao_pass, clamp) + 2 + 1) // 2) * 2
    np.testing.assert_array_equal(tiled["tm.image"], whole["tm.image"])


@pytest.mark.parametrize("ao_pass", ["gtao", "ssao"])
def test_the_ao_clamp_bites_only_near_the_camera(ao_pass):
    # At supersample 2 on 61 x 43 the teapot projects the radius to ~7 samples: the default
    # clamp (0.125 of the height, 10.75 samples) leaves the AO alone, 0.03 changes it.
    outs = {}
    for mr in (0.125, 0.9, 0.03):
        g = _deferred_with(ao_pass, factor=2, width=61, height=43, params={"ao": {"max_radius": mr}})
        outs[mr] = Executor(memory_cache_bytes=0, memory_limit=0).run(g, outputs=["ao.ao"])["ao.ao"]
    np.testing.assert_array_equal(outs[0.125], outs[0.9])
    assert not np.array_equal(outs[0.03], outs[0.9])


def test_a_camera_fitted_shadow_map_is_rendered_once_for_all_tiles(monkeypatch):
    # Its key covers the camera part, which leaves out the window: every tile keys it alike,
    # and the executor rendering the tiles keeps it between them.
    from rendergraph.passes.shadow_map import ShadowMapPass

    calls = []
    run = ShadowMapPass.run
    monkeypatch.setattr(ShadowMapPass, "run", lambda self, scene: calls.append(scene.camera.window) or run(self, scene))
    g = _with_resolve("graphs/deferred.json", "lit.color", factor=2, filt="tent", width=40, height=30)
    tiled = Executor(memory_cache_bytes=0, memory_limit=0, tile_size=8).run(g)
    assert tiled.tiling.tiles == 5 * 4 and calls == [None]  # once, and it saw the whole view
    reasons = {n.node: n.reason for n in tiled.nodes}
    assert "per screen tile" in reasons["sun_map"]


def test_the_window_is_its_own_scene_part():
    # Passes placing pixels by image coordinates declare it; the others see the whole view.
    scene = builtin_scene("builtin:teapot").with_resolution(47, 31)
    part = scene.with_window((5, 7, 20, 11))
    assert part.part_key("camera") == scene.part_key("camera")
    assert part.part_key("window") != scene.part_key("window") and part.content_key() != scene.content_key()
    assert part.part_view(frozenset({"camera"}), "t").camera.window is None
    assert part.part_view(frozenset({"camera", "window"}), "t").camera.window == (5, 7, 20, 11)


def _with_resolve_run_unshadowed(width: int, height: int) -> np.ndarray:
    g = _with_resolve("graphs/phong.json", "lit.color", factor=2, filt="tent", width=width, height=height)
    return Executor(memory_cache_bytes=0, memory_limit=0).run(g)["tm.image"]


# -- when it tiles, and when it does not -----------------------------------------------------------


def test_a_run_over_the_budget_is_tiled_as_large_as_fits():
    g = _with_resolve("graphs/phong.json", "lit.color", factor=4, width=96, height=96)
    ex = Executor(memory_cache_bytes=0)
    full = ex.estimate(g).peak_bytes
    limit = (full + (64 << 20)) // 2  # above the base slack, well under the whole frame
    whole = Executor(memory_cache_bytes=0, memory_limit=0).run(g)
    tiled = Executor(memory_cache_bytes=0, memory_limit=limit).run(g)
    rec = tiled.tiling
    assert rec.tiled and rec.tiles > 1 and rec.estimate_bytes == full
    assert rec.tile_estimate_bytes <= limit
    np.testing.assert_array_equal(tiled["tm.image"], whole["tm.image"])
    assert tiled.report()["tiling"]["tiles"] == rec.tiles


def test_an_untileable_pass_keeps_the_run_whole_and_says_why():
    # Ray-traced AO follows rays through the whole scene, wherever they land on screen: no apron.
    g = _deferred_with("raytraced_ao", factor=2, width=24, height=16)
    run = Executor(memory_cache_bytes=0, memory_limit=0, tile_size=4).run(g)
    assert not run.tiling.tiled
    assert "node 'ao' (raytraced_ao)" in run.tiling.reason and "declares no apron" in run.tiling.reason


def test_an_untileable_run_over_the_budget_is_refused_with_the_reason():
    g = _deferred_with("raytraced_ao", factor=2, width=24, height=16)
    with pytest.raises(MemoryEstimateError, match=r"not tiled: node 'ao' \(raytraced_ao\)"):
        Executor(memory_cache_bytes=0, memory_limit=1).run(g)


def test_a_gbuffer_output_read_after_the_resolve_keeps_the_run_whole():
    g = _with_resolve("graphs/phong.json", "lit.color", factor=2, width=16, height=16)
    run = Executor(memory_cache_bytes=0, memory_limit=0, tile_size=4).run(g, outputs=["tm.image", "gb.mask"])
    assert not run.tiling.tiled and "'gb.mask'" in run.tiling.reason


def test_without_a_resolve_nothing_is_tiled():
    run = Executor(memory_cache_bytes=0, memory_limit=0, tile_size=4).run(
        Graph.load("graphs/phong.json"), overrides=["scene.width=8", "scene.height=8"])
    assert not run.tiling.tiled and "no node resolves" in run.tiling.reason

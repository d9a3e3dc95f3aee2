"""Scene parts: each node is keyed by the parts of the scene it reads, reads nothing else, and
shadow nodes of lights that cast no shadows are pruned.  Every re-run claim is asserted from
the run report's statuses."""

from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from rendergraph import Graph
from rendergraph.buffers import COLOR, SCENE, BufferSpec
from rendergraph.errors import GraphError, ParameterError, PassDefinitionError, SceneError
from rendergraph.executor import Executor
from rendergraph.memo import MEMO
from rendergraph.passdef import Input, Output, Pass, param
from rendergraph.passes.shadow_map import ShadowMapPass
from rendergraph.registry import register_pass
from rendergraph.scene import load_scene
from rendergraph.scene.framing import orbit_camera
from rendergraph.scene.parts import UndeclaredSceneRead, shadow_channel

ROOT = Path(__file__).resolve().parent.parent
DEFERRED = ROOT / "graphs" / "deferred.json"
SMALL = ["sun_map.resolution=128", "ao.steps=2"]

BASE_SCENE = {
    "format": "rendergraph.scene", "version": 1, "name": "parts",
    "camera": {"position": [5.4, 6.2, 10.9], "target": [0.3, 1.3, 0.0], "fov_y": 40, "near": 0.5, "far": 60,
               "resolution": [40, 32]},
    "lights": [
        {"type": "ambient", "name": "fill", "intensity": 0.15},
        {"type": "directional", "name": "sun", "direction": [0.55, -1.0, -0.15], "color": [1.0, 0.97, 0.92],
         "casts_shadows": True},
    ],
    "materials": [
        {"name": "porcelain", "diffuse": [0.80, 0.78, 0.74], "specular": 0.6, "shininess": 64},
        {"name": "ground", "diffuse": [0.55, 0.55, 0.58], "specular": 0.05, "shininess": 8},
    ],
    "objects": [
        {"name": "teapot", "primitive": "teapot", "resolution": 3, "material": "porcelain"},
        {"name": "ground", "primitive": "plane", "size": 16, "material": "ground"},
    ],
}


def write_scene(tmp_path: Path, name: str, edit=None) -> str:
    desc = copy.deepcopy(BASE_SCENE)
    if edit is not None:
        edit(desc)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(desc))
    return str(path)


def ran(result) -> set[str]:
    return set(result.ran())


def statuses(result) -> dict[str, str]:
    return {n.node: n.status for n in result.nodes}


@pytest.fixture
def deferred() -> Graph:
    return Graph.load(DEFERRED)


# -- what re-runs ---------------------------------------------------------------------------


def test_a_light_colour_re_runs_only_the_lighting_and_later(tmp_path, deferred) -> None:
    ex = Executor()
    first = ex.run(deferred, scene=write_scene(tmp_path, "a"), overrides=SMALL)
    assert ran(first) == set(deferred.nodes)

    def warmer(d):
        d["lights"][1]["color"] = [1.0, 0.6, 0.3]

    second = ex.run(deferred, scene=write_scene(tmp_path, "b", warmer), overrides=SMALL)
    assert ran(second) == {"scene", "lit", "tm"}
    assert statuses(second)["sun"] == "cached" and statuses(second)["gb"] == "cached"
    assert not np.array_equal(first["tm.image"], second["tm.image"])


def test_a_light_direction_also_re_runs_its_shadow_map(tmp_path, deferred) -> None:
    ex = Executor()
    ex.run(deferred, scene=write_scene(tmp_path, "a"), overrides=SMALL)

    def turn(d):
        d["lights"][1]["direction"] = [-0.4, -1.0, 0.2]

    second = ex.run(deferred, scene=write_scene(tmp_path, "b", turn), overrides=SMALL)
    assert ran(second) == {"scene", "sun_map", "sun", "lit", "tm"}


def test_moving_the_camera_keeps_the_scene_fitted_shadow_map_and_the_loaded_meshes(tmp_path, deferred) -> None:
    ex = Executor()
    scene = write_scene(tmp_path, "a")
    fixed = [*SMALL, "sun_map.fit=scene", "sun_map.resolution=512"]  # neither fitted nor sized by the view
    ex.run(deferred, scene=scene, overrides=fixed)
    second = ex.run(deferred, scene=scene, overrides=[*fixed, "scene.orbit_deg=30"])
    assert ran(second) == {"scene", "gb", "ao", "ao_blur", "sun", "lit", "tm"}
    assert statuses(second)["sun_map"] == "cached"
    assert second.memo["scene"]["hits"] >= 1 and second.memo["scene"]["misses"] == 0


@pytest.mark.parametrize("sun_map", [[], ["sun_map.fit=scene", "sun_map.resolution=0"], ["sun_map.resolution=0"]])
def test_moving_the_camera_re_renders_a_map_fitted_or_sized_to_the_view(tmp_path, deferred, sun_map) -> None:
    # A map fitted to the view (the default), sized from it (resolution 0, the default), or both
    # reads the camera and re-runs when the camera moves.
    ex = Executor()
    scene = write_scene(tmp_path, "a")
    ex.run(deferred, scene=scene, overrides=[*SMALL, *sun_map])
    second = ex.run(deferred, scene=scene, overrides=[*SMALL, *sun_map, "scene.orbit_deg=30"])
    assert "sun_map" in ran(second)


def test_moving_the_camera_reuses_the_bvh(tmp_path) -> None:
    graph = Graph.load(ROOT / "graphs" / "shadow_reference.json")
    ex = Executor()
    scene = write_scene(tmp_path, "a")
    MEMO.clear()
    first = ex.run(graph, scene=scene)
    assert first.memo["bvh"]["misses"] == 1
    second = ex.run(graph, scene=scene, overrides=["scene.orbit_deg=-40", "scene.elevation_deg=10"])
    assert "sun" in ran(second)
    assert second.memo["bvh"] == {**second.memo["bvh"], "hits": 1, "misses": 0}
    assert second.memo["scene"]["misses"] == 0


def test_a_material_colour_re_runs_the_gbuffer_not_the_shadow_map(tmp_path, deferred) -> None:
    ex = Executor()
    ex.run(deferred, scene=write_scene(tmp_path, "a"), overrides=SMALL)

    def paint(d):
        d["materials"][0]["diffuse"] = [0.2, 0.5, 0.9]

    second = ex.run(deferred, scene=write_scene(tmp_path, "b", paint), overrides=SMALL)
    assert "gb" in ran(second) and "lit" in ran(second)
    assert "sun_map" not in ran(second)
    assert statuses(second)["sun_map"] == "cached"


def test_the_report_lists_the_parts_each_key_covered(tmp_path, deferred) -> None:
    result = Executor().run(deferred, scene=write_scene(tmp_path, "a"), overrides=SMALL)
    parts = {n["node"]: n.get("scene_parts") for n in result.report()["nodes"]}
    assert parts["gb"] == ["camera", "geometry", "materials", "window"]  # rasterizes its window's pixels
    assert parts["sun_map"] == ["camera", "geometry", "light_poses"]  # fitted to the whole view by default
    assert parts["lit"] == ["camera", "lights"]
    assert parts["sun"] == ["camera"]
    assert parts["tm"] is None and parts["scene"] is None


# -- shadow nodes of lights that cast none ---------------------------------------------------


def no_shadows(d):
    d["lights"][1]["casts_shadows"] = False


def unshadowed(graph: Graph) -> Graph:
    """``graph`` without its shadow chain: what a scene without shadow casters should render."""
    data = graph.to_json()
    data["nodes"] = [n for n in data["nodes"] if n["id"] not in ("sun_map", "sun")]
    for n in data["nodes"]:
        n.get("inputs", {}).pop("visibility", None)
    return Graph.from_json(data)


def test_a_scene_without_shadow_casters_prunes_the_shadow_nodes_and_renders_lit(tmp_path, deferred) -> None:
    scene = write_scene(tmp_path, "dark", no_shadows)
    result = Executor().run(deferred, scene=scene, overrides=SMALL)
    st = statuses(result)
    assert st["sun_map"] == "pruned" and st["sun"] == "pruned"
    reasons = {n.node: n.reason for n in result.nodes}
    assert "light 'sun' casts no shadows" not in reasons["sun_map"]  # by index: the first caster
    assert reasons["sun_map"] == "the scene has no shadow-casting light"
    assert "'sun_map'" in reasons["sun"] and "shadow_map" in reasons["sun"]
    assert st["lit"] == "ran"
    plain = Executor().run(unshadowed(deferred), scene=scene, overrides=["ao.steps=2"])
    np.testing.assert_array_equal(result["tm.image"], plain["tm.image"])


def test_a_blurred_visibility_of_a_pruned_shadow_is_pruned_and_renders_lit(tmp_path, deferred) -> None:
    """Rule: a blur has nothing to do once the visibility it blurs is pruned (its
    ``visibility_in`` is essential), so it is pruned too and phong sees no visibility."""
    data = deferred.to_json()
    data["nodes"].append({"id": "sun_blur", "pass": "blur",
                          "inputs": {"visibility_in": "sun.visibility", "position": "gb.position",
                                     "normal": "gb.normal", "depth": "gb.depth"}})
    for n in data["nodes"]:
        if n["id"] == "lit":
            n["inputs"]["visibility"] = "sun_blur.visibility"
    blurred = Graph.from_json(data)
    scene = write_scene(tmp_path, "dark", no_shadows)
    result = Executor().run(blurred, scene=scene, overrides=SMALL)
    st = statuses(result)
    assert st["sun_blur"] == "pruned" and st["lit"] == "ran"
    assert "'visibility_in' comes from 'sun'" in {n.node: n.reason for n in result.nodes}["sun_blur"]
    plain = Executor().run(unshadowed(deferred), scene=scene, overrides=["ao.steps=2"])
    np.testing.assert_array_equal(result["tm.image"], plain["tm.image"])
    # With a shadow-casting light the blur runs as usual.
    lit = Executor().run(blurred, scene=write_scene(tmp_path, "sunny"), overrides=SMALL)
    assert statuses(lit)["sun_blur"] == "ran"


def test_a_named_light_that_casts_no_shadows_prunes_its_shadow_map(tmp_path, deferred) -> None:
    scene = write_scene(tmp_path, "dark", no_shadows)
    result = Executor().run(deferred, scene=scene, overrides=[*SMALL, "sun_map.light=sun"])
    assert {n.node: n.reason for n in result.nodes}["sun_map"] == "light 'sun' casts no shadows"
    assert statuses(result)["lit"] == "ran"


def test_shadow_map_by_name_and_by_index_agree(tmp_path, deferred) -> None:
    scene = write_scene(tmp_path, "a")
    by_index = Executor().run(deferred, scene=scene, overrides=SMALL)
    by_name = Executor().run(deferred, scene=scene, overrides=[*SMALL, "sun_map.light=sun"])
    np.testing.assert_array_equal(by_index["tm.image"], by_name["tm.image"])
    parts = {n.node: n.scene_parts for n in by_name.nodes}
    assert parts["sun_map"] == ["camera", "geometry", "light_pose:sun"]


def test_a_light_name_that_does_not_exist_is_an_error(tmp_path, deferred) -> None:
    with pytest.raises(SceneError, match="no light named 'moon'.*'fill', 'sun'") as info:
        Executor().run(deferred, scene=write_scene(tmp_path, "a"), overrides=[*SMALL, "sun_map.light=moon"])
    assert info.value.node == "sun_map"


def test_requesting_a_pruned_output_is_an_error(tmp_path) -> None:
    graph = Graph.load(ROOT / "graphs" / "shadow.json")
    with pytest.raises(GraphError, match="requested output 'sun.visibility'.*pruned.*no shadow-casting light"):
        Executor().run(graph, scene=write_scene(tmp_path, "dark", no_shadows))


def test_pruned_nodes_reach_no_observer_and_the_graph_still_dumps(tmp_path, deferred) -> None:
    scene = write_scene(tmp_path, "dark", no_shadows)
    seen = []
    result = Executor().run(deferred, scene=scene, overrides=SMALL, dump_dir=tmp_path / "dump",
                            progress=lambda i, n, node, *_: seen.append((i, n, node)))
    assert [s[2] for s in seen] == ["scene", "gb", "ao", "ao_blur", "lit", "tm"]
    assert seen[-1][:2] == (6, 6)
    assert not (tmp_path / "dump" / "sun_map.exr").exists() and (tmp_path / "dump" / "lit.exr").exists()
    assert len(result.plan.order) == 6 and "sun_map" in result.plan.pruned


def test_executor_keys_leave_out_pruned_nodes(tmp_path, deferred) -> None:
    keys = Executor().keys(deferred, scene=write_scene(tmp_path, "dark", no_shadows))
    assert "sun_map" not in keys and "lit" in keys


TWO_SUNS = {"type": "directional", "name": "rim", "direction": [-0.7, -1.0, 0.4], "color": [0.5, 0.6, 1.0],
            "casts_shadows": True}


def two_light_graph(address: str) -> Graph:
    """Two shadow chains stacked for phong; ``address`` is "name" or "index"."""
    data = Graph.load(DEFERRED).to_json()
    nodes = {n["id"]: n for n in data["nodes"]}
    key_map, key_vis = nodes["sun_map"], nodes["sun"]
    key_map["params"] = {"light": "sun" if address == "name" else 0, "resolution": 128}
    rim_map = {"id": "rim_map", "pass": "shadow_map",
               "params": {"light": "rim" if address == "name" else 1, "resolution": 128},
               "inputs": {"scene": "scene.scene"}}
    rim_vis = copy.deepcopy(key_vis)
    rim_vis["id"] = "rim"
    rim_vis["inputs"]["shadow_map"] = "rim_map.map"
    stack = {"id": "vis", "pass": "stack_visibility", "params": {"count": 2},
             "inputs": {"v0": "sun.visibility", "v1": "rim.visibility"}}
    nodes["lit"]["inputs"]["visibility"] = "vis.visibility"
    nodes["ao"]["params"] = {"steps": 2}
    data["nodes"] = [*data["nodes"][:-2], rim_map, rim_vis, stack, *data["nodes"][-2:]]
    return Graph.from_json(data)


def one_light_graph(light: str) -> Graph:
    """One shadow chain, for ``light``, straight into phong."""
    g = Graph.load(DEFERRED)
    g.set_param("sun_map", "light", light)
    g.set_param("sun_map", "resolution", 128)
    g.set_param("ao", "steps", 2)
    return g


@pytest.mark.parametrize("address", ["name", "index"])
def test_stacked_channels_stay_the_shadow_casters_when_one_is_pruned(tmp_path, address) -> None:
    def two(d):
        d["lights"].append(TWO_SUNS)

    def rim_only(d):
        two(d)
        d["lights"][1]["casts_shadows"] = False

    ex = Executor()
    both = ex.run(two_light_graph(address), scene=write_scene(tmp_path, "two", two))
    assert {"sun_map", "rim_map", "vis"} <= ran(both)
    assert not np.array_equal(both["tm.image"], ex.run(one_light_graph("rim"), scene=write_scene(
        tmp_path, "two", two))["tm.image"])

    scene = write_scene(tmp_path, "rim_only", rim_only)
    pruned = ex.run(two_light_graph(address), scene=scene)
    st = statuses(pruned)
    gone = "sun" if address == "name" else "rim"  # by index, the chain past the one caster goes
    assert st[f"{gone}_map"] == "pruned" and st[gone] == "pruned" and st["vis"] == "ran"
    # Channel 0 is now the rim light, the only shadow caster: as if its chain were the only one.
    alone = ex.run(one_light_graph("rim"), scene=scene)
    np.testing.assert_array_equal(pruned["tm.image"], alone["tm.image"])


def test_a_stack_whose_every_input_is_pruned_is_pruned_and_phong_renders_lit(tmp_path) -> None:
    def none_cast(d):
        d["lights"].append({**TWO_SUNS, "casts_shadows": False})
        d["lights"][1]["casts_shadows"] = False

    result = Executor().run(two_light_graph("name"), scene=write_scene(tmp_path, "none", none_cast))
    st = statuses(result)
    assert st["vis"] == "pruned" and st["lit"] == "ran"
    assert "every input it has is gone" in {n.node: n.reason for n in result.nodes}["vis"]


# -- declarations and the guard ----------------------------------------------------------------


def test_an_unknown_part_fails_when_the_class_is_defined() -> None:
    with pytest.raises(PassDefinitionError, match="no part 'meshes'.*geometry"):
        class Bad(Pass):
            scene = Input(SCENE, reads=("meshes",))
            out = Output(COLOR)

            def run(self, scene):
                return {}


def test_reads_on_a_buffer_fails_when_the_class_is_defined() -> None:
    with pytest.raises(PassDefinitionError, match="has no parts"):
        class Bad(Pass):
            src = Input(COLOR, reads=("geometry",))
            out = Output(COLOR)

            def run(self, src):
                return {}


@register_pass("test_parts_sneaky")
class SneakyPass(Pass):
    """Declares the camera, reads the lights too."""

    scene = Input(SCENE, reads=("camera",))
    out = Output(BufferSpec("float32", 1, "scalar"))

    @dataclass(frozen=True)
    class Params:
        peek: str = param("lights", choices=("lights", "camera", "geometry", "light_color", "name"))

    def run(self, scene):
        p = self.params.peek
        if p == "light_color":
            _ = scene_light_color(scene)
        elif p == "geometry":
            _ = scene.geometry()
        else:
            _ = getattr(scene, p)
        cam = scene.camera
        return {"out": np.zeros((cam.height, cam.width, 1), np.float32)}


def scene_light_color(scene):
    return [lt.color for lt in scene.lights]


def sneaky_graph(peek: str) -> Graph:
    return Graph.from_json({"format": "rendergraph.graph", "version": 1, "scene": "builtin:teapot", "nodes": [
        {"id": "scene", "pass": "scene", "params": {"width": 8, "height": 8}},
        {"id": "peek", "pass": "test_parts_sneaky", "params": {"peek": peek}, "inputs": {"scene": "scene.scene"}}],
        "outputs": ["peek.out"]})


@pytest.mark.parametrize("peek, attr, part", [("lights", "lights", "lights"), ("geometry", "geometry()", "geometry"),
                                              ("name", "name", None)])
def test_the_guard_catches_an_undeclared_read(peek, attr, part) -> None:
    with pytest.raises(UndeclaredSceneRead) as info:
        Executor().run(sneaky_graph(peek))
    msg = str(info.value)
    assert "pass 'test_parts_sneaky' (node 'peek')" in msg and f"scene.{attr}" in msg
    if part:
        assert f"declare reads=('camera', '{part}')" in msg
    assert Executor().run(sneaky_graph("camera"))["peek.out"].shape == (8, 8, 1)


def test_the_guard_lets_a_light_pose_through_and_stops_its_colour(tmp_path) -> None:
    scene = load_scene("builtin:teapot")
    view = scene.part_view(frozenset({"light_pose:sun"}), "pass 'x'")
    sun = view.lights[1]
    assert sun.name == "sun" and np.array_equal(sun.direction, scene.lights[1].direction)
    assert view.lights[0].casts_shadows is False
    with pytest.raises(UndeclaredSceneRead, match="color of light 'sun'.*light:sun"):
        _ = sun.color
    with pytest.raises(UndeclaredSceneRead, match="direction of light 'fill'|kind of light 'fill'"):
        _ = view.lights[0].kind
    assert shadow_channel(view, "sun") == (0, "sun")
    with pytest.raises(UndeclaredSceneRead, match="scene.camera"):
        _ = view.camera
    full = scene.part_view(frozenset({"lights"}), "pass 'x'")
    assert full.lights is scene.lights


def test_an_undeclared_scene_input_reads_and_is_keyed_on_everything(tmp_path) -> None:
    @register_pass("test_parts_everything")
    class Everything(Pass):
        scene = Input(SCENE)
        out = Output(BufferSpec("float32", 1, "scalar"))

        def run(self, scene):
            assert scene.name == "parts"  # the scene itself: no view
            return {"out": np.zeros((2, 2, 1), np.float32)}

    g = Graph.from_json({"format": "rendergraph.graph", "version": 1, "nodes": [
        {"id": "scene", "pass": "scene"},
        {"id": "all", "pass": "test_parts_everything", "inputs": {"scene": "scene.scene"}}], "outputs": ["all.out"]})
    ex = Executor()
    first = ex.run(g, scene=write_scene(tmp_path, "a"))
    assert {n.node: n.scene_parts for n in first.nodes}["all"] == ["camera", "geometry", "light_poses", "lights",
                                                                   "materials", "window"]
    assert "all" in ran(ex.run(g, scene=write_scene(tmp_path, "b", no_shadows)))
    assert "all" not in ran(ex.run(g, scene=write_scene(tmp_path, "b", no_shadows)))


def test_a_shadow_map_fitted_to_the_view_reads_the_camera(tmp_path) -> None:
    def graph(fit: str) -> Graph:
        return Graph.from_json({"format": "rendergraph.graph", "version": 1, "nodes": [
            {"id": "scene", "pass": "scene"},
            {"id": "map", "pass": "shadow_map", "params": {"fit": fit, "resolution": 64},
             "inputs": {"scene": "scene.scene"}}], "outputs": ["map.map"]})

    scene = write_scene(tmp_path, "a")
    ex = Executor()
    for fit, parts, reruns in (("scene", ["geometry", "light_poses"], False),
                               ("camera", ["camera", "geometry", "light_poses"], True)):
        first = ex.run(graph(fit), scene=scene)
        assert {n.node: n.scene_parts for n in first.nodes}["map"] == parts
        moved = ex.run(graph(fit), scene=scene, overrides=["scene.orbit_deg=45"])
        assert ("map" in ran(moved)) is reruns


def test_a_parts_read_hook_must_name_real_parts() -> None:
    @register_pass("test_parts_bad_hook")
    class BadHook(Pass):
        scene = Input(SCENE, reads=("camera",))
        out = Output(BufferSpec("float32", 1, "scalar"))

        def parts_read(self, port):
            return frozenset({"camra"})

        def run(self, scene):
            return {"out": np.zeros((1, 1, 1), np.float32)}

    g = Graph.from_json({"format": "rendergraph.graph", "version": 1, "scene": "builtin:teapot", "nodes": [
        {"id": "scene", "pass": "scene"}, {"id": "b", "pass": "test_parts_bad_hook", "inputs": {"scene": "scene.scene"}}],
        "outputs": ["b.out"]})
    with pytest.raises(PassDefinitionError, match="no part 'camra'"):
        Executor().run(g)


# -- part keys and the camera overrides --------------------------------------------------------


def test_part_keys_follow_their_parts() -> None:
    scene = load_scene("builtin:teapot")
    assert scene.part_key("geometry") == scene.geometry().content_key()
    moved = scene.with_camera(position=(1.0, 2.0, 3.0))
    assert moved.geometry() is scene.geometry()
    same = ("geometry", "materials", "lights", "light_poses", "light_pose:sun")
    assert all(moved.part_key(p) == scene.part_key(p) for p in same)
    assert moved.part_key("camera") != scene.part_key("camera")
    assert moved.content_key() != scene.content_key()
    dimmer = scene.with_lights([scene.lights[0], dataclasses.replace(scene.lights[1], intensity=0.5)])
    assert dimmer.part_key("lights") != scene.part_key("lights")
    assert dimmer.part_key("light_pose:sun") == scene.part_key("light_pose:sun")
    assert dimmer.part_key("light:sun") != scene.part_key("light:sun")
    assert dimmer.part_key("light_poses") == scene.part_key("light_poses")
    turned = scene.with_lights([scene.lights[0], dataclasses.replace(scene.lights[1], direction=(0.0, -1.0, 0.0))])
    assert turned.part_key("light_pose:sun") != scene.part_key("light_pose:sun")
    assert turned.part_key("camera") == scene.part_key("camera")




def test_orbit_camera_turns_about_the_target() -> None:
    scene = load_scene("builtin:teapot")
    cam = scene.camera.with_resolution(16, 16)
    d = cam.position - cam.target
    turned = orbit_camera(cam, 90.0)
    e = turned.position - turned.target
    np.testing.assert_allclose(e, [d[2], d[1], -d[0]], atol=1e-12)  # +Z goes to +X
    np.testing.assert_allclose(turned.target, cam.target)
    assert (turned.width, turned.fov_y_deg, turned.near) == (16, cam.fov_y_deg, cam.near)
    raised = orbit_camera(cam, 0.0, 10.0)
    r = raised.position - raised.target
    assert np.isclose(np.linalg.norm(r), np.linalg.norm(d))
    before = np.degrees(np.arctan2(d[1], np.hypot(d[0], d[2])))
    after = np.degrees(np.arctan2(r[1], np.hypot(r[0], r[2])))
    assert np.isclose(after - before, 10.0)
    np.testing.assert_allclose(orbit_camera(orbit_camera(cam, 30.0), -30.0).position, cam.position, atol=1e-12)
    with pytest.raises(SceneError, match="outside"):
        orbit_camera(cam, 0.0, 120.0)
    assert orbit_camera(cam) is cam


def test_a_shadow_pass_fed_a_scene_that_is_not_a_source_still_says_why(tmp_path) -> None:
    scene = load_scene(write_scene(tmp_path, "dark", no_shadows))
    pass_ = ShadowMapPass(ShadowMapPass.Params(), node_id="m")
    with pytest.raises(ParameterError, match="no shadow-casting light"):
        pass_.run(scene)


@register_pass("test_parts_scene_relay")
class SceneRelay(Pass):
    """Not a source: hands its scene on (a pass that edits scenes would look like this)."""

    scene = Input(SCENE)
    out = Output(SCENE)

    def run(self, scene):
        return {"out": scene}


def relayed_graph() -> Graph:
    return Graph.from_json({"format": "rendergraph.graph", "version": 1, "nodes": [
        {"id": "scene", "pass": "scene"},
        {"id": "relay", "pass": "test_parts_scene_relay", "inputs": {"scene": "scene.scene"}},
        {"id": "map", "pass": "shadow_map", "params": {"resolution": 64, "fit": "scene"},
         "inputs": {"scene": "relay.out"}}],
        "outputs": ["map.map"]})


def test_a_scene_from_a_node_that_is_not_a_source_keys_every_part_conservatively(tmp_path) -> None:
    ex = Executor()
    scene = write_scene(tmp_path, "a")
    first = ex.run(relayed_graph(), scene=scene)
    assert {n.node: n.scene_parts for n in first.nodes}["map"] == ["geometry", "light_poses"]
    # The relay's output key changes with the camera, so the map re-runs: correct, if not minimal.
    assert "map" in ran(ex.run(relayed_graph(), scene=scene, overrides=["scene.orbit_deg=20"]))
    assert "map" not in ran(ex.run(relayed_graph(), scene=scene, overrides=["scene.orbit_deg=20"]))
    # Its scene is not known before it runs, so nothing is pruned: the shadow map says why it cannot run.
    with pytest.raises(ParameterError, match="no shadow map to render: the scene has no shadow-casting light"):
        ex.run(relayed_graph(), scene=write_scene(tmp_path, "dark", no_shadows))

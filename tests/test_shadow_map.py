"""Shadow maps: the fitted projections, the depth against a float64 ray cast, and the resource's
round trips through the disk cache and EXR dumps."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from test_shadow import box_on_plane

from rendergraph import Executor, Graph
from rendergraph.cli.main import main
from rendergraph.dump import read_dump
from rendergraph.errors import ParameterError, RenderGraphError
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.shadow import shadow_visibility
from rendergraph.render.shadow_map import (
    EDGE_TEXELS,
    MAX_POINT_FOV_DEG,
    ShadowMap,
    render_shadow_map,
)
from rendergraph.render.transforms import transform_points
from rendergraph.resources import known_resources
from rendergraph.scene import Camera, Light, Material, MeshObject, Scene, builtin_scene
from rendergraph.scene.primitives import box, plane

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


def tilted_scene(lights) -> Scene:
    """A quad tilted 30 degrees about X over a small box: overlapping depths, no symmetry."""
    quad = plane(4.0)
    t = math.radians(30.0)
    tilt = np.eye(4)
    tilt[1:3, 1:3] = [[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]
    lift = np.eye(4)
    lift[:3, 3] = [0.4, 0.3, -0.2]
    objects = (MeshObject("quad", *quad, transform=tilt), MeshObject("box", *box((0.6, 0.6, 1.2)), transform=lift))
    cam = Camera(position=(0.0, 3.0, 6.0), target=(0.0, 0.0, 0.0), width=16, height=16)
    return Scene(cam, tuple(lights), objects, (Material("m"),))


def raycast_depth(sm: ShadowMap, scene: Scene):
    """Nearest light-space depth through every texel centre, by float64 ray casting, and the
    texels whose ray passes within 1e-4 (in barycentrics) of some triangle's edge."""
    r = sm.resolution
    centres = (np.arange(r) + 0.5) / r * 2.0 - 1.0
    xn, yn = np.meshgrid(centres, -centres)  # row 0 is the top (+y)
    tri = transform_points(sm.view, scene.geometry().triangles().reshape(-1, 3))[:, :3].reshape(-1, 3, 3)
    p = sm.projection
    if sm.kind == "directional":
        orig = np.stack([(xn - p[0, 3]) / p[0, 0], (yn - p[1, 3]) / p[1, 1], np.zeros_like(xn)], -1)
        dirs = np.broadcast_to([0.0, 0.0, -1.0], orig.shape)
    else:
        dirs = np.stack([xn / p[0, 0], yn / p[1, 1], -np.ones_like(xn)], -1)
        orig = np.zeros_like(dirs)
    o, d = orig.reshape(-1, 1, 3), dirs.reshape(-1, 1, 3)
    v0, e1, e2 = tri[None, :, 0], (tri[:, 1] - tri[:, 0])[None], (tri[:, 2] - tri[:, 0])[None]
    pv = np.cross(d, e2)
    det = np.sum(e1 * pv, axis=-1)
    ok = np.abs(det) > 1e-12
    inv = 1.0 / np.where(ok, det, 1.0)
    s = o - v0
    u = np.sum(s * pv, -1) * inv
    q = np.cross(s, e1)
    v = np.sum(d * q, -1) * inv
    t = np.sum(e2 * q, -1) * inv  # the rays' z step is -1, so t is the linear depth gained
    w = 1.0 - u - v
    inside = ok & (u > 0) & (v > 0) & (w > 0)
    near_edge = ok & (np.minimum(np.minimum(u, v), w) > -1e-4) & ~((u > 1e-4) & (v > 1e-4) & (w > 1e-4))
    depth0 = -o[..., 2]  # depth of the ray origin (0 for the point light)
    best = np.where(inside, depth0 + t, np.inf).min(axis=1)
    return best.reshape(r, r), near_edge.any(axis=1).reshape(r, r)


@pytest.mark.parametrize("light", [Light("directional", direction=(0.3, -1.0, -0.4), casts_shadows=True),
                                   Light("point", position=(1.0, 3.0, 2.0), casts_shadows=True),
                                   Light("spot", position=(1.0, 3.0, 2.0), direction=(-1.0, -3.0, -2.0),
                                         outer_angle=25.0, casts_shadows=True)])
def test_map_matches_float64_ray_cast(light, errstate):
    # Rule: each texel holds the light-space depth of the nearest surface through its centre.
    s = tilted_scene([light])
    sm = render_shadow_map(s, 0, resolution=64)
    expected, ambiguous = raycast_depth(sm, s)
    assert sm.depth.dtype == np.float32 and sm.depth.shape == (64, 64)
    sure = ~ambiguous
    assert sure.mean() > 0.9
    np.testing.assert_array_equal(np.isinf(sm.depth[sure]), np.isinf(expected[sure]))
    hit = sure & np.isfinite(expected)
    assert hit.mean() > 0.3 and (~np.isfinite(expected[sure])).any()
    np.testing.assert_allclose(sm.depth[hit], expected[hit], rtol=2e-6, atol=1e-6)


def test_directional_fit_encloses_the_scene_with_square_texels(errstate):
    s = builtin_scene("teapot", resolution=4)
    sm = render_shadow_map(s, 0, resolution=128, fit="scene")
    p = sm.projection
    assert p[0, 0] == p[1, 1] and p[3].tolist() == [0, 0, 0, 1]  # orthographic, square texels
    ndc = transform_points(p @ sm.view, s.geometry().positions)
    # The widest PCF kernel centred on the outermost vertex reads only texels of the map.
    margin_texels = (1.0 - np.abs(ndc[:, :2]).max()) * 128 / 2
    assert margin_texels == pytest.approx(EDGE_TEXELS, rel=1e-9)
    assert -1.0 < ndc[:, 2].min() and ndc[:, 2].max() < 1.0
    np.testing.assert_allclose(sm.light_vector, s.lights[1].direction, atol=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 30.0])
def test_directional_fit_turns_the_map_to_the_smallest_square(yaw, errstate):
    # Rule: a 16 x 16 square under a sun straight down fits a 16-wide box (plus the edge
    # padding) however the square is turned about Y, not 16 (cos + sin) as the unturned fit would.
    c, s_ = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    turn = np.eye(4)
    turn[:3, :3] = [[c, 0, s_], [0, 1, 0], [-s_, 0, c]]
    scene = Scene(Camera(position=(0, 5, 5), target=(0, 0, 0)),
                  (Light("directional", direction=(0, -1, 0), casts_shadows=True),),
                  (MeshObject("ground", *plane(16.0), transform=turn),), (Material("m"),))
    sm = render_shadow_map(scene, 0, resolution=256, fit="scene")
    assert sm.tan_half == pytest.approx(8.0 * 256 / (256 - 2 * EDGE_TEXELS), rel=1e-9)
    assert np.isfinite(sm.depth).mean() > 0.9


@pytest.mark.parametrize("position", [(1.0, 3.0, 2.0), (0.0, 0.6, 0.0), (0.0, 1.575, 0.0)])
def test_point_fit_encloses_what_is_in_front(position, errstate):
    # (0, 0.6, 0) sits inside the scene's bounds; (0, 1.575, 0) at their centre (axis falls back to -Y).
    lt = Light("point", position=position, casts_shadows=True)
    s = box_on_plane(8, lights=(lt,))
    sm = render_shadow_map(s, 0, resolution=64, fit="scene")
    p = sm.projection
    assert p[3, 2] == -1.0 and p[0, 0] == p[1, 1]
    fov = 2.0 * math.degrees(math.atan(sm.tan_half))
    assert 0.0 < fov <= MAX_POINT_FOV_DEG + 1e-9
    light_view = transform_points(sm.view, s.geometry().positions)
    front = -light_view[:, 2] > 0
    clip = transform_points(p, light_view[:, :3])
    if fov < MAX_POINT_FOV_DEG:
        assert (np.abs(clip[front, :2]) <= clip[front, 3:4]).all()
    np.testing.assert_allclose(sm.light_vector, position, atol=1e-12)
    assert np.isfinite(sm.depth).any() and not np.isnan(sm.depth).any() and (sm.depth >= 0).all()


@pytest.mark.parametrize("outer, expected_half_angle", [(10.0, 10.0), (60.0, 60.0), (65.0, None), (89.0, None)])
def test_spot_fit_is_the_cone_or_the_scene_whichever_is_narrower(outer, expected_half_angle, errstate):
    # Rule: a spot's frustum looks along its axis; its half-angle is the cone's when the scene
    # is wider than the cone (nothing outside the cone is lit, so nothing there needs a
    # shadow), else the smallest that holds every vertex in front of the light, and never
    # more than a point light's cap.
    lp = np.array([0.3, 3.0, -0.2])
    spot = Light("spot", position=lp, direction=(0.0, -1.0, 0.0), outer_angle=outer, casts_shadows=True)
    s = box_on_plane(8, lights=(spot,))
    sm = render_shadow_map(s, 0, resolution=64, fit="scene")
    # Fitted to what the camera sees instead, the frustum is never wider.
    assert render_shadow_map(s, 0, resolution=64).tan_half <= sm.tan_half * (1 + 1e-12)
    assert sm.kind == "spot" and sm.projection[3, 2] == -1.0 and sm.projection[0, 0] == sm.projection[1, 1]
    np.testing.assert_allclose(-sm.view[2, :3], [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(sm.light_vector, lp, atol=1e-12)
    half = math.degrees(math.atan(sm.tan_half))
    if expected_half_angle is not None:
        assert half == pytest.approx(expected_half_angle, rel=1e-12)
    else:
        light_view = transform_points(sm.view, s.geometry().positions)
        front = -light_view[:, 2] > 0
        lateral = np.maximum(np.abs(light_view[front, 0]), np.abs(light_view[front, 1])) / -light_view[front, 2]
        assert half < min(outer, MAX_POINT_FOV_DEG / 2.0)  # the ground (10 wide, 3 below) is narrower
        assert sm.tan_half == pytest.approx(lateral.max() * 1.001, rel=1e-9)
    assert np.isfinite(sm.depth).mean() > 0.5 and (sm.depth[np.isfinite(sm.depth)] > 0).all()


def test_spot_fit_caps_a_wide_cone_and_survives_an_empty_scene(errstate):
    cam = Camera(position=(0, 0, 5), target=(0, 0, 0))
    wide = Light("spot", position=(0, 0.5, 0), direction=(0, -1, 0), outer_angle=89.0, casts_shadows=True)
    s = Scene(cam, (wide,), (MeshObject("ground", *plane(1000.0)),), (Material("m"),))
    sm = render_shadow_map(s, 0, resolution=64)
    assert math.degrees(math.atan(sm.tan_half)) == pytest.approx(MAX_POINT_FOV_DEG / 2.0, rel=1e-12)
    assert np.isposinf(render_shadow_map(Scene(cam, (wide,)), 0, resolution=16).depth).all()


@pytest.mark.parametrize("direction", [(0.0, -1.0, 0.0), (0.0, 1.0, 0.0), (1e-9, -1.0, 0.0)])
def test_light_parallel_to_y(direction, errstate):
    s = box_on_plane(8, direction=direction)
    sm = render_shadow_map(s, 0, resolution=64)
    assert np.isfinite(sm.view).all() and np.isfinite(sm.projection).all()
    assert np.isfinite(sm.depth).mean() > 0.5


def test_empty_scene_and_flat_scene(errstate):
    cam = Camera(position=(0, 0, 5), target=(0, 0, 0))
    sun = Light("directional", direction=(0, -1, 0), casts_shadows=True)
    empty = render_shadow_map(Scene(cam, (sun,)), 0, resolution=64)
    assert np.isposinf(empty.depth).all()
    lamp = Light("point", position=(0, 2, 0), casts_shadows=True)
    assert np.isposinf(render_shadow_map(Scene(cam, (lamp,)), 0, resolution=64).depth).all()
    # A plane seen edge-on by its sun has no extent across the light: the box stays finite.
    edge_on = Scene(cam, (Light("directional", direction=(1, 0, 0), casts_shadows=True),),
                    (MeshObject("ground", *plane(4.0)),), (Material("m"),))
    sm = render_shadow_map(edge_on, 0, resolution=64)
    assert np.isfinite(sm.projection).all()


def test_light_index_errors():
    cam = Camera(position=(0, 0, 5), target=(0, 0, 0))
    with pytest.raises(ParameterError, match=r"has 0 shadow-casting light\(s\).*casts_shadows"):
        render_shadow_map(Scene(cam, (Light("directional", direction=(0, -1, 0)),)), 0)
    s = box_on_plane(4)
    with pytest.raises(ParameterError, match=r"light 1 does not exist.*use 0..0"):
        render_shadow_map(s, 1)


def test_resource_checks_its_arrays():
    eye = np.eye(4)
    with pytest.raises(ValueError, match=r"must be \(R, R\)"):
        ShadowMap(np.zeros((4, 5), np.float32), eye, eye, "directional")
    with pytest.raises(ValueError, match="NaN"):
        ShadowMap(np.full((2, 2), np.nan, np.float32), eye, eye, "directional")
    with pytest.raises(ValueError, match="kind"):
        ShadowMap(np.zeros((2, 2), np.float32), eye, eye, "area")
    sm = ShadowMap(np.zeros((2, 2)), eye, eye, "point", light_index=np.int64(3))
    assert sm.depth.dtype == np.float32 and sm.light_index == 3 and not sm.depth.flags.writeable


@pytest.mark.parametrize("light", [Light("point", position=(1.0, 3.0, 2.0), casts_shadows=True),
                                   Light("spot", position=(1.0, 3.0, 2.0), direction=(-1, -3, -2), casts_shadows=True)])
def test_payload_round_trip_is_exact(light):
    s = tilted_scene([light])
    sm = render_shadow_map(s, 0, resolution=64)
    arrays, meta = sm.to_payload()
    json.dumps(meta)  # JSON-able as it stands
    back = ShadowMap.from_payload({k: v.copy() for k, v in arrays.items()}, json.loads(json.dumps(meta)))
    np.testing.assert_array_equal(back.depth, sm.depth)
    np.testing.assert_array_equal(back.view, sm.view)
    np.testing.assert_array_equal(back.projection, sm.projection)
    assert (back.kind, back.light_index) == (sm.kind, sm.light_index)
    assert "shadow_map" in known_resources()


def map_graph(scene: str = "builtin:teapot") -> Graph:
    g = Graph("maps")
    g.scene = scene
    g.add("scene", "scene", width=24, height=24)
    g.add("sm", "shadow_map", {"scene": "scene.scene"}, resolution=128, params={"light": 0})
    g.request("sm.map")
    return g


def test_disk_cache_round_trip(tmp_path):
    first = Executor(cache_dir=tmp_path).run(map_graph())
    again = Executor(cache_dir=tmp_path).run(map_graph())
    assert first.status("sm") == "ran" and again.status("sm") == "cached"
    a, b = first["sm.map"], again["sm.map"]
    assert isinstance(b, ShadowMap)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.view, b.view)
    np.testing.assert_array_equal(a.projection, b.projection)


def replay_graph(path) -> dict:
    return {"format": "rendergraph.graph", "version": 1, "scene": "builtin:teapot",
            "nodes": [{"id": "rec", "pass": "exr", "params": {"path": str(path)}},
                      {"id": "scene", "pass": "scene", "params": {"width": 24, "height": 24}},
                      {"id": "gb", "pass": "gbuffer", "inputs": {"scene": "scene.scene"}},
                      {"id": "sh", "pass": "shadow",
                       "inputs": {"scene": "scene.scene", "shadow_map": "rec.map", "position": "gb.position",
                                  "normal": "gb.normal", "mask": "gb.mask"}}],
            "outputs": ["sh.visibility"]}


def test_exr_dump_and_replay(tmp_path):
    # --dump writes the map to sm.exr; the exr source pass loads it back whole, and a
    # shadow pass on the replayed map gives exactly the visibility of the original.
    graph_file = tmp_path / "maps.json"
    map_graph().save(graph_file)
    assert main(["run", str(graph_file), "--dump", str(tmp_path / "dump"), "-q"]) == 0
    path = tmp_path / "dump" / "sm.exr"
    specs, values, header = read_dump(path, known_resources())
    original = Executor().run(map_graph())["sm.map"]
    back = values["map"]
    assert isinstance(back, ShadowMap) and specs["map"].name == "shadow_map" and header["pass"] == "shadow_map"
    np.testing.assert_array_equal(back.depth, original.depth)  # float32 channels: bit-exact, +inf included
    np.testing.assert_array_equal(back.view, original.view)
    np.testing.assert_array_equal(back.projection, original.projection)

    replay = tmp_path / "replay.json"
    replay.write_text(json.dumps(replay_graph(path)))
    replayed = Executor().run(Graph.load(replay))["sh.visibility"]
    s = builtin_scene("teapot").with_resolution(24, 24)
    g = render_gbuffer(s, outputs=("position", "normal", "mask"))
    direct = shadow_visibility(g["position"], g["normal"], original, s.camera.view_matrix(), mask=g["mask"], pcf=3)
    np.testing.assert_array_equal(replayed, direct)


def test_exr_replay_in_a_fresh_process(tmp_path):
    # The exr node comes first, before any pass that imports rendergraph.render.shadow_map: the
    # resource kind is found through rendergraph.resources.BUILTIN_RESOURCES.
    graph_file = tmp_path / "maps.json"
    map_graph().save(graph_file)
    assert main(["run", str(graph_file), "--dump", str(tmp_path / "dump"), "-q"]) == 0
    replay = tmp_path / "replay.json"
    replay.write_text(json.dumps(replay_graph(tmp_path / "dump" / "sm.exr")))
    r = subprocess.run([sys.executable, "-m", "rendergraph", "run", str(replay), "-q"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_pass_parameters_are_checked():
    g = map_graph()
    for bad, why in ((32, "must be 0 \\(auto\\) or 64..8192"), (-1, "must be >= 0"), (9000, "must be <= 8192")):
        g.nodes["sm"].params["resolution"] = bad
        with pytest.raises(RenderGraphError, match=f"resolution.*{why}"):
            Executor().run(g)
    g.nodes["sm"].params["resolution"] = 128
    g.nodes["sm"].params["fit"] = "everything"
    with pytest.raises(RenderGraphError, match="fit"):
        Executor().run(g)
    g.nodes["sm"].params["fit"] = "scene"
    g.nodes["sm"].params["resolution"] = 128
    g.nodes["sm"].params["cull"] = "sideways"
    with pytest.raises(RenderGraphError, match="cull"):
        Executor().run(g)


@pytest.mark.parametrize("ortho", [True, False])
def test_linear_depth_kernel_matches_numpy(ortho):
    from rendergraph.render.shadow_map import linear_depth_from_ndc
    from rendergraph.render.transforms import orthographic, perspective

    proj = orthographic(-1, 1, -1, 1, 0.5, 40.0) if ortho else perspective(60.0, 1.0, 0.5, 40.0)
    ndc = np.random.default_rng(0).uniform(-1, 1, (5, 7))
    ndc[0, 0] = np.inf
    p22, p23 = proj[2, 2], proj[2, 3]
    expected = (ndc - p23) / -p22 if ortho else p23 / (ndc + p22)
    expected = np.where(np.isinf(ndc), np.inf, np.maximum(expected, 0.0)).astype(np.float32)
    np.testing.assert_array_equal(linear_depth_from_ndc(ndc, proj), expected)
    # The ends of the depth range come back as near and far.
    ends = linear_depth_from_ndc(np.array([[-1.0, 1.0]]), proj)
    np.testing.assert_allclose(ends[0], [0.5, 40.0], rtol=1e-6)


# -- fitted to what the camera sees ------------------------------------------------------------


def box_on_ground(ground: float, size: int = 128, lights=None) -> Scene:
    """The box of ``box_on_plane`` on a ground ``ground`` units wide, seen from the side."""
    import dataclasses

    base = box_on_plane(size, lights=lights)
    s = dataclasses.replace(base, objects=(MeshObject("ground", *plane(ground), material_index=0), base.objects[1]))
    return s.with_camera(position=(3.0, 5.0, 4.0), target=(0.5, 0.0, 0.0), up=(0.0, 1.0, 0.0))


def misclassified(scene: Scene, sm: ShadowMap) -> tuple[float, int, int]:
    """Fraction of the pixels facing the light that the map classifies otherwise than the rays,
    and the ground's shadowed pixel counts (rays, map)."""
    from rendergraph.render.metrics import visibility_confusion
    from rendergraph.render.raytraced_shadow import raytraced_visibility

    g = render_gbuffer(scene, outputs=("position", "normal", "mask", "face_id", "object_id"))
    truth = raytraced_visibility(scene, g["position"], g["normal"], 0, mask=g["mask"], face_id=g["face_id"])
    vis = shadow_visibility(g["position"], g["normal"], sm, scene.camera.view_matrix(), mask=g["mask"])
    view = scene.camera.view_matrix()
    n = g["normal"].astype(np.float64) @ view[:3, :3]
    lt = scene.lights[0]
    if lt.kind == "directional":
        to_light = -np.asarray(lt.direction, dtype=np.float64)
    else:
        to_light = np.asarray(lt.position) - (g["position"].astype(np.float64) - view[:3, 3]) @ view[:3, :3]
    facing = (g["mask"][..., 0] > 0) & (np.sum(n * to_light, axis=-1) > 0)
    c = visibility_confusion(vis, truth, threshold=0.5, mask=facing)
    ground = (g["object_id"][..., 0] == 0) & facing
    return c["misclassified"], int(((truth[..., 0] == 0) & ground).sum()), int(((vis[..., 0] < 0.5) & ground).sum())


def test_box_shadow_survives_a_1e4_unit_ground(errstate):
    # Rule: the map covers the receivers the camera sees and the casters over them, not the
    # whole scene, so a box's shadow on a ground 1e4 units wide is there and matches the ray-
    # traced one: at most 0.3% of the pixels facing the light classified otherwise (0.04-0.3%
    # measured at 128-512 px; the errors are the shadow's edge moving by under a texel).  Fitted
    # to the whole scene, a 2048 map's texel is 5 units: the shadow is gone.
    s = box_on_ground(1e4)
    camera_fit = render_shadow_map(s, 0)
    wrong, truth_px, map_px = misclassified(s, camera_fit)
    assert truth_px > 400 and abs(map_px - truth_px) <= 0.05 * truth_px and wrong <= 0.003
    assert camera_fit.tan_half < 10.0  # the box and what the camera sees of the ground, not 5000
    wrong_scene, truth_px, map_px = misclassified(s, render_shadow_map(s, 0, resolution=2048, fit="scene"))
    assert map_px == 0 and wrong_scene > 0.03


def test_camera_fit_covers_every_visible_receiver_and_its_casters(errstate):
    # Rule: every G-buffer point projects inside the map, at least EDGE_TEXELS from its border
    # (so the widest PCF kernel reads only map texels), and in front of its far plane; every
    # caster part over the square is behind its near plane.  A tall post outside the camera's
    # view still shadows the ground in view.
    import dataclasses

    s = box_on_ground(100.0, 96, lights=(Light("directional", direction=(1.0, -0.6, 0.4), casts_shadows=True),))
    lift = np.eye(4)
    lift[:3, 3] = [-9.0, 4.0, -3.0]
    post = MeshObject("post", *box((0.4, 8.0, 0.4)), transform=lift)
    s = dataclasses.replace(s, objects=s.objects + (post,))
    g = render_gbuffer(s, outputs=("position", "mask", "object_id"))
    assert not (g["object_id"] == 2).any()  # the post itself is not in view
    sm = render_shadow_map(s, 0, resolution=256)
    view = s.camera.view_matrix()
    world = (g["position"][g["mask"][..., 0] > 0].astype(np.float64) - view[:3, 3]) @ view[:3, :3]
    ndc = transform_points(sm.projection @ sm.view, world)
    assert (np.abs(ndc[:, :2]) <= 1.0 - 2.0 * EDGE_TEXELS / 256 + 1e-9).all()
    assert (ndc[:, 2] > -1.0).all() and (ndc[:, 2] < 1.0).all()
    post_ndc = transform_points(sm.projection @ sm.view, s.geometry().positions[-8:])
    over = (np.abs(post_ndc[:, :2]) <= 1.0).all(axis=1)
    assert (post_ndc[over, 2] > -1.0).all()
    wrong, truth_px, map_px = misclassified(s, sm)
    assert truth_px > 0 and wrong <= 0.01  # the post's shadow is in the map too


def test_point_light_near_plane_stays_in_front_of_casters(errstate):
    # Rule: fitted to the receivers in view, a point light's frustum still starts in front of a
    # caster hanging between it and them, however close to the light.
    import dataclasses

    lamp = Light("point", position=(0.5, 6.0, 0.5), casts_shadows=True)
    s = box_on_ground(40.0, 96, lights=(lamp,))
    lift = np.eye(4)
    lift[:3, 3] = [0.5, 5.5, 0.5]  # a plate 0.5 under the lamp
    plate = MeshObject("plate", *box((1.0, 0.05, 1.0)), transform=lift)
    s = dataclasses.replace(s, objects=s.objects + (plate,))
    assert not (render_gbuffer(s, outputs=("object_id",))["object_id"] == 2).any()  # not a receiver in view
    sm = render_shadow_map(s, 0, resolution=256)
    near = sm.projection[2, 3] / (sm.projection[2, 2] - 1.0)
    assert near < 0.45
    wrong, truth_px, map_px = misclassified(s, sm)
    assert truth_px > 100 and wrong <= 0.01


def test_auto_resolution_follows_the_frame_not_the_scene_scale(errstate):
    # Rule: resolution 0 gives about two texels per pixel of the light-facing receivers in view:
    # it grows with the image, stays well under 2048 for a 512 x 512 view of the teapot, and
    # does not change when the whole scene is scaled.
    s = builtin_scene("teapot")
    sizes = [render_shadow_map(s.with_resolution(n, n), 0).resolution for n in (256, 512, 1024)]
    assert 256 <= sizes[0] < sizes[1] < sizes[2] and sizes[1] < 2048
    assert 1.6 < sizes[2] / sizes[1] < 2.4
    ref = render_shadow_map(box_on_plane(128), 0)
    for scale in (1e-4, 1e4):
        sm = render_shadow_map(box_on_plane(128, scale=scale), 0)
        assert sm.resolution == ref.resolution
        assert sm.tan_half == pytest.approx(ref.tan_half * scale, rel=1e-6)

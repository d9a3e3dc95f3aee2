"""Deferred shadow-map visibility: closed-form footprints, acne, edge cases, kernel vs reference.

The helpers at the top (the box-on-plane scene and its analytic shadow polygon) are shared
with tests/test_raytraced_shadow.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.errors import RenderGraphError
from rendergraph.passes.stack import stack_visibility
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.shadow import (
    PCF_SIZES,
    shadow_visibility,
    shadow_visibility_reference,
)
from rendergraph.render.shadow_map import ShadowMap, render_shadow_map
from rendergraph.render.transforms import look_at, orthographic
from rendergraph.scene import Camera, Light, Material, MeshObject, Scene, builtin_scene
from rendergraph.scene.primitives import box, plane

# -- a box on a plane, seen from straight above, and its analytic shadow ----------------------

SUN = np.array([1.0, -1.0, 0.5])  # the way the light travels
SUN_COS = 1.0 / 1.5  # cosine between the sun and the ground's normal: |SUN_y| / |SUN|
CAM_HEIGHT, CAM_FOV, GROUND = 8.0, 40.0, 10.0
# The cube is turned about Y so no edge lines up with the pixel grid (aligned edges bias a
# pixel count by up to half a row each).
YAW = math.radians(25.0)


def yaw_matrix(scale: float = 1.0) -> np.ndarray:
    m = np.eye(4)
    c, s = math.cos(YAW), math.sin(YAW)
    m[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    m[1, 3] = 0.5 * scale
    return m


def box_on_plane(size: int = 128, *, scale: float = 1.0, direction=SUN, lights=None) -> Scene:
    """A unit cube (turned by ``YAW``) on a 10 x 10 ground (y = 0) under a sun; the camera looks straight down.

    Every ground pixel then covers the same area, ``pixel_size(scene) ** 2``.
    """
    cube, ground = box(1.0 * scale), plane(GROUND * scale)
    objects = (MeshObject("ground", *ground, material_index=0), MeshObject("box", *cube, transform=yaw_matrix(scale)))
    cam = Camera(position=(0.0, CAM_HEIGHT * scale, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0),
                 fov_y_deg=CAM_FOV, near=0.5 * scale, far=20.0 * scale, width=size, height=size)
    if lights is None:
        lights = (Light("directional", direction=direction, casts_shadows=True),)
    return Scene(cam, tuple(lights), objects, (Material("m"),), name="box_on_plane")


def pixel_size(scene: Scene) -> float:
    """World size of one pixel on the ground (the camera looks straight down at it)."""
    cam = scene.camera
    return 2.0 * cam.position[1] * math.tan(math.radians(cam.fov_y_deg) / 2.0) / cam.height


def cube_corners(scale: float = 1.0) -> np.ndarray:
    c = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]) * scale
    m = yaw_matrix(scale)
    return c @ m[:3, :3].T + m[:3, 3]


def cross2(a, b) -> float:
    """z of the cross product of two 2-D vectors."""
    return float(a[0] * b[1] - a[1] * b[0])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """``(K, 2)`` counter-clockwise hull of ``(N, 2)`` points (monotone chain)."""
    pts = sorted(set(map(tuple, np.round(points, 12))))

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and cross2(np.subtract(out[-1], out[-2]), np.subtract(p, out[-2])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def clip_convex(subject: np.ndarray, clipper: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: ``subject`` inside the counter-clockwise convex ``clipper``."""
    out = list(map(np.asarray, subject))
    for a, b in zip(clipper, np.roll(clipper, -1, axis=0)):
        inp, out = out, []
        side = [cross2(b - a, p - a) >= 0 for p in inp]
        for k, p in enumerate(inp):
            q, sq = inp[k - 1], side[k - 1]
            if side[k] != sq:
                t = cross2(b - a, q - a) / cross2(b - a, q - p)
                out.append(q + t * (p - q))
            if side[k]:
                out.append(p)
    return np.array(out)


def inside_and_distance(poly: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ``(N, 2)`` points: inside the counter-clockwise convex polygon, and the distance to its boundary."""
    inside = np.ones(len(pts), dtype=bool)
    dist = np.full(len(pts), np.inf)
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        e = b - a
        inside &= (e[0] * (pts[:, 1] - a[1]) - e[1] * (pts[:, 0] - a[0])) >= 0
        t = np.clip(((pts - a) @ e) / (e @ e), 0.0, 1.0)
        dist = np.minimum(dist, np.linalg.norm(pts - (a + t[:, None] * e), axis=1))
    return inside, dist


def ground_xz(poly3: np.ndarray) -> np.ndarray:
    return poly3[:, [0, 2]] * [1.0, -1.0]  # (x, -z): counter-clockwise seen from above stays so


def analytic_shadow(direction=SUN, scale: float = 1.0) -> np.ndarray:
    """The cube's shadow on y = 0: the hull of its corners projected along the light, as (x, -z)."""
    d = np.asarray(direction, dtype=np.float64)
    c = cube_corners(scale)
    projected = c + (-c[:, 1:2] / d[1]) * d
    return convex_hull(ground_xz(projected))


def camera_occlusion(scene: Scene, scale: float = 1.0) -> np.ndarray:
    """The ground hidden by the cube from the camera: its corners projected from the eye onto y = 0."""
    eye = scene.camera.position
    c = cube_corners(scale)
    t = eye[1] / (eye[1] - c[:, 1:2])
    return convex_hull(ground_xz(eye + t * (c - eye)))


def world_positions(scene: Scene, position: np.ndarray) -> np.ndarray:
    view = scene.camera.view_matrix()
    p = position.reshape(-1, 3).astype(np.float64)
    return (p - view[:3, 3]) @ view[:3, :3]


def ground_classification(scene: Scene, vis: np.ndarray, g: dict, *, margin: float, scale: float = 1.0):
    """Compare ground pixels with the analytic shadow: returns (wrong away from the boundary,
    pixels checked, measured shadowed area, expected visible shadowed area)."""
    ground = g["object_id"].reshape(-1) == 0
    xz = ground_xz(world_positions(scene, g["position"])[ground])
    poly = analytic_shadow(scale=scale)
    inside, dist = inside_and_distance(poly, xz)
    v = vis.reshape(-1)[ground]
    far_from_edge = dist > margin
    wrong = np.count_nonzero(far_from_edge & (inside != (v < 0.5)))
    measured = float(np.sum(1.0 - v)) * pixel_size(scene) ** 2
    expected = area(poly) - area(clip_convex(poly, camera_occlusion(scene, scale)))
    return wrong, int(np.count_nonzero(far_from_edge)), measured, expected


def gbuffer(scene: Scene) -> dict:
    return render_gbuffer(scene, outputs=("position", "normal", "mask", "object_id"))


def visibility(scene: Scene, g: dict, *, resolution: int = 1024, reference: bool = False, **kw) -> np.ndarray:
    sm = render_shadow_map(scene, 0, resolution=resolution)
    fn = shadow_visibility_reference if reference else shadow_visibility
    return fn(g["position"], g["normal"], sm, scene.camera.view_matrix(), mask=g["mask"], **kw)


# -- closed forms -------------------------------------------------------------------------------

@pytest.mark.parametrize("pcf", [1, 3])
def test_box_shadow_footprint_matches_analytic(pcf, errstate):
    # Rule: the cube's shadow on the ground is the hull of its corners projected along the
    # light. Away from its boundary (farther than the PCF footprint plus a texel and a pixel)
    # every ground pixel is classified right, and the shadowed area seen by the camera (the
    # polygon minus what the cube hides) agrees within 2 %.
    s = box_on_plane(128)
    g = gbuffer(s)
    sm = render_shadow_map(s, 0, resolution=1024)
    vis = shadow_visibility(g["position"], g["normal"], sm, s.camera.view_matrix(), mask=g["mask"], pcf=pcf)
    margin = math.sqrt(2) * (pcf / 2 * sm.texel_size() / SUN_COS + pixel_size(s))
    wrong, checked, measured, expected = ground_classification(s, vis, g, margin=margin)
    assert checked > 0.9 * np.count_nonzero(g["object_id"] == 0)
    assert wrong == 0
    assert expected > 1.0  # the scene shows a real shadow (about 600 pixels)
    assert measured == pytest.approx(expected, rel=0.02)


def test_plane_at_80_degrees_has_no_acne_at_the_defaults(errstate):
    # Rule: a plane lit 80 degrees from its normal is fully lit: the receiver-plane test has
    # no acne at any slope, for every kernel, at the default bias.
    t = math.radians(80.0)
    sun = Light("directional", direction=(math.sin(t), -math.cos(t), 0.0), casts_shadows=True)
    ground = plane(40.0)
    cam = Camera(position=(0.0, 6.0, 6.0), target=(0.0, 0.0, 0.0), fov_y_deg=50.0, width=96, height=96)
    s = Scene(cam, (sun,), (MeshObject("ground", *ground),), (Material("m"),))
    g = gbuffer(s)
    assert (g["mask"] > 0).all()
    for resolution in (256, 2048):
        for pcf in PCF_SIZES:
            vis = visibility(s, g, resolution=resolution, pcf=pcf)
            assert (vis == 1.0).all(), (resolution, pcf, int(np.count_nonzero(vis < 1)))
    # Control: the classic comparison (the receiver's own depth against every texel) at the
    # same biases does show acne there, so the test above has teeth: a PCF tap k texels away
    # sees the plane up to k * tan(80) deeper, more than the slope bias's 1 * tan(80).
    classic = visibility(s, g, resolution=256, pcf=5, receiver_plane=False)
    assert (classic < 1).mean() > 0.5


def test_pcf_is_fractional_only_near_shadow_edges(errstate):
    # Rule: with a k x k kernel a pixel gets 0 < v < 1 only when its kernel straddles the
    # shadow boundary: the kernel's texel centres lie within sqrt(2) * k / 2 texels of the
    # receiver in the light's image plane, which the ground stretches by 1 / cos(sun angle).
    # Every fractional pixel of this scene is on the ground, none on the cube.
    s = box_on_plane(128)
    g = gbuffer(s)
    sm = render_shadow_map(s, 0, resolution=512)
    for pcf in (3, 5):
        vis = shadow_visibility(g["position"], g["normal"], sm, s.camera.view_matrix(), mask=g["mask"],
                                pcf=pcf).reshape(-1)
        fractional = (vis > 0) & (vis < 1)
        assert fractional.any()
        assert (g["object_id"].reshape(-1)[fractional] == 0).all()
        xz = ground_xz(world_positions(s, g["position"]))[fractional]
        _, dist = inside_and_distance(analytic_shadow(), xz)
        assert dist.max() <= math.sqrt(2) * pcf / 2 * sm.texel_size() / SUN_COS


def test_hard_shadow_is_binary_and_pcf_levels_are_multiples(errstate):
    s = box_on_plane(48)
    g = gbuffer(s)
    hard = visibility(s, g, pcf=1)
    assert set(np.unique(hard)) <= {0.0, 1.0}
    soft = visibility(s, g, pcf=3)
    np.testing.assert_array_equal(np.round(soft * 9), soft * 9)


def test_faces_turned_from_the_light_are_dark(errstate):
    # Rule: where N.L <= 0 no light arrives: visibility 0 (the cube's far sides, seen from their side).
    s = box_on_plane(64).with_camera(position=(4.0, 3.0, 4.0), target=(0.0, 0.5, 0.0), up=(0.0, 1.0, 0.0))
    g = gbuffer(s)
    vis = visibility(s, g).reshape(-1)
    view = s.camera.view_matrix()
    n_world = g["normal"].reshape(-1, 3) @ view[:3, :3]
    away = (n_world @ -(SUN / np.linalg.norm(SUN)) <= 0) & (g["mask"].reshape(-1) > 0)
    assert away.any() and (vis[away] == 0).all()


# -- the kernel against its reference -------------------------------------------------------------

@pytest.mark.parametrize("kw", [dict(pcf=1), dict(pcf=3), dict(pcf=5, normal_offset=1.5, slope_bias=0.5),
                                dict(pcf=3, receiver_plane=False, bias=0.25)])
def test_kernel_matches_reference_on_teapot(kw, errstate):
    s = builtin_scene("teapot", resolution=6).with_resolution(64, 56)
    g = gbuffer(s)
    a = visibility(s, g, resolution=256, **kw)
    b = visibility(s, g, resolution=256, reference=True, **kw)
    np.testing.assert_array_equal(a, b)
    assert 0.0 < a.mean() < 1.0


@pytest.mark.parametrize("pcf", [1, 5])
def test_kernel_matches_reference_for_point_light(pcf, errstate):
    lamp = Light("point", position=(2.0, 4.0, 1.0), casts_shadows=True)
    s = box_on_plane(48, lights=(lamp,))
    g = gbuffer(s)
    a = visibility(s, g, resolution=256, pcf=pcf)
    b = visibility(s, g, resolution=256, pcf=pcf, reference=True)
    np.testing.assert_array_equal(a, b)
    assert (a == 0).any() and (a == 1).any()


def test_point_light_shadow_of_the_cube(errstate):
    # Rule: under a point light the cube's shadow is the hull of its corners projected from
    # the light onto the ground; away from its edge every ground pixel agrees.
    lp = np.array([2.0, 4.0, 1.0])
    s = box_on_plane(96, lights=(Light("point", position=lp, casts_shadows=True),))
    g = gbuffer(s)
    sm = render_shadow_map(s, 0, resolution=1024)
    vis = shadow_visibility(g["position"], g["normal"], sm, s.camera.view_matrix(), mask=g["mask"], pcf=1)
    c = cube_corners()
    poly = convex_hull(ground_xz(lp + (lp[1] / (lp[1] - c[:, 1:2])) * (c - lp)))
    ground = g["object_id"].reshape(-1) == 0
    xz = ground_xz(world_positions(s, g["position"])[ground])
    inside, dist = inside_and_distance(poly, xz)
    texel = float(sm.texel_size(np.linalg.norm(lp)))  # the ground near the cube is ~4.5 from the lamp
    far = dist > 2 * texel + 2 * pixel_size(s)
    v = vis.reshape(-1)[ground]
    assert np.count_nonzero(far & (inside != (v < 0.5))) == 0
    assert np.count_nonzero(inside & far) > 100


def test_spot_light_shadow_of_the_cube(errstate):
    # Rule: a spot light's map is a perspective map along its axis: the cube's shadow is the
    # hull of its corners projected from the light, as for a point light, and every ground
    # pixel away from its edge agrees.  The frustum is the spot's cone (30 degrees), not the
    # whole scene, so its texels are finer than the point light's on the same scene.
    lp = np.array([2.0, 4.0, 1.0])
    spot = Light("spot", position=lp, direction=-lp, inner_angle=20.0, outer_angle=30.0, casts_shadows=True)
    s = box_on_plane(96, lights=(spot,))
    g = gbuffer(s)
    sm = render_shadow_map(s, 0, resolution=1024)
    point_map = render_shadow_map(box_on_plane(8, lights=(Light("point", position=lp, casts_shadows=True),)), 0,
                                  resolution=1024)
    assert sm.kind == "spot" and sm.tan_half == pytest.approx(math.tan(math.radians(30.0)), rel=1e-12)
    assert sm.tan_half < 0.5 * point_map.tan_half
    np.testing.assert_allclose(-sm.view[2, :3], -lp / np.linalg.norm(lp), atol=1e-12)  # looks along the axis
    vis = shadow_visibility(g["position"], g["normal"], sm, s.camera.view_matrix(), mask=g["mask"], pcf=1)
    c = cube_corners()
    poly = convex_hull(ground_xz(lp + (lp[1] / (lp[1] - c[:, 1:2])) * (c - lp)))
    ground = g["object_id"].reshape(-1) == 0
    xz = ground_xz(world_positions(s, g["position"])[ground])
    inside, dist = inside_and_distance(poly, xz)
    texel = float(sm.texel_size(np.linalg.norm(lp)))
    far = dist > 2 * texel + 2 * pixel_size(s)
    v = vis.reshape(-1)[ground]
    assert np.count_nonzero(far & (inside != (v < 0.5))) == 0
    assert np.count_nonzero(inside & far) > 100


@pytest.mark.parametrize("pcf", [1, 5])
def test_kernel_matches_reference_for_spot_light(pcf, errstate):
    spot = Light("spot", position=(2.0, 4.0, 1.0), direction=(-2.0, -4.0, -1.0), outer_angle=20.0,
                 casts_shadows=True)
    s = box_on_plane(48, lights=(spot,))
    g = gbuffer(s)
    a = visibility(s, g, resolution=256, pcf=pcf)
    b = visibility(s, g, resolution=256, pcf=pcf, reference=True)
    np.testing.assert_array_equal(a, b)
    assert (a == 0).any() and (a == 1).any()


# -- degenerate inputs ----------------------------------------------------------------------------

def test_empty_pixels_are_lit(errstate):
    s = box_on_plane(16)
    g = gbuffer(s)
    sm = render_shadow_map(s, 0, resolution=64)
    pos, nrm = np.zeros((3, 4, 3), np.float32), np.zeros((3, 4, 3), np.float32)
    for fn in (shadow_visibility, shadow_visibility_reference):
        assert (fn(pos, nrm, sm, s.camera.view_matrix()) == 1).all()
        # A mask of 0 wins over a valid normal.
        assert (fn(g["position"], g["normal"], sm, s.camera.view_matrix(), mask=np.zeros_like(g["mask"])) == 1).all()


def test_one_by_one_image_and_map(errstate):
    s = box_on_plane(1)
    g = gbuffer(s)
    for resolution in (1, 64):
        sm = render_shadow_map(s, 0, resolution=resolution)
        for pcf in (1, 5):
            v = shadow_visibility(g["position"], g["normal"], sm, s.camera.view_matrix(), mask=g["mask"], pcf=pcf)
            r = shadow_visibility_reference(g["position"], g["normal"], sm, s.camera.view_matrix(), mask=g["mask"],
                                            pcf=pcf)
            assert v.shape == (1, 1, 1) and np.isfinite(v).all()
            np.testing.assert_array_equal(v, r)


@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_extreme_scene_scales(scale, errstate):
    # Rule: the biases are in texels, so scaling the whole scene changes nothing but rounding.
    ref_scene = box_on_plane(64)
    ref = visibility(ref_scene, gbuffer(ref_scene), resolution=512, pcf=3)
    s = box_on_plane(64, scale=scale)
    vis = visibility(s, gbuffer(s), resolution=512, pcf=3)
    assert np.isfinite(vis).all() and vis.min() >= 0 and vis.max() <= 1
    assert (vis != ref).mean() < 0.01


@pytest.mark.parametrize("direction", [(0.0, -1.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)])
def test_light_along_y_and_along_camera_up(direction, errstate):
    # +-Y is the light's look_at up vector; (0, 0, -1) is this camera's up (and grazes the ground).
    s = box_on_plane(32, direction=direction)
    g = gbuffer(s)
    vis = visibility(s, g, resolution=128, pcf=3)
    assert np.isfinite(vis).all() and 0.0 <= vis.min() and vis.max() <= 1.0
    ground = g["object_id"][..., 0] == 0
    if direction[1] < 0:  # straight down: the ground is lit except under the cube (hidden anyway)
        assert (vis[ground] == 1).all()
    else:  # from below or grazing: the ground faces away from (or edge-on to) the light
        assert (vis[ground] == 0).all()


def test_map_depth_at_the_far_plane_and_receivers_beyond_it(errstate):
    # A hand-made map: every texel at the far plane of its box, and receivers on both sides.
    view = look_at((0.0, 10.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0))
    proj = orthographic(-1.0, 1.0, -1.0, 1.0, 0.0, 10.0)
    sm = ShadowMap(np.full((8, 8), 10.0, np.float32), view, proj, "directional")
    cam = np.eye(4)  # the camera at the origin of the world, looking down -Z
    pos = np.array([[[0.0, 0.0, 0.0], [0.0, -5.0, 0.0], [0.5, -2.0, 0.5]]], np.float32)  # depths 10, 15, 12
    nrm = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (1, 3, 1))
    for fn in (shadow_visibility, shadow_visibility_reference):
        v = fn(pos, nrm, sm, cam, pcf=3, bias=0.0)
        assert v[0, :, 0].tolist() == [1.0, 0.0, 0.0]


def test_receivers_outside_the_light_frustum_are_lit(errstate):
    # A map covering only |x|, |z| <= 1 around the origin, fully occluded inside.
    view = look_at((0.0, 10.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0))
    proj = orthographic(-1.0, 1.0, -1.0, 1.0, 0.0, 20.0)
    sm = ShadowMap(np.full((16, 16), 1.0, np.float32), view, proj, "directional")
    xs = np.array([-3.0, -0.5, 0.0, 0.5, 3.0])
    pos = np.stack([xs, np.zeros(5), np.zeros(5)], -1)[None].astype(np.float32)
    nrm = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (1, 5, 1))
    for pcf in (1, 5):
        v = shadow_visibility(pos, nrm, sm, np.eye(4), pcf=pcf)[0, :, 0]
        assert v.tolist() == [1.0, 0.0, 0.0, 0.0, 1.0]
    # Behind a point light is outside its frustum too.
    lamp_view = look_at((0.0, 1.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0))
    from rendergraph.render.transforms import perspective

    pm = ShadowMap(np.zeros((16, 16), np.float32), lamp_view, perspective(60.0, 1.0, 0.1, 10.0), "point")
    above = np.array([[[0.0, 2.0, 0.0], [5.0, 0.0, 0.0]]], np.float32)  # behind the lamp; beside its cone
    up = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (1, 2, 1))
    down = -up
    assert shadow_visibility(above[:, :1], down[:, :1], pm, np.eye(4)).tolist() == [[[1.0]]]
    assert shadow_visibility(above[:, 1:], up[:, 1:], pm, np.eye(4)).tolist() == [[[1.0]]]


def test_bad_arguments():
    s = box_on_plane(4)
    g = gbuffer(s)
    sm = render_shadow_map(s, 0, resolution=64)
    with pytest.raises(ValueError, match="pcf must be one of"):
        shadow_visibility(g["position"], g["normal"], sm, s.camera.view_matrix(), pcf=4)
    with pytest.raises(TypeError, match="expected a ShadowMap"):
        shadow_visibility(g["position"], g["normal"], "map", s.camera.view_matrix())


# -- graphs: shadow -> phong, several lights, and the swap to ray tracing --------------------------

def shadow_graph(pass_name: str = "shadow", lights: int = 1) -> Graph:
    g = Graph("shadows")
    g.add("scene", "scene", width=32, height=32)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    gin = {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal", "mask": "gb.mask"}
    vis = []
    for k in range(lights):
        if pass_name == "shadow":
            g.add(f"sm{k}", "shadow_map", {"scene": "scene.scene"}, light=k, resolution=256)
            g.add(f"sh{k}", "shadow", dict(gin, shadow_map=f"sm{k}.map"), pcf=3)
        else:
            g.add(f"sh{k}", "raytraced_shadow", gin, light=k)
        vis.append(f"sh{k}.visibility")
    g.add("vis", "stack_visibility", {f"v{k}": v for k, v in enumerate(vis)}, count=lights)
    g.add("lit", "phong", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                           "albedo": "gb.albedo", "specular": "gb.specular", "shininess": "gb.shininess",
                           "mask": "gb.mask", "visibility": "vis.visibility"})
    g.request("lit.color", "vis.visibility")
    return g


def two_sun_scene(tmp_path) -> str:
    import json

    path = tmp_path / "two_suns.json"
    path.write_text(json.dumps({
        "format": "rendergraph.scene", "version": 1,
        "camera": {"position": [0, 8, 0.01], "target": [0, 0, 0], "fov_y": 40, "near": 0.5, "far": 20,
                   "resolution": [32, 32]},
        "lights": [{"type": "ambient", "intensity": 0.1},
                   {"type": "directional", "direction": [1, -1, 0.5], "casts_shadows": True},
                   {"type": "directional", "direction": [-1, -1, 0], "casts_shadows": True}],
        "objects": [{"name": "ground", "primitive": "plane", "size": 10},
                    {"name": "cube", "primitive": "box", "size": 1, "transform": {"translate": [0, 0.5, 0]}}],
    }))
    return str(path)


def test_two_lights_stacked_into_phong(tmp_path):
    scene = two_sun_scene(tmp_path)
    r = Executor().run(shadow_graph("shadow", 2), scene=scene)
    vis = r["vis.visibility"]
    assert vis.shape == (32, 32, 2) and vis.dtype == np.float32
    # Each sun throws its own shadow: the channels differ, and each has shadowed ground.
    assert (vis[..., 0] != vis[..., 1]).any()
    assert (vis[..., 0] == 0).any() and (vis[..., 1] == 0).any()
    assert np.isfinite(r["lit.color"]).all()


def test_swap_to_raytraced_shadow_by_renaming_the_pass(tmp_path):
    scene = two_sun_scene(tmp_path)
    mapped = Executor().run(shadow_graph("shadow", 2), scene=scene)["vis.visibility"]
    traced = Executor().run(shadow_graph("raytraced_shadow", 2), scene=scene)["vis.visibility"]
    assert traced.shape == mapped.shape
    assert np.mean(np.abs(traced - mapped)) < 0.03


def test_stack_visibility_count_must_match_the_wiring(tmp_path):
    g = shadow_graph("shadow", 1)
    g.nodes["vis"].params["count"] = 2
    with pytest.raises(RenderGraphError, match="v0, v1 must be connected; connected: v0"):
        Executor().run(g, scene=two_sun_scene(tmp_path))


def test_stack_visibility_function():
    a, b = np.zeros((2, 3, 1), np.float32), np.ones((2, 3, 1), np.float32)
    out = stack_visibility([a, b, a])
    assert out.shape == (2, 3, 3) and out[..., 1].tolist() == [[1, 1, 1], [1, 1, 1]]
    with pytest.raises(ValueError, match="differ in size"):
        stack_visibility([a, np.ones((3, 3, 1), np.float32)])

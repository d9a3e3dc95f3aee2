"""Ray-traced shadows: against brute force, the analytic footprint, edge cases."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_shadow import (
    box_on_plane,
    convex_hull,
    cube_corners,
    gbuffer,
    ground_classification,
    ground_xz,
    inside_and_distance,
    world_positions,
)

from rendergraph.compile import validate_params
from rendergraph.errors import ParameterError, RenderGraphError
from rendergraph.passes.raytraced_shadow import RaytracedShadowPass
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.raytrace import ray_triangle_reference
from rendergraph.render.raytraced_shadow import raytraced_visibility
from rendergraph.render.shadow_map import shadow_light
from rendergraph.scene import Camera, Light, Material, MeshObject, Scene, builtin_scene
from rendergraph.scene.primitives import plane


def traced(scene: Scene, g: dict, **kw) -> np.ndarray:
    return raytraced_visibility(scene, g["position"], g["normal"], 0, mask=g["mask"], **kw)


# -- against brute force --------------------------------------------------------------------------

def brute_force(scene: Scene, g: dict) -> np.ndarray:
    """The rule written out directly (no face ids): a ray per facing pixel from the point moved
    along its normal by 8 float32 ulps of its largest view coordinate (plus 256 float64 ulps of
    its largest world one), every triangle tested (numpy)."""
    view = scene.camera.view_matrix()
    n = g["normal"].reshape(-1, 3).astype(np.float64) @ view[:3, :3]
    n /= np.linalg.norm(n, axis=1, keepdims=True).clip(1e-300)
    p = world_positions(scene, g["position"])
    eps = 8 * 2.0 ** -24 * np.abs(g["position"].reshape(-1, 3).astype(np.float64)).max(axis=1)
    eps += 256 * 2.0 ** -52 * np.abs(p).max(axis=1)
    covered = g["mask"].reshape(-1) > 0
    to_light = np.broadcast_to(-shadow_light(scene, 0).direction, p.shape)
    facing = covered & (np.sum(n * to_light, axis=1) > 0)
    t = ray_triangle_reference(scene.geometry().triangles(), p[facing] + eps[facing, None] * n[facing],
                               to_light[facing])
    vis = np.where(covered, 0.0, 1.0)
    vis[facing] = np.isinf(t)
    return vis.reshape(g["mask"].shape).astype(np.float32)


def test_matches_brute_force(errstate):
    s = builtin_scene("teapot", resolution=3).with_resolution(40, 32)
    g = render_gbuffer(s, outputs=("position", "normal", "mask", "face_id"))
    vis = traced(s, g)
    np.testing.assert_array_equal(vis, brute_force(s, g))
    assert (vis == 0).any() and (vis == 1).any()
    # With face ids the origins sit a few float64 ulps off the triangles instead: the same
    # shadows but for rays grazing an edge.
    assert (traced(s, g, face_id=g["face_id"]) != vis).mean() < 0.01


def test_embree_engine_agrees(errstate):
    pytest.importorskip("embreex")
    s = box_on_plane(48)
    g = gbuffer(s)
    np.testing.assert_array_equal(traced(s, g, engine="embree"), traced(s, g))


# -- closed forms -------------------------------------------------------------------------------

def test_box_shadow_footprint_matches_analytic(errstate):
    # Rule: as for the shadow map, but exact: every ground pixel farther than 1e-3 from the
    # polygon's edge is classified right, and the area agrees within 2 % (the pixel sampling).
    s = box_on_plane(128)
    g = gbuffer(s)
    wrong, checked, measured, expected = ground_classification(s, traced(s, g), g, margin=1e-3)
    assert wrong == 0 and checked > 0.99 * np.count_nonzero(g["object_id"] == 0)
    assert measured == pytest.approx(expected, rel=0.02)


def test_point_light_footprint_and_max_distance(errstate):
    lp = np.array([2.0, 4.0, 1.0])
    s = box_on_plane(64, lights=(Light("point", position=lp, casts_shadows=True),))
    g = gbuffer(s)
    vis = traced(s, g)
    c = cube_corners()
    poly = convex_hull(ground_xz(lp + (lp[1] / (lp[1] - c[:, 1:2])) * (c - lp)))
    ground = g["object_id"].reshape(-1) == 0
    inside, dist = inside_and_distance(poly, ground_xz(world_positions(s, g["position"])[ground]))
    v = vis.reshape(-1)[ground]
    assert np.count_nonzero((dist > 1e-3) & (inside != (v < 0.5))) == 0 and inside.any()
    # Rule: a point light's ray stops at the light: under a lamp hung below a ceiling the
    # ground is lit, although every ray continued past the lamp would meet the ceiling.
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    flip[1, 3] = 3.0
    room = Scene(Camera(position=(0.0, 2.5, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y_deg=60.0,
                        width=24, height=24),
                 (Light("point", position=(1.0, 2.0, 0.0), casts_shadows=True),),
                 (MeshObject("ground", *plane(10.0)), MeshObject("ceiling", *plane(10.0), transform=flip)),
                 (Material("m"),))
    g2 = gbuffer(room)
    assert (g2["object_id"] == 0).all() and (traced(room, g2) == 1).all()


def test_spot_light_visibility_is_its_point_lights(errstate):
    # Rule: visibility is occlusion only: a spot's rays stop at the light like a point
    # light's, and its cone (applied by the shading passes) does not enter.
    lp = (2.0, 4.0, 1.0)
    point = box_on_plane(48, lights=(Light("point", position=lp, casts_shadows=True),))
    spot = point.with_lights((Light("spot", position=lp, direction=(0, -1, 0), outer_angle=5.0, casts_shadows=True),))
    g = gbuffer(point)
    a, b = traced(point, g), traced(spot, g)
    np.testing.assert_array_equal(a, b)
    assert (a == 0).any() and (a == 1).any()


def test_faces_turned_from_the_light_are_dark(errstate):
    s = box_on_plane(48).with_camera(position=(4.0, 3.0, 4.0), target=(0.0, 0.5, 0.0), up=(0.0, 1.0, 0.0))
    g = gbuffer(s)
    vis = traced(s, g).reshape(-1)
    n_world = g["normal"].reshape(-1, 3) @ s.camera.view_matrix()[:3, :3]
    sun = s.lights[0].direction
    away = (n_world @ -sun <= 0) & (g["mask"].reshape(-1) > 0)
    assert away.any() and (vis[away] == 0).all()


# -- degenerate inputs ------------------------------------------------------------------------------

def test_empty_pixels_one_by_one_and_no_mask(errstate):
    s = box_on_plane(1)
    g = gbuffer(s)
    v = traced(s, g)
    assert v.shape == (1, 1, 1) and np.isfinite(v).all()
    zeros = np.zeros((2, 3, 3), np.float32)
    assert (raytraced_visibility(s, zeros, zeros, 0) == 1).all()


@pytest.mark.parametrize("face_ids", [False, True])
@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_extreme_scene_scales(scale, face_ids, errstate):
    # Rule: the ray offset is derived from each point's own magnitude, so scaling the scene
    # changes nothing but rounding.
    def run(sc):
        g = render_gbuffer(sc, outputs=("position", "normal", "mask", "face_id"))
        return traced(sc, g, face_id=g["face_id"] if face_ids else None)

    ref = run(box_on_plane(48))
    vis = run(box_on_plane(48, scale=scale))
    assert np.isfinite(vis).all() and (vis != ref).mean() < 0.01


@pytest.mark.parametrize("face_ids", [False, True])
def test_box_shadow_does_not_change_when_the_ground_grows(face_ids, errstate):
    # Rule: the ray offset does not grow with the scene, so a box's shadow on the ground and
    # its own lit and shadowed faces are the same on a ground 10 or 1e4 units wide (same
    # camera).  With 1e-4 of the bounding radius, the 1e4-unit ground started its rays 0.7
    # units up: 366 pixels changed and the shadow on the ground shrank from 497 to 131 pixels.
    runs = []
    for ground in (10.0, 1e4):
        s = dataclasses.replace(box_on_plane(96), objects=(MeshObject("ground", *plane(ground), material_index=0),
                                                           box_on_plane(96).objects[1]))
        s = s.with_camera(position=(3.0, 5.0, 4.0), target=(0.5, 0.0, 0.0), up=(0.0, 1.0, 0.0))
        g = render_gbuffer(s, outputs=("position", "normal", "mask", "object_id", "face_id"))
        runs.append((traced(s, g, face_id=g["face_id"] if face_ids else None)[..., 0], g["object_id"][..., 0]))
    (a, oid_a), (b, oid_b) = runs
    both = (oid_a >= 0) & (oid_a == oid_b)
    assert ((oid_a == 1) & both).sum() > 300 and ((a == 0) & (oid_a == 0) & both).sum() > 300
    assert (a[both] != b[both]).sum() <= 2  # a ray grazing an edge may flip


@pytest.mark.parametrize("direction", [(0.0, -1.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)])
def test_light_along_y_and_along_camera_up(direction, errstate):
    s = box_on_plane(24, direction=direction)
    g = gbuffer(s)
    vis = traced(s, g)
    assert np.isfinite(vis).all()
    ground = g["object_id"][..., 0] == 0
    assert (vis[ground] == (1.0 if direction[1] < 0 else 0.0)).all()


def test_light_index_is_checked():
    s = box_on_plane(4)
    g = gbuffer(s)
    with pytest.raises(ParameterError, match="light 2 does not exist"):
        raytraced_visibility(s, g["position"], g["normal"], 2)
    with pytest.raises(ParameterError, match="engine"):
        raytraced_visibility(s, g["position"], g["normal"], 0, engine="optix")
    with pytest.raises(RenderGraphError, match="light.*must be >= 0"):
        validate_params(RaytracedShadowPass, {"light": -1}, file=None, node="rt")


def test_teapot_casts_its_shadow_right_of_the_pot(errstate):
    # The built-in scene's sun throws the teapot's shadow to the right, onto the ground.
    s = builtin_scene("teapot", resolution=6).with_resolution(48, 48)
    g = render_gbuffer(s, outputs=("position", "normal", "mask", "object_id"))
    vis = traced(s, g)[..., 0]
    ground_shadow = (g["object_id"][..., 0] == 1) & (vis == 0)
    cols = np.nonzero(ground_shadow)[1]
    pot_cols = np.nonzero(g["object_id"][..., 0] == 0)[1]
    assert cols.size > 20 and np.median(cols) > np.median(pot_cols)


def test_the_terminator_of_a_smooth_ball_is_lit(errstate):
    # Rule: a convex object shadows only its own far side, which N.L <= 0 (shading normal)
    # already makes dark: every pixel with N.L > 0 is lit.  Pixels whose shading normal faces
    # the light but whose flat triangle does not (the terminator of a coarse mesh) are where
    # a ray from the flat triangle meets the triangle itself; with face ids the origin is
    # lifted to the smooth surface first.  Control: without face ids they are shadowed.
    from test_raytraced_ao import coarse_ball

    s = coarse_ball(Light("directional", direction=(0.3, -0.2, -1.0), casts_shadows=True))
    g = render_gbuffer(s, outputs=("position", "normal", "mask", "face_id"))
    view = s.camera.view_matrix()
    n = g["normal"].astype(np.float64) @ view[:3, :3]
    to_light = -np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])
    facing = (g["mask"][..., 0] > 0) & (n @ to_light > 0)
    geo = s.geometry()
    fid = g["face_id"][..., 0]
    tri = geo.positions[geo.faces[np.maximum(fid, 0)]]
    flat_facing = np.cross(tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :]) @ to_light > 0
    terminator = facing & ~flat_facing
    assert facing.sum() > 1000 and terminator.sum() >= 5
    lifted = traced(s, g, face_id=g["face_id"])[..., 0]
    assert (lifted[facing] == 1.0).all()
    assert (traced(s, g)[..., 0][terminator] == 0.0).all()

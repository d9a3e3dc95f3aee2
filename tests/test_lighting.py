"""The one lighting path: a spot light's closed form, the numba light against the numpy one,
and every shading method lit through it (``rendergraph/render/lighting.py``)."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.halftone import halftone, halftone_reference
from rendergraph.render.lighting import SPOT, direct_light, light_reference, pack_lights
from rendergraph.render.phong import shade_phong, shade_phong_reference
from rendergraph.render.toon import shade_toon, shade_toon_reference
from rendergraph.scene import Light, Material, builtin_scene
from scenes import wall_scene

GRAPHS = Path(__file__).parent.parent / "graphs"

# The wall of tests/scenes.py (z = -5, normal +z, seen from the origin down -z with a 60 degree
# lens) and a spot HEIGHT above its centre, pointing straight at it.
WALL_Z, FOV, HEIGHT = -5.0, 60.0, 2.0


def spot_wall(size: int, inner: float, outer: float, **kw):
    spot = Light("spot", position=[0.0, 0.0, WALL_Z + HEIGHT], direction=[0.0, 0.0, -1.0], inner_angle=inner,
                 outer_angle=outer, falloff=(1.0, 0.0, 0.0), **kw)
    s = wall_scene(size, size, z=WALL_Z, fov=FOV, lights=(spot,))
    return s.__class__(camera=s.camera, lights=s.lights, objects=s.objects,
                       materials=(Material("white", diffuse=1.0, specular=0.0),))


def pixel_angles(size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(theta, points)``: each pixel centre's ray hits the wall at ``points`` (H, W, 3), seen
    from the spot at angle ``theta`` (radians) off its axis -- from the camera model alone."""
    t = math.tan(math.radians(FOV) / 2.0)
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    x, y = np.meshgrid(c * t * -WALL_Z, -c * t * -WALL_Z)  # square image: aspect 1, row 0 at the top
    points = np.stack([x, y, np.full_like(x, WALL_Z)], axis=-1)
    return np.arctan2(np.hypot(x, y), HEIGHT), points


def smoothstep_cone(theta: np.ndarray, inner: float, outer: float) -> np.ndarray:
    c, ci, co = np.cos(theta), math.cos(math.radians(inner)), math.cos(math.radians(outer))
    x = np.clip((c - co) / (ci - co), 0.0, 1.0) if ci > co else (c >= ci).astype(np.float64)
    return x * x * (3.0 - 2.0 * x)


# -- the spot light's closed form ------------------------------------------------------------

@pytest.mark.parametrize("inner, outer", [(20.0, 40.0), (0.0, 90.0), (30.0, 30.0)])
def test_spot_above_a_plane_closed_form(inner, outer, errstate):
    # Rule: a spot straight above a white wall (no falloff, no specular) lights a pixel seen
    # at angle theta off the spot's axis with cos(theta) (N.L) times the cone: 1 within the
    # inner angle, 0 beyond the outer one, smoothstep in cos(theta) between.
    size = 61
    s = spot_wall(size, inner, outer)
    theta, points = pixel_angles(size)  # from the camera model: which region each pixel is in
    g = render_gbuffer(s)
    np.testing.assert_allclose(g["position"], points, atol=1e-5)  # the G-buffer is where we think
    # The value is checked at the angle of the position the shader is given (float32, off the
    # camera model by up to ~5e-6, which the ramp's slope would turn into 1e-5 of colour).
    p = g["position"].astype(np.float64)
    theta_g = np.arctan2(np.hypot(p[..., 0], p[..., 1]), p[..., 2] - WALL_Z + HEIGHT)
    expected = np.cos(theta_g) * smoothstep_cone(theta_g, inner, outer)
    for fn in (shade_phong, shade_phong_reference):
        color = fn(g["position"], g["normal"], g["albedo"], g["specular"], g["shininess"], s.lights,
                   s.camera.view_matrix(), mask=g["mask"])
        np.testing.assert_allclose(color[..., 0], expected, rtol=1e-6, atol=1e-7)
        full = theta <= math.radians(inner) - 1e-4
        dark = theta >= math.radians(outer) + 1e-4
        ramp = ~full & ~dark
        np.testing.assert_allclose(color[full, 0], np.cos(theta_g[full]), rtol=1e-6)
        assert (color[dark] == 0.0).all()
        if inner < outer:  # a soft edge: strictly between full and none, falling with the angle
            r = color[ramp, 0] / np.cos(theta_g[ramp])
            assert ((r >= 0.0) & (r <= 1.0)).all() and r.min() < 0.5 < r.max()
            order = np.argsort(theta_g[ramp])
            assert (np.diff(r[order]) <= 1e-6).all()
        else:  # inner == outer: a hard edge
            assert not ramp[np.abs(theta - math.radians(outer)) > 1e-4].any()
        for region in (full, dark, ramp) if 0.0 < inner < outer < 90.0 else (full | ramp,):
            assert np.count_nonzero(region) > 50  # each case is really exercised


def test_spot_cone_midpoint_and_falloff(errstate):
    # Rule: at the angle whose cosine is halfway between cos(inner) and cos(outer) the cone is
    # exactly 1/2; the distance falloff multiplies it (as a point light's).
    inner, outer = 20.0, 40.0
    mid = math.acos(0.5 * (math.cos(math.radians(inner)) + math.cos(math.radians(outer))))
    d = 3.0
    p = np.array([[[d * math.sin(mid), 0.0, -d * math.cos(mid)]]])
    n = np.array([[[0.0, 0.0, 1.0]]])
    for falloff, dist_term in (((1.0, 0.0, 0.0), 1.0), ((0.0, 0.0, 1.0), 1.0 / d ** 2), ((1.0, 2.0, 0.0), 1 / 7.0)):
        spot = Light("spot", position=(0, 0, 0), direction=(0, 0, -1), inner_angle=inner, outer_angle=outer,
                     falloff=falloff)
        _, _, atten, _ = light_reference(p, n, pack_lights([spot], np.eye(4)), 0)
        assert atten[0, 0] == pytest.approx(0.5 * dist_term, rel=1e-12)


# -- the numba light is the numpy light, bit for bit ---------------------------------------------

def test_direct_light_equals_light_reference_for_every_kind(errstate):
    # Rule: direct_light (what every kernel inlines) returns exactly light_reference's L, N.L,
    # attenuation and visibility: directional, point and spot lights, shadow channels present
    # and missing, a pixel on a light, one on the spot's axis, one behind it.
    rng = np.random.default_rng(11)
    h, w = 5, 7
    position = rng.uniform(-2.0, 2.0, (h, w, 3)).astype(np.float32)
    normal = rng.normal(size=(h, w, 3))
    normal = (normal / np.linalg.norm(normal, axis=-1, keepdims=True)).astype(np.float32)
    normal[0, 0] = 0.0  # an empty pixel
    spot_pos = np.array([0.5, 1.0, -1.0], np.float32)
    position[1, 1] = spot_pos  # on the spot itself
    position[1, 2] = spot_pos + np.float32([0.0, -1.5, 0.0])  # on its axis
    position[1, 3] = spot_pos + np.float32([0.0, 1.5, 0.0])  # behind it
    view = np.eye(4)
    view[:3, :3] = [[0.6, 0.0, -0.8], [0.0, 1.0, 0.0], [0.8, 0.0, 0.6]]  # a turned camera
    view[:3, 3] = [0.3, -0.2, 0.1]
    world_spot = view[:3, :3].T @ (spot_pos - view[:3, 3])
    lights = (Light("ambient", intensity=0.3),
              Light("directional", direction=(0.3, -1.0, 0.2), casts_shadows=True),
              Light("point", position=(1.0, 2.0, 0.5), falloff=(1.0, 0.2, 0.1)),
              Light("spot", position=world_spot, direction=view[:3, :3].T @ [0.0, -1.0, 0.0], inner_angle=15.0,
                    outer_angle=70.0, casts_shadows=True),
              Light("spot", position=(-1.0, 0.5, 2.0), direction=(1.0, -0.2, -1.0), inner_angle=0.0,
                    outer_angle=90.0, falloff=(0.5, 0.0, 1.0), casts_shadows=True))
    packed = pack_lights(lights, view)
    assert list(packed.kinds[2:]) == [SPOT, SPOT] and list(packed.shadow_channel) == [0, -1, 1, 2]
    visibility = rng.uniform(-0.2, 1.2, (h, w, 2)).astype(np.float32)  # the second spot's channel is missing
    for vis_buf in (None, visibility):
        has_vis = vis_buf is not None
        buf = vis_buf if has_vis else np.zeros((1, 1, 1), np.float32)
        for k in range(packed.count):
            l_dir, ndotl, atten, vis = light_reference(position, normal, packed, k, vis_buf)
            got = np.zeros((h, w, 6))
            for i, j in itertools.product(range(h), range(w)):
                nx, ny, nz = (float(v) for v in normal[i, j])
                px, py, pz = (float(v) for v in position[i, j])
                got[i, j] = direct_light(packed.kinds, packed.params, packed.shadow_channel, k, i, j, nx, ny, nz,
                                         px, py, pz, buf, has_vis)
            np.testing.assert_array_equal(got[..., :3], l_dir)
            np.testing.assert_array_equal(got[..., 3], ndotl)
            np.testing.assert_array_equal(got[..., 4], atten)
            np.testing.assert_array_equal(got[..., 5], vis)
            assert np.isfinite(got).all()
    # The on-axis pixel is in the first spot's full cone, the one behind it gets nothing.
    _, _, atten, _ = light_reference(position, normal, packed, 2)
    assert atten[1, 2] == pytest.approx(1.0 / 1.5 ** 2) and atten[1, 3] == 0.0


def test_pack_lights_puts_the_spot_in_view_space(errstate):
    view = np.eye(4)
    view[:3, :3] = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
    view[:3, 3] = [1.0, 2.0, 3.0]
    spot = Light("spot", position=(1.0, 0.0, 0.0), direction=(2.0, 0.0, 0.0), inner_angle=60.0, outer_angle=90.0)
    packed = pack_lights([spot], view)
    np.testing.assert_allclose(packed.vecs[0], [1.0, 2.0, 4.0])
    np.testing.assert_allclose(packed.axis[0], [0.0, 0.0, 1.0])  # unit, rotated
    np.testing.assert_allclose(packed.cones[0], [0.5, 0.0], atol=1e-15)
    empty = pack_lights([Light("ambient")], view)  # no direct light: empty, well-shaped arrays
    assert empty.count == 0 and empty.axis.shape == (0, 3) and empty.cones.shape == (0, 2)


# -- every shading method lights with it ---------------------------------------------------------

def test_kernels_match_references_with_spot_lights(errstate):
    s = builtin_scene("teapot").with_resolution(48, 40)
    lights = (*s.lights, Light("spot", color=[1.0, 0.8, 0.5], intensity=30.0, position=[1.5, 4.0, 1.0],
                               direction=[-0.3, -1.0, -0.2], inner_angle=10.0, outer_angle=25.0, casts_shadows=True),
              Light("spot", intensity=5.0, position=[-2.0, 1.0, 3.0], direction=[0.5, -0.2, -1.0], outer_angle=60.0))
    s = s.with_lights(lights)
    g = render_gbuffer(s)
    rng = np.random.default_rng(9)
    vis = rng.uniform(0.0, 1.0, (40, 48, 2)).astype(np.float32)
    ao = rng.uniform(0.0, 1.0, (40, 48, 1)).astype(np.float32)
    view = s.camera.view_matrix()
    base = (g["position"], g["normal"], g["albedo"])
    for kw in ({}, {"visibility": vis, "ao": ao}):
        for model in ("blinn", "phong"):
            args = (*base, g["specular"], g["shininess"], s.lights, view)
            fast = shade_phong(*args, mask=g["mask"], model=model, **kw)
            np.testing.assert_allclose(fast, shade_phong_reference(*args, mask=g["mask"], model=model, **kw),
                                       rtol=1e-6, atol=1e-7)
        fast = shade_toon(*base, s.lights, view, mask=g["mask"], **kw)
        np.testing.assert_allclose(fast, shade_toon_reference(*base, s.lights, view, mask=g["mask"], **kw),
                                   rtol=1e-6, atol=1e-7)
        fast = halftone(*base, s.lights, view, mask=g["mask"], **kw)
        np.testing.assert_allclose(fast, halftone_reference(*base, s.lights, view, mask=g["mask"], **kw),
                                   rtol=1e-6, atol=1e-7)


def spot_scene_file(folder: Path) -> Path:
    """A ground plane seen from straight above under a shadow-casting spot, and nothing else."""
    body = {"format": "rendergraph.scene", "version": 1,
            "camera": {"position": [0, 8, 0], "target": [0, 0, 0], "up": [0, 0, -1], "fov_y": 60},
            "lights": [{"type": "spot", "position": [0, 3, 0], "direction": [0, -1, 0], "inner_angle": 25,
                        "outer_angle": 40, "falloff": "none", "casts_shadows": True}],
            "materials": [{"name": "white", "diffuse": 1.0, "specular": 0.0}],
            "objects": [{"name": "ground", "primitive": "plane", "size": 20, "material": "white"}]}
    path = folder / "spot.json"
    path.write_text(json.dumps(body))
    return path


@pytest.mark.parametrize("graph, node", [("phong.json", "lit"), ("toon.json", "toon"), ("halftone.json", "halftone"),
                                         ("halftone_ao_shadows.json", "ht"), ("deferred.json", "lit")])
def test_shipped_graphs_light_a_scene_file_with_a_spot(graph, node, tmp_path):
    # Rule: through the scene file, its pass and its kernel, each method lights the spot's
    # pool (within the outer angle) and leaves the ground beyond it unlit; the graphs with
    # shadow maps render the spot's map too.
    size = 64
    r = Executor().run(Graph.load(GRAPHS / graph), scene=str(spot_scene_file(tmp_path)),
                       outputs=[f"{node}.color", "gb.position"],
                       overrides=[f"scene.width={size}", f"scene.height={size}"])
    color, p = r[f"{node}.color"].astype(np.float64), r["gb.position"].astype(np.float64)
    # Camera 8 above the ground: view-space (x, y) at depth 8 are the ground's (x, -z).
    theta = np.arctan2(np.hypot(p[..., 0], p[..., 1]), 3.0)
    inside = theta < math.radians(25.0) - 0.02
    outside = theta > math.radians(40.0) + 0.02
    assert np.count_nonzero(inside) > 200 and np.count_nonzero(outside) > 200
    lum = color @ [0.2126, 0.7152, 0.0722]
    assert lum[inside].min() > lum[outside].max() + 0.1
    np.testing.assert_allclose(lum[outside], lum[outside].flat[0], atol=1e-6)  # unlit: all one colour
